"""Training recipes against unseen remeshers on the CoMA-like face: the table "What was tried for
unseen remeshers" of docs/benchmarks.md (printed, not written there).

    python benchmarks/recipes.py [--steps 6000] [--recipes earlier jitter noise one-kind hearshape hearshape-min120 resolution hearshape-cosine hearshape-exact three-kinds quadric-isotropic oracle-quadric] [--threads 1] [--seed 0]

Each recipe trains the paper's network (Adam 1e-4, batch 16) for ``--steps`` on 600 training shapes of
the CoMA-like family and reports its full-resolution error and, over it, the errors from hearshape's
own 500- and 200-vertex remeshes (seen) and from open3d's quadric decimation and vertex clustering
(unseen). Run two at a time with ``--threads 1`` to use both cores of a 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from coma_like import face_family  # noqa: E402
from spectra import DATA, ROOT  # noqa: E402

from hearshape.data import PAPER_RECIPE  # noqa: E402

ONE_KIND = {"train_remeshers": ["hearshape"]}  # the copies' connectivities all by quadric collapse (before 2026-12-20)
JITTERED = {"n_train_remeshes": 24, "remesh_jitter": 0.3, **ONE_KIND}
RECIPES = {  # data module options, model options
    "paper": (PAPER_RECIPE, {}),
    "earlier": ({"n_train_remeshes": 6, "remesh_jitter": 0.0, "spectrum_noise": 0.0, **ONE_KIND}, {}),
    "jitter": ({**JITTERED, "spectrum_noise": 0.0}, {}),
    "noise": ({"n_train_remeshes": 6, "remesh_jitter": 0.0, "spectrum_noise": 0.05, **ONE_KIND}, {}),
    "one-kind": ({**JITTERED, "spectrum_noise": 0.05}, {}),  # hearshape's recipe until 2026-12-20
    "hearshape": ({}, {}),  # the data module's defaults: 24 jittered copies of two kinds (quadric, isotropic), noise 0.05
    "resolution": ({**JITTERED, "spectrum_noise": 0.05, "remesh_max": 3930}, {"resolution_input": True}),
    # the copies' vertex counts reach below the coarsest test resolution (120 to 1000, not 200 to 1000)
    "hearshape-min120": ({"remesh_min": 120}, {}),
    "hearshape-cosine": ({}, {"lr_schedule": "cosine"}),  # the learning rate decays from 1e-4 to 1e-6 over --steps
    "hearshape-exact": ({}, {"exact_pi": True}),  # and a second pi on the exact spectra only, gated (docs/learning.md)
    # copies of each shape decimated by its own quadrics (hearshape.remesh.quadric), beside the template's connectivities
    "three-kinds": ({"train_remeshers": ["hearshape", "hearshape-isotropic", "hearshape-quadric"]}, {}),
    "quadric-isotropic": ({"train_remeshers": ["hearshape-quadric", "hearshape-isotropic"]}, {}),
    # an oracle, not a recipe: the training copies come from the unseen open3d quadric decimation
    # itself (each training shape on its own, 24 vertex counts from 200 to 1000), so its test column bounds what
    # any recipe could reach from those copies in this budget (face_family(oracle="open3d-quadric"))
    "oracle-quadric": ({"oracle": "open3d-quadric"}, {}),
}


def run(name: str, steps: int, out: Path, seed: int = 0) -> dict:
    import lightning as L

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.evaluate import evaluate

    data_options, model_options = RECIPES[name]
    data = face_family(600, 40, **data_options)
    L.seed_everything(seed, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=30, latent_dim=30, lr=1e-4, **model_options)
    trainer = L.Trainer(max_steps=steps, max_epochs=-1, logger=False, enable_checkpointing=False, enable_model_summary=False,
                        check_val_every_n_epoch=10**6, accelerator="cpu", devices=1)
    t = time.perf_counter()
    trainer.fit(model, datamodule=data)
    trainer.save_checkpoint(out / f"{name}{'' if seed == 0 else f'-seed{seed}'}.ckpt")
    m = evaluate(model.eval(), data)
    m["train_seconds"] = time.perf_counter() - t
    return m


def row(name: str, m: dict) -> str:
    full = m["shape_error"]["model"]["full"]
    cells = [f"{m['shape_error']['model']['500'] / full:.2f} / {m['shape_error']['model']['200'] / full:.2f}"]
    for u in m.get("unseen", {}).values():
        cells.append(f"{u['model']['500'] / full:.2f} / {u['model']['200'] / full:.2f}")
    return f"| {name} | {full * 1e5:.2f} | " + " | ".join(cells) + " |"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--recipes", nargs="+", choices=sorted(RECIPES), default=["earlier", "jitter", "noise", "one-kind", "hearshape", "resolution"])
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--seed", type=int, default=0, help="the network's initialization and batch order (the family stays the same)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "recipes"))
    args = ap.parse_args(argv)
    if not (DATA / "coma" / "pose.mat").exists():
        print(f"skipped: {DATA / 'coma' / 'pose.mat'} is not here", file=sys.stderr)
        return 0
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("| recipe | full, x 1e-5 | seen 500 / 200 | open3d quadric | open3d clustering |\n|---|---|---|---|---|")
    for name in args.recipes:
        m = run(name, args.steps, out, args.seed)
        (out / f"{name}{'' if args.seed == 0 else f'-seed{args.seed}'}.json").write_text(json.dumps(m, indent=1))
        print(row(name, m), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
