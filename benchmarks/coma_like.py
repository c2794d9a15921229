"""The paper's CoMA setup on a CoMA-like family; writes its section of docs/benchmarks.md.

    python benchmarks/coma_like.py [--minutes 25] [--n-train 1853] [--n-test 100] [--quick]

The synthetic generator deforms the real CoMA face (../shared/data/coma/pose.mat, 3931 vertices,
the paper's eyeless FLAME topology) in metres; 1853 training shapes and a held-out subject of 100,
30 cubic FEM eigenvalues each, test copies remeshed to about 1000, 500 and 200 vertices. The model
is the paper's exactly: the 3931-vertex MLP autoencoder, pi and rho, Adam at 1e-4, batch 16, the
reference's loss weights, trained for ``--minutes`` of wall time on this CPU. Reported beside the
paper's Table 1 (x 1e-5 m^2).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import DATA, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- coma:begin -->", "<!-- coma:end -->"
PAPER = {"model": {"full": 1.61, "1000": 1.62, "500": 1.71, "200": 2.13},
         "nearest_neighbour": {"full": 4.47, "1000": 4.63, "500": 4.01, "200": 2.65}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=25.0, help="training wall time")
    ap.add_argument("--n-train", type=int, default=1853)
    ap.add_argument("--n-test", type=int, default=100)
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "coma_like"))
    args = ap.parse_args(argv)
    template = DATA / "coma" / "pose.mat"
    if not template.exists():
        print(f"skipped: {template} is not here", file=sys.stderr)
        return 0
    if args.quick:
        args.n_train, args.n_test, args.minutes = 60, 8, 0.3

    import lightning as L
    from lightning.pytorch.loggers import CSVLogger

    from hearshape.evaluate import evaluate, write_report
    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seconds = {}
    t = time.perf_counter()
    data = SyntheticShapes(template=str(template), units="template", n_train=args.n_train, n_test=args.n_test,
                           discretization="CubicFEM", k=30, batch_size=16, spectra_workers=2)
    data.setup("fit")
    seconds["spectra"] = time.perf_counter() - t
    L.seed_everything(0, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=30, latent_dim=30, lr=1e-4)
    trainer = L.Trainer(
        max_time={"minutes": args.minutes}, max_epochs=-1, logger=CSVLogger(out / "logs", name="coma_like"),
        enable_checkpointing=False, enable_model_summary=False, check_val_every_n_epoch=25, accelerator="cpu", devices=1,
    )
    t = time.perf_counter()
    trainer.fit(model, datamodule=data)
    seconds["train"] = time.perf_counter() - t
    model.eval()
    metrics = evaluate(model, data)
    metrics["seconds"] = seconds
    metrics["epochs"] = int(trainer.current_epoch)
    metrics["steps"] = int(trainer.global_step)
    metrics["remeshed_vertices"] = {r: len(m[0].verts) for r, m in data.collection.test_remeshed.items()}
    trainer.save_checkpoint(out / "model.ckpt")
    write_report(metrics, out, title="CoMA-like family: the paper's model on the CoMA face topology")
    print(json.dumps(metrics, indent=1))
    if not args.quick:
        write_doc(metrics, args)
    return 0


def write_doc(m: dict, args) -> None:
    se = m["shape_error"]
    cols = ["full", "1000", "500", "200"]
    e5 = lambda x: f"{x * 1e5:.2f}"  # noqa: E731
    lines = [
        BEGIN,
        f"`python benchmarks/coma_like.py --minutes {args.minutes:g}` on {machine()}.",
        "",
        f"{args.n_train} training shapes and a held-out subject of {m['n_test']}, deformed from the real CoMA face",
        "(3931 vertices) in metres; cubic FEM, k = 30; remeshed test copies of "
        + ", ".join(f"{v}" for v in m["remeshed_vertices"].values()) + " vertices.",
        f"Spectra {m['seconds']['spectra'] / 60:.1f} min; training {m['seconds']['train'] / 60:.1f} min "
        f"({m['steps']} steps, {m['epochs']} epochs; the paper trains about 2000 epochs).",
        "",
        "| shape error, x 1e-5 m^2 | full | 1000 | 500 | 200 | 200 / full |",
        "|---|---|---|---|---|---|",
        "| hearshape, CoMA-like | " + " | ".join(e5(se["model"][c]) for c in cols) + f" | {se['model']['200'] / se['model']['full']:.2f} |",
        "| nearest neighbour, CoMA-like | " + " | ".join(e5(se["nearest_neighbour"][c]) for c in cols)
        + f" | {se['nearest_neighbour']['200'] / se['nearest_neighbour']['full']:.2f} |",
        "| hearshape / nearest neighbour | " + " | ".join(f"{se['model'][c] / se['nearest_neighbour'][c]:.2f}" for c in cols) + " | |",
        "| paper, CoMA, k = 30 | " + " | ".join(f"{PAPER['model'][c]:.2f}" for c in cols) + f" | {2.13 / 1.61:.2f} |",
        "| paper, nearest neighbour | " + " | ".join(f"{PAPER['nearest_neighbour'][c]:.2f}" for c in cols) + f" | {2.65 / 4.47:.2f} |",
        "| paper, ours / nearest neighbour | " + " | ".join(f"{PAPER['model'][c] / PAPER['nearest_neighbour'][c]:.2f}" for c in cols) + " | |",
        END,
    ]
    write_section("\n".join(lines), BEGIN, END, heading="The paper's model on a CoMA-like family")


if __name__ == "__main__":
    raise SystemExit(main())
