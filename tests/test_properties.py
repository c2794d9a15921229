"""Invariants of every Laplace-Beltrami spectrum, checked by hypothesis on random shapes and motions."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hearshape
from hearshape import Contour, Mesh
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
@given(seed=seeds, amplitude=st.floats(0.0, 0.4))
def test_eigenvalues_ascend_and_are_positive(seed, amplitude):
    rng = np.random.default_rng(seed)
    sphere = icosphere(2)
    v = sphere.verts * (1 + amplitude * rng.uniform(-1, 1, (len(sphere.verts), 1)))
    for disc in MESH_DISCS:
        w = hearshape.spectrum(Mesh(v, sphere.faces), disc, k=K).eigenvalues
        assert np.all(w > 0) and np.all(np.diff(w) >= 0)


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
