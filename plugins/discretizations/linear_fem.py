"""Linear (P1) finite elements: the cotangent Laplacian with consistent or lumped mass."""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy import sparse

from hearshape import fem
from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError
from hearshape.shapes import Mesh


class LinearFEM(Discretization):
    """Cotangent stiffness (P1 finite elements) with consistent or lumped mass.

    Parameters
    ----------
    mass
        ``"consistent"`` (``int phi_i phi_j``, area / 12 * [2 1 1; 1 2 1; 1 1 2] per triangle) or
        ``"lumped"`` (its row sums: a third of the area of the adjacent triangles at each vertex)
    nonmanifold
        ``"error"`` refuses meshes with edges shared by more than two faces; ``"tufted"``
        takes the stiffness of robust_laplacian's tufted cover (intrinsic Delaunay, Sharp & Crane
        2020), which accepts them. The mass is the same in both.
    """

    def __init__(
        self,
        mass: Literal["consistent", "lumped"] = "consistent",
        nonmanifold: Literal["error", "tufted"] = "error",
    ):
        if mass not in ("consistent", "lumped"):
            raise InvalidOptionError(f"LinearFEM mass should be 'consistent' or 'lumped', got {mass!r}")
        if nonmanifold not in ("error", "tufted"):
            raise InvalidOptionError(f"LinearFEM nonmanifold should be 'error' or 'tufted', got {nonmanifold!r}")
        self.mass = mass
        self.nonmanifold = nonmanifold

    def check(self, shape: Mesh) -> None:
        self.check_type(shape)
        self.check_mesh(
            shape,
            manifold=self.nonmanifold == "error",
            nonmanifold_hint="pass nonmanifold='tufted' (CLI: --discretization.nonmanifold tufted) to accept them",
        )

    def assemble(self, shape: Mesh) -> tuple[sparse.csr_array, sparse.csr_array]:
        self.check(shape)
        L, M, _ = fem.assemble(shape.verts, shape.faces, 1)
        if self.mass == "lumped":
            M = fem.lumped(M)
        if self.nonmanifold == "tufted":
            L = _tufted_stiffness(shape)
        return L, M


def _tufted_stiffness(mesh: Mesh) -> sparse.csr_array:
    import robust_laplacian

    verts = mesh.verts if mesh.verts.shape[1] == 3 else np.pad(mesh.verts, ((0, 0), (0, 1)))
    L, _ = robust_laplacian.mesh_laplacian(np.asarray(verts), np.asarray(mesh.faces))
    return sparse.csr_array(L)
