"""2D contours end to end: the paper's network trained on closed planar curves, recovery and super-resolution
against the nearest neighbour; writes its section of docs/benchmarks.md and its figures.

    python benchmarks/contours.py [--steps 3000] [--n-train 600] [--n-test 48] [--families circle heart]

Families (``SyntheticContours``, 100 points per curve): ``circle``, the ellipse-and-bumps family of
the unit circle, and ``heart``, the same deformations of the boundary loop of
../shared/data/spectral_tutorial/heart.ply (skipped when it is not here). Each family trains the
paper's autoencoder with pi and rho (MLP, latent 30, lr 1e-3, batch 16) for ``--steps`` steps on 30
``PlanarDomain`` eigenvalues (the region the curve encloses) and, for the circle family, on 30
``ContourLaplacian`` eigenvalues (the curve's own, which know only its length). Table-1 shape error
(mean squared point distance, no alignment) on the held-out region, from each full curve's spectrum
and from the curves resampled by arc length to 50 and 25 points (super-resolution), against the
nearest neighbour in eigenvalues. Figures: docs/images/contours_<family>.png (recovered over truth)
and contours_superres.png.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import DATA, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- contours:begin -->", "<!-- contours:end -->"
TEMPLATES = {"circle": None, "heart": DATA / "spectral_tutorial" / "heart.ply"}


def run(family: str, discretization: str, args, recipe: str = "hearshape") -> dict:
    import lightning as L
    import torch

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.data import PAPER_RECIPE
    from hearshape.evaluate import evaluate
    from hearshape.plugins.datasets.contours import SyntheticContours

    from hearshape.plugins.discretizations.contour import ContourLaplacian

    template = TEMPLATES[family]
    if discretization == "ContourLaplacian":  # cubic elements: 3N degrees of freedom, enough for k = 30 at 25 points
        discretization = ContourLaplacian(order=3)
    t = time.perf_counter()
    # the paper's recipe: pi reads each curve's own spectrum only (configs/contours.yaml); hearshape's
    # also a copy resampled to a random count, half of the time (the defaults, configs/contours-hearshape.yaml)
    options = {**PAPER_RECIPE, "n_train_resamples": False} if recipe == "paper" else {}
    data = SyntheticContours(template=None if template is None else str(template), n_train=args.n_train, n_test=args.n_test,
                             discretization=discretization, k=30, spectra_workers=2, **options)
    data.setup("fit")
    spectra_s = time.perf_counter() - t
    L.seed_everything(0, verbose=False)
    torch.set_num_threads(1)
    model = SpectralAutoencoder(data.n_vertices, k=30, lr=1e-3)
    trainer = L.Trainer(max_steps=args.steps, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu", devices=1, check_val_every_n_epoch=100)
    t = time.perf_counter()
    trainer.fit(model, datamodule=data)
    train_s = time.perf_counter() - t
    model.eval()
    m = evaluate(model, data)
    return {"family": family, "discretization": data.discretization.name, "recipe": recipe, "shape_error": m["shape_error"], "spectra_s": spectra_s,
            "train_s": train_s, "model": model, "data": data}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--n-train", type=int, default=600)
    ap.add_argument("--n-test", type=int, default=48)
    ap.add_argument("--families", nargs="+", choices=sorted(TEMPLATES), default=["circle", "heart"])
    ap.add_argument("--recipes", nargs="+", choices=["paper", "hearshape"], default=["paper", "hearshape"],
                    help="the training recipes (PlanarDomain rows; ContourLaplacian trains hearshape's only)")
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.n_train, args.n_test = 30, 40, 6
    from hearshape.figures import contours_beside_truth
    from hearshape.tasks import SuperResolution

    images = ROOT / "docs" / "images" if not args.quick else Path("/tmp")
    runs = []
    for family in args.families:
        if TEMPLATES[family] is not None and not TEMPLATES[family].exists():
            print(f"skipped {family}: {TEMPLATES[family]} is not here", file=sys.stderr)
            continue
        plan = [("PlanarDomain", recipe) for recipe in args.recipes] + ([("ContourLaplacian", "hearshape")] if family == "circle" else [])
        for disc, recipe in plan:
            print(f"{family}, {disc}, {recipe}'s recipe ...", file=sys.stderr, flush=True)
            r = run(family, disc, args, recipe)
            print(json.dumps({k: v for k, v in r.items() if k not in ("model", "data")}), flush=True)
            runs.append(r)
            if disc == "PlanarDomain" and recipe == args.recipes[-1]:
                c, model = r["data"].collection, r["model"]
                contours_beside_truth(model.recover(r["data"].evals["test"][:4]), c.test[:4], images / f"contours_{family}.png")
                if family == "circle":
                    lows = [c.test_remeshed[res][0] for res in c.test_remeshed]
                    highs = [SuperResolution()(model, low).shape.points for low in lows]
                    contours_beside_truth(np.stack(highs), np.stack([c.test[0][:, :2]] * len(lows)), images / "contours_superres.png",
                                          titles=[f"from {low.n_points} points" for low in lows])
    if args.quick or not runs:
        return 0
    e = lambda x: f"{x:.4f}"  # noqa: E731
    res = list(runs[0]["shape_error"]["model"])
    lines = [BEGIN, f"`python benchmarks/contours.py --steps {args.steps} --n-train {args.n_train} --n-test {args.n_test}` on {machine()}. "
             f"`SyntheticContours` ({args.n_train} training curves, {args.n_test} in a held-out region, 100 points each), "
             "the paper's network, 30 eigenvalues; shape error (mean squared point distance) from the full curve and from "
             "copies resampled by arc length to fewer points. Recipes: the paper's (`configs/contours.yaml`: pi reads each "
             "curve's own spectrum only) and hearshape's (`configs/contours-hearshape.yaml`: also, half of the time, the "
             "spectrum of the curve resampled to a random count).", "",
             "| family | spectra | recipe | method | " + " | ".join("full" if r == "full" else f"{r} points" for r in res) + " | spectra, s | training, s |",
             "|---|---|---|---|" + "---|" * (len(res) + 2)]
    for r in runs:
        se = r["shape_error"]
        for who, label in (("model", "hearshape"), ("nearest_neighbour", "nearest neighbour")):
            lines.append(f"| {r['family']} | {r['discretization']} | {r['recipe']}'s | {label} | " + " | ".join(e(se[who][x]) for x in res) +
                         (f" | {r['spectra_s']:.0f} | {r['train_s']:.0f} |" if who == "model" else " | | |"))
        lines.append(f"| {r['family']} | {r['discretization']} | {r['recipe']}'s | hearshape / nearest neighbour | " +
                     " | ".join(f"{se['model'][x] / se['nearest_neighbour'][x]:.2f}" for x in res) + " | | |")
    lines += ["", "![held-out curves of the circle family, recovered from their PlanarDomain spectra (red) over the truth (grey)]"
              "(images/contours_circle.png)", "", "![one held-out curve recovered from copies of 50 and 25 points]"
              "(images/contours_superres.png)"]
    if (images / "contours_heart.png").exists() and any(r["family"] == "heart" for r in runs):
        lines += ["", "![the heart family](images/contours_heart.png)"]
    lines.append(END)
    section = "\n".join(lines)
    print(section)
    write_section(section, BEGIN, END, heading="2D contours")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
