"""The supplementary's ablations as one command: the CoMA-like face model at k = 15, 30 and 60 cubic FEM
eigenvalues and at k = 30 linear FEM ones, equal epochs; writes its section of docs/benchmarks.md.

    python benchmarks/ablations.py [--minutes 24] [--epochs N] [--n-train 600] [--n-test 40]

The family and network of ``benchmarks/coma_like.py`` with the paper's recipe (pi reads each shape's
own spectrum), Adam at 1e-4, batch 16. ``--minutes`` is the budget of the whole run's training:
the first setting (cubic, k = 30) trains for a quarter of it, and every other setting for the same
number of epochs (``--epochs`` fixes the count instead). The Table-1 shape error (x 1e-5 m^2) at
full resolution and from hearshape's 1000-, 500- and 200-vertex remeshes, beside the supplementary's
figures at full resolution, and a recovered-beside-truth figure of each setting
(docs/images/ablation_*.png). Spectra are computed once per setting and cached (k = 60 cubic FEM
of the 640 faces takes about ten minutes here).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from coma_like import face_family  # noqa: E402
from spectra import DATA, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- ablations:begin -->", "<!-- ablations:end -->"
SETTINGS = (("CubicFEM", 30), ("CubicFEM", 15), ("CubicFEM", 60), ("LinearFEM", 30))  # the first sets the epochs
SUPPLEMENTARY = {("CubicFEM", 15): 3.74, ("CubicFEM", 30): 1.61, ("CubicFEM", 60): 1.60}  # full resolution, x 1e-5


def train(discretization: str, k: int, args, epochs: int | None, out: Path) -> dict:
    import lightning as L

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.data import PAPER_RECIPE
    from hearshape.evaluate import evaluate
    from hearshape.figures import recovered_beside_truth

    t = time.perf_counter()
    data = face_family(args.n_train, args.n_test, discretization=discretization, k=k, test_remeshers=[], **PAPER_RECIPE)
    spectra_s = time.perf_counter() - t
    L.seed_everything(0, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=k, latent_dim=30, lr=1e-4)
    limits = {"max_epochs": epochs} if epochs else {"max_time": {"minutes": args.minutes / len(SETTINGS)}, "max_epochs": -1}
    trainer = L.Trainer(**limits, logger=False, enable_checkpointing=False, enable_model_summary=False,
                        check_val_every_n_epoch=50, accelerator="cpu", devices=1)
    t = time.perf_counter()
    trainer.fit(model, datamodule=data)
    train_s = time.perf_counter() - t
    model.eval()
    m = evaluate(model, data)
    c = data.collection
    name = f"ablation_{'cubic' if discretization == 'CubicFEM' else 'linear'}_k{k}"
    recovered_beside_truth(model.recover(data.evals["test"][:4]), c.test[:4], c.faces, out / f"{name}.png")
    return {"discretization": discretization, "k": k, "epochs": int(trainer.current_epoch), "steps": int(trainer.global_step),
            "spectra_s": spectra_s, "train_s": train_s, "shape_error": m["shape_error"], "figure": f"{name}.png"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=24.0, help="training budget of the whole run")
    ap.add_argument("--epochs", type=int, default=None, help="train every setting this many epochs (default: from --minutes)")
    ap.add_argument("--n-train", type=int, default=600)
    ap.add_argument("--n-test", type=int, default=40)
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    args = ap.parse_args(argv)
    if not (DATA / "coma" / "pose.mat").exists():
        print(f"skipped: {DATA / 'coma' / 'pose.mat'} is not here", file=sys.stderr)
        return 0
    if args.quick:
        args.n_train, args.n_test, args.epochs = 40, 6, 2
    out = ROOT / "docs" / "images" if not args.quick else Path("/tmp")
    rows, epochs = [], args.epochs
    for disc, k in SETTINGS:
        print(f"{disc} k = {k} ...", file=sys.stderr, flush=True)
        rows.append(train(disc, k, args, epochs, out))
        epochs = epochs or rows[0]["epochs"]
        print(json.dumps(rows[-1]), flush=True)
    if args.quick:  # a check of the script: the real run's results stay as they are
        return 0
    results = ROOT / "benchmarks" / "results" / "ablations.json"
    results.parent.mkdir(parents=True, exist_ok=True)
    results.write_text(json.dumps(rows, indent=1))
    e5 = lambda x: f"{1e5 * x:.2f}"  # noqa: E731
    lines = [BEGIN, f"`python benchmarks/ablations.py --minutes {args.minutes:g}{f' --epochs {args.epochs}' if args.epochs else ''} "
             f"--n-train {args.n_train} --n-test {args.n_test}` on {machine()}. The CoMA-like face "
             f"({args.n_train} training shapes, {args.n_test} held out), the paper's network and recipe, {rows[0]['epochs']} epochs "
             "each; shape error x 1e-5 m^2 from the full-resolution spectra and from hearshape's remeshes.", "",
             "| spectra | full | 1000 | 500 | 200 | 200 / full | supplementary, full (CoMA) | spectra, min | training, min | figure |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        se = r["shape_error"]["model"]
        sup = SUPPLEMENTARY.get((r["discretization"], r["k"]))
        lines.append(f"| {'cubic' if r['discretization'] == 'CubicFEM' else 'linear'} FEM, k = {r['k']} | {e5(se['full'])} | "
                     f"{e5(se['1000'])} | {e5(se['500'])} | {e5(se['200'])} | {se['200'] / se['full']:.2f} | "
                     f"{'' if sup is None else f'{sup:.2f}'} | {r['spectra_s'] / 60:.1f} | {r['train_s'] / 60:.1f} | "
                     f"[{r['figure']}](images/{r['figure']}) |")
    nn = rows[0]["shape_error"]["nearest_neighbour"]
    lines += ["", f"The nearest neighbour (cubic, k = 30): {e5(nn['full'])} at full resolution, {e5(nn['200'])} at 200 vertices.",
              "", f"![recovered beside truth, cubic FEM, k = 30](images/{rows[0]['figure']})", END]
    section = "\n".join(lines)
    print(section)
    write_section(section, BEGIN, END, heading="The supplementary's ablations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
