"""The exact Lagrange reference elements and the global degree-of-freedom numbering."""

import numpy as np
import pytest

from hearshape import fem
from hearshape.testing import icosphere

from helpers import coo_assembly


@pytest.mark.parametrize("n,p", [(1, 1), (1, 3), (2, 1), (2, 2), (2, 3)])
def test_reference_matrices_integrate_exactly(n, p):
    mass, stiff = fem.reference_matrices(n, p)
    nloc = (p + 1) if n == 1 else (p + 1) * (p + 2) // 2
    assert mass.shape == (nloc, nloc) and stiff.shape == (n, n, nloc, nloc)
    # partition of unity: sum_ij int phi_i phi_j = |reference simplex| = 1 / n!
    assert mass.sum() == pytest.approx(1.0 if n == 1 else 0.5, abs=1e-14)
    np.testing.assert_allclose(mass, mass.T, atol=1e-15)
    # gradients of a constant vanish: every stiffness row sums to zero
    np.testing.assert_allclose(stiff.sum(axis=-1), 0, atol=1e-13)
    assert np.linalg.eigvalsh(mass)[0] > 0


def test_p1_triangle_is_the_cotangent_formula():
    mass, stiff = fem.reference_matrices(2, 1)
    np.testing.assert_allclose(mass, np.array([[2, 1, 1], [1, 2, 1], [1, 1, 2]]) / 24)
    # on the reference right triangle, the cotangent weights are 1/2 cot(90) = 0 and 1/2 cot(45) = 1/2
    K = stiff[0, 0] + stiff[1, 1]
    np.testing.assert_allclose(K, [[1, -0.5, -0.5], [-0.5, 0.5, 0], [-0.5, 0, 0.5]])


def test_p3_1d_element_matches_the_textbook_mass():
    mass, _ = fem.reference_matrices(1, 3)
    # the consistent P3 interval mass, nodes 0, 1, 1/3, 2/3 (Zienkiewicz), times 1/1680
    ref = np.array([[128, 19, 99, -36], [19, 128, -36, 99], [99, -36, 648, -81], [-36, 99, -81, 648]]) / 1680
    np.testing.assert_allclose(mass, ref, atol=1e-15)


def test_cubic_dofs_count_v_plus_2e_plus_f_and_edges_are_shared():
    mesh = icosphere(1)
    dofs, D = fem.dof_map(mesh.faces, len(mesh.verts), 3)
    edges, _ = mesh.edges()
    assert D == len(mesh.verts) + 2 * len(edges) + len(mesh.faces)
    counts = np.bincount(dofs.ravel(), minlength=D)
    assert set(np.unique(counts[len(mesh.verts) : len(mesh.verts) + 2 * len(edges)])) == {2}  # closed: 2 faces
    assert set(np.unique(counts[-len(mesh.faces) :])) == {1}


def test_edge_nodes_sit_at_the_same_point_from_both_faces():
    mesh = icosphere(1)
    dofs, D = fem.dof_map(mesh.faces, len(mesh.verts), 3)
    nodes = np.array(fem._nodes(2, 3)) / 3.0  # barycentric positions of the local nodes
    pos = np.einsum("ln,fnd->fld", nodes, mesh.verts[mesh.faces])  # (F, 10, 3)
    where = np.zeros((D, 3))
    where[dofs.ravel()] = pos.reshape(-1, 3)
    np.testing.assert_allclose(where[dofs.ravel()], pos.reshape(-1, 3), atol=1e-14)


# -- one connectivity, many shapes: the cached assembly pattern -----------------------------------


@pytest.mark.parametrize("p", [1, 2, 3])
def test_pattern_assembly_equals_the_plaincoo_assembly(p):
    mesh = icosphere(2)
    rng = np.random.default_rng(p)
    points = mesh.verts * (1 + 0.2 * rng.uniform(-1, 1, (len(mesh.verts), 1)))
    fem.clear_patterns()
    L, M, D = fem.assemble(points, mesh.faces, p)
    for got, want in zip((L, M), coo_assembly(points, mesh.faces, p)):
        assert got.shape == want.shape == (D, D) and got.has_sorted_indices
        np.testing.assert_allclose(got.toarray(), want.toarray(), rtol=1e-13, atol=1e-15 * abs(want).max())
    assert np.array_equal(L.indices, M.indices) and np.array_equal(L.indptr, M.indptr)  # one structure for both


def test_segments_assemble_through_the_pattern_too():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    points = np.stack([np.cos(t), 2 * np.sin(t)], axis=1)
    segments = np.stack([np.arange(40), (np.arange(40) + 1) % 40], axis=1)
    for got, want in zip(fem.assemble(points, segments, 3)[:2], coo_assembly(points, segments, 3)):
        np.testing.assert_allclose(got.toarray(), want.toarray(), rtol=1e-13, atol=1e-15)


def test_a_pattern_is_built_once_per_connectivity():
    fem.clear_patterns()
    mesh = icosphere(2)
    first = fem.pattern(mesh.faces, len(mesh.verts), 3)
    assert fem.pattern(mesh.faces.copy(), len(mesh.verts), 3) is first  # keyed by content, not by the array
    assert fem.pattern(mesh.faces, len(mesh.verts), 1) is not first  # another order, another pattern
    moved = mesh.verts * [1.3, 1.0, 0.8]
    L, M, _ = fem.assemble(moved, mesh.faces, 3)  # a second shape of the connectivity: its own matrices
    for got, want in zip((L, M), coo_assembly(moved, mesh.faces, 3)):
        np.testing.assert_allclose(got.toarray(), want.toarray(), rtol=1e-13, atol=1e-15 * abs(want).max())
    flipped = mesh.faces[:, ::-1].copy()
    assert fem.pattern(flipped, len(mesh.verts), 3) is not first
    for i in range(fem.PATTERNS_KEPT + 2):  # only the last few connectivities stay
        fem.pattern(np.roll(mesh.faces, i, axis=0), len(mesh.verts), 2)
    assert len(fem._patterns) == fem.PATTERNS_KEPT
