"""The shape fit of a scan, with and without the code prior, on the demo's own point-cloud model;
prints a table (the figures docs/data.md quotes).

    python benchmarks/scan_fits.py [--demo runs/demo] [--views 1 3]

For each held-out shape of a ``make demo`` folder, a scan of it (``hearshape.scan``, its default
camera and seed) is recovered three ways: the one pass D(E(P)), ``recover --points --fit surface``
without the prior, and the same with ``--fit_prior 0.3``; each answer's mean squared vertex error
against the held-out shape (the template's correspondence), and the fit's coverage of the fitted
surface (``SurfaceFit.coverage``, what the partial-scan warning reads).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    import hearshape
    from hearshape.tasks import Recover

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", default="runs/demo", help="a make demo folder (its pointcloud.ckpt and test/)")
    ap.add_argument("--views", type=int, nargs="+", default=[1, 3])
    args = ap.parse_args()
    demo = Path(args.demo)
    model = hearshape.load_model(demo / "pointcloud.ckpt")
    files = sorted((demo / "test").glob("*.ply"))
    routes = {"D(E(P))": {}, "fit": {"fit": "surface"}, "fit, prior 0.3": {"fit": "surface", "fit_prior": 0.3}}
    print(f"| views | shape | {' | '.join(routes)} | coverage of the free fit |")
    print("|---|---|" + "---|" * (len(routes) + 1))
    for views in args.views:
        errors = []
        for f in files:
            truth = hearshape.load(f)
            scan = hearshape.scan(truth, views=views)
            row, coverage = [], None
            for name, options in routes.items():
                result = Recover(**options)(model, scan)
                row.append(float(((result.shape.verts - truth.verts) ** 2).sum(axis=1).mean()))
                if name == "fit":
                    coverage = next(iter(result.info["surface_fit"].values()))["coverage"]  # name -> the fit's summary
            errors.append(row)
            print(f"| {views} | {f.stem} | {' | '.join(f'{e:.4f}' for e in row)} | {coverage:.2f} |", flush=True)
        e = np.array(errors)
        better = " | ".join(f"{e[:, j].mean():.4f} (below the one pass on {int((e[:, j] < e[:, 0]).sum())} of {len(e)})" if j else
                            f"{e[:, 0].mean():.4f}" for j in range(e.shape[1]))
        print(f"| {views} | mean | {better} | |")


if __name__ == "__main__":
    main()
