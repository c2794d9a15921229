"""The IJCV paper's optional cycle term, measured: the demo family trained with ``w_cycle`` 0 (the
default) and with the term on, same seed and steps; shape errors and the confidence's AUROC of each;
writes its section of docs/benchmarks.md.

    python benchmarks/cycle.py [--weights 0 1] [--steps 2000]

The term adds ``w_cycle * mean_k (rho(pi(lam)) - lam)^2`` (on the network's spectrum scale) to the
loss. Shape error: the paper's Table 1 metric on the 48 held-out shapes at full resolution, from
the dataset's own 500-vertex copies and from open3d's quadric decimation at 500 vertices, over the
nearest neighbour's. AUROC: as benchmarks/confidence.py, the cycle residual and the latent distance
against the same out-of-family shapes, scaled to the family's area.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from confidence import auroc, measure, other_families, real_meshes  # noqa: E402
from spectra import machine, write_section  # noqa: E402

BEGIN, END = "<!-- cycle:begin -->", "<!-- cycle:end -->"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", type=float, nargs="+", default=[0.0, 1.0])
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    from hearshape.demo import demo_data, train
    from hearshape.evaluate import evaluate

    data = demo_data()
    outside = real_meshes() + other_families()
    out = Path("runs/bench-cycle")
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for w in args.weights:
        model = train(data, max_steps=args.steps, out=out, name=f"w{w:g}", progress=False, w_cycle=w)
        m = evaluate(model, data)
        se, nn = m["shape_error"]["model"], m["shape_error"]["nearest_neighbour"]
        quadric = m["unseen"]["open3d-quadric"]
        _, scores = measure(model, data, outside)
        s = scores["scaled to the family's area"]
        rows.append((w, se["full"] / nn["full"], se["500"] / nn["500"], quadric["model"]["500"] / quadric["nearest_neighbour"]["500"],
                     auroc(s["in_cycle"], s["cycle"]), auroc(s["in_latent"], s["latent"])))
        print(rows[-1], flush=True)
    table = "\n".join(f"| {w:g} | {a:.3f} | {b:.3f} | {c:.3f} | {d:.3f} | {e:.3f} |" for w, a, b, c, d, e in rows)
    section = f"""{BEGIN}
`python benchmarks/cycle.py --weights {' '.join(f'{w:g}' for w in args.weights)} --steps {args.steps}` on {machine()}: the demo family,
one model per weight (same seed, {args.steps} steps). Shape errors over the nearest neighbour's (lower is better); AUROC of the
out-of-family shapes scaled to the family's area (higher is better).

| w_cycle | full | own remesher, 500 | open3d quadric, 500 | AUROC, cycle residual | AUROC, latent distance |
|---|---|---|---|---|---|
{table}
{END}"""
    write_section(section, BEGIN, END, heading="The cycle term")
    print(section)


if __name__ == "__main__":
    main()
