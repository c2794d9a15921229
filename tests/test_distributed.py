"""Spectra across processes: two gloo ranks each compute a disjoint share into the shared cache and
both end with every spectrum, through the datamodule (as `hearshape fit` under DDP) and through
`hearshape spectrum` under torchrun."""

import importlib
import json
import logging
import os
import subprocess
import sys

import numpy as np
import pytest

import hearshape
from hearshape.errors import InvalidOptionError
from hearshape.testing import icosphere


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.INFO)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def _datamodule_rank(rank: int, world: int, tmp: str) -> None:
    """One DDP rank: a gloo process group, Lightning's DDP strategy for the barrier, the datamodule's setup."""
    import torch.distributed as dist
    from lightning.pytorch.strategies import DDPStrategy

    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    os.environ["HEARSHAPE_CACHE_DIR"] = os.path.join(tmp, "cache")
    dist.init_process_group("gloo", init_method=f"file://{tmp}/rendezvous", rank=rank, world_size=world)
    records = _Records()
    logging.getLogger("hearshape.spectra").addHandler(records)
    logging.getLogger("hearshape.spectra").setLevel(logging.INFO)

    class Trainer:  # what the datamodule reads of Lightning's trainer
        world_size, global_rank, strategy = world, rank, DDPStrategy()

    data = SyntheticShapes(n_train=9, n_test=4, discretization="LinearFEM", k=5, spectra_workers=1, cache=True)
    data.trainer = Trainer()
    data.setup("fit")
    np.savez(os.path.join(tmp, f"rank{rank}.npz"), **data.evals)
    with open(os.path.join(tmp, f"rank{rank}.json"), "w") as f:
        json.dump(records.lines, f)
    dist.destroy_process_group()


def _computed(line: str) -> tuple[int, int]:
    words = line.split("computed ")[1].split()
    return int(words[0]), int(words[2])  # "computed N of M spectra"


def test_ddp_ranks_share_the_datasets_spectra(tmp_path):
    import torch.multiprocessing as mp

    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    mp.start_processes(_datamodule_rank, args=(2, str(tmp_path)), nprocs=2, start_method="spawn", join=True)
    alone = SyntheticShapes(n_train=9, n_test=4, discretization="LinearFEM", k=5, spectra_workers=1, cache=False)
    alone.setup("fit")
    total = sum(len(v) for v in alone.evals.values())
    shares = []
    for rank in (0, 1):
        lines = json.loads((tmp_path / f"rank{rank}.json").read_text())
        assert len(lines) == 2, lines  # its share, then all after the barrier
        computed, of = _computed(lines[0])
        assert of == len(range(rank, total, 2)) and computed == of  # its own share, every one computed here
        shares.append(computed)
        assert _computed(lines[1]) == (0, total)  # after the barrier: all read from the cache, none computed
        evals = np.load(tmp_path / f"rank{rank}.npz")
        assert set(evals.files) == set(alone.evals)
        for job, want in alone.evals.items():  # the ranks share the cores, so their BLAS rounds otherwise
            np.testing.assert_allclose(evals[job], want, rtol=1e-10)
    assert sum(shares) == total  # disjoint shares that cover the dataset


def test_spectrum_cli_under_torchrun_shares_the_work(tmp_path):
    base = icosphere(2)
    paths = []
    for i in range(5):
        paths.append(str(hearshape.save(tmp_path / f"s{i}.ply", hearshape.Mesh(base.verts * [1 + 0.1 * i, 1, 1], base.faces))))
    out = tmp_path / "all.npz"
    env = dict(os.environ, HEARSHAPE_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
         "-m", "hearshape", "spectrum", *paths, "--discretization", "LinearFEM", "-k", "5", "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.startswith("hearshape: rank")]
    share = {line.split()[2]: _computed(line) for line in lines if "its share" in line}
    assert share == {"0": (3, 3), "1": (2, 2)}, lines
    assert sum("computed 0 of 5" in line for line in lines) == 2, lines  # both ranks end with all five
    assert proc.stdout.count("# [") == 5  # rank 0 alone prints the table
    from hearshape.spectrum_files import read_spectra

    evals, _ = read_spectra(out)
    alone = hearshape.spectra(paths, "LinearFEM", k=5, cache=False, progress=False)
    np.testing.assert_allclose(evals, np.stack([s.eigenvalues for s in alone]), rtol=1e-12)
    assert "(cached)" not in proc.stdout  # computed by this job's ranks, though rank 0 read the others' from the cache
    again = subprocess.run([*proc.args, "--overwrite", "true", "--workers", str(2 * (os.cpu_count() or 1))],
                           capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0 and again.stdout.count("(cached)") == 5, again.stderr[-2000:]  # an earlier run's, now
    # the ranks' own lines and warnings, each with hearshape's prefix once ("hearshape: hearshape: warning: workers=...")
    assert "more than its share of the cores" in again.stderr and "hearshape: hearshape:" not in again.stderr, again.stderr[-2000:]
    assert all("computed 0 of" in line for line in again.stderr.splitlines() if line.startswith("hearshape: rank"))


def test_spectra_across_processes_cap_the_workers_at_a_ranks_cores(tmp_path, caplog):
    shapes = [icosphere(1), icosphere(2)]
    with caplog.at_level("WARNING", logger="hearshape.spectrum"):
        got = hearshape.spectra(shapes, "LinearFEM", k=3, cache=tmp_path, progress=False, rank=0, world_size=2,
                                barrier=lambda: None, workers=64, threads=1)
    assert len(got) == 2 and all(not s.cached for s in got)
    said = [r.getMessage() for r in caplog.records if "workers=64" in r.getMessage()]
    assert len(said) == 1 and "more than its share of the cores (1); computing with 1" in said[0], said


def test_spectrum_cli_under_torchrun_a_rank_that_fails_stops_the_other_in_one_line(tmp_path, monkeypatch):
    base = icosphere(2)
    good = [str(hearshape.save(tmp_path / f"s{i}.ply", hearshape.Mesh(base.verts * [1 + 0.1 * i, 1, 1], base.faces))) for i in range(3)]
    two = hearshape.Mesh(np.vstack([base.verts, base.verts + 5]), np.vstack([base.faces, base.faces + len(base.verts)]))
    bad = str(hearshape.save(tmp_path / "two.ply", two))  # rank 1's: two pieces
    env = dict(os.environ, HEARSHAPE_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
         "-m", "hearshape", "spectrum", good[0], bad, *good[1:], "--discretization", "LinearFEM", "-k", "5",
         "--out", str(tmp_path / "all.npz")],
        capture_output=True, text=True, env=env, timeout=300,
    )
    assert proc.returncode != 0 and not (tmp_path / "all.npz").exists()
    ours = [line for line in proc.stderr.splitlines() if line.startswith("hearshape: error:")]
    assert any("two.ply" in line and "components" in line for line in ours), proc.stderr[-3000:]
    assert any("rank 0 of 2: another rank stopped before the barrier" in line for line in ours), proc.stderr[-3000:]
    # no rank's traceback (torchrun's launcher prints its own report of a failed child after them)
    assert "[rank0]" not in proc.stderr and "barrier()" not in proc.stderr, proc.stderr[-3000:]
    # and a cache no rank can write is refused before any work: each would compute its share, then all of them
    (tmp_path / "file").write_text("")
    with pytest.raises(InvalidOptionError, match="meet in the cache, and .*file/spectra cannot be written"):
        hearshape.spectra(good, "LinearFEM", k=3, rank=0, world_size=2, cache=tmp_path / "file" / "spectra", barrier=lambda: None)
    # one that holds every spectrum already is read, writable or not (a read-only copy of a finished job's)
    full = tmp_path / "full"
    hearshape.spectra(good, "LinearFEM", k=3, cache=full, progress=False)
    from hearshape.cache import SpectrumCache

    monkeypatch.setattr(SpectrumCache, "writable", lambda self: False)
    got = hearshape.spectra(good, "LinearFEM", k=3, rank=0, world_size=2, cache=full, barrier=lambda: None)
    assert len(got) == 3 and all(s.cached for s in got)
    with pytest.raises(InvalidOptionError, match="cannot be written"):  # and one that lacks some is refused
        hearshape.spectra([*good, icosphere(1)], "LinearFEM", k=3, rank=0, world_size=2, cache=full, barrier=lambda: None)


def test_spectra_across_processes_refuses_what_cannot_work():
    shapes = [icosphere(1)]
    with pytest.raises(InvalidOptionError, match="need barrier"):
        hearshape.spectra(shapes, "LinearFEM", k=3, rank=0, world_size=2)
    with pytest.raises(InvalidOptionError, match="meet in the cache"):
        hearshape.spectra(shapes, "LinearFEM", k=3, rank=0, world_size=2, cache=False, barrier=lambda: None)
    with pytest.raises(InvalidOptionError, match="rank should be an integer from 0 to world_size - 1 = 1, got 2"):
        hearshape.spectra(shapes, "LinearFEM", k=3, rank=2, world_size=2, barrier=lambda: None)
    with pytest.raises(InvalidOptionError, match="world_size should be a positive integer, got 0"):
        hearshape.spectra(shapes, "LinearFEM", k=3, world_size=0)
    with pytest.raises(InvalidOptionError, match="threads should be a positive integer or None, got 0"):
        hearshape.spectra(shapes, "LinearFEM", k=3, threads=0)


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def test_rank_threads_share_the_machines_cores(monkeypatch):
    from hearshape.spectrum import rank_threads

    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    assert rank_threads(2, local=1) == _cores()
    assert rank_threads(2) == max(1, _cores() // 2)  # no word of the ranks on this machine: all of them, at most
    assert rank_threads(10 ** 6) == 1
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "1")  # torchrun: one rank on this machine, however many in all
    assert rank_threads(64) == _cores()
    for unreadable in ("abc", "0", "-3"):  # the safe side: every rank on this machine
        monkeypatch.setenv("LOCAL_WORLD_SIZE", unreadable)
        assert rank_threads(10 ** 6) == 1


def test_spectra_compute_with_the_threads_asked_and_ranks_share_the_cores(tmp_path, monkeypatch):
    """What each spectrum is computed under: the limit asked for (threadpoolctl's, seen from inside
    the computation on every BLAS library that can thread), and for one rank of two the machine's
    cores shared; the process's own setting comes back after the call."""
    import threadpoolctl
    from threadpoolctl import threadpool_info

    sp = importlib.import_module("hearshape.spectrum")  # the module, which the function hearshape.spectrum hides
    sp._load_factorizations()  # every BLAS the computation will use is loaded before the baseline is read

    def blas_threads():  # per library; a build without threads (cvxopt's own OpenBLAS) always says 1
        return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info()
                if lib["user_api"] == "blas" and lib.get("threading_layer") != "disabled"}

    limits, seen = [], []
    real = threadpoolctl.threadpool_limits
    monkeypatch.setattr(threadpoolctl, "threadpool_limits", lambda n: (limits.append(n), real(n))[1])
    compute = sp._compute
    monkeypatch.setattr(sp, "_compute", lambda item, config: (seen.append(blas_threads()), compute(item, config))[1])
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    before = blas_threads()
    shapes = [icosphere(1), icosphere(2)]
    hearshape.spectra(shapes, "LinearFEM", k=3, cache=False, progress=False, threads=1)
    assert limits == [1]
    assert seen == [{lib: 1 for lib in before}] * 2
    assert blas_threads() == before
    limits.clear(), seen.clear()
    hearshape.spectra(shapes, "LinearFEM", k=3, cache=tmp_path, progress=False, rank=0, world_size=2, barrier=lambda: None)
    share = max(1, _cores() // 2)
    assert limits == [share]
    # rank 0's share, then the shape the other rank did not put in the cache (this barrier waits for no one)
    assert seen == [{lib: share for lib in before}] * 2
    assert blas_threads() == before
    limits.clear()
    hearshape.spectra(shapes, "LinearFEM", k=3, cache=False, progress=False)
    assert limits == []  # one process alone keeps the libraries' own setting
