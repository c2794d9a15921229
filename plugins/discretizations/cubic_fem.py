"""Cubic (P3 Lagrange) finite elements with consistent mass."""

from __future__ import annotations

from scipy import sparse

from hearshape import fem
from hearshape.discretization import Discretization
from hearshape.shapes import Mesh


class CubicFEM(Discretization):
    """P3 Lagrange elements, 10 nodes per triangle, consistent mass: ``D = V + 2E + F``.

    Nodes: the three vertices, two on each edge (at 1/3 and 2/3), one at the centroid, on the flat
    triangles of the mesh. Reference integrals are exact (docs/discretizations.md). Eigenvalues
    converge as ``h^6`` against the flat mesh; on a curved surface the flat triangles' area deficit
    is what remains, and ``normalize="area"`` removes most of it.
    """

    def check(self, shape: Mesh) -> None:
        self.check_type(shape)
        self.check_mesh(
            shape,
            nonmanifold_hint="CubicFEM needs a manifold mesh: use LinearFEM(nonmanifold='tufted') "
            "(CLI: --discretization LinearFEM --discretization.nonmanifold tufted) or fix the mesh",
        )

    def assemble(self, shape: Mesh) -> tuple[sparse.csr_array, sparse.csr_array]:
        self.check(shape)
        L, M, _ = fem.assemble(shape.verts, shape.faces, 3)
        return L, M
