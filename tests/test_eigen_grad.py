"""Differentiable FEM eigenvalues: forward equals hearshape.spectrum, backward equals finite differences."""

import numpy as np
import pytest

import hearshape
from hearshape.shapes import Mesh


@pytest.mark.parametrize("order,name,mass", [(1, "LinearFEM", "consistent"), (1, "LinearFEM", "lumped"), (3, "CubicFEM", "consistent")])
def test_eigenvalue_gradient_matches_finite_differences(order, name, mass):
    import torch

    from hearshape.eigen_grad import fem_eigenvalues
    from hearshape.testing import icosphere

    m = icosphere(2)
    rng = np.random.default_rng(0)
    v = m.verts * (1 + 0.2 * rng.random((len(m.verts), 1)))  # no symmetry left: simple eigenvalues
    x = torch.tensor(v, requires_grad=True)
    lam = fem_eigenvalues(x, m.faces, order, 8, mass=mass)
    disc = {"class_path": name, "init_args": {"mass": mass}} if order == 1 else name
    assert np.allclose(lam.detach().numpy(), hearshape.spectrum(Mesh(v, m.faces), disc, k=8).eigenvalues, rtol=1e-10)
    w = rng.standard_normal(8)
    (lam * torch.tensor(w)).sum().backward()
    f = lambda vv: float(fem_eigenvalues(torch.tensor(vv), m.faces, order, 8, mass=mass).numpy() @ w)  # noqa: E731
    for _ in range(3):
        d = rng.standard_normal(v.shape)
        fd = (f(v + 1e-6 * d) - f(v - 1e-6 * d)) / 2e-6
        assert np.isclose(float((x.grad.numpy() * d).sum()), fd, rtol=1e-5), fd


def test_eigenvalues_of_a_disconnected_mesh_are_an_error():
    import torch

    from hearshape.eigen_grad import fem_eigenvalues
    from hearshape.errors import SpectrumError
    from hearshape.testing import icosphere

    s = icosphere(1)
    two = Mesh(np.vstack([s.verts, s.verts + 3]), np.vstack([s.faces, s.faces + len(s.verts)]))
    with pytest.raises(SpectrumError, match="2 zero eigenvalues"):
        fem_eigenvalues(torch.tensor(np.array(two.verts)), two.faces, 1, 4)




@pytest.mark.parametrize("order,mass", [(1, "consistent"), (1, "lumped"), (3, "consistent")])
def test_eigenvalue_jacobian_matches_autograd(order, mass):
    import torch

    from hearshape.eigen_grad import fem_eigenvalue_jacobian, fem_eigenvalues
    from hearshape.testing import icosphere

    m = icosphere(1)
    v = m.verts * (1 + 0.2 * np.random.default_rng(1).random((len(m.verts), 1)))
    lam, J = fem_eigenvalue_jacobian(v, m.faces, order, 6, mass=mass)
    ref = torch.autograd.functional.jacobian(lambda x: fem_eigenvalues(x, m.faces, order, 6, mass=mass), torch.tensor(v))
    assert J.shape == (6, len(v), 3)
    assert np.allclose(lam, fem_eigenvalues(torch.tensor(v), m.faces, order, 6, mass=mass).numpy(), rtol=1e-12)
    assert np.allclose(J, ref.numpy(), rtol=1e-8, atol=1e-10 * np.abs(J).max())


def test_eigenvalue_gradient_of_a_planar_mesh():
    """(V, 2) vertices: the gradient has their shape and matches finite differences."""
    import torch

    from hearshape.eigen_grad import fem_eigenvalues

    t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.c_[np.cos(t), 0.7 * np.sin(t)]
    verts = np.vstack([[0.05, 0.0], 0.5 * ring + [0.02, 0.01], ring])  # a centre, two rings: a disc of 25 vertices
    faces = [[0, 1 + i, 1 + (i + 1) % 12] for i in range(12)]
    faces += [[1 + i, 13 + i, 13 + (i + 1) % 12] for i in range(12)] + [[1 + i, 13 + (i + 1) % 12, 1 + (i + 1) % 12] for i in range(12)]
    faces = np.array(faces)
    x = torch.tensor(verts, requires_grad=True)
    fem_eigenvalues(x, faces, 1, 4).sum().backward()
    d = np.random.default_rng(3).standard_normal(verts.shape)
    f = lambda v: float(fem_eigenvalues(torch.tensor(v), faces, 1, 4).sum())  # noqa: E731
    assert x.grad.shape == (25, 2)
    assert np.isclose(float((x.grad.numpy() * d).sum()), (f(verts + 1e-6 * d) - f(verts - 1e-6 * d)) / 2e-6, rtol=1e-5)


@pytest.mark.parametrize("order,lumped", [(1, False), (1, True), (3, False)])
def test_per_cell_contractions_are_the_quadratic_forms_of_each_cell(order, lumped):
    """_contractions, in its (local node, cell x eigenvalue) layout, against the plain per-cell
    formula: S_ab = u_c^T stiff_ref[a, b] u_c and m = lam u_c^T mass_ref u_c, cell by cell."""
    from hearshape import eigen_grad
    from hearshape.testing import icosphere

    m = icosphere(1)
    rng = np.random.default_rng(1)
    v = m.verts * (1 + 0.2 * rng.random((len(m.verts), 1)))
    w, U, dofs, _ = eigen_grad._eigenpairs(v, np.asarray(m.faces, dtype=np.int64), order, 6, lumped)
    S, mm = eigen_grad._contractions(U, dofs, w, order, lumped)
    mass_ref, stiff_ref = eigen_grad._reference(order, lumped)
    stiff = stiff_ref.reshape(2, 2, dofs.shape[1], dofs.shape[1])
    for c in (0, 7, len(dofs) - 1):
        u = U[dofs[c]]  # (nloc, k)
        for i in range(len(w)):
            expected = np.array([[u[:, i] @ stiff[a, b] @ u[:, i] for b in range(2)] for a in range(2)])
            np.testing.assert_allclose(S[c, i], expected, rtol=1e-12, atol=1e-14 * np.abs(expected).max())
            np.testing.assert_allclose(mm[c, i], w[i] * u[:, i] @ mass_ref @ u[:, i], rtol=1e-12)


@pytest.mark.parametrize("order", [1, 3])
def test_the_jacobian_from_a_nearby_iterates_basis_is_the_lanczos_runs(order):
    """basis: a Ritz step where it is accurate to rtol (the eigenvalues and Jacobian within what a
    search needs, Eigenbasis.lanczos False); a Lanczos run where it is not (a far basis), or with
    rtol 0, the same answer as without a basis; a basis of the wrong size says what was expected."""
    from hearshape import InvalidOptionError
    from hearshape.eigen_grad import fem_eigenvalue_jacobian, ritz_guards
    from hearshape.testing import icosphere

    m = icosphere(3)
    rng = np.random.default_rng(2)
    v = m.verts * (1 + 0.2 * rng.random((len(m.verts), 1)))
    lam0, J0, basis = fem_eigenvalue_jacobian(v, m.faces, order, 10, return_basis=True)
    assert basis.lanczos and basis.vectors.shape[1] == 11 + ritz_guards(10)  # the constant, k and the guards
    np.testing.assert_allclose(lam0, fem_eigenvalue_jacobian(v, m.faces, order, 10)[0], rtol=1e-10)
    v1 = v + 1e-3 * rng.standard_normal(v.shape)
    lam, J = fem_eigenvalue_jacobian(v1, m.faces, order, 10)
    lam_r, J_r, near = fem_eigenvalue_jacobian(v1, m.faces, order, 10, basis=basis, return_basis=True)
    assert not near.lanczos and near.vectors.shape == basis.vectors.shape
    np.testing.assert_allclose(lam_r, lam, rtol=1e-4)
    assert np.linalg.norm(J_r - J) <= 2e-2 * np.linalg.norm(J), np.linalg.norm(J_r - J) / np.linalg.norm(J)
    # rtol 0: a Lanczos run, the plain call's answer (to the solver's rounding: it also computes the guards)
    lam_0, J_0, exact = fem_eigenvalue_jacobian(v1, m.faces, order, 10, basis=basis, rtol=0, return_basis=True)
    assert exact.lanczos
    np.testing.assert_allclose(lam_0, lam, rtol=1e-10)
    np.testing.assert_allclose(J_0, J, rtol=1e-5, atol=1e-8 * np.abs(J).max())
    # a basis from a shape far off: its estimate exceeds rtol, so a Lanczos run answers
    far = fem_eigenvalue_jacobian(m.verts * [1.5, 1, 0.6], m.faces, order, 10, return_basis=True)[2]
    lam_f, _, from_far = fem_eigenvalue_jacobian(v1, m.faces, order, 10, basis=far, return_basis=True)
    assert from_far.lanczos
    np.testing.assert_allclose(lam_f, lam, rtol=1e-10)
    with pytest.raises(InvalidOptionError, match=r"basis should hold the constant, k = 20 eigenvectors"):
        fem_eigenvalue_jacobian(v1, m.faces, order, 20, basis=basis)
    with pytest.raises(InvalidOptionError, match="rtol should be"):
        fem_eigenvalue_jacobian(v1, m.faces, order, 10, basis=basis, rtol=1.0)


def test_the_guards_keep_a_ritz_step_right_where_the_window_cuts_a_cluster():
    """On an ellipsoid near a sphere, k = 12 cuts through the fourth cluster of eigenvalues: with the
    guards the Ritz step is taken and within 1e-4 of a Lanczos run; over the k wanted eigenvectors
    alone the window's last eigenvalues are further off (in the search of tests/test_tasks.py they
    erred 1.8e-3 behind an estimate of 8e-4)."""
    from hearshape import eigen, eigen_grad
    from hearshape.eigen_grad import fem_eigenvalue_jacobian
    from hearshape.testing import icosphere

    m = icosphere(3)
    v = m.verts * [1.2, 1.0, 0.9] + 0.05 * m.verts[:, :1] ** 2
    basis = fem_eigenvalue_jacobian(v, m.faces, 3, 12, return_basis=True)[2]
    rng = np.random.default_rng(4)
    v1 = v * (1 + 0.02 * rng.standard_normal((1, 3))) + 2e-3 * rng.standard_normal(v.shape)
    lam = fem_eigenvalue_jacobian(v1, m.faces, 3, 12)[0]
    lam_r, _, near = fem_eigenvalue_jacobian(v1, m.faces, 3, 12, basis=basis, return_basis=True)
    assert not near.lanczos
    np.testing.assert_allclose(lam_r, lam, rtol=1e-4)
    # the same step over the k wanted alone (no guards): the window's edge is off (2e-4 here)
    L, M = eigen_grad._matrices(v1, np.asarray(m.faces, dtype=np.int64), 3, False)
    bare = eigen.ritz_eigenpairs(L, M, 13, basis.vectors[:, :13], sigma=-1e-3 / float(M.sum()))
    err = np.abs(bare.eigenvalues[1:] - lam) / lam
    assert err.max() > 1e-4 and err.argmax() >= 8, err


def test_a_warm_start_carries_the_basis_from_one_gradient_step_to_the_next():
    """fem_eigenvalues(warm=WarmStart()): the first call a Lanczos run, the next ones (small moves)
    Ritz steps with the same eigenvalues and gradients to within what a search needs; a call of
    another order or a larger k starts afresh; rtol 0 is the plain call's answer every time."""
    import torch

    from hearshape.eigen_grad import WarmStart, fem_eigenvalues, ritz_guards
    from hearshape.testing import icosphere

    m = icosphere(3)
    rng = np.random.default_rng(5)
    v = m.verts * (1 + 0.2 * rng.random((len(m.verts), 1)))
    warm = WarmStart()
    g = torch.linspace(1.0, 2.0, 10, dtype=torch.float64)
    for step in range(4):
        x = torch.tensor(v + 1e-3 * step * rng.standard_normal(v.shape), requires_grad=True)
        lam = fem_eigenvalues(x, m.faces, 3, 10, warm=warm)
        (lam * g).sum().backward()
        y = x.detach().clone().requires_grad_(True)
        exact = fem_eigenvalues(y, m.faces, 3, 10)
        (exact * g).sum().backward()
        np.testing.assert_allclose(lam.detach().numpy(), exact.detach().numpy(), rtol=1e-4)
        assert torch.linalg.norm(x.grad - y.grad) <= 2e-2 * torch.linalg.norm(y.grad)
    assert warm.counts == {"lanczos": 1, "ritz": 3, "ritz_declined": 0}
    # another order, another k (even one inside the guards), another mass: each a fresh start
    fem_eigenvalues(torch.tensor(v), m.faces, 1, 10, warm=warm)
    fem_eigenvalues(torch.tensor(v), m.faces, 1, 12, warm=warm)
    fem_eigenvalues(torch.tensor(v), m.faces, 1, 12, "lumped", warm=warm)
    assert warm.counts["lanczos"] == 4 and warm.counts["ritz"] == 3 and warm.counts["ritz_declined"] == 0
    fem_eigenvalues(torch.tensor(v), m.faces, 1, 12, "lumped", warm=warm)  # the same problem again: a Ritz step
    assert warm.counts["ritz"] == 4 and warm.basis.vectors.shape[1] == 13 + ritz_guards(12)
    plain = WarmStart(0)
    for _ in range(2):
        a = fem_eigenvalues(torch.tensor(v), m.faces, 3, 10, warm=plain)
        assert a.numpy().tobytes() == fem_eigenvalues(torch.tensor(v), m.faces, 3, 10).numpy().tobytes()
    assert plain.counts == {"lanczos": 2, "ritz": 0, "ritz_declined": 0}
    with pytest.raises(hearshape.InvalidOptionError, match="rtol should be"):
        WarmStart(1.5)
    assert WarmStart(np.float32(0.01)).rtol == pytest.approx(0.01)  # numpy scalars are numbers too
