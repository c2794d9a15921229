"""The point-cloud Laplacian of robust_laplacian (Sharp & Crane 2020)."""

from __future__ import annotations

import numpy as np
from scipy import sparse

from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.shapes import Mesh, PointCloud


class PointCloudLaplacian(Discretization):
    """Laplacian of a point cloud from local Delaunay triangulations of its neighbourhoods (tufted cover).

    Takes point clouds, and meshes by their vertices alone (the faces are ignored). The mass is
    lumped: each point's share of the estimated surface area.

    Parameters
    ----------
    n_neighbors
        neighbours of each point in its local triangulation
    mollify_factor
        intrinsic mollification, relative to the mean edge length
    """

    accepts = (PointCloud, Mesh)

    def __init__(self, n_neighbors: int = 30, mollify_factor: float = 1e-5):
        from hearshape.task import check_positive

        check_positive("n_neighbors", n_neighbors, 3)
        if isinstance(mollify_factor, bool) or not isinstance(mollify_factor, (int, float, np.number)) or not mollify_factor >= 0:
            raise InvalidOptionError(f"mollify_factor should be a non-negative number, got {mollify_factor!r}")
        self.n_neighbors = int(n_neighbors)
        self.mollify_factor = float(mollify_factor)

    def assemble(self, shape: PointCloud | Mesh) -> tuple[sparse.csr_array, sparse.csr_array]:
        import robust_laplacian

        self.check_type(shape)
        points = shape.points
        if points.shape[1] != 3:
            raise InvalidShapeError(f"{self.name} needs 3D points, got shape {points.shape}")
        if len(points) <= self.n_neighbors:
            raise InvalidShapeError(
                f"{self.name}(n_neighbors={self.n_neighbors}) needs more than {self.n_neighbors} points, "
                f"got {len(points)}"
            )
        n_distinct = len(np.unique(points, axis=0))
        if n_distinct < len(points):
            raise InvalidShapeError(
                f"{self.name}: {len(points) - n_distinct} points repeat another point's position; "
                "merge them with repair=True (CLI: --repair)"
            )
        # centred first: far from the origin, the local triangulations lose digits (2% off at a shift of
        # the shape's size), and a Laplacian cannot depend on where the shape stands
        centred = np.array(points) - points.mean(axis=0)
        spread = np.linalg.svd(centred, compute_uv=False)  # the cloud's extent along its principal axes
        if spread[1] <= 1e-6 * spread[0]:
            raise InvalidShapeError(
                f"{self.name}: the {len(points)} points lie on a line (their second principal extent is "
                f"{spread[1] / spread[0]:.1e} of the first); a Laplace-Beltrami spectrum needs points that sample a surface"
            )
        try:
            L, M = robust_laplacian.point_cloud_laplacian(centred, mollify_factor=self.mollify_factor, n_neighbors=self.n_neighbors)
        except RuntimeError as exc:  # geometry-central's asserts, where the local triangulations fail
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InvalidShapeError(
                f"{self.name}: robust_laplacian could not triangulate the neighbourhoods of these {len(points)} points "
                f"({first}); do they sample a surface? Points along a curve, or a few far from the rest, do not"
            ) from None
        return sparse.csr_array(L), sparse.csr_array(M)
