import os
from pathlib import Path

import lightning.pytorch  # noqa: F401  first here: its log handler binds to the real stderr, not to one test's capsys
import numpy as np
import pytest

from hearshape.shapes import Mesh
from hearshape.testing import icosphere

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("HEARSHAPE_TEST_DATA", ROOT.parent / "shared" / "data"))


def data_file(relative: str) -> Path:
    """A file of ../shared/data, or a skip that says why."""
    path = DATA / relative
    if not path.exists():
        pytest.skip(f"real test meshes not found: {path} (set HEARSHAPE_TEST_DATA to the data folder)")
    return path


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    """Every test gets its own spectrum cache, so no test reads another's entries."""
    monkeypatch.setenv("HEARSHAPE_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture(scope="session")
def sphere2562() -> Mesh:
    return icosphere(4)


@pytest.fixture(scope="session")
def sphere162() -> Mesh:
    return icosphere(2)


def sphere_eigenvalues(k: int) -> np.ndarray:
    """l(l+1) with multiplicity 2l+1, l >= 1: the unit sphere's first k non-zero eigenvalues."""
    return np.concatenate([[l * (l + 1)] * (2 * l + 1) for l in range(1, 20)])[:k].astype(float)


def grid_square(n: int, jitter: float = 0.0, seed: int = 0) -> Mesh:
    """The unit square [0, 1]^2 as an n x n grid of right triangles (open, Neumann boundary)."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    verts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    if jitter:
        rng = np.random.default_rng(seed)
        inner = (verts[:, 0] > 0) & (verts[:, 0] < 1) & (verts[:, 1] > 0) & (verts[:, 1] < 1)
        verts[inner, :2] += jitter / n * rng.uniform(-1, 1, (inner.sum(), 2))
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return Mesh(verts, faces)


def square_eigenvalues(k: int) -> np.ndarray:
    """pi^2 (m^2 + n^2), (m, n) != (0, 0): the Neumann unit square."""
    vals = sorted(np.pi**2 * (m * m + n * n) for m in range(12) for n in range(12) if m or n)
    return np.array(vals[:k])


def _train_tiny(out: Path, encoder: str = "MLPEncoder", steps: int = 400):
    import lightning as L

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.plugins.datasets.synthetic import SyntheticShapes
    from hearshape.registry import default_registry

    data = SyntheticShapes(n_train=160, n_test=12, discretization="LinearFEM", k=12, batch_size=16,
                           cache=str(out / "cache"), spectra_workers=1)
    L.seed_everything(0, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=data.k, lr=1e-3, encoder=default_registry().get("encoder", encoder))
    trainer = L.Trainer(max_steps=steps, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu", devices=1, check_val_every_n_epoch=50)
    trainer.fit(model, datamodule=data)
    ckpt = out / f"tiny-{encoder}.ckpt"
    trainer.save_checkpoint(ckpt)
    return data, model.eval(), ckpt


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """A small dense model trained on the synthetic family (LinearFEM, k = 12): data, model, checkpoint."""
    return _train_tiny(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="session")
def tiny_points(tmp_path_factory):
    """The same with a PointNet encoder."""
    return _train_tiny(tmp_path_factory.mktemp("tiny-points"), encoder="PointNetEncoder", steps=300)


def pytest_sessionfinish(session, exitstatus):
    session.config._hearshape_exitstatus = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the test process with pytest's own exit status, without the interpreter's teardown.

    Once, on the CI machine, the suite passed (345 of 345) and the process then aborted in the
    interpreter's teardown ('corrupted size vs. prev_size'), so make reported a failure. The teardown
    frees what a dozen native libraries loaded into this one process (torch and its OpenMP, open3d
    and its TBB, scikit-learn's and fast-simplification's own OpenMP, CHOLMOD, nanobind); it did not
    happen again in six full runs here (one under glibc's malloc checks, one with eight OpenMP
    threads a pool). Every test has asserted and pytest has reported by now: what this skips can
    change no result, only crash after them. It is a safety net, not a fix: such a crash can mean
    that memory was corrupted earlier, and this hides it. ``HEARSHAPE_TEST_TEARDOWN=1`` keeps the
    normal exit, to look for it.
    """
    if os.environ.get("HEARSHAPE_TEST_TEARDOWN") == "1" or not hasattr(config, "_hearshape_exitstatus"):
        return
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(config._hearshape_exitstatus)
