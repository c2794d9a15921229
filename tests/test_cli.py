"""The hearshape command as a user runs it: output formats, files, and every error as one line."""

import importlib
import json
import os
import re
import subprocess
import sys

from pathlib import Path

import numpy as np
import pytest

import hearshape
from hearshape.cli import main
from hearshape.testing import icosphere

from conftest import data_file

KEYS = ["path", "discretization", "options", "k", "normalize", "n_vertices", "n_dofs", "area", "eigenvalues", "seconds", "cached"]


@pytest.fixture
def mesh_file(tmp_path):
    return str(hearshape.save(tmp_path / "sphere.ply", icosphere(2)))


def test_json_lines_have_exactly_the_documented_keys(mesh_file, tmp_path, capsys):
    other = str(hearshape.save(tmp_path / "big.off", hearshape.Mesh(icosphere(2).verts * 2, icosphere(2).faces)))
    assert main(["spectrum", mesh_file, other, "-k", "6", "--format", "json", "--discretization", "LinearFEM",
                 "--discretization.mass", "lumped"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2
    a, b = map(json.loads, lines)
    assert list(a) == KEYS
    assert a["path"] == mesh_file and a["discretization"] == "LinearFEM" and a["options"]["mass"] == "lumped"
    assert a["k"] == 6 and a["normalize"] == "none" and a["n_vertices"] == 162 and a["n_dofs"] == 162
    np.testing.assert_allclose(np.array(b["eigenvalues"]) * 4, a["eigenvalues"], rtol=1e-5)  # twice the size (OFF keeps ~8 digits)


def test_table_and_default_discretization(mesh_file, capsys):
    assert main(["spectrum", mesh_file, "-k", "3"]) == 0
    out = capsys.readouterr().out
    assert "CubicFEM()" in out and "D=1442" in out
    rows = [l.split() for l in out.splitlines() if not l.startswith("#")][1:]
    assert [r[0] for r in rows] == ["1", "2", "3"]
    assert float(rows[0][1]) == pytest.approx(2.0, rel=3e-2)  # l(l+1) on a coarse 162-vertex sphere


def test_out_file_written_and_never_overwritten(mesh_file, tmp_path, capsys):
    out = tmp_path / "spectra.npz"
    assert main(["spectrum", mesh_file, "-k", "4", "--out", str(out), "--format", "json"]) == 0
    with np.load(out) as z:
        assert z["eigenvalues"].shape == (1, 4) and list(z["paths"]) == [mesh_file]
        assert json.loads(str(z["config"]))["discretization"] == "CubicFEM"
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["spectrum", mesh_file, "-k", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "exists; pass --overwrite" in err and out.read_bytes() == before
    assert main(["spectrum", mesh_file, "-k", "5", "--out", str(out), "--overwrite", "true"]) == 0
    with np.load(out) as z:
        assert z["eigenvalues"].shape == (1, 5)
    assert main(["spectrum", mesh_file, "-k", "6", "--out", str(out), "--overwrite"]) == 0  # a bare flag, as users type it
    with np.load(out) as z:
        assert z["eigenvalues"].shape == (1, 6)
    assert main(["spectrum", mesh_file, "-k", "3", "--out", str(out), "--overwrite", "false"]) == 2
    # a folder by the output's name is refused before any work, --overwrite or not, and left as it was
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    (folder / "mine.txt").write_text("the user's")
    capsys.readouterr()
    assert main(["spectrum", mesh_file, "-k", "4", "--out", str(folder), "--overwrite", "true"]) == 2
    assert capsys.readouterr().err.strip() == f"hearshape: error: {folder} is a folder; name a .npz file to write (in it, or beside it)"
    assert [f.name for f in folder.iterdir()] == ["mine.txt"]


def test_presets_and_config_files(mesh_file, tmp_path, capsys):
    assert main(["spectrum", mesh_file, "--preset", "linear-lumped-k30", "-k", "3", "--format", "json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["discretization"] == "LinearFEM" and rec["options"]["mass"] == "lumped" and rec["k"] == 3
    assert main(["spectrum", mesh_file, "-k", "3", "--preset", "linear-lumped-k30", "--format", "json"]) == 0
    captured = capsys.readouterr()  # the preset's k replaces the one before it, and says so
    assert json.loads(captured.out)["k"] == 30 and captured.err.strip() == (
        "hearshape: warning: --preset linear-lumped-k30 comes after -k: where the preset sets those, its values replace "
        "them; give options after --preset to override it")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("discretization:\n  class_path: ContourLaplacian\n  init_args: {order: 3}\nk: 4\n")
    np.save(tmp_path / "c.npy", np.stack([np.cos(np.linspace(0, 6, 40)), np.sin(np.linspace(0, 6, 40))], 1))
    assert main(["spectrum", str(tmp_path / "c.npy"), "--config", str(cfg), "--format", "json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["discretization"] == "ContourLaplacian" and rec["options"] == {"order": 3} and rec["n_dofs"] == 120


def test_a_registry_of_ones_own_keeps_the_built_in_presets(mesh_file, tmp_path, capsys, monkeypatch):
    """A registry made to hold one's models ($HEARSHAPE_REGISTRY) had lost every built-in preset
    (`fit --preset synthetic`: unknown, an empty list); its own presets are added over them, a file
    preset read relative to the registry that gives it."""
    from hearshape.registry import builtin_registry_file, get_preset, load_presets

    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "k4.yaml").write_text("discretization: LinearFEM\nk: 4\n")
    own = tmp_path / "mine" / "registry.yaml"
    own.write_text("presets:\n  my-k4:\n    command: spectrum\n    config: k4.yaml\n"
                   "  linear-lumped-k30:\n    command: spectrum\n    config: {k: 5}\nmodels: {}\n")
    monkeypatch.setenv("HEARSHAPE_REGISTRY", str(own))
    presets = load_presets()
    assert "synthetic" in presets and "my-k4" in presets and presets["linear-lumped-k30"]["config"] == {"k": 5}  # its own wins
    assert get_preset("my-k4", "spectrum") == (tmp_path / "mine" / "k4.yaml").resolve()
    assert get_preset("synthetic", "fit") == (builtin_registry_file().parent / "configs" / "synthetic.yaml").resolve()
    assert main(["spectrum", mesh_file, "--preset", "my-k4", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["k"] == 4
    assert main(["list", "preset"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"# {own}, {builtin_registry_file()}" and any(line.startswith("my-k4 ") for line in out)
    assert any(line.startswith("synthetic ") for line in out)
    later = tmp_path / "later" / "registry.yaml"  # named before register writes it: the built-in presets, no error
    monkeypatch.setenv("HEARSHAPE_REGISTRY", str(later))
    assert "synthetic" in load_presets()
    assert main(["spectrum", mesh_file, "--preset", "linear-lumped-k30", "-k", "3", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["options"]["mass"] == "lumped"
    assert main(["list", "preset"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == f"# {later} (not written yet), {builtin_registry_file()}"


def test_workers_and_cache_flags(mesh_file, tmp_path, capsys, monkeypatch):
    files = [mesh_file, str(hearshape.save(tmp_path / "b.ply", hearshape.Mesh(icosphere(2).verts * 3, icosphere(2).faces)))]
    assert main(["spectrum", *files, "-k", "4", "--workers", "2", "--format", "json", "--discretization", "LinearFEM"]) == 0
    par = [json.loads(l)["eigenvalues"] for l in capsys.readouterr().out.splitlines()]
    assert main(["spectrum", *files, "-k", "4", "--discretization", "LinearFEM"]) == 0  # read back: said so
    heads = [line for line in capsys.readouterr().out.splitlines() if line.startswith("# [")]
    assert len(heads) == 2 and all(line.endswith(" (cached)") for line in heads), heads
    assert main(["spectrum", *files, "-k", "4", "--cache", "false", "--format", "json", "--discretization", "LinearFEM"]) == 0
    seq = [json.loads(l)["eigenvalues"] for l in capsys.readouterr().out.splitlines()]
    np.testing.assert_allclose(par, seq, rtol=1e-12)  # BLAS threads differ between the two: round-off only
    module = importlib.import_module("hearshape.spectrum")
    asked, real = [], module.spectra
    monkeypatch.setattr(module, "spectra", lambda *a, **kw: (asked.append(kw.get("threads")), real(*a, **kw))[1])
    assert main(["spectrum", *files, "-k", "4", "--cache", "false", "--threads", "1", "--format", "json",
                 "--discretization", "LinearFEM"]) == 0
    one = [json.loads(l)["eigenvalues"] for l in capsys.readouterr().out.splitlines()]
    np.testing.assert_allclose(one, seq, rtol=1e-10)
    assert main(["spectrum", *files, "-k", "4", "--cache", "false", "--discretization", "LinearFEM"]) == 0
    assert asked == [1, None]  # the flag reaches spectra; without it, the libraries' own setting


def test_components_and_repair_flags(capsys):
    flame = str(data_file("coma/flame_template.obj"))
    assert main(["spectrum", flame, "-k", "3", "--components", "largest", "--discretization", "LinearFEM", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_vertices"] == 3931
    soup = str(data_file("spectral_tutorial/estrellica.off"))
    assert main(["spectrum", soup, "-k", "3", "--repair", "true", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_vertices"] == 12


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["kind", "name", "module", "summary"]
    assert any(l.split()[:3] == ["discretization", "CubicFEM", "hearshape.plugins.discretizations.cubic_fem"] for l in out)
    assert main(["list", "discretization"]) == 0
    assert main(["list", "decoders"]) == 2


BAD = [
    (["spectrum", "{missing}"], "no such file"),
    (["spectrum", "{mesh}", "--discretization", "CubicFem"], "Did you mean 'CubicFEM'"),
    (["spectrum", "{mesh}", "--discretization", "LinearFEM", "--discretization.mass", "lumpy"], "lumpy"),
    (["spectrum", "{mesh}", "--discretization.mass", "lumped"], "mass"),
    (["spectrum", "{mesh}", "-k", "zero"], "zero"),
    (["spectrum", "{mesh}", "-k", "0"], "k should be a positive integer"),
    (["spectrum", "{mesh}", "-k", "5000"], "k=5000 needs 5001 eigenvalues"),
    (["spectrum", "{mesh}", "--normalize", "volume"], "volume"),
    (["spectrum", "{mesh}", "--format", "xml"], "xml"),
    (["spectrum", "{mesh}", "--workers", "0"], "workers should be a positive integer"),
    (["spectrum", "{mesh}", "--threads", "0"], "threads should be a positive integer or None, got 0"),
    (["spectrum", "{empty}"], "file is empty"),
    (["spectrum", "{nan}"], "NaN or inf"),
    (["spectrum", "{mesh}", "--out", "{dir}/x.txt"], "--out should name a .npz file"),
    (["spectrum", "{mesh}", "--out", "{dir}/nodir/x.npz"], "nodir: no such folder (--out "),  # before any spectrum
    (["spectrum", "{mesh}", "--preset", "nope"], "unknown preset 'nope'"),
    (["spectrum"], "paths"),
    (["frobnicate"], "frobnicate"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_exit_2_and_no_output_file(args, message, mesh_file, tmp_path):
    (tmp_path / "empty.ply").write_bytes(b"")
    np.save(tmp_path / "nan.npy", np.array([[0, 0, np.nan]] * 40))
    fill = dict(mesh=mesh_file, missing=str(tmp_path / "missing.ply"), empty=str(tmp_path / "empty.ply"),
                nan=str(tmp_path / "nan.npy"), dir=str(tmp_path))
    argv = [a.format(**fill) for a in args] + ["--out", str(tmp_path / "result.npz")] * (args[0] == "spectrum" and "--out" not in args)
    proc = subprocess.run([sys.executable, "-m", "hearshape", *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("hearshape: error: ") and message in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not (tmp_path / "result.npz").exists() and not list(tmp_path.glob(".result*"))


def test_spectrum_checks_its_factorization_and_output_before_any_work(mesh_file, tmp_path, monkeypatch, capsys):
    """A factorization that is not installed is refused up front, not at the first sparse problem
    (a cached or small one never asked for it, and a family's first file was blamed); standard
    output that cannot be written leaves no --out behind."""
    import hearshape.eigen

    monkeypatch.setattr(hearshape.eigen, "available_factorizations", lambda: ["superlu"])
    assert main(["spectrum", mesh_file, "--discretization", "LinearFEM", "-k", "3", "--factorization", "cvxopt"]) == 2
    assert capsys.readouterr().err.strip() == ("hearshape: error: factorization 'cvxopt' is not installed (pip install "
                                               "hearshape[cvxopt]); available here: ['superlu']")
    monkeypatch.undo()
    out = tmp_path / "s.npz"
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "hearshape", "spectrum", mesh_file, "-k", "3", "--out", str(out)],
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.strip() == ("hearshape: error: standard output: No space left on device; "
                                                            "--out was not written"), proc.stderr
    assert not out.exists() and not list(tmp_path.glob(".s.npz*"))
    # a reader that stops early (`| true` reads nothing) had all it wanted: --out is written, exit 141
    proc = subprocess.run(["bash", "-c", f"'{sys.executable}' -m hearshape spectrum '{mesh_file}' -k 3 --out '{out}' | true; "
                           "echo ${PIPESTATUS[0]}"], capture_output=True, text=True, timeout=120)
    assert proc.stdout.strip() == "141" and out.exists() and proc.stderr == "", proc


def _session_processes(sid: int) -> list[int]:
    """The processes of session ``sid`` still alive (Linux /proc; a zombie counts as gone)."""
    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            alive.append(int(stat.parent.name))
    return alive


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from Linux's /proc")
def test_sigterm_stops_the_spectrum_workers_too(tmp_path):
    """`kill PID` (SIGTERM to the command alone) ends it the way Ctrl-C does: exit 143, one line, and
    no worker process left behind (the default action ended the main process alone; its forkserver
    and workers lived on, orphaned)."""
    import signal
    import time

    from hearshape.testing import icosphere

    base = icosphere(4)  # 40 CubicFEM spectra of 2562 vertices: far more than the 4 s before the signal
    paths = [str(hearshape.save(tmp_path / f"s{i:02d}.ply", hearshape.Mesh(base.verts * [1 + 0.02 * i, 1, 1], base.faces)))
             for i in range(40)]
    def entries(cache):
        return [f for f in cache.rglob("*.npz") if not f.name.startswith(".")]

    # signalled as the workers start (the pool still being built), and while they compute
    for when, ready in (("starting", lambda cache: len(_session_processes(proc.pid)) >= 3),
                        ("computing", lambda cache: len(entries(cache)) >= 1)):
        cache = tmp_path / when
        proc = subprocess.Popen([sys.executable, "-m", "hearshape", "spectrum", *paths, "-k", "20", "--workers", "2"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                                env=dict(os.environ, HEARSHAPE_CACHE_DIR=str(cache)))
        deadline = time.time() + 120
        while not ready(cache) and proc.poll() is None and time.time() < deadline:
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        said = [line for line in err.strip().splitlines() if not line.startswith("hearshape: spectra: ")]  # progress, in a log
        assert proc.returncode == 143 and said == ["hearshape: terminated"], (when, err)
        assert len(entries(cache)) < len(paths), when  # stopped at once, not after the queue
        deadline = time.time() + 10
        while _session_processes(proc.pid) and time.time() < deadline:
            time.sleep(0.2)
        left = _session_processes(proc.pid)
        for pid in left:  # not to leave them to the next test, had they lived
            os.kill(pid, signal.SIGKILL)
        assert not left, f"{when}: processes left behind: {left}"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from Linux's /proc")
def test_ctrl_c_that_reaches_the_workers_is_left_to_the_command(tmp_path):
    """Ctrl-C at a terminal reaches every process of the command: each worker had raised its own
    KeyboardInterrupt and printed its traceback under "Process ForkServerProcess-1:" beside the
    command's one line. A worker now leaves it to the command; signalled alone, it computes on."""
    import signal
    import time

    from hearshape.testing import icosphere

    base = icosphere(4)
    paths = [str(hearshape.save(tmp_path / f"s{i:02d}.ply", hearshape.Mesh(base.verts * [1 + 0.02 * i, 1, 1], base.faces)))
             for i in range(16)]
    cache = tmp_path / "cache"
    proc = subprocess.Popen([sys.executable, "-m", "hearshape", "spectrum", *paths, "-k", "10", "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=dict(os.environ, HEARSHAPE_CACHE_DIR=str(cache)))
    deadline = time.time() + 120
    while not any(cache.rglob("*.npz")) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    others = [pid for pid in _session_processes(proc.pid) if pid != proc.pid]  # the workers, the forkserver, the tracker
    for pid in others:
        os.kill(pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert len(others) >= 3 and proc.returncode == 0 and err == "", (others, proc.returncode, err)
    assert len([f for f in cache.rglob("*.npz") if not f.name.startswith(".")]) == len(paths)


def test_a_folders_bad_meshes_are_all_named_before_the_first_spectrum(tmp_path, capsys):
    """A dataset with two bad meshes among good ones: the first was found after every good spectrum
    before it (minutes of CubicFEM), the second only on the next run. Each shape's cheap checks
    (Discretization.check) now run first, and one line names both; nothing is computed."""
    from hearshape.testing import icosphere

    s = icosphere(2)
    folder = tmp_path / "data"
    folder.mkdir()
    for i in range(3):
        hearshape.save(folder / f"good_{i}.ply", hearshape.Mesh(s.verts * (1 + 0.1 * i), s.faces))
    a, b = s.faces[0, 0], s.faces[0, 1]  # a fin on the first face's edge: three faces there
    fin = hearshape.Mesh(np.vstack([s.verts, [[3.0, 3.0, 3.0]]]), np.vstack([s.faces, [[a, b, len(s.verts)]]]))
    hearshape.save(folder / "zz_fin.ply", fin)
    two = hearshape.Mesh(np.vstack([s.verts, s.verts + 5.0]), np.vstack([s.faces, s.faces + len(s.verts)]))
    hearshape.save(folder / "zz_two.ply", two)
    cache = tmp_path / "cache"
    assert main(["spectrum", str(folder), "-k", "4", "--cache", "false"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("hearshape: error: 2 of 5 shapes cannot be computed, none was: "), err
    assert "zz_fin.ply: CubicFEM: mesh has 1 non-manifold edge shared" in err and "zz_two.ply: CubicFEM: " in err, err
    spectra = hearshape.spectra([folder / "good_0.ply", folder / "zz_two.ply"], "CubicFEM", k=4, cache=cache, progress=False,
                                components="largest")  # what the command would compute is what is checked
    assert len(spectra) == 2 and len(list(cache.rglob("*.npz"))) == 2
    with pytest.raises(hearshape.InvalidShapeError, match=r"^2 of 4 shapes cannot be computed, none was: .*zz_fin.ply: CubicFEM: mesh .*"
                                                          r"zz_two.ply: CubicFEM: mesh has 2 connected components"):
        hearshape.spectra([folder / "good_0.ply", folder / "zz_fin.ply", folder / "zz_two.ply", folder / "zz_fin.ply"], "CubicFEM",
                          k=4, cache=False, progress=False)  # one line a shape, a shape given twice once, the job's count

    from hearshape.discretization import Discretization
    from hearshape.plugins.discretizations.linear_fem import LinearFEM

    class Points(Discretization):
        """A plugin's operator that reads any shape's points, and never said which shapes it takes."""

        def assemble(self, shape):
            return LinearFEM().assemble(hearshape.Mesh(shape.points, s.faces))

    clouds = [hearshape.PointCloud(s.verts * (1 + 0.1 * i)) for i in range(2)]
    assert len(hearshape.spectra(clouds, Points(), k=3, cache=False, progress=False)) == 2  # as spectrum() takes them


def test_a_long_job_in_a_log_says_how_far_it_is(tmp_path):
    """With stderr in a file (a batch job's log), `hearshape spectrum` over hundreds of shapes said
    nothing until it ended (the bar is for terminals): now a line at every tenth, with the time left."""
    from hearshape.testing import icosphere

    base = icosphere(1)
    paths = [str(hearshape.save(tmp_path / f"s{i:02d}.ply", hearshape.Mesh(base.verts * [1 + 0.01 * i, 1, 1], base.faces)))
             for i in range(30)]
    proc = subprocess.run([sys.executable, "-m", "hearshape", "spectrum", *paths, "-k", "3", "--discretization", "LinearFEM",
                           "--cache", "false"], capture_output=True, text=True, timeout=300)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 0 and len(lines) == 9 and all(re.fullmatch(
        r"hearshape: spectra: \d+ of 30 \(\d+%\), [\d.e+]+ a second, about \d+ (s|min) left", line) for line in lines), lines
    few = subprocess.run([*proc.args[:4], *paths[:5], *proc.args[4 + len(paths):]], capture_output=True, text=True, timeout=300)
    assert few.returncode == 0 and few.stderr == "", few.stderr  # a short job: nothing until its table


def test_help_and_version():
    from hearshape.io import READERS

    for args in (["--help"], ["spectrum", "--help"], ["list", "--help"]):
        proc = subprocess.run([sys.executable, "-m", "hearshape", *args], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0 and "usage" in proc.stdout.lower()
        if args[0] == "spectrum":  # every format load reads (GLB, PTS, XYZN were missing), the --force choices, the cache's folder
            text = " ".join(proc.stdout.split())
            assert all(s[1:].upper() in text for s in READERS), text
            assert "(mesh, points, contour)" in text and "~/.cache/hearshape/spectra" in text, text
    proc = subprocess.run([sys.executable, "-m", "hearshape", "--version"], capture_output=True, text=True)
    assert proc.stdout.strip() == f"hearshape {hearshape.__version__}"


def test_output_cut_short_by_its_reader_ends_quietly(mesh_file, tmp_path):
    """`hearshape spectrum ... | head`: the reader closes the pipe before the table comes; no
    traceback, no "Exception ignored" at shutdown, the exit status a shell gives SIGPIPE."""
    import os

    read, write = os.pipe()
    os.close(read)  # a reader that is already gone
    try:
        proc = subprocess.run([sys.executable, "-m", "hearshape", "spectrum", mesh_file, "-k", "4"], stdout=write,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr


def test_ctrl_c_is_one_line_and_exit_130(monkeypatch, capsys):
    import hearshape.cli as cli

    def interrupted(cfg):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_list", interrupted)
    assert main(["list"]) == 130
    assert capsys.readouterr().err.strip() == "hearshape: interrupted"


@pytest.mark.parametrize("where", ["numpy", "jsonargparse"])
def test_ctrl_c_during_the_first_imports_is_one_line_too(where):
    """Ctrl-C while the command still imports numpy (the package's own import) or jsonargparse (the
    command's): the console script imported all of it before any handler stood, so it printed a
    traceback and exit 1. A Python user's `import hearshape` still raises KeyboardInterrupt."""
    def stop(argv0):
        return ("import sys, importlib.abc\n"
                "class Stop(importlib.abc.MetaPathFinder):\n"
                "    def find_spec(self, name, path=None, target=None):\n"
                f"        if name == {where!r}:\n"
                "            raise KeyboardInterrupt\n"
                "sys.meta_path.insert(0, Stop())\n"
                f"sys.argv = [{argv0!r}, 'list']\n"
                "from hearshape.console import run\n"
                "run()\n")

    proc = subprocess.run([sys.executable, "-c", stop("/usr/local/bin/hearshape")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130 and proc.stderr.strip() == "hearshape: interrupted", (proc.returncode, proc.stderr)
    assert proc.stdout == ""
    if where == "numpy":  # inside `import hearshape`: a script's own import is not the command, and its Ctrl-C stays its own
        script = subprocess.run([sys.executable, "-c", stop("my_script.py")], capture_output=True, text=True, timeout=120)
        assert script.returncode != 130 and "KeyboardInterrupt" in script.stderr, script


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_while_trimesh_imports_is_not_lost(tmp_path, sig):
    """trimesh catches BaseException around its optional imports: a SIGTERM or Ctrl-C that came while
    it imported (in the first second of `hearshape spectrum` over .obj files) was caught there, and the
    command ran to its end with exit 0 and its whole table. The signal is now held over that import
    and handled after it."""
    from hearshape.testing import icosphere

    obj = hearshape.save(tmp_path / "ball.obj", icosphere(2))  # read through trimesh
    code = ("import os, signal, sys, importlib.abc\n"
            "class Signal(importlib.abc.MetaPathFinder):\n"
            "    sent = False\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name == 'scipy.spatial' and 'trimesh.grouping' in sys.modules and not Signal.sent:  # in trimesh's try\n"
            "            Signal.sent = True  # once, as a user presses Ctrl-C once\n"
            f"            os.kill(os.getpid(), signal.{sig})\n"
            "sys.meta_path.insert(0, Signal())\n"
            f"sys.argv = ['hearshape', 'spectrum', {str(obj)!r}, '-k', '3', '--cache', 'false']\n"
            "from hearshape.console import run\n"
            "run()\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    said = "terminated" if sig == "SIGTERM" else "interrupted"
    assert (proc.returncode, proc.stderr.strip(), proc.stdout) == (143 if sig == "SIGTERM" else 130, f"hearshape: {said}", ""), proc


def test_a_folder_that_cannot_be_written_is_one_line_and_exit_2(mesh_file, tmp_path, monkeypatch, capsys):
    """A read-only folder, or one without permission, refuses the temporary file every output goes
    through: the commands said so in a PermissionError traceback (exit 1), then in one line after all
    their work (every spectrum computed); now in one line before it, exit 2. So does any other refusal
    of the system's (a full disk) while a command writes."""
    import tempfile

    import hearshape.cli as cli

    def refused(*args, **kw):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    monkeypatch.setattr(tempfile, "mkdtemp", refused)
    out = tmp_path / "locked" / "p.pcd"
    out.parent.mkdir()
    for argv in (["sample", mesh_file, "--n", "50", "--out", str(out)],
                 ["spectrum", mesh_file, "-k", "3", "--out", str(out.with_suffix(".npz"))]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        target = out.with_suffix(Path(argv[-1]).suffix)
        assert err == [f"hearshape: error: {target}: its folder {out.parent} cannot be written (Permission denied)"], err
    assert not list(out.parent.iterdir())
    from hearshape.task import Result

    several = Result("Recover", shapes={"a": icosphere(1), "b": icosphere(1)})
    with pytest.raises(hearshape.ShapeIOError, match=f"^cannot write {tmp_path / 'locked' / 'many'}: Permission denied$"):
        several.save(tmp_path / "locked" / "many")  # a folder of results goes through mkdtemp

    def full(cfg):
        raise OSError(28, "No space left on device", "/data/out.npz")

    monkeypatch.setattr(cli, "cmd_list", full)
    assert main(["list"]) == 2
    assert capsys.readouterr().err.strip() == "hearshape: error: /data/out.npz: No space left on device"


def test_a_folder_is_its_shape_files(tmp_path, capsys):
    folder = tmp_path / "shapes"
    folder.mkdir()
    hearshape.save(folder / "b.ply", icosphere(2))
    hearshape.save(folder / "a.off", hearshape.Mesh(icosphere(2).verts * 2, icosphere(2).faces))
    (folder / "README.txt").write_text("notes")  # TXT holds anything: named one by one, not read from a folder
    (folder / "sub").mkdir()  # empty: nothing to say of it
    assert main(["spectrum", str(folder), "-k", "3", "--format", "json", "--discretization", "LinearFEM"]) == 0
    captured = capsys.readouterr()
    rows = [json.loads(line) for line in captured.out.splitlines()]
    assert [r["path"] for r in rows] == [str(folder / "a.off"), str(folder / "b.ply")]
    np.testing.assert_allclose(rows[0]["eigenvalues"], np.array(rows[1]["eigenvalues"]) / 4, rtol=1e-10)
    assert captured.err.strip() == f"hearshape: warning: {folder}: skipping 1 file that is not meshes or point clouds (README.txt)"
    # a dataset stored as subject/*.ply, and a link that leads nowhere, were skipped without a word
    hearshape.save(folder / "sub" / "c.ply", icosphere(1))
    (folder / "gone.ply").symlink_to(tmp_path / "nowhere.ply")
    assert main(["spectrum", str(folder), "-k", "3", "--format", "json", "--discretization", "LinearFEM"]) == 0
    err = capsys.readouterr().err.strip()
    assert "1 link to nothing (gone.ply)" in err and "1 subfolder (sub) with 1 shape file, which a folder is not read into" in err, err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["spectrum", str(empty), "--out", str(tmp_path / "s.npz")]) == 2
    assert capsys.readouterr().err.startswith(f"hearshape: error: {empty}: a folder with no shape file (PLY,")
    assert not (tmp_path / "s.npz").exists()
    (empty / "subject_1").mkdir()
    hearshape.save(empty / "subject_1" / "scan.ply", icosphere(1))
    assert main(["spectrum", str(empty)]) == 2
    assert "; it holds 1 subfolder (subject_1) with 1 shape file" in capsys.readouterr().err


def test_an_answer_never_replaces_the_file_it_is_made_from(mesh_file, tmp_path, monkeypatch, capsys):
    """--overwrite replaces an earlier answer, not the input: remeshing a mesh onto its own file, sampling
    it onto its own name spelled another way, writing spectra over a mesh they read, or over a file of a
    folder they read, is refused, and the input stays."""
    monkeypatch.chdir(tmp_path)
    before = Path(mesh_file).read_bytes()
    npz = hearshape.save(tmp_path / "m.npz", icosphere(1))
    kept = npz.read_bytes()
    for argv in (["remesh", mesh_file, "--vertices", "100", "--out", mesh_file, "--overwrite"],
                 ["sample", mesh_file, "--n", "50", "--out", "sphere.ply", "--overwrite", "true"],  # relative: the same file
                 ["spectrum", str(npz), "-k", "3", "--out", "m.npz", "--overwrite", "true"],
                 ["spectrum", str(tmp_path), "-k", "3", "--out", str(npz), "--overwrite", "true"]):  # a file of a folder read
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("hearshape: error: ") and "is also an input of this command; its answer would replace it" in err, err
    assert Path(mesh_file).read_bytes() == before and npz.read_bytes() == kept
    out = tmp_path / "coarse.ply"
    hearshape.save(out, icosphere(1))
    assert main(["remesh", mesh_file, "--vertices", "100", "--out", str(out), "--overwrite"]) == 0  # an earlier answer is replaced
    assert len(hearshape.load(out).verts) != len(icosphere(1).verts)
