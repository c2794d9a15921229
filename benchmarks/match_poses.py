"""Matching through the template with meshes in other poses: each registered onto its recovery, or not;
writes its section of docs/benchmarks.md.

    python benchmarks/match_poses.py [--family demo|coma] [--model PATH] [--pairs 8] [--quick]

Pairs of held-out shapes of the demo family (SyntheticShapes 600/48; the true map is the same point
of the sphere) or of the CoMA-like face (``--family coma``, 600/40, with the paper-recipe model of
``make bench-coma``; the true map goes through the true shapes: each vertex to the nearest template
vertex of its true shape, that vertex on the other true shape, and its nearest vertex there),
remeshed to 1000 and 500 vertices by hearshape's remesher (and by open3d's quadric decimation,
which training never used, to 1000 and 500 vertices of the face or 500 and 300 of the demo's
642-vertex shapes, in random poses, their true map through the true shapes), as they come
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
    ap.add_argument("--family", choices=("demo", "coma"), default="demo")
    ap.add_argument("--model", default=None, help="a model of the family (default: make demo's, or make bench-coma's paper.ckpt)")
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    args = ap.parse_args(argv)
    import torch
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    from hearshape.demo import demo_data
    from hearshape.plugins.datasets.synthetic import fibonacci_sphere
    from hearshape.plugins.tasks.match import geodesic_errors
    from hearshape.remesh import remesh
    from hearshape.shapes import Mesh
    from hearshape.tasks import Match
    from hearshape.training import load_model

    torch.set_num_threads(1)
    coma = args.family == "coma"
    args.model = args.model or str(ROOT / ("benchmarks/results/coma_like/paper.ckpt" if coma else "runs/demo/model.ckpt"))
    if not Path(args.model).exists():
        print(f"{args.model} is absent: run {'make bench-coma' if coma else 'make demo'} first", file=sys.stderr)
        return 2
    model = load_model(args.model)
    if coma:
        from coma_like import face_family

        from hearshape.data import PAPER_RECIPE

        data = face_family(600, 40, **PAPER_RECIPE)
    else:
        data = demo_data(120 if args.quick else 600, 8 if args.quick else 48)
    c = data.collection
    sphere_truth = cKDTree(fibonacci_sphere(500)).query(fibonacci_sphere(1000))[1]

    def through_true_shapes(i, j, a, b):
        return cKDTree(b.verts).query(c.test[j][cKDTree(c.test[i]).query(a.verts)[1]])[1]

    def true_map(i, j, a, b):
        return through_true_shapes(i, j, a, b) if coma else sphere_truth

    unseen_sizes = (1000, 500) if c.test.shape[1] > 1000 else (500, 300)  # a decimation has fewer vertices than its shape
    rng = np.random.default_rng(0)

    def moved(m):
        R = Rotation.random(random_state=rng).as_matrix()
        return Mesh(m.verts @ R.T + rng.normal(0, 0.5, 3), m.faces)

    # the face's section sits below the demo family's, under its heading
    begin, end = (BEGIN.replace("poses", "poses-coma"), END.replace("poses", "poses-coma")) if coma else (BEGIN, END)
    rows: dict = {}
    pairs = 1 if args.quick else args.pairs
    for p in range(pairs):
        j = (p + 1) % len(c.test)
        a, b = c.test_remeshed["1000"][p], c.test_remeshed["500"][j]
        truth = true_map(p, j, a, b)
        am, bm = moved(a), moved(b)
        # copies from a remesher that training never used, in random poses
        qa, qb = (remesh(Mesh(c.test[i], c.faces), n, "open3d-quadric") for i, n in zip((p, j), unseen_sizes))
        q_truth = through_true_shapes(p, j, qa, qb)
        qa, qb = moved(qa), moved(qb)
        for name, (task, x, y) in {
            "in the model's frame, align none": (Match(align="none"), a, b),
            "in the model's frame, align rigid (default)": (Match(), a, b),
            "in random poses, align none": (Match(align="none"), am, bm),
            "in random poses, align rigid (default)": (Match(), am, bm),
            "open3d quadric remeshes (unseen), in random poses, align none": (Match(align="none"), qa, qb),
            "open3d quadric remeshes (unseen), in random poses, align rigid (default)": (Match(), qa, qb),
        }.items():
            t = time.perf_counter()
            p2p = task(model, x, y)["p2p"]
            rows.setdefault(name, []).append((geodesic_errors(p2p, q_truth if "quadric" in name else truth, y).mean(),
                                               time.perf_counter() - t))
        print(p, {k: v[-1] for k, v in rows.items()}, flush=True)
    what = "the CoMA-like face (3931 vertices)" if coma else "the demo family"
    lines = [begin, f"`python benchmarks/match_poses.py --family {args.family} --pairs {pairs}` on {machine()}; "
             f"model `{Path(args.model).name}`.", "",
             f"{pairs} pairs of held-out shapes of {what} (1000 and 500 vertices of hearshape's remesher; open3d's quadric "
             f"decimation, unseen in training, at {unseen_sizes[0]} and {unseen_sizes[1]}), "
             "`Match(method=\"hearshape\")` with ZoomOut; mean Princeton geodesic error:", "",
             "| meshes | geodesic error | seconds per pair |", "|---|---|---|"]
    for name, v in rows.items():
        lines.append(f"| {name} | {np.mean([e for e, _ in v]):.4f} | {np.mean([t for _, t in v]):.2f} |")
    lines.append(end)
    text = "\n".join(lines)
    print(text)
    if not args.quick:
        write_section(text, begin, end, heading=None if coma else "Matching through the template, meshes in any pose")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
