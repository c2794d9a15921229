"""Invariants of every Laplace-Beltrami spectrum, checked by hypothesis on random shapes and motions."""

import numpy as np
import pytest
import scipy.linalg
import scipy.spatial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hearshape
from hearshape import Contour, Mesh, PointCloud, eigen
from hearshape.testing import example_shape, icosphere, random_rotation

SETTINGS = settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
MESH_DISCS = ["LinearFEM", "CubicFEM"]
BASE = example_shape(Mesh)  # a bumpy 162-vertex sphere
K = 12


@pytest.fixture(scope="module")
def base_spectra():
    return {d: hearshape.spectrum(BASE, d, k=K).eigenvalues for d in MESH_DISCS}


seeds = st.integers(0, 2**32 - 1)


@SETTINGS
@pytest.mark.parametrize("disc", MESH_DISCS)
@given(seed=seeds)
def test_rigid_motion(disc, seed, base_spectra):
    rng = np.random.default_rng(seed)
    R, t = random_rotation(rng), rng.uniform(-10, 10, 3)
    w = hearshape.spectrum(Mesh(BASE.verts @ R.T + t, BASE.faces), disc, k=K).eigenvalues
    np.testing.assert_allclose(w, base_spectra[disc], rtol=1e-8)


@SETTINGS
@pytest.mark.parametrize("disc", MESH_DISCS)
@given(seed=seeds)
def test_relabeling_face_order_and_orientation(disc, seed, base_spectra):
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(BASE.verts))
    faces = np.argsort(perm)[BASE.faces]
    faces = faces[rng.permutation(len(faces))]
    flip = rng.random(len(faces)) < 0.5
    faces[flip] = faces[flip][:, ::-1]  # orientation flips
    faces = np.stack([np.roll(f, int(r)) for f, r in zip(faces, rng.integers(0, 3, len(faces)))])  # corner order
    w = hearshape.spectrum(Mesh(BASE.verts[perm], faces), disc, k=K).eigenvalues
    np.testing.assert_allclose(w, base_spectra[disc], rtol=1e-8)


@SETTINGS
@pytest.mark.parametrize("disc", MESH_DISCS)
@given(s=st.floats(1e-3, 1e3))
def test_scale_law_and_area_normalization(disc, s, base_spectra):
    scaled = Mesh(BASE.verts * s, BASE.faces)
    w = hearshape.spectrum(scaled, disc, k=K).eigenvalues
    np.testing.assert_allclose(w, base_spectra[disc] / s**2, rtol=1e-7)
    a = hearshape.spectrum(scaled, disc, k=K, normalize="area").eigenvalues
    b = hearshape.spectrum(BASE, disc, k=K, normalize="area").eigenvalues
    np.testing.assert_allclose(a, b, rtol=1e-7)


@SETTINGS
@pytest.mark.parametrize("disc", MESH_DISCS)
@given(seed=seeds, reorient=st.booleans())
def test_reflection(disc, seed, reorient, base_spectra):
    rng = np.random.default_rng(seed)
    R = random_rotation(rng) * np.array([-1.0, 1.0, 1.0])  # det -1: a mirror
    faces = BASE.faces[:, ::-1] if reorient else BASE.faces
    w = hearshape.spectrum(Mesh(BASE.verts @ R.T, faces), disc, k=K).eigenvalues
    np.testing.assert_allclose(w, base_spectra[disc], rtol=1e-8)


def random_sphere_points(rng: np.random.Generator, n: int, amplitude: float) -> np.ndarray:
    """(n, 3) points of a random smooth star-shaped deformation of the unit sphere, given by directions."""
    u = rng.standard_normal((n, 3))
    return deform_sphere(rng, u / np.linalg.norm(u, axis=1, keepdims=True), amplitude)


def deform_sphere(rng: np.random.Generator, u: np.ndarray, amplitude: float) -> np.ndarray:
    """Unit vectors ``u`` (n, 3) moved to radius ``1 + amplitude * (a few random low-frequency waves)``."""
    freq, phase, weight = rng.normal(0, 1.5, (3, 3)), rng.uniform(0, 2 * np.pi, 3), rng.uniform(-1, 1, 3) / 3
    r = 1 + amplitude * (np.sin(u @ freq.T + phase) @ weight)
    return u * r[:, None]


def random_mesh(rng: np.random.Generator, kind: str, amplitude: float, disc: str) -> Mesh:
    """A small random mesh: a smoothly deformed icosphere (exactly the icosphere at amplitude 0, with
    its degenerate eigenvalues), or the Delaunay triangulation of a jittered grid on the unit square."""
    if kind == "sphere":
        sphere = icosphere(1 if disc == "CubicFEM" else int(rng.integers(1, 3)))  # D = 362; 42 or 162
        noise = 1 + 0.05 * amplitude * rng.uniform(-1, 1, (len(sphere.verts), 1))
        return Mesh(deform_sphere(rng, sphere.verts, amplitude) * noise, sphere.faces)
    n = int(rng.integers(4, 8))  # (n + 1)^2 vertices; D up to 484 for CubicFEM
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    pts = np.stack([x.ravel(), y.ravel()], axis=1)
    inner = np.all((pts > 0) & (pts < 1), axis=1)
    pts[inner] += (0.05 + amplitude) / n * rng.uniform(-1, 1, (inner.sum(), 2))  # < h / 2: no two meet
    tri = scipy.spatial.Delaunay(pts)
    return Mesh(np.column_stack([pts, np.zeros(len(pts))]), tri.simplices)


@settings(SETTINGS, max_examples=12)
@pytest.mark.parametrize("disc", MESH_DISCS)
@given(seed=seeds, kind=st.sampled_from(["sphere", "square"]), amplitude=st.sampled_from([0.0, 0.1, 0.4]),
       k=st.integers(1, 24))
def test_no_eigenvalue_missed_against_a_dense_solve(disc, seed, kind, amplitude, k, monkeypatch):
    """The sparse path (shift-invert Lanczos, for CubicFEM over the condensed Schur complement)
    finds exactly the k smallest non-zero eigenvalues that a dense solve finds, degenerate ones too."""
    mesh = random_mesh(np.random.default_rng(seed), kind, amplitude, disc)
    L, M = hearshape.default_registry().create("discretization", disc).assemble(mesh)
    D = L.shape[0]
    k = min(k, D - 3)  # k + 1 < D - 1 eigenpairs: what the sparse path takes
    solvers = []

    def spy(A):
        solvers.append(condense(A))
        return solvers[-1]

    condense = eigen._condense
    with monkeypatch.context() as mp:
        mp.setattr(eigen, "DENSE_LIMIT", 0)  # every size takes the sparse path
        mp.setattr(eigen, "_condense", spy)
        w = hearshape.spectrum(mesh, disc, k=k).eigenvalues
    assert solvers, "the sparse path did not run"  # the solver's condensation first (a count after it condenses too)
    assert solvers[0] is not None or disc != "CubicFEM", "the P3 interior nodes should have been condensed"
    dense = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, k])
    assert abs(dense[0]) <= 1e-8 * dense[k]
    np.testing.assert_allclose(w, dense[1:], rtol=1e-8)


@SETTINGS
@pytest.mark.parametrize("disc", MESH_DISCS)
@given(seed=seeds, kind=st.sampled_from(["sphere", "square"]), amplitude=st.sampled_from([0.0, 0.4]),
       where=st.floats(0.0, 1.0), s=st.floats(1e-2, 1e2))
def test_the_eigenvalue_count_is_the_dense_solves_at_every_shift_and_scale(disc, seed, kind, amplitude, where, s):
    """Sylvester's count below a shift anywhere in the spectrum (mid-way between two distinct
    eigenvalues) is the dense solve's, and it is the same count for the shape scaled by s at the
    shift scaled by 1 / s^2."""
    mesh = random_mesh(np.random.default_rng(seed), kind, amplitude, disc)
    L, M = hearshape.default_registry().create("discretization", disc).assemble(mesh)
    w = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True)
    gaps = np.flatnonzero(np.diff(w) > 1e-6 * w[-1])
    i = int(gaps[min(int(where * len(gaps)), len(gaps) - 1)]) + 1  # w[i - 1] < tau < w[i]
    tau = 0.5 * (w[i - 1] + w[i])
    assert eigen.eigenvalue_count(L, M, tau) == i
    Ls, Ms = hearshape.default_registry().create("discretization", disc).assemble(Mesh(mesh.verts * s, mesh.faces))
    assert eigen.eigenvalue_count(Ls, Ms, tau / s**2) == i


@SETTINGS
@given(seed=seeds, n=st.integers(120, 300), s=st.floats(1e-2, 1e2))
def test_point_cloud_laplacian_scale_law_and_dense_agreement(seed, n, s):
    """lam(s X) = lam(X) / s^2 for PointCloudLaplacian; its eigenvalues are the dense solve's, one
    zero and no negative one."""
    cloud = PointCloud(random_sphere_points(np.random.default_rng(seed), n, amplitude=0.4))
    disc = hearshape.default_registry().create("discretization", "PointCloudLaplacian")
    base = hearshape.spectrum(cloud, disc, k=K).eigenvalues
    L, M = disc.assemble(cloud)
    dense = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True)
    assert dense[0] >= -1e-10 * dense[K] and abs(dense[0]) <= 1e-8 * dense[K] < dense[1]
    np.testing.assert_allclose(base, dense[1 : K + 1], rtol=1e-8)
    w = hearshape.spectrum(PointCloud(cloud.points * s), disc, k=K).eigenvalues
    np.testing.assert_allclose(w, base / s**2, rtol=1e-9)


def _moved_clouds(motion: str) -> tuple[np.ndarray, np.ndarray]:
    if motion == "rotation":  # one random cloud in a hundred; found by hypothesis
        rng = np.random.default_rng(28116793)
        cloud = random_sphere_points(rng, 254, amplitude=0.4)
        return cloud, cloud @ random_rotation(rng).T
    cloud = random_sphere_points(np.random.default_rng(0), 300, amplitude=0.4)
    return cloud, {"translation": cloud + 5.0, "mirror": cloud * [-1.0, 1.0, 1.0], "relabeling": cloud[::-1]}[motion]


def test_point_cloud_laplacian_is_translation_invariant():
    """Far from the origin the local triangulations used to lose digits (2%, up to 5%, at a shift of the
    shape's size); the points are centred first now, so a shift changes nothing."""
    cloud, moved = _moved_clouds("translation")
    a = hearshape.spectrum(PointCloud(cloud), "PointCloudLaplacian", k=K).eigenvalues
    b = hearshape.spectrum(PointCloud(moved), "PointCloudLaplacian", k=K).eigenvalues
    np.testing.assert_allclose(b, a, rtol=1e-8)


@pytest.mark.parametrize("motion", ["mirror", "relabeling", "rotation"])
def test_point_cloud_laplacian_is_invariant_to_its_own_accuracy(motion):
    """robust_laplacian's neighbourhoods depend on the points' order and orientation where distances
    tie (measured over 100 random clouds of 120-300 points: mirror ~7e-4, renumbering ~5e-4, a
    rotation in a hundred up to 3e-4); far below the discretization's own error, and bounded here."""
    cloud, moved = _moved_clouds(motion)
    a = hearshape.spectrum(PointCloud(cloud), "PointCloudLaplacian", k=K).eigenvalues
    b = hearshape.spectrum(PointCloud(moved), "PointCloudLaplacian", k=K).eigenvalues
    np.testing.assert_allclose(b, a, rtol=3e-3)


@SETTINGS
@given(seed=seeds, s=st.floats(1e-2, 1e2))
def test_contour_scale_law_and_rotation_along_the_loop(seed, s):
    rng = np.random.default_rng(seed)
    c = example_shape(Contour)
    base = hearshape.spectrum(c, "ContourLaplacian", k=8).eigenvalues
    moved = Contour(np.roll(c.points, int(rng.integers(1, c.n_points)), axis=0) @ random_rotation(rng, 2).T * s)
    np.testing.assert_allclose(hearshape.spectrum(moved, "ContourLaplacian", k=8).eigenvalues, base / s**2, rtol=1e-8)
    reverse = Contour(c.points[::-1])
    np.testing.assert_allclose(hearshape.spectrum(reverse, "ContourLaplacian", k=8).eigenvalues, base, rtol=1e-9)
