"""The main job, ``hearshape demo``: data, spectra, two models, evaluation, recoveries and figures.

Everything lands in one folder (``runs/demo`` by default):
``model.ckpt`` (the dense model, usable by ``hearshape recover --model``), ``pointcloud.ckpt``,
``report.md`` (with the surface fit's rows on the first 8 held-out shapes), ``metrics.json``, ``test/*.ply`` (held-out ground truths, template connectivity),
``recovered/*.ply``, ``recovered.png``, ``superres.png`` and ``error_vs_resolution.png``. A second run reuses the
cached spectra.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path


from hearshape.errors import ShapeIOError

__all__ = ["demo_data", "run_demo", "train", "train_demo_models"]

# hearshape's recipe without the noise on the copies' spectra: this family's copies lie 0.6% from the exact
# spectra (the face's 4%), and at 2000 steps noise of 5% left the model 2x worse on every copy and at
# full resolution, seen and unseen remeshers alike (docs/benchmarks.md, "What make demo gives")
DEMO_NOISE = 0.0  # spectrum_noise of the demo's data (the data module's default is 0.05)
DEMO_FITS = 8  # held-out shapes whose answers the report also fits to their inputs' surfaces (superres --fit surface)


def train(data, *, encoder: str = "MLPEncoder", max_steps: int = 2000, lr: float = 1e-3, out: Path, name: str,
          spectrum_transform: str = "raw", progress: bool = True, seed: int | None = None, **model_options):
    """Fit a SpectralAutoencoder on ``data`` with Lightning; returns the trained model (eval mode).
    ``seed`` seeds the network's start and batch order (None: the data's seed); ``model_options`` go to
    the model (``w_cycle=...``, ...)."""
    import lightning as L
    from lightning.pytorch.loggers import CSVLogger

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.progress import progress_bar
    from hearshape.registry import default_registry

    from hearshape.training import quiet_lightning

    quiet_lightning()
    enc = default_registry().get("encoder", encoder)
    L.seed_everything(data.seed if seed is None else seed, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=data.k, encoder=enc, lr=lr, spectrum_transform=spectrum_transform,
                                **model_options)
    trainer = L.Trainer(
        max_steps=max_steps,
        logger=CSVLogger(out / "logs", name=name),
        enable_checkpointing=False,
        enable_progress_bar=progress,
        callbacks=[progress_bar()] if progress else None,  # steps against max_steps, not "Epoch 9/-2"
        enable_model_summary=False,
        check_val_every_n_epoch=10,
        log_every_n_steps=10,  # within an epoch of the demo's (35 batches): Lightning warns at its 50
        accelerator="cpu",
        devices=1,
    )
    trainer.fit(model, datamodule=data)
    trainer.save_checkpoint(out / f"{name}.ckpt", weights_only=False)  # the whole checkpoint, as Lightning's default, said outright
    return model.eval()


def demo_data(n_train: int = 600, n_test: int = 48, **options):
    """The demo's data module (SyntheticShapes, batch 16, no noise on its copies' spectra), set up;
    ``options`` go to the data module (``point_sampling=...``) over the demo's own."""
    from hearshape.registry import default_registry

    data = default_registry().create("dataset", "SyntheticShapes", n_train=n_train, n_test=n_test,
                                     **{"batch_size": 16, "spectrum_noise": DEMO_NOISE, **options})
    data.setup("fit")
    return data


def train_demo_models(data, *, steps: int = 2000, out: Path, progress: bool = True):
    """The demo's two models trained on ``data`` for ``steps`` steps each: the dense model
    (``model.ckpt`` in ``out``) and the point-cloud one (``pointcloud.ckpt``)."""
    dense = train(data, max_steps=steps, out=out, name="model", progress=progress)
    # rho of the point model learns standardized spectra, and its learning rate decays (cosine, to 1% of 1e-3):
    # at a constant rate its spectrum error ended anywhere from 0.22 to 0.71 over four seeds (the nearest
    # neighbour's is 0.68), with the decay from 0.18 to 0.25 (docs/learning.md, "The learning-rate schedule").
    # The dense model keeps the constant rate: the decay made it 3% to 4% worse at two seeds of three, 3% better at the third.
    points = train(data, encoder="PointNetEncoder", max_steps=steps, out=out, name="pointcloud", progress=progress,
                   spectrum_transform="standardize", lr_schedule="cosine")
    return dense, points


def run_demo(out: str | Path = "runs/demo", *, n_train: int = 600, n_test: int = 48, steps: int = 2000,
             overwrite: bool = False, progress: bool = True) -> dict:
    """Run the whole job; returns the metrics (also in ``out/metrics.json``)."""
    from hearshape.evaluate import evaluate, write_report
    from hearshape.io import save
    from hearshape.shapes import Mesh
    from hearshape.task import check_positive
    from hearshape.tasks import SuperResolution

    steps = check_positive("steps", steps)  # 0 would train nothing, -1 would train without end
    n_train, n_test = check_positive("n_train", n_train, 2), check_positive("n_test", n_test)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ShapeIOError(f"{out} is a file; --out names the results folder")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise ShapeIOError(f"{out} exists and is not empty; pass --overwrite true to replace its results")
    out.mkdir(parents=True, exist_ok=True)
    seconds = {}

    def stage(text: str) -> None:  # one line a stage on stderr, so a log of the run (no terminal, no bars) says where it is
        if progress:
            print(f"hearshape demo: {text}", file=sys.stderr, flush=True)

    t = time.perf_counter()
    stage(f"1/3 the data and its spectra ({n_train} training and {n_test} held-out shapes, their remeshed copies; cached after the first run)")
    data = demo_data(n_train, n_test)
    seconds["spectra"] = time.perf_counter() - t
    t = time.perf_counter()
    stage(f"2/3 training the dense model and the point-cloud model ({steps} steps each; spectra took {seconds['spectra']:.0f} s)")
    dense, points = train_demo_models(data, steps=steps, out=out, progress=progress)
    seconds["train"] = time.perf_counter() - t
    stage(f"3/3 evaluating on the held-out subject: every remesher, the baselines, {DEMO_FITS} surface fits, figures "
          f"(training took {seconds['train']:.0f} s)")
    metrics = evaluate(dense, data, point_model=points, fit_surface=DEMO_FITS)
    metrics["seconds"] = seconds
    c = data.collection
    (out / "test").mkdir(exist_ok=True)
    (out / "recovered").mkdir(exist_ok=True)
    shown = min(4, len(c.test))
    recovered = dense.recover(data.evals["test"][:shown])
    for i in range(shown):
        save(out / "test" / f"{i:03d}.ply", Mesh(c.test[i], c.faces), overwrite=True)
        save(out / "recovered" / f"{i:03d}.ply", Mesh(recovered[i], c.faces), overwrite=True)
    try:
        from hearshape.figures import recovered_beside_truth, superres_figure

        recovered_beside_truth(recovered, c.test[:shown], c.faces, out / "recovered.png")
        # super-resolution of one held-out shape: its remeshes above, the template-resolution answers below
        res = [r for r in ("1000", "500", "200") if r in c.test_remeshed]
        lows = [c.test_remeshed[r][0] for r in res]
        superres_figure(lows, [SuperResolution()(dense, m).shape for m in lows], c.test[0], out / "superres.png")
    except ImportError:
        pass
    write_report(metrics, out, title="hearshape demo: the synthetic family's held-out subject")
    return metrics
