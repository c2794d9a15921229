"""Built-in discretizations of the Laplace-Beltrami operator."""

from hearshape.hookspecs import hookimpl
from hearshape.plugins.discretizations.contour import ContourLaplacian
from hearshape.plugins.discretizations.cubic_fem import CubicFEM
from hearshape.plugins.discretizations.linear_fem import LinearFEM
from hearshape.plugins.discretizations.point_cloud import PointCloudLaplacian

__all__ = ["LinearFEM", "CubicFEM", "PointCloudLaplacian", "ContourLaplacian"]


@hookimpl
def hearshape_register_discretizations():
    return [LinearFEM, CubicFEM, PointCloudLaplacian, ContourLaplacian]
