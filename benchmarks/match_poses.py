"""Matching through the template with meshes in other poses: each registered onto its recovery, or not;
writes its section of docs/benchmarks.md.

    python benchmarks/match_poses.py [--model runs/demo/model.ckpt] [--pairs 8] [--quick]

Pairs of held-out shapes of the demo family (SyntheticShapes 600/48), remeshed to 1000 and 500
vertices by hearshape's remesher (the true map is known: the same point of the sphere), as they come
(in the model's frame) and each moved by a random rigid motion; ``Match(method="hearshape")`` with
``align="rigid"`` (the default: each mesh registered onto its own recovery) and ``align="none"``.
Mean Princeton geodesic error and seconds per pair.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- match-poses:begin -->", "<!-- match-poses:end -->"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "runs" / "demo" / "model.ckpt"), help="a model of the demo family (make demo)")
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    args = ap.parse_args(argv)
    import torch
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    from hearshape.plugins.datasets.synthetic import SyntheticShapes, fibonacci_sphere
    from hearshape.plugins.tasks.match import geodesic_errors
    from hearshape.shapes import Mesh
    from hearshape.tasks import Match
    from hearshape.training import load_model

    torch.set_num_threads(1)
    if not Path(args.model).exists():
        print(f"{args.model} is absent: run make demo first", file=sys.stderr)
        return 2
    model = load_model(args.model)
    data = SyntheticShapes(n_train=120 if args.quick else 600, n_test=8 if args.quick else 48, batch_size=16)
    data.setup("fit")
    c = data.collection
    truth = cKDTree(fibonacci_sphere(500)).query(fibonacci_sphere(1000))[1]
    rng = np.random.default_rng(0)

    def moved(m):
        R = Rotation.random(random_state=rng).as_matrix()
        return Mesh(m.verts @ R.T + rng.normal(0, 0.5, 3), m.faces)

    rows: dict = {}
    pairs = 1 if args.quick else args.pairs
    for p in range(pairs):
        a, b = c.test_remeshed["1000"][p], c.test_remeshed["500"][(p + 1) % len(c.test)]
        am, bm = moved(a), moved(b)
        for name, (task, x, y) in {
            "in the model's frame, align none": (Match(align="none"), a, b),
            "in the model's frame, align rigid (default)": (Match(), a, b),
            "in random poses, align none": (Match(align="none"), am, bm),
            "in random poses, align rigid (default)": (Match(), am, bm),
        }.items():
            t = time.perf_counter()
            p2p = task(model, x, y)["p2p"]
            rows.setdefault(name, []).append((geodesic_errors(p2p, truth, y).mean(), time.perf_counter() - t))
        print(p, {k: v[-1] for k, v in rows.items()}, flush=True)
    lines = [BEGIN, f"`python benchmarks/match_poses.py --pairs {pairs}` on {machine()}; model `{Path(args.model).name}`.", "",
             f"{pairs} pairs of held-out shapes of the demo family (1000 and 500 vertices of hearshape's remesher), "
             "`Match(method=\"hearshape\")` with ZoomOut; mean Princeton geodesic error:", "",
             "| meshes | geodesic error | seconds per pair |", "|---|---|---|"]
    for name, v in rows.items():
        lines.append(f"| {name} | {np.mean([e for e, _ in v]):.4f} | {np.mean([t for _, t in v]):.2f} |")
    lines.append(END)
    text = "\n".join(lines)
    print(text)
    if not args.quick:
        write_section(text, BEGIN, END, heading="Matching through the template, meshes in any pose")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
