"""Every way to extend hearshape: registration hooks, each returning component classes.

A plugin is a module (or any object) with functions of these names marked ``@hearshape.hookimpl``,
registered through the ``hearshape`` entry-point group. Built-in components come through the same
hooks. Training events are Lightning callbacks, not hooks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from hearshape.discretization import Discretization
    from hearshape.data import ShapeDataModule
    from hearshape.nn import Decoder, Encoder, Mapper
    from hearshape.task import Task

PROJECT = "hearshape"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def hearshape_register_discretizations() -> list[type[Discretization]]:
    """Discretizations of the Laplace-Beltrami operator: subclasses of :class:`hearshape.Discretization`.

    Each is registered under its class name, the name used by ``hearshape.spectrum``, by
    ``--discretization`` on the command line and by ``class_path`` in YAML.
    """


@hookspec
def hearshape_register_encoders() -> list[type[Encoder]]:
    """Encoders: subclasses of :class:`hearshape.nn.Encoder`, shapes (B, V, 3) or points (B, N, 3) to (B, d).

    Their constructor takes ``(n_vertices, latent_dim, ...)``; the model fills the two sizes.
    Selected with ``--model.encoder NAME`` or ``encoder: {class_path: NAME}``.
    """


@hookspec
def hearshape_register_decoders() -> list[type[Decoder]]:
    """Decoders: subclasses of :class:`hearshape.nn.Decoder`, latent codes (B, d) to vertices (B, V, 3).

    Their constructor takes ``(n_vertices, latent_dim, ...)``.
    """


@hookspec
def hearshape_register_mappers() -> list[type[Mapper]]:
    """Mappers: subclasses of :class:`hearshape.nn.Mapper`, (B, in) to (B, out): the model's pi and rho.

    Their constructor takes ``(in_features, out_features, ...)``: ``(k, d)`` for pi, ``(d, k)`` for rho.
    """


@hookspec
def hearshape_register_datasets() -> list[type[ShapeDataModule]]:
    """Datasets: subclasses of :class:`hearshape.data.ShapeDataModule`, Lightning data modules that own
    their discretization and compute every spectrum once, cached.

    Selected with ``--data NAME`` or ``data: {class_path: NAME}``.
    """


@hookspec
def hearshape_register_tasks() -> list[type[Task]]:
    """Tasks: subclasses of :class:`hearshape.task.Task`, the applications of a trained model.

    Each is a callable in Python and the ``hearshape`` subcommand named by its ``command``.
    """
