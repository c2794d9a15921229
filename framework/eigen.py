"""The smallest eigenpairs of ``L u = lam M u``: shift-invert Lanczos over a sparse Cholesky factor.

``L`` is symmetric positive semi-definite and ``M`` symmetric positive definite, so for a shift
``sigma < 0`` the matrix ``L - sigma M`` is positive definite and a Cholesky factorization solves
with it. ARPACK's shift-invert mode then finds the eigenvalues nearest ``sigma``, the smallest ones,
from a fixed start vector, so results repeat exactly run to run.

Factorizations, fastest first as measured in docs/benchmarks.md: ``"cvxopt"`` (CHOLMOD's supernodal
Cholesky over OpenBLAS, in cvxopt's wheel: the optional extra ``hearshape[cvxopt]``, GPL-3),
``"cholespy"`` (CHOLMOD bundled in a wheel, a dependency), ``"cholmod"`` (scikit-sparse over the
system's SuiteSparse), ``"superlu"`` (scipy, always present). ``"auto"`` takes the first one
importable. Small problems are solved densely.

Where the factorization gives its triangular halves (cvxopt's: ``A = R^T R``), ARPACK runs on the
standard symmetric problem ``R^-T M R^-1 v = v / (lam - sigma)`` instead of the generalized one:
the same Krylov spaces, so the same steps and eigenvalues to rounding, with one product with ``M``
a step instead of about three and no ``M``-inner products.

:func:`laplace_eigenpairs` is the one recipe every spectrum in hearshape goes through: ``k + 1``
eigenpairs at a shift scaled by the shape's measure, exactly one zero eigenvalue, that one dropped.
"""

from __future__ import annotations

import contextlib
import functools
import numbers
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import scipy.linalg
from scipy import sparse
from scipy.sparse import linalg as splinalg

from hearshape.errors import InvalidOptionError, SpectrumError

__all__ = ["FACTORIZATIONS", "RITZ_RTOL", "Eigenpairs", "Factor", "RitzPairs", "available_factorizations", "check_ritz_rtol", "eigenvalue_count", "factorize",
           "laplace_eigenpairs", "laplace_shift", "ritz_eigenpairs", "smallest_eigenpairs"]

ZERO_RTOL = 1e-8  # an eigenvalue below this fraction of the largest one computed counts as zero
DENSE_LIMIT = 600  # below this many degrees of freedom a dense solver is faster and exact
# Lanczos sees one direction of each eigenspace; the other copies of a repeated eigenvalue (symmetric
# shapes: 3 and 5 on an icosphere) only surface through rounding, and a cluster at the end of the
# window can come back short, the next eigenvalue in its place (icosphere(3), LinearFEM, k=30). So
# the sparse path runs twice where it must (docs/discretizations.md, "The eigensolver"):
# - first fast: GUARD_FAST more eigenpairs than wanted, and (eigenvalues only) ARPACK's residual
#   tolerance TOL_FAST, which leaves the eigenvalues as exact as a full-precision run (their error
#   is the square of the residual's) but stops before rounding has surfaced every copy of a repeat;
# - then, only where the first run's eigenvalues hold a cluster (two within CLUSTER_RTOL: exact
#   repeats, which only a symmetric shape has) and a count (below) does not show them whole, again
#   over the same factorization with GUARD more
#   and full precision, the settings that find every copy on the icospheres, boxes, cylinders and
#   tori of the tests. A shape without exact symmetry pays one fast run.
# A problem whose mass-matrix diagonal takes fewer than SYMMETRIC_DISTINCT of its values distinct
# (its nodes fall into orbits of a large symmetry group: 0.2% to 2.5% on those test shapes, 67% to
# 100% on the real meshes, 18% and 30% on the tests' bumpy sphere with its two mirror planes, which
# repeat no eigenvalue) takes the careful settings at once: it would need them anyway. A fast run
# that holds a cluster first goes through eigenvalue_count, which counts the eigenvalues below a
# shift past the window (Sylvester's inertia): a window it shows whole needs no second run.
GUARD = 10
GUARD_FAST = 4
TOL_FAST = 1e-8
CLUSTER_RTOL = 1e-6
SYMMETRIC_DISTINCT = 0.1
FAST_FIRST = True  # False: every sparse solve takes the careful settings at once (benchmarks time both)
CERTIFY_GAP = 1e-4  # a count's shift lies mid-way in a gap of the found eigenvalues at least this wide (relative)

# Lanczos vectors ARPACK keeps beyond the m wanted (its default keeps m + 1 more). Its basis is the
# largest buffer of a big spectrum (D x ncv doubles: 245 MB at D = 368642 with the default). Where
# the default's basis exceeds BIG_BASIS bytes, m + max(20, m / 2) are kept: as fast on the large
# benchmark shapes (docs/discretizations.md); fewer than about m + 10 stalls on the large clusters
# of symmetric shapes (an icosphere's 13-fold one at k = 30). Small problems keep the default.
LANCZOS_EXTRA = 20
BIG_BASIS = 64 * 2**20

Solve = Callable[[np.ndarray], np.ndarray]


class Factor:
    """An exact solver of ``A x = b`` (call it with ``b``, (D,) or (D, r)) and, where the factorization
    gives them, the solves with its triangular halves ``A = R^T R``: ``rinv(y) = R^-1 y`` and
    ``rinv_t(z) = R^-T z``, else None."""

    def __init__(self, solve: Solve, rinv: Solve | None = None, rinv_t: Solve | None = None):
        self.solve, self.rinv, self.rinv_t = solve, rinv, rinv_t

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self.solve(b)

    @property
    def split(self) -> bool:
        """Whether the triangular halves are there (the standard-form eigenproblem can run)."""
        return self.rinv is not None


def _per_row(v: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``v`` (D,) shaped to scale the rows of ``like``, (D,) or (D, r)."""
    return v.reshape((-1,) + (1,) * (like.ndim - 1))


def _cvxopt_lower(A: sparse.csr_array):
    """The lower triangle of ``A`` as cvxopt's sparse matrix (what CHOLMOD reads with ``uplo="L"``)."""
    import cvxopt

    C = sparse.tril(A, format="coo")
    return cvxopt.spmatrix(cvxopt.matrix(C.data), cvxopt.matrix(C.row.astype(np.int64)), cvxopt.matrix(C.col.astype(np.int64)), A.shape)


def _cholmod_factor(A: sparse.csr_array, supernodal: int):
    """CHOLMOD's ``P A P^T = L D L^T`` of the symmetric ``A`` (cvxopt), and ``D^-1`` (ones where the
    factor is supernodal ``L L^T``); ArithmeticError at a pivot CHOLMOD cannot take. ``supernodal``:
    CHOLMOD's option, 0 (simplicial ``L D L^T``, which takes negative pivots) or 1 (CHOLMOD chooses);
    whatever a caller set globally is put back after."""
    import cvxopt
    from cvxopt import cholmod

    X = _cvxopt_lower(A)
    saved = dict(cholmod.options)
    cholmod.options.clear()
    cholmod.options["supernodal"] = supernodal
    try:
        F = cholmod.symbolic(X, uplo="L")
        cholmod.numeric(X, F)
    finally:
        cholmod.options.clear()
        cholmod.options.update(saved)
    d_inv = cvxopt.matrix(1.0, (A.shape[0], 1))
    cholmod.solve(F, d_inv, sys=6)
    return F, np.asarray(d_inv).ravel()


def _cvxopt(A: sparse.csr_array) -> Factor:
    import cvxopt
    from cvxopt import cholmod

    # CHOLMOD chooses (supernodal 1): simplicial P A P^T = L D L^T where the factor is sparse (P1: its
    # solves are 1.5x faster than the supernodal one's), supernodal L L^T (D = I) where it is dense
    # enough (P3)
    try:
        F, d_inv = _cholmod_factor(A, 1)
    except ArithmeticError as exc:
        raise SpectrumError(f"the shifted operator is not positive definite (CHOLMOD stopped at column {exc.args[0]})") from None
    if not np.all(d_inv > 0):
        raise SpectrumError("the shifted operator is not positive definite (a non-positive pivot in CHOLMOD's L D L^T)")
    scale = np.sqrt(d_inv)  # D^-1/2

    def systems(*codes: int, before: np.ndarray | None = None, after: np.ndarray | None = None) -> Solve:
        def run(b: np.ndarray) -> np.ndarray:
            b = np.asarray(b, dtype=np.float64)
            if before is not None:
                b = b * _per_row(before, b)
            B = cvxopt.matrix(b)
            for code in codes:
                cholmod.solve(F, B, sys=code)
            x = np.asarray(B).reshape(b.shape)
            return x if after is None else x * _per_row(after, x)

        return run

    # with R = D^1/2 L^T P (A = R^T R): R^-1 y scales by D^-1/2, solves L^T x' = y (sys 5), then
    # x = P^T x' (sys 8: P X = B); R^-T z: z' = P z (sys 7: P^T X = B), L x = z' (sys 4), scaled by D^-1/2
    return Factor(systems(0), systems(5, 8, before=scale), systems(7, 4, after=scale))


def _cholespy(A: sparse.csr_array) -> Factor:
    from cholespy import CholeskySolverD, MatrixType

    # Handed over as CSR, never as CSC: cholespy takes a CSC input's buffers as its own, sorts them in
    # place and realloc()s them (cholespy 2.2: csc_sum_duplicates), which corrupts the heap under
    # numpy's feet; a CSR input it copies into buffers it allocated (one copy of A, no COO triplets)
    A = sparse.csr_array(A)
    indptr, indices = A.indptr.astype(np.int32, copy=False), A.indices.astype(np.int32, copy=False)
    solver = CholeskySolverD(A.shape[0], indptr, indices, A.data.astype(np.float64, copy=False), MatrixType.CSR)

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(b, dtype=np.float64)
        x = np.empty_like(b)
        solver.solve(b, x)
        return x

    return Factor(solve)


def _cholmod(A: sparse.csr_array) -> Factor:
    from sksparse.cholmod import cholesky

    return Factor(cholesky(sparse.csc_matrix(A)))


def _superlu(A: sparse.csr_array) -> Factor:
    # a symmetric ordering and no pivoting: what a Cholesky-like LU of an SPD matrix wants
    lu = splinalg.splu(
        sparse.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
    )
    return Factor(lu.solve)


FACTORIZATIONS: dict[str, Callable[[sparse.csr_array], Factor]] = {
    "cvxopt": _cvxopt,
    "cholespy": _cholespy,
    "cholmod": _cholmod,
    "superlu": _superlu,
}

_MODULES = {"cvxopt": "cvxopt.cholmod", "cholespy": "cholespy", "cholmod": "sksparse.cholmod", "superlu": "scipy.sparse.linalg"}


def check_factorization(factorization: str) -> None:
    """Refuse, before any work, a factorization that is no name of :data:`FACTORIZATIONS` or not
    installed here (a dense or cached problem would never ask for it, and a family's first sparse one
    would fail late, blaming its file)."""
    if factorization == "auto":
        return
    if factorization not in FACTORIZATIONS:
        raise InvalidOptionError(f"factorization should be 'auto' or one of {sorted(FACTORIZATIONS)}, got {factorization!r}")
    if factorization not in available_factorizations():
        hint = " (pip install hearshape[cvxopt])" if factorization == "cvxopt" else (
            " (scikit-sparse, over the system's SuiteSparse)" if factorization == "cholmod" else "")
        raise InvalidOptionError(f"factorization {factorization!r} is not installed{hint}; available here: {available_factorizations()}")


def available_factorizations() -> list[str]:
    """Names of the factorizations importable here, fastest first."""
    import importlib.util

    out = []
    for name, module in _MODULES.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            out.append(name)
    return out


def factorize(A: sparse.sparray, factorization: str = "auto") -> Factor:
    """An exact sparse solver of the symmetric positive definite ``A``: ``factorize(A)(b)`` solves
    ``A x = b`` for ``b`` (D,) or (D, r). ``factorization``: ``"auto"`` (the first installed of
    :data:`FACTORIZATIONS`, fastest first) or one of them by name."""
    A = sparse.csr_array(A)
    if factorization == "auto":
        factorization = available_factorizations()[0]
    if factorization not in FACTORIZATIONS:
        raise InvalidOptionError(
            f"factorization should be 'auto' or one of {sorted(FACTORIZATIONS)}, got {factorization!r}"
        )
    try:
        return FACTORIZATIONS[factorization](A)
    except ImportError as exc:
        raise InvalidOptionError(
            f"factorization {factorization!r} is not installed ({exc}); available here: "
            f"{available_factorizations()}"
        ) from None


def _condense(A: sparse.csr_array) -> tuple | None:
    """The elimination of the degrees of freedom coupled to nothing but a clique, when it pays.

    An independent set of the degrees of freedom with the fewest couplings (the interior node of each
    P3 triangle; on a boundary, where the nodes of a boundary edge have as few, each one coupled to
    no candidate of lower index) has a diagonal block of its own; when eliminating it adds no fill
    (their neighbours are already coupled to each other) the Schur complement
    ``S = A_oo - A_ob diag(A_bb)^-1 A_bo`` is as sparse as ``A_oo`` and smaller than ``A``, so it
    factorizes and solves faster, exactly. Returns ``(b, o, d, A_ob, S)`` (the eliminated and kept
    degrees of freedom, the eliminated diagonal, the coupling, the complement), or None where no such
    set is worth eliminating. ``A`` is symmetric, so ``A_bo`` is ``A_ob.T``.
    """
    D = A.shape[0]
    degree = np.diff(A.indptr)
    b = np.flatnonzero(degree == degree.min())
    Acc = A[b][:, b]  # the candidates' couplings among themselves, the diagonal included
    first = np.minimum.reduceat(Acc.indices, Acc.indptr[:-1]) == np.arange(len(b))  # an independent set
    b, d = b[first], Acc.diagonal()[first]
    del Acc
    if len(b) < 0.1 * D:
        return None
    cand = np.zeros(D, dtype=bool)
    cand[b] = True
    o = np.flatnonzero(~cand)
    Ao = A[o]
    Aob, Aoo = Ao[:, b], Ao[:, o]
    del Ao
    S = (Aoo - Aob @ sparse.diags_array(1.0 / d) @ Aob.T).tocsr()
    if S.nnz > Aoo.nnz:  # elimination would add fill: leave it to the factorization's ordering
        return None
    return b, o, d, Aob, S


def _shift_invert_solver(L: sparse.csr_array, M: sparse.csr_array, sigma: float, factorization: str) -> Factor:
    """An exact solver of ``A = L - sigma M``, condensed (:func:`_condense`) where that pays, with
    the triangular halves of ``A`` where the factorization gives them. ``A`` and the Schur
    complement live only here: each is released once what follows it is built, before the
    eigensolver's vectors are."""
    A = _shifted(L, M, sigma)
    parts = _condense(A)
    if parts is None:
        return factorize(A, factorization)
    del A
    b, o, d, Aob, S = parts
    del parts
    solve_S = factorize(S, factorization)
    del S
    Abo = Aob.T

    def solve(r: np.ndarray) -> np.ndarray:
        y = r[b] / _per_row(d, r)
        x = np.empty(r.shape)
        xo = solve_S(r[o] - Aob @ y)
        x[o] = xo
        x[b] = y - (Abo @ xo) / _per_row(d, r)
        return x

    if not solve_S.split:
        return Factor(solve)
    # A = R^T R with R = [[D^1/2, D^-1/2 A_bo], [0, R_S]] (rows b, o) and S = R_S^T R_S
    root = np.sqrt(d)

    def rinv(y: np.ndarray) -> np.ndarray:
        x = np.empty(y.shape)
        xo = solve_S.rinv(y[o])
        x[o] = xo
        x[b] = y[b] / _per_row(root, y) - (Abo @ xo) / _per_row(d, y)
        return x

    def rinv_t(z: np.ndarray) -> np.ndarray:
        w = np.empty(z.shape)
        wb = z[b] / _per_row(root, z)
        w[b] = wb
        w[o] = solve_S.rinv_t(z[o] - Aob @ (wb / _per_row(root, z)))
        return w

    return Factor(solve, rinv, rinv_t)


def eigenvalue_count(L: sparse.sparray, M: sparse.sparray, tau: float, factorization: str = "auto") -> int | None:
    """How many eigenvalues of ``L u = lam M u`` lie below ``tau``, counted, not computed.

    Sylvester's law of inertia: ``L - tau M`` has as many negative eigenvalues as the pencil has
    eigenvalues below ``tau``, and as many as the pivots of its ``L D L^T`` factorization that are
    negative. The factorization is CHOLMOD's simplicial ``L D L^T`` (cvxopt) where cvxopt is
    installed (``factorization`` ``"auto"`` or ``"cvxopt"``), else SuperLU's with diagonal pivots
    only (the other factorizations give no pivots); the eliminated interior nodes of
    :func:`_condense` add their own pivots, the diagonal. Neither pivots off the diagonal, so the
    count is only trusted where the factorization solves ``(L - tau M) x = b`` to a backward error
    of :data:`COUNT_BACKWARD` for a random ``b``; None where it does not (or hits a zero pivot):
    ``tau`` then lies too close to an eigenvalue to say. A count costs about one factorization.
    """
    if factorization != "auto" and factorization not in FACTORIZATIONS:
        raise InvalidOptionError(f"factorization should be 'auto' or one of {sorted(FACTORIZATIONS)}, got {factorization!r}")
    if factorization == "cvxopt" and "cvxopt" not in available_factorizations():
        raise InvalidOptionError(f"factorization 'cvxopt' is not installed (pip install hearshape[cvxopt]); available here: "
                                 f"{available_factorizations()}")
    cvx = factorization == "cvxopt" or (factorization == "auto" and "cvxopt" in available_factorizations())
    L, M = sparse.csr_array(L), sparse.csr_array(M)
    A = _shifted(L, M, tau)
    parts = _condense(A)
    negative, S = 0, A
    if parts is not None:
        _, _, d, _, S = parts
        if not np.all(d != 0):
            return None
        negative = int(np.sum(d < 0))
    pivots = _pivots(S, "cvxopt" if cvx else "superlu")
    return None if pivots is None else negative + int(np.sum(pivots < 0))


COUNT_BACKWARD = 1e-10


def _pivots(A: sparse.csr_array, how: str) -> np.ndarray | None:
    """The pivots ``D`` of a symmetric ``P A P^T = L D L^T`` without off-diagonal pivoting, or None
    where one is zero or the factorization's backward error exceeds :data:`COUNT_BACKWARD`."""
    b = np.random.default_rng(1).standard_normal(A.shape[0])
    if how == "cvxopt":
        import cvxopt
        from cvxopt import cholmod

        try:
            F, d_inv = _cholmod_factor(A, 0)  # simplicial L D L^T: it takes negative pivots
        except ArithmeticError:  # a zero pivot
            return None
        x = cvxopt.matrix(b)
        cholmod.solve(F, x, sys=0)
        pivots, x = 1.0 / d_inv, np.asarray(x).ravel()
    else:
        try:
            lu = splinalg.splu(sparse.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                               options={"SymmetricMode": True})
        except RuntimeError:  # exactly singular
            return None
        if not np.array_equal(lu.perm_r, lu.perm_c):  # a pivot off the diagonal: no L D L^T
            return None
        pivots, x = lu.U.diagonal(), lu.solve(b)
    scale = np.abs(A).max() * np.abs(x).max() + np.abs(b).max()
    if not np.all(np.isfinite(x)) or np.abs(A @ x - b).max() > COUNT_BACKWARD * scale:
        return None
    return pivots


def _shifted(L: sparse.csr_array, M: sparse.csr_array, shift: float) -> sparse.csr_array:
    """``L - shift M``, on the one pattern where the two share it (hearshape.fem's assemblies)."""
    if L.nnz == M.nnz and np.array_equal(L.indptr, M.indptr) and np.array_equal(L.indices, M.indices):
        return sparse.csr_array((L.data - shift * M.data, L.indices, L.indptr), shape=L.shape)
    return (L - shift * M).tocsr()


def smallest_eigenpairs(
    L: sparse.sparray,
    M: sparse.sparray,
    n: int,
    *,
    sigma: float,
    vectors: bool = False,
    factorization: str = "auto",
    tol: float | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """The ``n`` smallest eigenpairs of ``L u = lam M u``.

    Parameters
    ----------
    L : (D, D) sparse, symmetric positive semi-definite
    M : (D, D) sparse, symmetric positive definite
    n : how many eigenpairs, ``n < D``
    sigma : negative shift, small against the smallest non-zero eigenvalue
    vectors : also return the eigenvectors
    factorization : ``"auto"``, ``"cvxopt"``, ``"cholespy"``, ``"cholmod"`` or ``"superlu"``
    tol : ARPACK's relative residual tolerance of the fast run; None: :data:`TOL_FAST` for
        eigenvalues alone, full precision with eigenvectors (whose error is the residual's, where the
        eigenvalues' is its square). A caller that needs the eigenvectors only to about ``tol``
        (a gradient, a Jacobian for a Gauss-Newton step) saves the last Lanczos steps with a
        looser one (:data:`hearshape.eigen_grad.GRADIENT_TOL`).
        The careful run (clusters) is at full precision always.

    Returns
    -------
    evals : (n,) float64 ascending
    evecs : (D, n) float64 M-orthonormal, or None
        On the sparse path ARPACK is asked for :data:`GUARD_FAST` more pairs, then, where those hold
        an exact repeat that :func:`eigenvalue_count` does not show whole, for :data:`GUARD` more at
        full precision (at once where the mass matrix looks symmetric, :func:`_looks_symmetric`); the
        extra ones are dropped here.
    """
    D = L.shape[0]
    if n > D:
        raise SpectrumError(f"asked for {n} eigenpairs of a problem with only {D} degrees of freedom")
    if not sigma < 0:
        raise InvalidOptionError(f"sigma should be negative, got {sigma}")
    if tol is None:
        tol = 0.0 if vectors else TOL_FAST
    if not 0 <= tol < 1:
        raise InvalidOptionError(f"tol should be at least 0 (full precision) and below 1, got {tol}")
    if D <= DENSE_LIMIT or n >= D - 1:
        with _one_blas_thread() if D <= DENSE_LIMIT else contextlib.nullcontext():
            w, U = scipy.linalg.eigh(L.toarray(), M.toarray(), subset_by_index=[0, n - 1])
        return w, (U if vectors else None)
    L, M = sparse.csr_array(L), sparse.csr_array(M)
    factor = _shift_invert_solver(L, M, sigma, factorization)
    v0 = np.random.default_rng(0).standard_normal(D)  # fixed: the same answer on every run
    # the fast run; where it holds a repeat that a count does not show whole, the careful settings
    # (at once where the mass matrix looks symmetric)
    if FAST_FIRST and not _looks_symmetric(M):
        w, U = _arpack(L, M, factor, n, sigma, v0, vectors, GUARD_FAST, tol)
        if not _clustered(w) or _certified(L, M, w, n, factorization):
            return w[:n], (None if U is None else U[:, :n])
        del U
    w, U = _arpack(L, M, factor, n, sigma, v0, vectors, GUARD, 0.0)
    return w[:n], (None if U is None else U[:, :n])


@functools.lru_cache(maxsize=1)
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _one_blas_thread():
    """BLAS on one thread for a small dense solve, whatever the process's setting: a problem this small
    gains nothing from a second thread, and where other work holds the cores the threads wait for
    each other (2026-12-25, a loaded 2-core machine, 31 of 300 and of 600 eigenpairs: 7 to 16 ms on
    one thread against 19 to 20 on two, and 31 to 50 against 70 to 90; an audit's 305 x 305 problem
    took 2.9 s on two threads beside other work, 7 ms on one)."""
    return _blas_controller().limit(limits=1, user_api="blas")


def _certified(L, M, w: np.ndarray, n: int, factorization: str) -> bool | None:
    """Whether the ascending eigenvalues ``w`` (``n`` wanted, then guards) are every eigenvalue below
    the middle of their first gap from the ``n``-th on (at least :data:`CERTIFY_GAP` relative), as
    :func:`eigenvalue_count` counts them there: True, False (the count says some are missing), or
    None (no such gap among the guards, or no count to be had)."""
    wide = np.flatnonzero((w[n:] - w[n - 1:-1]) >= CERTIFY_GAP * np.abs(w[n:]))
    if not len(wide):
        return None
    j = n + int(wide[0])
    count = eigenvalue_count(L, M, 0.5 * (w[j - 1] + w[j]), factorization)
    return None if count is None else count == j


def _arpack(L, M, factor: Factor, n: int, sigma: float, v0: np.ndarray, vectors: bool, guard: int, tol: float):
    """``n + guard`` eigenpairs nearest ``sigma`` from ARPACK, ascending: on the standard problem
    ``R^-T M R^-1`` where ``factor`` is split, else in its generalized shift-invert mode. Both see
    the eigenvalues ``1 / (lam - sigma)``, so ``tol`` means the same in both."""
    D = L.shape[0]
    m = min(n + guard, D - 2)
    ncv = None  # ARPACK's default, 2m + 1, where its basis is small
    if D * (2 * m + 1) * 8 > BIG_BASIS:
        ncv = min(m + max(LANCZOS_EXTRA, m // 2), D - 1)
    if factor.split:
        op = splinalg.LinearOperator((D, D), matvec=lambda v: factor.rinv_t(M @ factor.rinv(v)), dtype=np.float64)
        result = splinalg.eigsh(op, m, which="LA", v0=v0, ncv=ncv, tol=tol, return_eigenvectors=vectors)
        mu, V = result if vectors else (result, None)
        w = sigma + 1.0 / mu
        # u = R^-1 v is L u = lam M u's eigenvector with u^T A u = 1, so u^T M u = 1 / (lam - sigma) = mu
        U = None if V is None else factor.rinv(V) / np.sqrt(mu)
    else:
        op = splinalg.LinearOperator((D, D), matvec=factor, dtype=np.float64)
        mass = splinalg.LinearOperator((D, D), matvec=M.dot, dtype=np.float64)  # lean: ARPACK calls it ~3x per step
        result = splinalg.eigsh(L, m, mass, sigma=sigma, OPinv=op, v0=v0, ncv=ncv, tol=tol, return_eigenvectors=vectors)
        w, U = result if vectors else (result, None)
    order = np.argsort(w)
    return w[order], (None if U is None else U[:, order])


def laplace_shift(area: float, dim: int = 2) -> float:
    """The shift of :func:`laplace_eigenpairs`' solves: ``-1e-3`` in the eigenvalues of a shape of
    unit measure (they are O(1) there), for a shape of measure ``area`` in ``dim`` dimensions."""
    return -1e-3 * float(area) ** (-2.0 / dim)


# The largest estimated relative eigenvalue error (ritz_eigenpairs' ``change``) at which a search
# takes a Rayleigh-Ritz step from a nearby iterate's eigenvectors instead of a Lanczos run
# (hearshape.eigen_grad, hearshape.tasks.Isospectralize's ``ritz_rtol``). On round_cuber's trials,
# over a basis with guards, the estimate overstated the error 2x to 10x; with 1e-2 that search
# ended as close to its target as with a Lanczos run every trial (cubic spectral error 0.038
# against 0.042) in 0.63x the time (docs/discretizations.md).
RITZ_RTOL = 1e-2


def check_ritz_rtol(rtol, name: str = "rtol") -> float:
    """``rtol`` as a float, where it is a number from 0 (a Lanczos run every time) to below 1; else an
    :class:`InvalidOptionError` that names the option ``name``."""
    if isinstance(rtol, (bool, np.bool_)) or not isinstance(rtol, numbers.Real) or not 0 <= rtol < 1:
        raise InvalidOptionError(f"{name} should be at least 0 (a Lanczos run every time) and below 1, got {rtol!r}")
    return float(rtol)


class RitzPairs(NamedTuple):
    """What :func:`ritz_eigenpairs` returns.

    Attributes
    ----------
    eigenvalues : (n,) float64 ascending, the Ritz values
    eigenvectors : (D, n) float64 M-orthonormal, the Ritz vectors
    change : (n,) how much the block step moved each Ritz value, relative to it: an estimate of its
        error; where ``basis`` reaches a few vectors past the n wanted, an overestimate where measured
        (2x to 10x on round_cuber's cubic trials), and where it does not, an underestimate at a
        cluster the window cuts (docs/discretizations.md)
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    change: np.ndarray


def ritz_eigenpairs(L: sparse.sparray, M: sparse.sparray, n: int, basis: np.ndarray, *, sigma: float,
                    steps: int = 1, factorization: str = "auto") -> RitzPairs:
    """The ``n`` smallest eigenpairs of ``L u = lam M u`` from eigenvectors of a nearby problem, by
    Rayleigh-Ritz over ``span[basis, (L - sigma M)^-1 M basis]``: one block of shift-invert solves
    (one per column of ``basis``) where a Lanczos run takes about three per wanted eigenpair.

    For a sequence of nearby problems of one pattern (an optimization's iterates, each a small step
    from the last), where ``basis`` holds the last one's eigenvectors: those are first-order right,
    so the Ritz values over ``basis`` alone are second-order right, and the block step improves
    them further. No count of the eigenvalues is checked: one that entered the window from beyond
    the basis's span is missed, so this is for the intermediate steps of a search, not for an
    answer. ``change`` tells how far to trust each pair (the relative difference between the Ritz
    values over ``basis`` alone and over the whole space).

    Parameters
    ----------
    L, M, sigma, factorization : as :func:`smallest_eigenpairs`
    n : how many eigenpairs, at most the number of columns of ``basis``
    basis : (D, r) the guesses, e.g. the M-orthonormal eigenvectors of the previous iterate (the
        constant included where the zero eigenpair is wanted), best with a few more than ``n`` (the
        Ritz values at the window's edge are right only where the basis reaches past it)
    """
    D = L.shape[0]
    basis = np.asarray(basis, dtype=np.float64)
    if basis.ndim != 2 or basis.shape[0] != D:
        raise InvalidOptionError(f"basis should be (D, r) with D = {D} (the problem's size), got shape {basis.shape}")
    if not 1 <= n <= basis.shape[1]:
        raise InvalidOptionError(f"n should be between 1 and the basis's {basis.shape[1]} columns, got {n}")
    if not np.all(np.isfinite(basis)):
        raise InvalidOptionError(f"the basis should be finite, got {int(np.sum(~np.isfinite(basis)))} entries NaN or infinite")
    if not sigma < 0:
        raise InvalidOptionError(f"sigma should be negative, got {sigma}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidOptionError(f"steps should be a positive integer (block steps beyond the basis), got {steps!r}")
    L, M = sparse.csr_array(L), sparse.csr_array(M)
    W, MW, LW = basis, M @ basis, L @ basis
    G, K = _symmetric(W.T @ MW), _symmetric(W.T @ LW)
    before = _projected(K, G)[0][:n]
    solve = _shift_invert_solver(L, M, sigma, factorization)
    MZ = MW
    for _ in range(steps):  # block Krylov: each step's new directions, M-orthogonal to what came before
        Z = solve(MZ)
        size = np.linalg.norm(Z, axis=0)
        for _ in range(2):  # twice (classical Gram-Schmidt loses what the first pass cancels); W^T M Z = (M W)^T Z
            Z -= W @ np.linalg.lstsq(G, MW.T @ Z, rcond=None)[0]
        # a direction inside span(W) (the constant's image, or a dependent guess) leaves rounding only: dropped
        keep = np.linalg.norm(Z, axis=0) > 1e-10 * np.maximum(size, np.finfo(float).tiny)
        Z = Z[:, keep]
        MZ = M @ Z
        norms = np.sqrt(np.maximum(np.einsum("ij,ij->j", Z, MZ), np.finfo(float).tiny))
        Z, MZ = Z / norms, MZ / norms
        LZ = L @ Z
        G = _symmetric(np.block([[G, W.T @ MZ], [Z.T @ MW, Z.T @ MZ]]))
        K = _symmetric(np.block([[K, W.T @ LZ], [Z.T @ LW, Z.T @ LZ]]))
        W, MW, LW = np.hstack([W, Z]), np.hstack([MW, MZ]), np.hstack([LW, LZ])
    theta, Y = _projected(K, G)
    theta, Y = theta[:n], Y[:, :n]
    change = np.abs(before - theta) / np.maximum(np.abs(theta), np.finfo(float).tiny)
    return RitzPairs(theta, W @ Y, change)


def _symmetric(A: np.ndarray) -> np.ndarray:
    return (A + A.T) / 2


def _projected(K: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The eigenpairs of the small pencil ``(K, G)``, ascending, ``Y^T G Y = I``; the directions in
    which ``G`` is numerically singular (a basis nearly dependent) dropped first."""
    d = np.sqrt(np.maximum(np.diag(G), np.finfo(float).tiny))
    Gs = G / np.outer(d, d)
    g, E = np.linalg.eigh(Gs)
    keep = g > 1e-10 * g.max()
    T = E[:, keep] / np.sqrt(g[keep])
    theta, Y = np.linalg.eigh(_symmetric(T.T @ (K / np.outer(d, d)) @ T))
    return theta, (T @ Y) / d[:, None]


def _looks_symmetric(M: sparse.csr_array) -> bool:
    """Whether the mass matrix's diagonal repeats as a symmetric mesh's does (fewer than
    :data:`SYMMETRIC_DISTINCT` of its values distinct, to 10 digits): a shape with exact repeats."""
    d = M.diagonal()
    return np.unique(np.round(d / np.abs(d).max(), 10)).size < SYMMETRIC_DISTINCT * len(d)


def _clustered(w: np.ndarray) -> bool:
    """Whether two of the ascending non-zero eigenvalues ``w`` agree to :data:`CLUSTER_RTOL`: an exact
    repeat (a symmetric shape), whose copies a fast Lanczos run may not all have found."""
    nonzero = w > ZERO_RTOL * w[-1]
    close = np.diff(w) <= CLUSTER_RTOL * np.abs(w[1:])
    return bool(np.any(close & nonzero[1:] & nonzero[:-1]))


class Eigenpairs(NamedTuple):
    """What :func:`laplace_eigenpairs` returns.

    Attributes
    ----------
    eigenvalues : (k,) float64 ascending, read-only
    eigenvectors : (D, k) float64 M-orthonormal, or None
    M : (D, D) sparse, the mass matrix the eigenvectors are orthonormal in
    area : the shape's measure ``1 @ M @ 1`` (surface area; length for contours)
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray | None
    M: sparse.sparray
    area: float


def laplace_eigenpairs(
    L: sparse.sparray,
    M: sparse.sparray,
    k: int,
    *,
    dim: int = 2,
    vectors: bool = False,
    include_zero: bool = False,
    factorization: str = "auto",
    tol: float | None = None,
    what: str = "the operator",
    where: str = "",
) -> Eigenpairs:
    """The ``k`` smallest non-zero eigenpairs of a Laplace-Beltrami operator ``L u = lam M u``.

    The one recipe of hearshape: ``k + 1`` eigenpairs with a negative shift of
    ``-1e-3 * area ** (-2 / dim)`` (so the shift is small against the eigenvalues at every scale),
    a check that exactly one of them is zero (the constants: one connected component), and that
    zero eigenpair dropped.

    Parameters
    ----------
    L : (D, D) sparse, symmetric positive semi-definite, ``L @ 1 = 0``
    M : (D, D) sparse, symmetric positive definite
    k : how many eigenpairs to return, ``k + 1 <= D``
    dim : intrinsic dimension of the shape, 2 for surfaces, 1 for curves
    vectors : also return the eigenvectors
    include_zero : return the first ``k`` eigenpairs, the zero one (the constant) included, instead;
        ``k + 1`` are still computed, so that the zero one is checked to be the only one
    factorization, tol : see :func:`smallest_eigenpairs`
    what, where : for messages: the operator's name (``"CubicFEM"``) and the shape it is on
        (``"on this mesh of 642 points"``)

    Raises
    ------
    SpectrumError : ``k + 1 > D``, or not exactly one zero eigenvalue
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise InvalidOptionError(f"k should be a positive integer, got {k!r}")
    on = f" {where}" if where else ""
    D = L.shape[0]
    if k + 1 > D:
        why = "the zero one and one more to check it is the only zero" if include_zero else "with the zero one"
        raise SpectrumError(
            f"k={k} needs {k + 1} eigenvalues ({why}), but {what} gives only {D} degrees "
            f"of freedom{on}; ask for k <= {D - 1} or refine it"
        )
    area = float(M.sum())
    w, U = smallest_eigenpairs(L, M, k + 1, sigma=laplace_shift(area, dim), vectors=vectors, factorization=factorization, tol=tol)
    zeros = int(np.sum(w <= ZERO_RTOL * w[-1]))
    if zeros == 0:
        raise SpectrumError(
            f"{what} has no zero eigenvalue{on}; expected one, the constants' (L @ 1 should be 0); "
            f"smallest eigenvalue {w[0]:.3g}"
        )
    if zeros != 1:
        raise SpectrumError(
            f"{what} has {zeros} zero eigenvalues{on}; expected one. The operator is disconnected "
            "(several components, or points too far apart for their neighbourhoods); components='largest' "
            "(CLI: --components largest) keeps the largest piece"
        )
    keep = slice(0, k) if include_zero else slice(1, k + 1)
    evals = w[keep]
    evals.setflags(write=False)
    return Eigenpairs(evals, None if U is None else U[:, keep], M, area)
