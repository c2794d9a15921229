"""Dense correspondence between two shapes of different connectivity, through the model's template."""

from __future__ import annotations

from typing import Literal

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.task import Result, Task, as_shape, check_positive

METHODS = ("hearshape", "descriptors", "fmap")


def laplacian_basis(mesh, k: int):
    """The first k eigenpairs (constant included) of hearshape's LinearFEM on a mesh's vertices, with its mass matrix."""
    from hearshape import eigen
    from hearshape.plugins.discretizations.linear_fem import LinearFEM

    L, M = LinearFEM().assemble(mesh)
    pairs = eigen.laplace_eigenpairs(L, M, min(k, L.shape[0] - 1), vectors=True, include_zero=True,
                                     what="LinearFEM", where=f"on this mesh of {len(mesh.verts)} points")
    return pairs.eigenvalues, pairs.eigenvectors, pairs.M


def spectral_descriptors(evals: np.ndarray, evecs: np.ndarray, n: int = 16) -> np.ndarray:
    """Heat and wave kernel signatures (pyfmaps) on hearshape's eigenpairs, (V, 2n), each column of unit RMS."""
    from pyFM.signatures import auto_HKS, auto_WKS

    d = np.hstack([auto_HKS(evals, evecs, n, scaled=True), auto_WKS(evals, evecs, n, scaled=True)])
    return d / np.sqrt((d**2).mean(axis=0, keepdims=True)).clip(1e-12)


def fmap_from_descriptors(basis_src, basis_dst, desc_src, desc_dst, k: int, alpha: float = 1e-3) -> np.ndarray:
    """The (k, k) functional map from src to dst preserving descriptors and commuting with the Laplacians.

    Row by row in closed form: ``min |C a - b|^2 + alpha sum_j (mu_i - lam_j)^2 C_ij^2``.
    """
    lam, U, M = basis_src
    mu, W, N = basis_dst
    a = U[:, :k].T @ (M @ desc_src)  # (k, p) descriptor coefficients
    b = W[:, :k].T @ (N @ desc_dst)
    scale = max(lam[k - 1], mu[k - 1]) ** 2
    C = np.empty((k, k))
    AAT = a @ a.T
    for i in range(k):
        reg = alpha * np.diag((mu[i] - lam[:k]) ** 2) / scale * np.trace(AAT) / k
        C[i] = np.linalg.solve(AAT + reg, a @ b[i])
    return C


def zoomout(p2p_ab: np.ndarray, basis_a, basis_b, k_init: int, k_final: int) -> np.ndarray:
    """ZoomOut (spectral upsampling, pyfmaps) of a vertex map a -> b, from k_init to k_final eigenfunctions."""
    from pyFM.refine.zoomout import zoomout_refine
    from pyFM.spectral import p2p_to_FM

    _, U_a, M_a = basis_a
    _, U_b, _ = basis_b
    k_final = min(k_final, U_a.shape[1], U_b.shape[1])
    k_init = min(k_init, k_final)
    fm_ba = p2p_to_FM(p2p_ab, U_b[:, :k_init], U_a[:, :k_init], A2=M_a)  # functions on b to functions on a
    if k_final == k_init:
        from pyFM.spectral import FM_to_p2p

        return FM_to_p2p(fm_ba, U_b[:, :k_init], U_a[:, :k_init])
    _, p2p = zoomout_refine(fm_ba, U_b[:, :k_final], U_a[:, :k_final], nit=k_final - k_init, step=1, A2=M_a,
                            return_p2p=True)
    return np.asarray(p2p, dtype=np.int64)


class Match(Task):
    """A dense map between two meshes of any connectivity and resolution: each vertex of the first to a vertex of the second.

    ``method="hearshape"``: each shape is recovered in the template's connectivity from its spectrum
    (``model.shape_of``), which puts the two in correspondence through the template; each vertex of
    A goes to the nearest vertex of its recovery, across to the same template vertex of B's
    recovery, and to the nearest vertex of B; then ZoomOut refines the map. Baselines, without a
    model: ``"descriptors"`` (nearest neighbours in heat and wave kernel signatures) and ``"fmap"``
    (a functional map from those descriptors, then ZoomOut). Eigenpairs come from hearshape's
    LinearFEM, descriptors and ZoomOut from pyfmaps. The result's array ``p2p`` (V_a,) holds, for
    each vertex of the first mesh, its match on the second.

    Parameters
    ----------
    method : ``hearshape`` (through the model's template) or a baseline
    refine : ZoomOut refinement of the map
    k_init : eigenfunctions where ZoomOut starts
    k_final : eigenfunctions where it ends
    """

    command = "match"
    needs_model = "optional"
    out_help = "the map (.npz: p2p, for each vertex of the first, its match on the second)"

    def __init__(self, method: Literal["hearshape", "descriptors", "fmap"] = "hearshape", refine: bool = True,
                 k_init: int = 20, k_final: int = 60):
        if method not in METHODS:
            raise InvalidOptionError(f"method should be one of {METHODS}, got {method!r}")
        self.method, self.refine = method, bool(refine)
        self.k_init = check_positive("k_init", k_init, 2)
        self.k_final = check_positive("k_final", k_final, self.k_init)

    def __call__(self, model, a, b) -> Result:
        """``model``: anything with ``shape_of(mesh) -> (V, 3)`` (a trained model), or None for a baseline."""
        from scipy.spatial import cKDTree

        from hearshape.shapes import Mesh

        if self.method == "hearshape" and model is None:
            raise InvalidOptionError("method 'hearshape' needs a model (--model NAME_OR_CKPT); the baselines need none")
        a, b = as_shape(a), as_shape(b)
        for name, s in (("first", a), ("second", b)):
            if not isinstance(s, Mesh):
                raise InvalidShapeError(f"match takes two meshes; the {name} is a {s.noun}")
        basis_a = laplacian_basis(a, self.k_final)
        basis_b = laplacian_basis(b, self.k_final)
        if self.method == "hearshape":
            ra, rb = model.shape_of(a), model.shape_of(b)
            to_template = cKDTree(ra).query(a.verts)[1]  # a's vertex -> template vertex
            p2p = cKDTree(b.verts).query(rb[to_template])[1]  # -> the same template vertex on b's recovery -> b
        else:
            da = spectral_descriptors(basis_a[0], basis_a[1])
            db = spectral_descriptors(basis_b[0], basis_b[1])
            if self.method == "descriptors":
                p2p = cKDTree(db).query(da)[1]
            else:
                from pyFM.spectral import FM_to_p2p

                C_ab = fmap_from_descriptors(basis_a, basis_b, da, db, self.k_init)  # a -> b on coefficients
                # a vertex map a -> b comes from the map of functions b -> a: its transpose, for an isometry-like pair
                p2p = FM_to_p2p(C_ab.T, basis_b[1][:, : self.k_init], basis_a[1][:, : self.k_init])
        p2p = np.asarray(p2p, dtype=np.int64)
        if self.refine and self.method != "descriptors":
            p2p = zoomout(p2p, basis_a, basis_b, self.k_init, self.k_final)

        def draw(path):
            from hearshape.figures import correspondence_figure

            correspondence_figure(a, b, p2p, path)

        return Result("Match", arrays={"p2p": p2p}, draw=draw,
                      message=f"{len(p2p)} vertices matched to {len(b.verts)} ({self.method})")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("first", help="the mesh whose vertices are matched")
        parser.add_argument("second", help="the mesh they are matched to")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        return (as_shape(cfg.first), as_shape(cfg.second))


def geodesic_errors(p2p: np.ndarray, truth: np.ndarray, mesh) -> np.ndarray:
    """Princeton protocol: geodesic distance on ``mesh`` between matched and true vertices, over sqrt(area)."""
    import potpourri3d as pp3d

    solver = pp3d.MeshHeatMethodDistanceSolver(np.asarray(mesh.verts), np.asarray(mesh.faces))
    out = np.empty(len(p2p))
    for t in np.unique(truth):
        rows = np.flatnonzero(truth == t)
        out[rows] = solver.compute_distance(int(t))[p2p[rows]]
    return out / np.sqrt(mesh.area)


def cumulative_curve(errors: np.ndarray, upto: float = 0.25, n: int = 26) -> tuple[np.ndarray, np.ndarray]:
    """The fraction of matches within each geodesic error threshold from 0 to ``upto``."""
    t = np.linspace(0, upto, n)
    return t, (errors[None] <= t[:, None]).mean(axis=1)
