"""Laplace-Beltrami eigenvalues as differentiable functions of the vertex positions (PyTorch).

The forward pass is hearshape's sparse eigensolver on the Lagrange FEM matrices (linear or cubic,
with consistent mass, or linear with lumped mass: the row sums, a third of the adjacent triangles'
area at each vertex);
the backward pass is the eigenvalue derivative ``d lam_i = u_i^T (dL - lam_i dM) u_i`` for
M-orthonormal eigenvectors ``u_i``, contracted per triangle, so no step ever forms a dense matrix or
a dense eigendecomposition. Simple eigenvalues are assumed (the derivative of a repeated eigenvalue
is not defined; the formula gives that of the basis the solver returns).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from hearshape import eigen, fem
from hearshape.errors import InvalidOptionError

__all__ = ["EigensolveCounts", "Eigenbasis", "FEMEigenvalues", "RITZ_RTOL", "WarmStart", "fem_eigenvalues", "fem_eigenvalue_jacobian", "ritz_guards"]

# ARPACK's residual tolerance for every eigensolve of this module (the eigenvalues of fem_eigenvalues,
# which the optimizations of hearshape.tasks read, and the eigenvectors their gradients are made of):
# the eigenvectors to about 1e-6 over their gap, not to rounding, and the eigenvalues still to about
# 1e-12 (their error is the square of the residual's). On round_cuber's cubic FEM problem (k = 30)
# 90 Lanczos steps instead of 108. A mesh that looks symmetric (the kind with exact repeats, whose
# copies a loose run could miss) still takes hearshape.eigen's careful full-precision run at once.
GRADIENT_TOL = 1e-6
RITZ_RTOL = eigen.RITZ_RTOL  # the default estimated error at which a Ritz step replaces a Lanczos run (see there)


def ritz_guards(k: int) -> int:
    """How many eigenvectors beyond the k wanted an :class:`Eigenbasis` carries: the Ritz values at the
    window's edge are right only where the basis reaches past it (a cluster that the k-th eigenvalue
    cuts through, or one entering from above, is otherwise missed, and its step's ``change`` does
    not show it: on an ellipsoid, k = 12, an error of 1.8e-3 behind a change of 8e-4)."""
    return max(3, int(k) // 4)


class Eigenbasis(NamedTuple):
    """The eigenvectors of one iterate, for the next one's Rayleigh-Ritz step
    (:func:`fem_eigenvalue_jacobian`'s ``basis``).

    Attributes
    ----------
    vectors : (D, k + 1 + g) float64 M-orthonormal: the constant (the zero eigenvalue's), the k
        eigenvectors and g = :func:`ritz_guards` more where a Lanczos run made them (fewer where
        the mesh has too few degrees of freedom); a Ritz step's keep the column count of the basis
        it came from
    lanczos : whether they come from a Lanczos run (to its tolerance) or from a Ritz step (to ``rtol``)
    """

    vectors: np.ndarray
    lanczos: bool


def _cell_geometry(x: torch.Tensor, cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per triangle, ``vol * G^{-1}`` (C, 2, 2) and ``vol`` (C,) with ``G = J J^T``, ``vol = sqrt(det G)``."""
    p = x[cells]  # (C, 3, 3)
    J = p[:, 1:] - p[:, :1]  # (C, 2, 3)
    G = J @ J.transpose(1, 2)  # (C, 2, 2)
    det = G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] ** 2
    vol = det.clamp_min(1e-300).sqrt()
    adj = torch.stack([torch.stack([G[:, 1, 1], -G[:, 0, 1]], -1), torch.stack([-G[:, 0, 1], G[:, 0, 0]], -1)], -2)
    return adj / vol[:, None, None], vol  # vol * G^{-1} = adj(G) / sqrt(det G)


def _eigenpairs(x: np.ndarray, faces: np.ndarray, order: int, k: int, lumped: bool, matrices=None):
    """Eigenvalues (k,) and M-orthonormal eigenvectors (D, k) of the FEM Laplacian, the dof table and
    the area; ``matrices``: ``(L, M)`` where the caller assembled them already."""
    L, M = matrices if matrices is not None else _matrices(x, faces, order, lumped)
    pairs = eigen.laplace_eigenpairs(
        L, M, k, vectors=True, tol=GRADIENT_TOL, what=f"the order-{order} FEM Laplacian", where=f"on this mesh of {len(x)} vertices"
    )
    return pairs.eigenvalues, pairs.eigenvectors, fem.pattern(faces, len(x), order).dofs, pairs.area


def _matrices(x: np.ndarray, faces: np.ndarray, order: int, lumped: bool):
    L, M, _ = fem.assemble(x, faces, order)
    return L, (fem.lumped(M) if lumped else M)


def _reference(order: int, lumped: bool):
    mass_ref, stiff_ref = fem.reference_matrices(2, order)
    if lumped:  # the lumped mass is linear in the cell's area as well: its reference matrix lumped the same way
        mass_ref = np.diag(mass_ref.sum(axis=1))
    return mass_ref, stiff_ref


class EigensolveCounts(dict):
    """How many evaluations of a search each kind of eigensolve answered: ``lanczos``, ``ritz``, and
    ``ritz_declined`` (the Lanczos runs whose Ritz step was tried first and whose estimate exceeded
    the tolerance). A dict, so that it goes into a result's info as it is."""

    def __init__(self):
        super().__init__(lanczos=0, ritz=0, ritz_declined=0)

    def add(self, tried: bool, found: Eigenbasis) -> None:
        """One evaluation: ``tried``, whether a basis was offered for a Ritz step; ``found``, what answered."""
        self["lanczos" if found.lanczos else "ritz"] += 1
        self["ritz_declined"] += int(tried and found.lanczos)


class WarmStart:
    """The last eigenbasis of a gradient search, carried from one :func:`fem_eigenvalues` call to the
    next (``warm=``): each call's eigenpairs come from a Ritz step over the last call's basis where
    its estimated relative error is at most ``rtol`` (:func:`fem_eigenvalue_jacobian`'s rule), else
    from a Lanczos run. For a loop of small steps on one mesh (Adam's); a call of another order,
    mass, k or number of degrees of freedom takes a Lanczos run and starts the basis afresh (its
    guards included). Another mesh of the same size is not told apart: use one per mesh.
    ``counts``: how many calls each kind answered, and the Lanczos runs whose Ritz step was declined.
    A Ritz step checks no eigenvalue count: take the answer's eigenvalues from a call without it.
    """

    def __init__(self, rtol: float = RITZ_RTOL):
        self.rtol, self.basis, self.problem = eigen.check_ritz_rtol(rtol), None, None
        self.counts = EigensolveCounts()

    def solve(self, x: np.ndarray, faces: np.ndarray, order: int, k: int, lumped: bool):
        """The k eigenpairs and the dof table at ``x``; the basis kept for the next call."""
        problem = (order, lumped, k, fem.pattern(faces, len(x), order).D)
        basis = self.basis if problem == self.problem else None  # another stage's problem: a fresh start, guards included
        if self.rtol == 0:  # a Lanczos run every call, as without a warm start (no guards to keep)
            self.counts["lanczos"] += 1
            return _eigenpairs(x, faces, order, k, lumped)[:3]
        w, U, dofs, self.basis = _search_eigenpairs(x, faces, order, k, lumped, basis, self.rtol, True)
        self.problem = problem
        self.counts.add(basis is not None, self.basis)
        return w, U, dofs


class FEMEigenvalues(torch.autograd.Function):
    """``lam = FEMEigenvalues.apply(verts, faces, order, k, lumped, warm)``: the k smallest non-zero eigenvalues."""

    @staticmethod
    def forward(ctx, verts: torch.Tensor, faces: np.ndarray, order: int, k: int, lumped: bool = False,
                warm: WarmStart | None = None) -> torch.Tensor:
        x = verts.detach().cpu().double().numpy()
        w, U, dofs = _eigenpairs(x, faces, order, k, lumped)[:3] if warm is None else warm.solve(x, faces, order, k, lumped)
        ctx.save_for_backward(verts)
        ctx.faces, ctx.order, ctx.dofs, ctx.lumped = faces, order, dofs, lumped
        ctx.w, ctx.U = w, U
        return torch.tensor(w, dtype=verts.dtype, device=verts.device)  # a copy: ours is read-only

    @staticmethod
    def backward(ctx, grad_w: torch.Tensor):
        (verts,) = ctx.saved_tensors
        g = grad_w.detach().cpu().double().numpy()  # (k,)
        mass_ref, stiff_ref = _reference(ctx.order, ctx.lumped)
        u = ctx.U[ctx.dofs]  # (C, nloc, k)
        n_cells, nloc = ctx.dofs.shape
        # the gradient of sum_i g_i lam_i: per cell, P = sum_i g_i u_i u_i^T and Q = sum_i g_i lam_i u_i u_i^T
        # (nloc x nloc), then S_ab = <stiff_ref[a, b], P> and m = <mass_ref, Q>
        P = np.matmul(u * g, u.transpose(0, 2, 1)).reshape(n_cells, -1)
        Q = np.matmul(u * (g * ctx.w), u.transpose(0, 2, 1)).reshape(n_cells, -1)
        S = (P @ stiff_ref.reshape(4, -1).T).reshape(n_cells, 1, 2, 2)
        m = (Q @ mass_ref.ravel())[:, None]
        x = verts.detach().cpu().double().numpy()
        grad = _gather(_cell_gradients(x, ctx.faces, S, m), ctx.faces, len(x))[0]
        return torch.as_tensor(grad, dtype=verts.dtype, device=verts.device), None, None, None, None, None


def fem_eigenvalues(verts: torch.Tensor, faces, order: int = 3, k: int = 30, mass: str = "consistent", *,
                    warm: WarmStart | None = None) -> torch.Tensor:
    """The k smallest non-zero eigenvalues of the order-``order`` Lagrange FEM Laplacian of a triangle
    mesh, (k,), differentiable with respect to ``verts`` (V, 3).

    ``mass="lumped"`` (order 1 only, as :class:`LinearFEM`'s option) takes the mass matrix's row sums.
    """
    return FEMEigenvalues.apply(verts, np.asarray(faces, dtype=np.int64), int(order), int(k), _lumped(mass, order), warm)


def _lumped(mass: str, order: int) -> bool:
    """``mass`` checked: ``consistent``, or ``lumped`` with linear elements."""
    if mass not in ("consistent", "lumped"):
        raise InvalidOptionError(f"mass should be 'consistent' or 'lumped', got {mass!r}")
    if mass == "lumped" and int(order) != 1:
        raise InvalidOptionError(f"lumped mass is defined here for linear elements only (order 1), got order {order}")
    return mass == "lumped"


def fem_eigenvalue_jacobian(verts: np.ndarray, faces, order: int = 3, k: int = 30, mass: str = "consistent", *,
                            basis: Eigenbasis | None = None, rtol: float = RITZ_RTOL, return_basis: bool = False):
    """The k smallest non-zero FEM eigenvalues (k,) and their Jacobian (k, V, 3) at ``verts`` (V, 3).

    One eigensolve and one pass over the triangles, for all k eigenvalues at once (a Gauss-Newton
    step needs every row; k backward passes of :func:`fem_eigenvalues` would do k times the work).
    Row i is ``d lam_i / d verts``; the same formula as the backward pass, contracted per eigenvalue.

    For the iterates of a search, each a small step from the last: ``return_basis=True`` also
    returns this iterate's :class:`Eigenbasis`, and ``basis`` (a nearby iterate's, same mesh
    connectivity, order, k and mass) replaces the Lanczos run by a Rayleigh-Ritz step over that
    basis and one block of solves (:func:`hearshape.eigen.ritz_eigenpairs`, about half the cost on
    round_cuber's cubic FEM), where its estimated relative error is at most ``rtol`` and it finds
    exactly one zero eigenvalue; else the Lanczos run is made as without ``basis`` (for
    k + :func:`ritz_guards` pairs where ``return_basis``: the basis reaches past the k wanted,
    which keeps the next Ritz step right at the window's edge). A Ritz step does not check the
    eigenvalue count, so the answer of a search should come from a Lanczos run
    (``Eigenbasis.lanczos``).
    """
    lumped = _lumped(mass, order)
    eigen.check_ritz_rtol(rtol)
    x = np.asarray(verts, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    order, k = int(order), int(k)
    w, U, dofs, found = _search_eigenpairs(x, faces, order, k, lumped, basis, rtol, return_basis)
    S, m = _contractions(U, dofs, w, order, lumped)
    J = _gather(_cell_gradients(x, faces, S, m), faces, len(x))
    return (w, J, found) if return_basis else (w, J)


def _search_eigenpairs(x: np.ndarray, faces: np.ndarray, order: int, k: int, lumped: bool, basis: Eigenbasis | None, rtol: float,
                       return_basis: bool):
    """The k eigenvalues, their M-orthonormal eigenvectors (D, k), the dof table and this point's
    :class:`Eigenbasis` (None unless ``return_basis``): by a Ritz step over ``basis`` where it is
    accurate to ``rtol``, else by a Lanczos run (for k + guards pairs where ``return_basis``)."""
    L, M = _matrices(x, faces, order, lumped)
    found = _ritz(L, M, k, basis, rtol) if basis is not None and rtol > 0 else None
    if found is not None:
        w, V = found[0][1 : k + 1], found[1]
        return w, V[:, 1 : k + 1], fem.pattern(faces, len(x), order).dofs, Eigenbasis(V, False)
    g = min(ritz_guards(k), L.shape[0] - 2 - k) if return_basis else 0  # guards, where the mesh has room
    w, U, dofs, area = _eigenpairs(x, faces, order, k + max(g, 0), lumped, (L, M))
    V = Eigenbasis(np.hstack([np.full((len(U), 1), 1.0 / np.sqrt(area)), U]), True) if return_basis else None
    return w[:k], U[:, :k], dofs, V


def _ritz(L, M, k: int, basis: Eigenbasis, rtol: float):
    """The smallest eigenpairs, as many as ``basis`` has columns (the zero one first, then the k
    wanted, then the guards), by a Ritz step over ``basis``, or None where the k wanted ones'
    estimated error exceeds ``rtol`` or the zero eigenvalue is not the only one."""
    V = basis.vectors
    if V.ndim != 2 or V.shape[0] != L.shape[0] or V.shape[1] < k + 1:
        raise InvalidOptionError(f"basis should hold the constant, k = {k} eigenvectors and any guards, of {L.shape[0]} degrees of "
                                 f"freedom: (D, at least k + 1) = ({L.shape[0]}, {k + 1}+); got shape {V.shape}")
    pairs = eigen.ritz_eigenpairs(L, M, V.shape[1], V, sigma=eigen.laplace_shift(M.sum()))
    w = pairs.eigenvalues
    zeros = int(np.sum(w <= eigen.ZERO_RTOL * w[k]))
    if zeros != 1 or pairs.change[1 : k + 1].max() > rtol:
        return None
    return w, pairs.eigenvectors


def _contractions(U: np.ndarray, dofs: np.ndarray, w: np.ndarray, order: int, lumped: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per cell and eigenvalue, ``S_ab = u^T stiff_ref[a, b] u`` (C, k, 2, 2) and ``m = lam u^T mass_ref u`` (C, k)."""
    mass_ref, stiff_ref = _reference(order, lumped)
    n_cells, nloc = dofs.shape
    k = len(w)
    # each cell's local values of each eigenvector, local node first: (nloc, C * k), so that one
    # product with the (a, b, i) x j stack of the reference matrices and one row-wise sum do every
    # cell and eigenvalue (3.8x faster than the (C, nloc, k) layout on a 1000-vertex cubic mesh)
    u = U[dofs.T].reshape(nloc, n_cells * k)
    Ku = (stiff_ref.reshape(4 * nloc, nloc) @ u).reshape(4, nloc, n_cells * k)
    S = np.einsum("ajn,jn->an", Ku, u)  # (4, C * k)
    m = np.einsum("jn,jn->n", mass_ref @ u, u).reshape(n_cells, k) * w
    return S.reshape(4, n_cells, k).transpose(1, 2, 0).reshape(n_cells, k, 2, 2), m


def _cell_gradients(x: np.ndarray, faces: np.ndarray, S: np.ndarray, m: np.ndarray) -> np.ndarray:
    """d/d(corners) of each cell's ``E = <vol G^-1, S> - m vol``, (C, k, 3 corners, dim), in closed form.

    With ``G = [[A, B], [B, C]]`` (``A = e1.e1``, ``B = e1.e2``, ``C = e2.e2``), ``vol G^-1 = [[C, -B],
    [-B, A]] / vol`` and ``vol = sqrt(AC - B^2)``.
    """
    p = x[faces]  # (C, 3, dim)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    A, B, Cc = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    vol = np.sqrt(np.maximum(A * Cc - B**2, 1e-300))[:, None]  # (C, 1)
    S00, S11, S01 = S[:, :, 0, 0], S[:, :, 1, 1], S[:, :, 0, 1] + S[:, :, 1, 0]
    N = (Cc[:, None] * S00 - B[:, None] * S01 + A[:, None] * S11) / vol  # <vol G^-1, S>, (C, k)
    q = (N / vol + m) / vol  # -dE/dvol / vol: with dvol/dA = C / 2vol, dvol/dC = A / 2vol, dvol/dB = -B / vol
    EA = S11 / vol - q * Cc[:, None] / 2
    EC = S00 / vol - q * A[:, None] / 2
    EB = -S01 / vol + q * B[:, None]
    d1 = 2 * EA[:, :, None] * e1[:, None] + EB[:, :, None] * e2[:, None]  # dE/de1, (C, k, dim)
    d2 = 2 * EC[:, :, None] * e2[:, None] + EB[:, :, None] * e1[:, None]
    return np.stack([-(d1 + d2), d1, d2], axis=2)


def _gather(per_cell: np.ndarray, faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Each corner's term summed into its vertex: (C, k, 3, dim) to (k, V, dim)."""
    from scipy import sparse

    n_cells, k, _, dim = per_cell.shape
    gather = sparse.csr_array((np.ones(3 * n_cells), (faces.ravel(), np.arange(3 * n_cells))), shape=(n_vertices, 3 * n_cells))
    J = gather @ per_cell.transpose(0, 2, 1, 3).reshape(3 * n_cells, k * dim)  # (V, k * dim)
    return J.reshape(n_vertices, k, dim).transpose(1, 0, 2)

