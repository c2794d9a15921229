"""hearshape: shapes from their Laplace-Beltrami spectra, and spectra from shapes.

The public API::

    import hearshape
    mesh = hearshape.load("face.ply")
    spec = hearshape.spectrum(mesh, discretization="CubicFEM", k=30)
    spec.eigenvalues            # (30,) ascending, the zero eigenvalue dropped
    hearshape.default_registry().names("discretization")
"""

from hearshape.discretization import Discretization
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
from hearshape.io import load, save
from hearshape.registry import Registry, build_plugin_manager, default_registry
from hearshape.shapes import Contour, Mesh, PointCloud, Shape, boundary_contour, largest_component, repair
from hearshape.spectrum import Spectrum, spectra, spectrum

__version__ = "0.1.0"


def load_model(name_or_path, **kwargs):
    """A trained model from a checkpoint path or a name in registry.yaml (see hearshape.training.load_model)."""
    from hearshape.training import load_model as _load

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
    "hookimpl",
    "largest_component",
    "load",
    "load_model",
    "repair",
    "save",
    "spectra",
    "spectrum",
]
