"""Built-in discretizations of the Laplace-Beltrami operator."""

from hearshape.hookspecs import hookimpl

__all__ = ["hearshape_register_discretizations"]


@hookimpl
def hearshape_register_discretizations():
    # imported here, not at module import: scipy.sparse loads only when discretizations are asked for
    from hearshape.plugins.discretizations.contour import ContourLaplacian
    from hearshape.plugins.discretizations.cubic_fem import CubicFEM
    from hearshape.plugins.discretizations.linear_fem import LinearFEM
    from hearshape.plugins.discretizations.planar_domain import PlanarDomain
    from hearshape.plugins.discretizations.point_cloud import PointCloudLaplacian

    return [LinearFEM, CubicFEM, PointCloudLaplacian, ContourLaplacian, PlanarDomain]
