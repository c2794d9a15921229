"""Tasks: the paper's applications, each a plain callable in Python and a subcommand of ``hearshape``.

A task is built with what it needs once (a trained model, options) and then called on shapes,
spectra or latent codes; what it returns is the input of the next task, so composing tasks is plain
Python::

    model = hearshape.load_model("runs/demo/model.ckpt")
    high = SuperResolution(model)(hearshape.load("low.ply"))
    frames = Interpolate(model, steps=5)(high, hearshape.load("other.ply"))

On the command line each registered task is the subcommand ``Task.command``: its options come from
:meth:`Task.add_arguments` and :meth:`Task.run` turns parsed options into files (PLY meshes, NPZ
arrays and, with ``--figure``, a PNG). Registered through ``hearshape_register_tasks``.
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError

__all__ = ["Task", "model_spectrum", "as_shape"]


class Task(abc.ABC):
    """One application of a trained model (or of none, for baselines).

    Subclasses set ``command`` (the subcommand's name) and implement ``__call__``,
    :meth:`add_arguments` and :meth:`run`.
    """

    command: ClassVar[str]

    @abc.abstractmethod
    def __call__(self, *args, **kwargs) -> Any:
        """Run the task on shapes, spectra or codes; returns shapes, arrays or dicts of them."""

    @classmethod
    @abc.abstractmethod
    def add_arguments(cls, parser) -> None:
        """Add the subcommand's options to a jsonargparse parser (``--out`` and ``--overwrite`` come from the base)."""

    @classmethod
    @abc.abstractmethod
    def run(cls, cfg) -> int:
        """Run from parsed options, writing the outputs; return the exit code."""

    @classmethod
    def summary(cls) -> str:
        doc = (cls.__doc__ or "").strip().splitlines()
        return doc[0] if doc else cls.command


def as_shape(shape):
    """A Shape from a Shape or a file path."""
    from hearshape.io import load
    from hearshape.shapes import Shape

    if isinstance(shape, Shape):
        return shape
    if isinstance(shape, (str, Path)):
        return load(shape)
    raise InvalidShapeError(f"expected a Mesh, PointCloud or a file path, got {type(shape).__name__}")


def model_spectrum(model, shape) -> np.ndarray:
    """The spectrum that ``model`` reads, of a shape of any connectivity: the model's own discretization, k
    and normalization. A point cloud needs a point-cloud model, whose estimate rho(E(P)) is used."""
    from hearshape.shapes import Mesh, PointCloud
    from hearshape.spectrum import spectrum

    shape = as_shape(shape)
    if isinstance(shape, PointCloud):
        if not model.point_input:
            raise InvalidShapeError(
                f"got a point cloud ({shape.n_points} points) and a dense model, which reads "
                f"{model.discretization.name} spectra of meshes; use a point-cloud model (PointNetEncoder)"
            )
        return model.estimate_spectrum(shape)
    if not isinstance(shape, Mesh):
        raise InvalidShapeError(f"expected a mesh or a point cloud, got a {shape.noun}")
    return spectrum(shape, model.discretization, k=model.hparams.k, normalize=model.info.get("normalize", "none")).eigenvalues


def check_positive(name: str, value, minimum: int = 1) -> int:
    if int(value) != value or value < minimum:
        raise InvalidOptionError(f"{name} should be an integer of at least {minimum}, got {value!r}")
    return int(value)
