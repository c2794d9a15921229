"""Every way to extend hearshape: registration hooks, each returning component classes.

A plugin is a module (or any object) with functions of these names marked ``@hearshape.hookimpl``,
registered through the ``hearshape`` entry-point group. Built-in components come through the same
hooks. Training events are Lightning callbacks, not hooks.
"""

from __future__ import annotations

import pluggy

from hearshape.discretization import Discretization

PROJECT = "hearshape"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def hearshape_register_discretizations() -> list[type[Discretization]]:
    """Discretizations of the Laplace-Beltrami operator: subclasses of :class:`hearshape.Discretization`.

    Each is registered under its class name, the name used by ``hearshape.spectrum``, by
    ``--discretization`` on the command line and by ``class_path`` in YAML.
    """
