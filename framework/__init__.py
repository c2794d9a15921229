"""hearshape: shapes from their Laplace-Beltrami spectra, and spectra from shapes.

The public API::

    import hearshape
    mesh = hearshape.load("face.ply")
    spec = hearshape.spectrum(mesh, discretization="CubicFEM", k=30)
    spec.eigenvalues            # (30,) ascending, the zero eigenvalue dropped
    hearshape.default_registry().names("discretization")
"""

from hearshape.errors import (
    DuplicateComponentError,
    HearshapeError,
    InvalidOptionError,
    InvalidShapeError,
    ShapeIOError,
    SpectrumError,
    UnknownComponentError,
)
from hearshape.hookspecs import hookimpl

__version__ = "0.1.0"

# the rest of the public API loads on first use (PEP 562), so `import hearshape` and every command
# pay only for what they touch: a recovery from a spectrum file never imports scipy.sparse
_LAZY = {
    "Discretization": "hearshape.discretization",
    "load": "hearshape.io",
    "save": "hearshape.io",
    "Registry": "hearshape.registry",
    "build_plugin_manager": "hearshape.registry",
    "default_registry": "hearshape.registry",
    **{name: "hearshape.pointclouds" for name in ("sample", "scan", "reconstruct")},
    "fit_surface": "hearshape.surface_fit",
    **{name: "hearshape.shapes" for name in ("Contour", "Mesh", "PointCloud", "Shape", "boundary_contour",
                                             "largest_component", "repair")},
}
# eager: importing the submodule hearshape.spectrum would otherwise shadow the function of that name
try:
    from hearshape.spectrum import Spectrum, spectra, spectrum  # noqa: E402
except KeyboardInterrupt:  # Ctrl-C while the `hearshape` command starts (numpy): one line, as the command says it later
    import os as _os
    import sys as _sys

    if _os.path.basename(_sys.argv[0]) != "hearshape":  # a Python user's import: theirs to handle
        raise
    print("hearshape: interrupted", file=_sys.stderr)
    raise SystemExit(130) from None


#: submodules that are attributes after a plain ``import hearshape`` (``hearshape.remesh.remesh(...)``,
#: ``hearshape.tasks.Match``), imported on first use
_SUBMODULES = ("align", "cache", "checkpoints", "data", "eigen", "evaluate", "figures", "io", "model", "pointclouds",
               "registry", "remesh", "shapes", "spectrum_files", "surface_fit", "task", "tasks", "testing")


def __getattr__(name: str):
    import importlib

    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"hearshape.{name}")
    raise AttributeError(f"module 'hearshape' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | set(_SUBMODULES))


def load_model(name_or_path, **kwargs):
    """A trained model from a checkpoint path or a name in registry.yaml (see hearshape.checkpoints.load_model)."""
    from hearshape.checkpoints import load_model as _load

    return _load(name_or_path, **kwargs)

__all__ = [
    "Contour",
    "Discretization",
    "DuplicateComponentError",
    "HearshapeError",
    "InvalidOptionError",
    "InvalidShapeError",
    "Mesh",
    "PointCloud",
    "Registry",
    "Shape",
    "ShapeIOError",
    "Spectrum",
    "SpectrumError",
    "UnknownComponentError",
    "boundary_contour",
    "build_plugin_manager",
    "default_registry",
    "fit_surface",
    "hookimpl",
    "largest_component",
    "load",
    "load_model",
    "reconstruct",
    "repair",
    "sample",
    "save",
    "scan",
    "spectra",
    "spectrum",
]
