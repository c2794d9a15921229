"""hearshape.eigen: the one eigen recipe (laplace_eigenpairs) and the shift-invert solver under it."""

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

import hearshape
from conftest import data_file
from hearshape import InvalidOptionError, Mesh, SpectrumError, eigen, fem
from hearshape.testing import example_shape, icosphere

REGISTRY = hearshape.default_registry()


@pytest.fixture(scope="module")
def cubic():
    """CubicFEM on the bumpy 162-vertex sphere: D = 1442, the sparse path over the condensed solver."""
    mesh = example_shape(Mesh)
    disc = REGISTRY.create("discretization", "CubicFEM")
    return mesh, disc, *disc.assemble(mesh)


def test_laplace_eigenpairs_is_the_recipe_of_spectrum(cubic):
    mesh, disc, L, M = cubic
    pairs = eigen.laplace_eigenpairs(L, M, 8, vectors=True)
    spec = hearshape.spectrum(mesh, disc, k=8, eigenvectors=True)
    assert pairs.eigenvalues.tobytes() == spec.eigenvalues.tobytes()
    np.testing.assert_array_equal(pairs.eigenvectors[: len(mesh.verts)], spec.eigenvectors)
    assert pairs.M is M and pairs.area == float(M.sum()) == spec.area
    U, w = pairs.eigenvectors, pairs.eigenvalues
    assert U.shape == (L.shape[0], 8) and not w.flags.writeable
    np.testing.assert_allclose(U.T @ (M @ U), np.eye(8), atol=1e-9)
    assert np.abs(L @ U - (M @ U) * w).max() <= 1e-9 * w[-1] * np.abs(M @ U).max()


def test_a_looser_tolerance_keeps_the_eigenvalues_and_orthonormal_vectors(cubic, monkeypatch):
    """tol: what a gradient asks for (eigen_grad.GRADIENT_TOL); the eigenvalues stay as exact."""
    from hearshape.eigen_grad import GRADIENT_TOL

    _, _, L, M = cubic
    full = eigen.laplace_eigenpairs(L, M, 20, vectors=True)
    seen, arpack = [], eigen._arpack
    monkeypatch.setattr(eigen, "_arpack", lambda *a: seen.append(a[-1]) or arpack(*a))
    loose = eigen.laplace_eigenpairs(L, M, 20, vectors=True, tol=GRADIENT_TOL)
    assert seen == [GRADIENT_TOL]  # the fast run took it (no cluster here, so no careful run)
    np.testing.assert_allclose(loose.eigenvalues, full.eigenvalues, rtol=1e-10)
    U, w = loose.eigenvectors, loose.eigenvalues
    np.testing.assert_allclose(U.T @ (M @ U), np.eye(20), atol=1e-9)
    assert np.abs(L @ U - (M @ U) * w).max() <= 1e-5 * w[-1] * np.abs(M @ U).max()
    for bad in (-1e-3, 1.0):
        with pytest.raises(InvalidOptionError, match="tol should be"):
            eigen.laplace_eigenpairs(L, M, 8, tol=bad)


def test_include_zero_keeps_the_constant_and_nothing_else_changes(cubic):
    _, _, L, M = cubic
    nonzero = eigen.laplace_eigenpairs(L, M, 8, vectors=True)
    both = eigen.laplace_eigenpairs(L, M, 8, vectors=True, include_zero=True)
    assert abs(both.eigenvalues[0]) <= 1e-10 * both.eigenvalues[-1]
    np.testing.assert_array_equal(both.eigenvalues[1:], nonzero.eigenvalues[:7])  # one solve of k + 1 pairs
    np.testing.assert_allclose(np.abs(both.eigenvectors[:, 0]), 1 / np.sqrt(both.area), rtol=1e-8)  # M-unit constant


def tetra_and_two_spheres():
    tetra = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))
    s = icosphere(1)
    two = Mesh(np.vstack([s.verts, s.verts + 3]), np.vstack([s.faces, s.faces + len(s.verts)]))
    return tetra, two


def test_errors_say_what_was_asked_what_the_operator_gives_and_what_to_do():
    tetra, two = tetra_and_two_spheres()
    lin = REGISTRY.create("discretization", "LinearFEM")
    L, M = lin.assemble(tetra)
    where = "on this mesh of 4 points"
    with pytest.raises(SpectrumError, match=r"k=4 needs 5 eigenvalues \(with the zero one\), but LinearFEM gives only 4 "
                       r"degrees of freedom on this mesh of 4 points; ask for k <= 3"):
        eigen.laplace_eigenpairs(L, M, 4, what="LinearFEM", where=where)
    with pytest.raises(SpectrumError, match=r"k=4 needs 5 eigenvalues \(the zero one and one more"):
        eigen.laplace_eigenpairs(L, M, 4, include_zero=True, what="LinearFEM", where=where)
    L2, M2, _ = fem.assemble(two.verts, two.faces, 1)  # the discretization itself refuses two components
    with pytest.raises(SpectrumError, match="LinearFEM has 2 zero eigenvalues; expected one. The operator is disconnected"):
        eigen.laplace_eigenpairs(L2, M2, 5, what="LinearFEM")
    with pytest.raises(SpectrumError, match=r"the operator has no zero eigenvalue; expected one, the constants' \(L @ 1"):
        eigen.laplace_eigenpairs(L + M, M, 2)
    with pytest.raises(hearshape.InvalidOptionError, match="k should be a positive integer, got 0"):
        eigen.laplace_eigenpairs(L, M, 0)


@pytest.mark.parametrize("k", [21, 23, 30, 45])
def test_every_copy_of_a_repeated_eigenvalue_is_found(k):
    """Regression: on the exact icosphere (eigenvalues repeated 3, 4 and 5 times), ARPACK asked for
    exactly k + 1 pairs came back one copy short at these k, the next eigenvalue in its place."""
    mesh = icosphere(3)  # 642 vertices: the sparse path
    L, M = REGISTRY.create("discretization", "LinearFEM").assemble(mesh)
    dense = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[1, k])
    np.testing.assert_allclose(hearshape.spectrum(mesh, "LinearFEM", k=k).eigenvalues, dense, rtol=1e-9)


@pytest.mark.skipif("cholespy" not in eigen.available_factorizations(), reason="cholespy is not installed")
def test_the_factorization_leaves_the_callers_arrays_alone():
    """Regression: handed a CSC matrix, cholespy 2.2 sorts its arrays in place and realloc()s them,
    memory numpy owns; the suite then died at exit with a corrupted heap. A CSR input it copies."""
    rng = np.random.default_rng(0)
    n = 40
    B = rng.normal(size=(n, n)) * (rng.random((n, n)) < 0.15)
    A = scipy.sparse.csr_array(B @ B.T + n * np.eye(n))
    for r in range(n):  # scramble each row's order: a matrix cholespy would sort
        lo, hi = A.indptr[r], A.indptr[r + 1]
        row = lo + rng.permutation(hi - lo)
        A.indices[lo:hi], A.data[lo:hi] = A.indices[row], A.data[row]
    A.has_sorted_indices = False
    indptr, indices, data = A.indptr.copy(), A.indices.copy(), A.data.copy()
    solve = eigen.FACTORIZATIONS["cholespy"](A)
    assert np.array_equal(A.indptr, indptr) and np.array_equal(A.indices, indices) and np.array_equal(A.data, data)
    b = rng.normal(size=n)
    np.testing.assert_allclose(A @ solve(b), b, atol=1e-10)


def _runs(monkeypatch) -> list[tuple[int, float]]:
    """Record the (guard, tolerance) of every ARPACK run of the sparse path."""
    runs = []
    arpack = eigen._arpack

    def spy(L, M, factor, n, sigma, v0, vectors, guard, tol):
        runs.append((guard, tol))
        return arpack(L, M, factor, n, sigma, v0, vectors, guard, tol)

    monkeypatch.setattr(eigen, "_arpack", spy)
    return runs


def test_a_symmetric_shape_takes_the_careful_settings_and_no_copy_is_lost(monkeypatch):
    """icosphere(3), LinearFEM, k = 30: the fast run alone comes back with copies of repeated
    eigenvalues missing (errors of 50% where the next eigenvalue took their place). Its mass
    matrix's diagonal repeats, so it takes the careful settings at once; and were that not seen,
    the fast run's repeats would send it to the count, which finds it short, and through the careful
    settings second. Both find every copy."""
    L, M = REGISTRY.create("discretization", "LinearFEM").assemble(icosphere(3))
    dense = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, 30])
    sigma = -1e-3 / float(M.sum())
    factor = eigen._shift_invert_solver(L, M, sigma, "auto")
    v0 = np.random.default_rng(0).standard_normal(L.shape[0])
    fast_guarded, _ = eigen._arpack(L, M, factor, 31, sigma, v0, False, eigen.GUARD_FAST, eigen.TOL_FAST)  # the fast run alone
    fast = fast_guarded[:31]
    assert np.max(np.abs(fast[1:] / dense[1:] - 1)) > 1e-3, "the fast run found every copy: this test no longer tests the careful settings"
    assert eigen._looks_symmetric(M)
    runs = _runs(monkeypatch)
    w, _ = eigen.smallest_eigenpairs(L, M, 31, sigma=sigma)
    assert runs == [(eigen.GUARD, 0.0)]
    np.testing.assert_allclose(w[1:], dense[1:], rtol=1e-9)
    monkeypatch.setattr(eigen, "_looks_symmetric", lambda M: False)  # a symmetric shape the diagonal does not give away
    w, _ = eigen.smallest_eigenpairs(L, M, 31, sigma=sigma)
    assert runs[1:] == [(eigen.GUARD_FAST, eigen.TOL_FAST), (eigen.GUARD, 0.0)]
    assert eigen._certified(L, M, fast_guarded, 31, "auto") is False
    np.testing.assert_allclose(w[1:], dense[1:], rtol=1e-9)


def _dense(L, M) -> np.ndarray:
    return scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True)


@pytest.mark.parametrize("factorization", ["auto", "superlu"])
@pytest.mark.parametrize("order", [1, 3])
def test_the_count_of_eigenvalues_below_a_shift_is_the_dense_solves(order, factorization):
    """Sylvester's inertia over L D L^T, on a closed sphere and an open disc (whose boundary the
    condensation treats apart), P1 and P3 (the interior nodes eliminated first), from the low
    end of the spectrum to beyond its middle."""
    from hearshape.shapes import largest_component

    sphere = example_shape(Mesh)
    disc, _ = largest_component(Mesh(sphere.verts, sphere.faces[sphere.verts[sphere.faces].mean(axis=1)[:, 2] < 0.3]))  # a cap cut off
    for mesh in (icosphere(2), disc):
        L, M, _ = fem.assemble(mesh.verts, mesh.faces, order)
        w = _dense(L, M)
        for i in (1, 7, 30, len(w) // 2):
            if w[i] - w[i - 1] > 1e-6 * w[i]:
                tau = 0.5 * (w[i - 1] + w[i])
                assert eigen.eigenvalue_count(L, M, tau, factorization) == i, (mesh, i)
        assert eigen.eigenvalue_count(L, M, -1.0, factorization) == 0
        assert eigen.eigenvalue_count(L, M, 2 * w[-1], factorization) == len(w)


def test_a_count_refuses_a_factorization_it_does_not_know():
    L, M, _ = fem.assemble(icosphere(1).verts, icosphere(1).faces, 1)
    with pytest.raises(InvalidOptionError, match="factorization should be"):
        eigen.eigenvalue_count(L, M, 1.0, "lapack")


def test_the_count_tells_a_complete_window_from_one_missing_a_copy():
    """icosphere(3), LinearFEM: the first 31 eigenvalues and guards, whole, are shown complete;
    with one copy of a five-fold eigenvalue dropped (the next one in its place) they are not."""
    L, M, _ = fem.assemble(icosphere(3).verts, icosphere(3).faces, 1)
    w = _dense(L, M)[:41]
    assert eigen._certified(L, M, w, 31, "auto") is True
    missing = np.delete(_dense(L, M)[:42], 27)
    assert abs(missing[26] - missing[27]) < 1e-9 * missing[27]  # 27 was one copy of a repeat
    assert eigen._certified(L, M, missing, 31, "auto") is False
    assert eigen._certified(L, M, w[:31], 31, "auto") is None  # no guards: no gap to count in


def test_a_fast_run_with_repeats_that_the_count_shows_whole_needs_no_second_run(monkeypatch):
    """icosphere(3), LinearFEM, 16 eigenpairs, its symmetry not seen: the fast run holds repeats,
    has found every copy, and the count shows it; no careful run follows."""
    L, M, _ = fem.assemble(icosphere(3).verts, icosphere(3).faces, 1)
    sigma = -1e-3 / float(M.sum())
    monkeypatch.setattr(eigen, "_looks_symmetric", lambda M: False)
    runs = _runs(monkeypatch)
    w, _ = eigen.smallest_eigenpairs(L, M, 16, sigma=sigma)
    assert runs == [(eigen.GUARD_FAST, eigen.TOL_FAST)]
    assert eigen._clustered(w)
    np.testing.assert_allclose(w[1:], _dense(L, M)[1:16], rtol=1e-9)


@pytest.mark.parametrize("rel", ["coma/pose.mat", "faust/tr_reg_000.off", "smal/horse.off"])
def test_no_eigenvalue_is_missed_on_real_meshes_too_large_for_a_dense_solve(rel):
    """CubicFEM, k = 30, on the CoMA face, a FAUST body and the SMAL horse (D = 35193 to 61994): the
    count below the middle of the gap after the 31st eigenvalue (the zero one included) is 31."""
    L, M = REGISTRY.create("discretization", "CubicFEM").assemble(hearshape.load(data_file(rel)))
    w, _ = eigen.smallest_eigenpairs(L, M, 32, sigma=eigen.laplace_shift(float(M.sum())))
    assert eigen.eigenvalue_count(L, M, 0.5 * (w[30] + w[31])) == 31


def test_symmetric_meshes_are_told_from_others_by_their_mass_diagonal(cubic):
    import trimesh

    for mesh in (icosphere(2), Mesh(np.asarray(trimesh.creation.box().subdivide().subdivide().vertices),
                                    np.asarray(trimesh.creation.box().subdivide().subdivide().faces))):
        for order in (1, 3):
            assert eigen._looks_symmetric(fem.assemble(mesh.verts, mesh.faces, order)[1])
    mesh, _, _, M = cubic  # the bumpy sphere: no symmetry
    assert not eigen._looks_symmetric(M) and not eigen._looks_symmetric(fem.assemble(mesh.verts, mesh.faces, 1)[1])


@pytest.mark.parametrize("vectors", [False, True])
def test_a_shape_without_symmetry_takes_one_fast_run_as_exact(vectors, monkeypatch, cubic):
    """The bumpy sphere (no exact repeats): one run, GUARD_FAST more pairs, the loose residual
    tolerance only without eigenvectors; its eigenvalues are the careful run's to rounding, and so
    are its eigenvectors (up to sign) where they were asked for."""
    _, _, L, M = cubic
    sigma = -1e-3 / float(M.sum())
    runs = _runs(monkeypatch)
    w, U = eigen.smallest_eigenpairs(L, M, 21, sigma=sigma, vectors=vectors)
    assert runs == [(eigen.GUARD_FAST, 0.0 if vectors else eigen.TOL_FAST)]
    monkeypatch.setattr(eigen, "FAST_FIRST", False)
    careful, V = eigen.smallest_eigenpairs(L, M, 21, sigma=sigma, vectors=vectors)
    assert runs[1:] == [(eigen.GUARD, 0.0)]
    np.testing.assert_allclose(w[1:], careful[1:], rtol=1e-12)
    if vectors:
        overlap = np.abs(np.einsum("di,di->i", U[:, 1:], M @ V[:, 1:]))
        np.testing.assert_allclose(overlap, 1.0, atol=1e-8)


def test_clusters_are_exact_repeats_not_close_neighbours_or_zeros():
    assert eigen._clustered(np.array([0.0, 1.0, 2.0, 2.0 * (1 + 1e-9), 3.0]))
    assert not eigen._clustered(np.array([0.0, 1.0, 2.0, 2.0 * (1 + 1e-4), 3.0]))  # close, distinct
    assert not eigen._clustered(np.array([1e-17, 2e-17, 1.0, 2.0]))  # zeros are laplace_eigenpairs' business


HAS_CVXOPT = "cvxopt" in eigen.available_factorizations()
needs_cvxopt = pytest.mark.skipif(not HAS_CVXOPT, reason="cvxopt (the extra hearshape[cvxopt]) is not installed")


@needs_cvxopt
@pytest.mark.parametrize("order", [1, 3])
def test_the_split_factorization_has_the_halves_of_the_shifted_operator(order, cubic):
    """cvxopt's factor, plain (P1) and through the condensation (P3): A = R^T R, so R^-T A R^-1 is the
    identity, R^-1 R^-T is A^-1, and the full solve is A's, for one right-hand side and several."""
    mesh = cubic[0]
    L, M, _ = fem.assemble(mesh.verts, mesh.faces, order)
    sigma = -1e-2
    A = (L - sigma * M).tocsr()
    factor = eigen._shift_invert_solver(L, M, sigma, "cvxopt")
    assert factor.split and (eigen._condense(A) is not None) == (order == 3)
    rng = np.random.default_rng(0)
    for y in (rng.standard_normal(A.shape[0]), rng.standard_normal((A.shape[0], 3))):
        np.testing.assert_allclose(factor.rinv_t(A @ factor.rinv(y)), y, atol=1e-9 * np.abs(y).max())
        x = factor(y)
        assert x.shape == y.shape
        np.testing.assert_allclose(A @ x, y, atol=1e-9 * np.abs(y).max())
        np.testing.assert_allclose(factor.rinv(factor.rinv_t(y)), x, rtol=1e-9, atol=1e-12 * np.abs(x).max())
    assert not eigen._shift_invert_solver(L, M, sigma, "superlu").split


@needs_cvxopt
@pytest.mark.parametrize("vectors", [False, True])
def test_the_standard_form_gives_the_generalized_forms_eigenpairs(vectors, cubic):
    """ARPACK on R^-T M R^-1 (cvxopt) and in its generalized shift-invert mode (SuperLU) run the same
    Krylov spaces: the same eigenvalues to rounding, and M-orthonormal eigenvectors of L u = lam M u."""
    _, _, L, M = cubic
    sigma = -1e-3 / float(M.sum())
    w, U = eigen.smallest_eigenpairs(L, M, 21, sigma=sigma, vectors=vectors, factorization="cvxopt")
    ref, V = eigen.smallest_eigenpairs(L, M, 21, sigma=sigma, vectors=vectors, factorization="superlu")
    np.testing.assert_allclose(w[1:], ref[1:], rtol=1e-11)
    if vectors:
        np.testing.assert_allclose(U.T @ (M @ U), np.eye(21), atol=1e-10)
        assert np.abs(L @ U - (M @ U) * w).max() <= 1e-9 * w[-1] * np.abs(M @ U).max()
        np.testing.assert_allclose(np.abs(np.einsum("di,di->i", U[:, 1:], M @ V[:, 1:])), 1.0, atol=1e-8)


@needs_cvxopt
@pytest.mark.parametrize("supernodal", [0, 2])
def test_cvxopt_is_factorized_as_the_halves_need_whatever_its_global_options_say(supernodal, cubic):
    """CHOLMOD chooses between its simplicial L D L^T and its supernodal L L^T per problem, and the
    halves hold for both (the P1 problem here goes simplicial); a caller's cvxopt.cholmod.options
    forcing either are set aside for the factorization and put back after it."""
    from cvxopt import cholmod

    mesh, _, L3, M3 = cubic
    L1, M1, _ = fem.assemble(mesh.verts, mesh.faces, 1)
    cholmod.options["supernodal"] = supernodal
    try:
        for L, M in ((L1, M1), (L3, M3)):
            sigma = -1e-3 / float(M.sum())
            ref, _ = eigen.smallest_eigenpairs(L, M, 11, sigma=sigma, factorization="superlu")
            factor = eigen._shift_invert_solver(L, M, sigma, "cvxopt")
            assert cholmod.options == {"supernodal": supernodal}
            y = np.random.default_rng(0).standard_normal(L.shape[0])
            np.testing.assert_allclose(factor.rinv_t((L - sigma * M) @ factor.rinv(y)), y, atol=1e-9 * np.abs(y).max())
            w, _ = eigen.smallest_eigenpairs(L, M, 11, sigma=sigma, factorization="cvxopt")
            np.testing.assert_allclose(w[1:], ref[1:], rtol=1e-11)
    finally:
        cholmod.options.clear()


@needs_cvxopt
def test_a_shifted_operator_that_is_not_positive_definite_is_a_spectrum_error():
    rng = np.random.default_rng(0)
    for A in (scipy.sparse.diags_array([1.0, -1.0, 2.0]), scipy.sparse.random_array((300, 300), density=0.01, rng=rng)):
        A = scipy.sparse.csr_array(A + A.T - 0.5 * scipy.sparse.eye_array(A.shape[0]))  # indefinite
        with pytest.raises(SpectrumError, match="not positive definite"):
            eigen.FACTORIZATIONS["cvxopt"](A)


def test_a_ritz_step_from_a_nearby_problems_eigenvectors_gives_its_eigenpairs(cubic):
    """ritz_eigenpairs: over the last iterate's eigenvectors (the constant included) and one block of
    solves, the eigenpairs of a slightly moved shape, M-orthonormal, with an error below their
    ``change``; a second block step is more accurate; bad arguments say what was expected."""
    mesh, disc, L, M = cubic
    old = eigen.laplace_eigenpairs(L, M, 8, vectors=True, include_zero=True)
    rng = np.random.default_rng(3)
    size = np.sqrt(((mesh.verts - mesh.verts.mean(0)) ** 2).sum(1).mean())
    moved = Mesh(mesh.verts + 2e-3 * size * rng.standard_normal(mesh.verts.shape), mesh.faces)
    L1, M1 = disc.assemble(moved)
    exact = eigen.laplace_eigenpairs(L1, M1, 8, include_zero=True).eigenvalues
    sigma = -1e-3 / float(M1.sum())
    errors = {}
    for steps in (1, 2):
        pairs = eigen.ritz_eigenpairs(L1, M1, 8, old.eigenvectors, sigma=sigma, steps=steps)
        w, U = pairs.eigenvalues, pairs.eigenvectors
        assert U.shape == (L.shape[0], 8) and np.all(np.diff(w) >= 0)
        np.testing.assert_allclose(U.T @ (M1 @ U), np.eye(8), atol=1e-9)
        assert abs(w[0]) <= 1e-10 * w[-1]  # the constant's
        err = np.abs(w[1:] - exact[1:]) / exact[1:]
        assert np.all(err <= pairs.change[1:]) and pairs.change[1:].max() < 1e-2, (err, pairs.change)
        errors[steps] = err.max()
    assert errors[2] < errors[1] < 1e-4, errors
    # the eigenvalues over the basis alone are what the block step improved on: far from a Lanczos run's
    far = eigen.ritz_eigenpairs(L1, M1, 8, rng.standard_normal((L.shape[0], 9)), sigma=sigma)
    assert far.change[1:].max() > 1e-2
    for kw, match in ((dict(basis=old.eigenvectors[:-1]), r"basis should be \(D, r\)"), (dict(n=9), "n should be between 1 and"),
                      (dict(sigma=0.0), "sigma should be negative")):
        args = dict(n=8, basis=old.eigenvectors, sigma=sigma) | kw
        with pytest.raises(InvalidOptionError, match=match):
            eigen.ritz_eigenpairs(L1, M1, args["n"], args["basis"], sigma=args["sigma"])


def test_a_small_dense_solve_runs_on_one_blas_thread_whatever_the_process_sets(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    L, M, _ = fem.assemble(icosphere(2).verts, icosphere(2).faces, 1)  # 162 dofs: the dense path
    seen, real = [], scipy.linalg.eigh
    monkeypatch.setattr(scipy.linalg, "eigh", lambda *a, **kw: (seen.append(
        max(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")), real(*a, **kw))[1])
    with threadpool_limits(2, user_api="blas"):
        w, _ = eigen.smallest_eigenpairs(L, M, 10, sigma=-1e-3)
        after = max(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")
    assert seen == [1] and after > 1  # one thread inside, the process's setting back after
    np.testing.assert_allclose(w, real(L.toarray(), M.toarray(), subset_by_index=[0, 9])[0], rtol=1e-12, atol=1e-12)
