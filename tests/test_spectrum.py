"""hearshape.spectrum and hearshape.spectra: options, eigenvectors, determinism, parallelism, cache."""

import subprocess
import sys

import numpy as np
import pytest

import hearshape
from hearshape import InvalidOptionError, InvalidShapeError, Mesh, SpectrumError
from hearshape.cache import SpectrumCache
from hearshape.eigen import available_factorizations
from hearshape.testing import icosphere

from conftest import data_file
from helpers import coo_assembly


def test_spectrum_fields(sphere162):
    s = hearshape.spectrum(sphere162, "CubicFEM", k=10)
    assert s.eigenvalues.shape == (10,) and s.k == 10 and s.discretization == "CubicFEM"
    assert s.n_vertices == 162 and s.n_dofs == 162 + 2 * 480 + 320
    assert s.area == pytest.approx(sphere162.area, rel=1e-12)
    assert s.eigenvectors is None and s.options == {}


def test_eigenvectors_are_m_orthonormal_eigenpairs():
    mesh = icosphere(3)  # 642 vertices: the sparse path for LinearFEM
    disc = hearshape.default_registry().create("discretization", "LinearFEM")
    s = hearshape.spectrum(mesh, disc, k=8, eigenvectors=True)
    L, M = disc.assemble(mesh)
    U = s.eigenvectors
    np.testing.assert_allclose(U.T @ (M @ U), np.eye(8), atol=1e-8)
    np.testing.assert_allclose(L @ U, (M @ U) * s.eigenvalues, atol=1e-7 * s.eigenvalues[-1])


def test_deterministic_to_the_bit(sphere2562):
    a = hearshape.spectrum(sphere2562, "CubicFEM", k=30).eigenvalues
    b = hearshape.spectrum(sphere2562, "CubicFEM", k=30).eigenvalues
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("factorization", available_factorizations())
def test_factorizations_agree(factorization, sphere2562):
    ref = hearshape.spectrum(sphere2562, "LinearFEM", k=30, factorization="superlu").eigenvalues
    got = hearshape.spectrum(sphere2562, "LinearFEM", k=30, factorization=factorization).eigenvalues
    np.testing.assert_allclose(got, ref, rtol=1e-10)


def test_dense_and_sparse_paths_agree():
    mesh = icosphere(3)  # 642 vertices: sparse by default, dense when the limit is raised
    from hearshape import eigen

    disc = hearshape.default_registry().create("discretization", "LinearFEM")
    old = eigen.DENSE_LIMIT
    try:
        eigen.DENSE_LIMIT = 10**6
        dense = hearshape.spectrum(mesh, disc, k=10).eigenvalues
    finally:
        eigen.DENSE_LIMIT = old
    sparse_ = hearshape.spectrum(mesh, disc, k=10).eigenvalues
    np.testing.assert_allclose(dense, sparse_, rtol=1e-10)


def test_k_larger_than_the_shape_allows():
    tetra = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))
    with pytest.raises(SpectrumError, match=r"k=30 needs 31 eigenvalues .* LinearFEM gives only 4 degrees of freedom .* k <= 3"):
        hearshape.spectrum(tetra, "LinearFEM", k=30)
    assert hearshape.spectrum(tetra, "LinearFEM", k=3).eigenvalues.shape == (3,)


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "10"])
def test_bad_k(bad, sphere162):
    with pytest.raises(InvalidOptionError, match="k should be a positive integer"):
        hearshape.spectrum(sphere162, "LinearFEM", k=bad)


def test_bad_normalize_and_components(sphere162):
    with pytest.raises(InvalidOptionError, match="normalize should be one of"):
        hearshape.spectrum(sphere162, "LinearFEM", normalize="volume")
    with pytest.raises(InvalidOptionError, match="components should be one of"):
        hearshape.spectrum(sphere162, "LinearFEM", components="all")


def test_unknown_discretization_name(sphere162):
    with pytest.raises(hearshape.UnknownComponentError, match="Did you mean 'CubicFEM'"):
        hearshape.spectrum(sphere162, "cubicfem")


def test_flame_template_components():
    path = data_file("coma/flame_template.obj")
    with pytest.raises(InvalidShapeError, match="mesh has 3 connected components"):
        hearshape.spectrum(path, "LinearFEM")
    s = hearshape.spectrum(path, "LinearFEM", k=5, components="largest", eigenvectors=True)
    assert s.n_vertices == 3931  # the face without the eyeballs: the paper's topology
    np.testing.assert_array_equal(s.vertices, np.arange(3931))
    face = hearshape.spectrum(data_file("coma/pose.mat"), "LinearFEM", k=5)
    assert s.eigenvectors.shape == (3931, 5) and face.n_vertices == 3931


def test_repair_fixes_what_the_checks_refuse():
    path = data_file("shapenet/bottle_modelT.obj")
    with pytest.raises(InvalidShapeError, match="unreferenced vertices"):
        hearshape.spectrum(path, "LinearFEM")
    tufted = hearshape.default_registry().create("discretization", "LinearFEM", nonmanifold="tufted")
    s = hearshape.spectrum(path, tufted, k=5, repair=True, components="largest")
    assert np.all(s.eigenvalues > 0)


def test_repair_keeps_the_vertex_order_and_maps_eigenvectors_to_the_input():
    from hearshape.testing import icosphere

    s = icosphere(2)
    clean = Mesh(s.verts * [3.0, 1.0, 0.5], s.faces)
    assert hearshape.repair(clean).verts.tobytes() == clean.verts.tobytes()  # a clean mesh is left as it is
    a = hearshape.spectrum(clean, "LinearFEM", k=4, eigenvectors=True)
    b = hearshape.spectrum(clean, "LinearFEM", k=4, eigenvectors=True, repair=True)
    assert b.vertices is None and np.allclose(np.abs(a.eigenvectors[:, 0]), np.abs(b.eigenvectors[:, 0]), atol=1e-8)
    # a seam: vertex 7 repeated at the end and used by one face; the repair merges it back, and
    # ``vertices`` says which input vertex each row of the eigenvectors belongs to
    n = len(clean.verts)
    faces = clean.faces.copy()
    faces[tuple(np.argwhere(faces == 7)[0])] = n
    seam = Mesh(np.vstack([clean.verts, clean.verts[7]]), faces)
    c = hearshape.spectrum(seam, "LinearFEM", k=4, eigenvectors=True, repair=True)
    assert np.array_equal(c.vertices, np.arange(n)) and np.allclose(c.eigenvalues, a.eigenvalues, rtol=1e-10)


def test_disconnected_point_cloud_is_a_clear_error():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((200, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    pts = np.vstack([a, a + 100.0])
    with pytest.raises(SpectrumError, match="2 zero eigenvalues"):
        hearshape.spectrum(hearshape.PointCloud(pts), "PointCloudLaplacian", k=5)


def test_points_on_a_line_are_a_clear_error_not_a_crash(tmp_path):
    # robust_laplacian's triangulations fail an assert (a RuntimeError) on collinear points, noisy or not
    t = np.linspace(0, 1, 200)[:, None]
    line = t * [1.0, 2.0, 0.0]
    for pts in (line, line + 1e-9 * np.random.default_rng(0).standard_normal(line.shape)):
        with pytest.raises(InvalidShapeError, match="200 points lie on a line"):
            hearshape.spectrum(hearshape.PointCloud(pts), "PointCloudLaplacian", k=5)
    # a thin band is a surface: it gets a spectrum
    band = np.hstack([t, np.random.default_rng(1).uniform(0, 0.05, (200, 1)), np.zeros((200, 1))])
    assert np.all(hearshape.spectrum(hearshape.PointCloud(band), "PointCloudLaplacian", k=5).eigenvalues > 0)
    # and on the command line: one line, exit 2, nothing written
    np.savetxt(tmp_path / "line.xyz", line)
    proc = subprocess.run([sys.executable, "-m", "hearshape", "spectrum", str(tmp_path / "line.xyz"), "-k", "5",
                           "--discretization", "PointCloudLaplacian", "--out", str(tmp_path / "s.npz")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0 and "lie on a line" in proc.stderr, proc.stderr
    assert not (tmp_path / "s.npz").exists()


# -- many at once -----------------------------------------------------------------------------------


def shapes_to_batch(n=4):
    base = icosphere(3)
    return [Mesh(base.verts * (1 + 0.1 * i * base.verts[:, :1] ** 2), base.faces) for i in range(n)]


def test_spectra_in_parallel_equal_the_loop(tmp_path):
    shapes = shapes_to_batch()
    loop = [hearshape.spectrum(s, "LinearFEM", k=8).eigenvalues for s in shapes]
    par = hearshape.spectra(shapes, "LinearFEM", k=8, workers=2, cache=False, progress=False)
    for a, b in zip(loop, par):
        np.testing.assert_array_equal(a, b.eigenvalues)


def test_spectra_cache_hit_miss_and_corrupt_entry(tmp_path):
    shapes = shapes_to_batch(3)
    cache = tmp_path / "c"
    first = hearshape.spectra(shapes, "LinearFEM", k=8, cache=cache, progress=False)
    files = sorted(cache.rglob("*.npz"))
    assert len(files) == 3
    stamps = [f.stat().st_mtime_ns for f in files]
    again = hearshape.spectra(shapes, "LinearFEM", k=8, cache=cache, progress=False)
    assert [f.stat().st_mtime_ns for f in files] == stamps  # read, not rewritten
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)
        assert a.n_dofs == b.n_dofs and a.options == b.options
    # another configuration is another entry
    hearshape.spectra(shapes[:1], "LinearFEM", k=9, cache=cache, progress=False)
    assert len(list(cache.rglob("*.npz"))) == 4
    # a corrupt entry (truncated) and a tampered one (valid file, wrong numbers) are both recomputed
    files[0].write_bytes(files[0].read_bytes()[:50])
    with np.load(files[1]) as z:
        arrays = dict(z)
    arrays["eigenvalues"] = arrays["eigenvalues"] * 2
    np.savez(files[1], **arrays)
    assert SpectrumCache(cache).get(files[0].stem) is None and SpectrumCache(cache).get(files[1].stem) is None
    fixed = hearshape.spectra(shapes, "LinearFEM", k=8, cache=cache, progress=False)
    for a, b in zip(first, fixed):
        np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)
    assert SpectrumCache(cache).get(files[0].stem) is not None
    assert not list(cache.rglob(".*"))  # no temporary file left behind


def test_a_cache_that_cannot_be_written_is_skipped_with_one_warning(tmp_path, caplog):
    shapes = shapes_to_batch(3)
    blocked = tmp_path / "a_file"
    blocked.write_text("the user's")  # HEARSHAPE_CACHE_DIR pointed at a file by mistake
    with caplog.at_level("WARNING", logger="hearshape.cache"):
        got = hearshape.spectra(shapes, "LinearFEM", k=6, cache=blocked / "spectra", progress=False, workers=1)
    plain = hearshape.spectra(shapes, "LinearFEM", k=6, cache=False, progress=False)
    for a, b in zip(got, plain):
        np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)
    warned = [r.getMessage() for r in caplog.records if "cannot be written" in r.getMessage()]
    assert len(warned) == 1 and "NotADirectoryError" in warned[0] and "--cache false" in warned[0], warned
    assert blocked.read_text() == "the user's"


def test_spectra_names_the_shape_that_failed(tmp_path):
    good = shapes_to_batch(1)[0]
    bad = Mesh(np.vstack([good.verts, [[5.0, 5, 5]]]), good.faces)  # an unreferenced vertex
    with pytest.raises(InvalidShapeError, match="^shape 1: LinearFEM: mesh has 1 unreferenced"):
        hearshape.spectra([good, bad], "LinearFEM", k=4, cache=False, progress=False)
    with pytest.raises(InvalidShapeError, match="^b.ply: "):
        hearshape.spectra([good, bad], "LinearFEM", k=4, cache=False, progress=False, workers=2, names=["a.ply", "b.ply"])


def test_workers_of_a_script_without_the_main_guard_say_what_to_do(tmp_path):
    """Worker processes import the script that started them: a script whose top level calls
    spectra(workers=2) without the ``__main__`` guard breaks the pool, and the error says so (and
    how to fix it) instead of ending in multiprocessing's BrokenProcessPool."""
    script = tmp_path / "no_guard.py"
    script.write_text("import hearshape\nfrom hearshape.testing import icosphere\n"
                      "hearshape.spectra([icosphere(1), icosphere(2)], 'LinearFEM', k=4, workers=2, cache=False, progress=False)\n")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("hearshape.errors.HearshapeError: a worker process of spectra(workers=2) ended"), proc.stderr[-2000:]
    assert 'if __name__ == "__main__":' in last and "workers=1" in last
    assert "bootstrapping" not in proc.stderr and "forkserver.py" not in proc.stderr  # the workers leave quietly


def _family(n, level=3):
    base = icosphere(level)
    return [Mesh(base.verts * (1 + 0.02 * (i + 1) * base.verts[:, :1] ** 2), base.faces) for i in range(n)]


def test_a_shape_that_fails_stops_the_workers_and_keeps_what_arrived(tmp_path):
    """With workers > 1 the first failure ends the call at once, not after the shapes queued behind
    it, and every spectrum that had arrived is whole in the cache."""
    import time

    good = _family(80)
    far = Mesh(good[0].verts + 5.0, good[0].faces)
    two = Mesh(np.vstack([good[0].verts, far.verts]), np.vstack([good[0].faces, far.faces + len(good[0].verts)]))
    start = time.perf_counter()
    hearshape.spectrum(good[0], "CubicFEM", k=30)
    one = time.perf_counter() - start
    cache = tmp_path / "c"
    start = time.perf_counter()
    with pytest.raises(InvalidShapeError, match="^shape 0: CubicFEM: mesh has 2 connected components"):
        hearshape.spectra([two, *good], "CubicFEM", k=30, workers=2, cache=cache, progress=False)
    took = time.perf_counter() - start
    # the queue behind the failure is 40 spectra a worker: computing it first would take far longer
    assert took < 10 * one + 3, f"{took:.1f} s, one spectrum {one:.2f} s"
    kept = list(cache.rglob("*.npz"))
    assert len(kept) < len(good)
    assert all(SpectrumCache(cache).get(f.stem) is not None for f in kept)  # whole, checksums right


def test_a_shape_given_twice_is_computed_once(tmp_path, monkeypatch):
    module = sys.modules["hearshape.spectrum"]

    calls = []
    real = module._compute
    monkeypatch.setattr(module, "_compute", lambda item, config: calls.append(1) or real(item, config))
    a, b = _family(2)
    got = hearshape.spectra([a, b, a], "LinearFEM", k=5, cache=tmp_path / "c", progress=False)
    assert len(calls) == 2
    np.testing.assert_array_equal(got[0].eigenvalues, got[2].eigenvalues)


def test_more_workers_than_cores_computes_with_the_cores_and_says_so(tmp_path, monkeypatch, caplog):
    module = sys.modules["hearshape.spectrum"]

    monkeypatch.setattr(module, "_cores", lambda: 1)
    with caplog.at_level("WARNING", logger="hearshape.spectra"):
        got = hearshape.spectra(_family(2), "LinearFEM", k=5, workers=64, cache=False, progress=False)
    warned = [r.getMessage() for r in caplog.records]
    assert any("workers=64 is more than the 1 cores" in m and "computing with 1" in m for m in warned), warned
    assert [g.eigenvalues.shape for g in got] == [(5,), (5,)]


def test_ctrl_c_stops_the_workers_of_the_command_at_once(tmp_path):
    """SIGINT to the command (`kill -INT`, `timeout -s INT`; a terminal's Ctrl-C reaches its workers too)
    during `hearshape spectrum --workers 2` ends it with exit code 130 without computing the queue
    first, and leaves no output file; the spectra that had arrived are whole in the cache."""
    import os
    import signal
    import time

    paths = [hearshape.save(tmp_path / f"s{i}.ply", s) for i, s in enumerate(_family(60))]
    cache = tmp_path / "cache"
    env = dict(os.environ, HEARSHAPE_CACHE_DIR=str(cache))
    out = tmp_path / "all.npz"
    proc = subprocess.Popen([sys.executable, "-m", "hearshape", "spectrum", *map(str, paths), "--workers", "2",
                             "--out", str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 240
    # a whole entry, not the temporary file one is written to (.KEY.npz.XXXX.npz): that one goes with the interrupt
    while not [f for f in cache.rglob("*.npz") if not f.name.startswith(".")] and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    os.kill(proc.pid, signal.SIGINT)
    stopped = time.monotonic()
    _, err = proc.communicate(timeout=240)
    waited = time.monotonic() - stopped
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "hearshape: interrupted", err[-2000:]
    kept = list(cache.rglob("*.npz"))
    assert 1 <= len(kept) < len(paths) and not out.exists()
    assert not [f for f in tmp_path.rglob(".*") if f.is_file()]  # no temporary file left
    assert all(SpectrumCache(cache / "spectra").get(f.stem) is not None for f in kept)
    # the queue behind the interrupt (dozens of spectra) was not computed first: that would take far longer
    assert waited < 10, f"{waited:.1f} s from SIGINT to exit"


def test_workers_of_a_script_on_standard_input_compute_in_this_process():
    """`python - < script.py`: worker processes cannot import a script that is no file, and the call
    computes in its own process with one warning instead of breaking the pool."""
    script = ("import hearshape\nfrom hearshape.testing import icosphere\n"
              "got = hearshape.spectra([icosphere(1), icosphere(2)], 'LinearFEM', k=4, workers=2, cache=False, progress=False)\n"
              "print(len(got), got[1].eigenvalues.shape)\n")
    proc = subprocess.run([sys.executable, "-"], input=script, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip() == "2 (4,)", proc.stderr[-2000:]
    assert proc.stderr.strip().splitlines() == ["hearshape: warning: worker processes import the calling script, and this one "
                                                "(<stdin>) is no file they can read (a script on standard input?); computing in "
                                                "this process"], proc.stderr


def test_condensed_solver_equals_the_plain_factorization(sphere162):
    from hearshape import eigen

    disc = hearshape.default_registry().create("discretization", "CubicFEM")
    L, M = disc.assemble(sphere162)
    A = (L + 1e-2 * M).tocsr()
    parts = eigen._condense(A)
    assert parts is not None  # P3 interior nodes are eliminated first
    assert len(parts[0]) == len(sphere162.faces)  # one interior node per triangle
    condensed = eigen._shift_invert_solver(L, M, -1e-2, "auto")  # A = L + 1e-2 M, through the condensation
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    np.testing.assert_allclose(condensed(b), eigen.factorize(A, "superlu")(b), rtol=1e-9, atol=1e-12)
    L1, M1 = hearshape.default_registry().create("discretization", "LinearFEM").assemble(sphere162)
    assert eigen._condense((L1 + M1).tocsr()) is None  # P1: elimination would add fill


@pytest.mark.parametrize("relative,k", [("coma/pose.mat", 30), ("smal/horse.off", 30), ("faust/tr_reg_000.off", 10)])
def test_a_family_of_one_connectivity_has_the_per_shape_spectra(relative, k):
    """A deformed family of a real mesh through hearshape.spectra (one assembly pattern, built once):
    every CubicFEM eigenvalue within 1e-8 of scipy's own shift-invert Lanczos on a plain COO assembly."""
    from scipy.sparse.linalg import eigsh

    from hearshape import fem

    mesh = hearshape.load(data_file(relative))
    x = (mesh.verts - mesh.verts.mean(axis=0)) / np.sqrt(mesh.area)
    family = [hearshape.Mesh(mesh.verts + 0.05 * np.sqrt(mesh.area) * np.sin(3 * x[:, [1, 2, 0]] + s), mesh.faces)
              for s in (0.0, 1.0)]
    fem.clear_patterns()
    got = hearshape.spectra(family, "CubicFEM", k=k, cache=False, progress=False)
    assert len(fem._patterns) == 1  # the family's one connectivity
    for shape, spec in zip(family, got):
        L, M = coo_assembly(shape.verts, shape.faces, 3)
        want = np.sort(eigsh(L, k + 1, M, sigma=-1e-3 / M.sum(), return_eigenvectors=False))[1:]
        np.testing.assert_allclose(spec.eigenvalues, want, rtol=1e-8)


def test_workers_run_one_thread_each(monkeypatch):
    """A worker caps the OpenMP threads of what it loads later (cholespy's CHOLMOD): two workers of
    two OpenMP threads each on two cores ran 2.5x slower than one worker alone."""
    from hearshape.spectrum import _worker_init

    import os

    import threadpoolctl

    limits = []
    monkeypatch.setattr(threadpoolctl, "threadpool_limits", limits.append)  # not this test process's BLAS
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.setenv(name, "2")  # recorded, so that what _worker_init sets is undone after the test
    _worker_init()
    assert [os.environ[n] for n in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")] == ["1"] * 3
    assert limits == [1]  # and the BLAS already loaded


@pytest.mark.parametrize("call, error, said", [
    (lambda m: hearshape.spectrum(m, "LinearFEM", k=3, eigenvectors="no"), InvalidOptionError, "eigenvectors should be True or False"),
    (lambda m: hearshape.spectra([m, m], "LinearFEM", k=3, names=["a"], cache=False), InvalidOptionError, "1 names for 2 shapes"),
    (lambda m: hearshape.default_registry().create("discretization", "PointCloudLaplacian", n_neighbors="x"), InvalidOptionError,
     "n_neighbors should be an integer"),
    (lambda m: hearshape.load(5), hearshape.ShapeIOError, "expected a path"),
    (lambda m: hearshape.sample(m, 100, seed="a"), InvalidOptionError, "seed should be an integer"),
    (lambda m: hearshape.remesh.remesh(m, "200"), InvalidOptionError, "a whole number of vertices"),
    (lambda m: hearshape.remesh.remesh(m, 200.5), InvalidOptionError, "a whole number of vertices"),
    (lambda m: hearshape.remesh.remesh(hearshape.PointCloud(m.verts), 200), InvalidShapeError, "remesh takes a mesh, got a point cloud"),
    (lambda m: hearshape.remesh.surface_gap(m, hearshape.PointCloud(m.verts)), InvalidShapeError, "surface_gap takes a mesh"),
])
def test_the_python_api_refuses_bad_arguments_in_its_own_words(call, error, said):
    with pytest.raises(error, match=said):
        call(icosphere(3))


def test_remesh_reads_a_path_as_the_other_functions_do(tmp_path):
    path = hearshape.save(tmp_path / "s.ply", icosphere(3))
    assert abs(hearshape.remesh.remesh(str(path), 300).n_points - 300) <= 9


PLUGIN_DISCRETIZATION = '''
import hearshape
from hearshape.plugins.discretizations.linear_fem import LinearFEM


class Scaled(hearshape.Discretization):
    """LinearFEM's matrices, the stiffness times FACTOR."""

    def assemble(self, shape):
        L, M = LinearFEM().assemble(shape)
        return L * FACTOR, M


FACTOR = {factor}
'''


def test_the_cache_reads_nothing_that_another_version_of_the_code_computed(tmp_path, monkeypatch):
    import importlib

    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # two edits in one second of one size: a .pyc would hide the second
    module = tmp_path / "my_discretization.py"
    cache = tmp_path / "cache"
    shape = icosphere(2)
    got = []
    for factor in (1.0, 2.0):  # the user edits their discretization between two runs
        module.write_text(PLUGIN_DISCRETIZATION.format(factor=factor))
        sys.modules.pop("my_discretization", None)
        importlib.invalidate_caches()
        disc = importlib.import_module("my_discretization").Scaled()
        first = hearshape.spectra([shape], disc, k=5, cache=cache, progress=False)[0]
        again = hearshape.spectra([shape], disc, k=5, cache=cache, progress=False)[0]
        assert not first.cached and again.cached
        np.testing.assert_array_equal(first.eigenvalues, again.eigenvalues)
        got.append(first.eigenvalues)
    np.testing.assert_allclose(got[1], 2 * got[0], rtol=1e-10)  # the new code's answer, not the cached one
    assert len(list(cache.rglob("*.npz"))) == 2


def test_a_point_cloud_takes_repair_and_components_as_a_mesh_does():
    rng = np.random.default_rng(0)
    sphere = rng.standard_normal((400, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    alone = hearshape.spectrum(hearshape.PointCloud(sphere), "PointCloudLaplacian", k=5)
    two = hearshape.PointCloud(np.vstack([sphere, sphere[:150] * 0.5 + [5, 0, 0]]))  # and a smaller piece apart
    with pytest.raises(SpectrumError, match="2 zero eigenvalues.*components='largest'"):
        hearshape.spectrum(two, "PointCloudLaplacian", k=5)
    largest = hearshape.spectrum(two, "PointCloudLaplacian", k=5, components="largest")
    np.testing.assert_allclose(largest.eigenvalues, alone.eigenvalues, rtol=1e-10)
    np.testing.assert_array_equal(largest.vertices, np.arange(400))
    repeated = hearshape.PointCloud(np.vstack([sphere[:7], sphere]))  # the first 7 points twice
    with pytest.raises(InvalidShapeError, match="7 points repeat another point's position; merge them with repair=True"):
        hearshape.spectrum(repeated, "PointCloudLaplacian", k=5)
    merged = hearshape.spectrum(repeated, "PointCloudLaplacian", k=5, repair=True)
    np.testing.assert_allclose(merged.eigenvalues, alone.eigenvalues, rtol=1e-10)
    np.testing.assert_array_equal(merged.vertices, np.r_[np.arange(7), np.arange(14, 407)])
    assert hearshape.spectrum(hearshape.PointCloud(sphere), "PointCloudLaplacian", k=5, repair=True).vertices is None


def test_one_spectrum_takes_a_thread_count_as_many_do(monkeypatch):
    """`hearshape.spectra(..., threads=1)` ran 4.5x faster than the libraries' own threads on a busy
    machine, and `hearshape.spectrum` had no such option: it takes one now, and answers the same."""
    import importlib

    from hearshape.testing import icosphere

    module = importlib.import_module("hearshape.spectrum")  # hearshape.spectrum, the attribute, is the function
    mesh = icosphere(3)
    seen = []
    real = module._thread_limit
    monkeypatch.setattr(module, "_thread_limit", lambda n: seen.append(n) or real(n))
    one = hearshape.spectrum(mesh, "LinearFEM", k=6, threads=1)
    assert seen == [1]
    np.testing.assert_allclose(one.eigenvalues, hearshape.spectrum(mesh, "LinearFEM", k=6).eigenvalues, rtol=1e-10)
    for bad in (0, 1.5, True):
        with pytest.raises(hearshape.InvalidOptionError, match="threads should be a positive integer or None"):
            hearshape.spectrum(mesh, "LinearFEM", k=6, threads=bad)
