"""Isospectralization: the reference recipe of Cosmo et al. against hearshape's, on the reference's own example
and on held-out shapes of the demo family; writes its section of docs/benchmarks.md and its figure.

    python benchmarks/isospectral.py [--n 3] [--quick]

- The reference's 3D example: ``round_cuber`` deformed toward the spectrum of ``round_cuber_out``
  (../shared/data/spectral_tutorial; one connectivity, so the shape error is per vertex after a
  rigid Procrustes alignment). Recipes: ``cosmo`` (the reference's: lumped linear FEM, its loss,
  regularizers and schedule, stages k = 9, 19, 29 of 2000 Adam steps), hearshape's default
  (Levenberg-Marquardt on its own objective, cubic FEM, stages 10, 20, 30 of 10 trials) and
  hearshape's objective by Adam (100 steps a stage, the default before). The spectral error of each
  result is measured in one yardstick, the cubic FEM spectrum (k = 30), beside each recipe's own.
- The demo family (SyntheticShapes 600/48, cubic FEM k = 30): ``--n`` held-out shapes, each from the
  mean training shape (a template) and from the training shape nearest in eigenvalues (the
  dataset's cached spectra, weighted by 1/i), by both recipes; the Table-1 shape error (no
  alignment: the family shares one frame) and the cubic spectral error.

Figure: docs/images/isospectral_round_cuber.png (the start, each recipe's answer, the target).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- isospectral:begin -->", "<!-- isospectral:end -->"
DATA = ROOT.parent / "shared" / "data" / "spectral_tutorial"
RECIPES = {
    "reference recipe (Cosmo et al.)": dict(recipe="cosmo"),
    "hearshape default (Levenberg-Marquardt)": dict(),
    "hearshape objective, Adam (100 steps a stage)": dict(solver="adam"),
}


def cubic_error(mesh, ref: np.ndarray) -> float:
    """The spectral error (sum over k of relative errors, hearshape.evaluate's) of the mesh's cubic FEM spectrum."""
    import hearshape
    from hearshape.evaluate import spectrum_error

    return spectrum_error(hearshape.spectrum(mesh, "CubicFEM", k=len(ref)).eigenvalues[None], ref[None])


def round_cuber(quick: bool, images: Path) -> dict:
    import hearshape
    from hearshape.align import procrustes
    from hearshape.figures import shape_grid
    from hearshape.tasks import Isospectralize

    start, target = hearshape.load(DATA / "round_cuber.ply"), hearshape.load(DATA / "round_cuber_out.ply")

    def aligned(x):
        T = procrustes(np.asarray(x), target.verts, "rigid")
        return float(((T(np.asarray(x)) - target.verts) ** 2).sum(1).mean())

    mu = hearshape.spectrum(target, "CubicFEM", k=30).eigenvalues
    rows = {"start": {"shape_error": aligned(start.verts), "cubic_spectral_error": cubic_error(start, mu)}}
    shapes = [start]
    for name, kw in RECIPES.items():
        if quick:
            kw = dict(kw, steps=2)
        r = Isospectralize(**kw)(None, target, start)
        shapes.append(r.shape)
        rows[name] = {"shape_error": aligned(r.shape.verts), "cubic_spectral_error": cubic_error(r.shape, mu),
                      "own_before": r.info["spectral_error_before"], "own_after": r.info["spectral_error_after"],
                      "steps": r.info["steps"], "seconds": r.info["seconds"]}
        print(name, rows[name], flush=True)
    shapes.append(target)
    up = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # the bump (+y) up
    shape_grid([hearshape.Mesh(s.verts @ up.T, s.faces) for s in shapes], images / "isospectral_round_cuber.png",
               titles=["start (round_cuber)", "reference recipe", "hearshape default", "hearshape objective, Adam",
                       "target (round_cuber_out)"])
    return rows


def demo_family(n: int, quick: bool) -> dict:
    from hearshape.evaluate import shape_error
    from hearshape.plugins.datasets.synthetic import SyntheticShapes
    from hearshape.shapes import Mesh
    from hearshape.tasks import Isospectralize

    data = SyntheticShapes(n_train=120 if quick else 600, n_test=8 if quick else 48, batch_size=16)
    data.setup("fit")
    c, idx = data.collection, data._train_idx
    train, train_evals, faces = c.train[idx], data.evals["train"][idx], c.faces
    w = 1.0 / np.arange(1, train_evals.shape[1] + 1)
    rows: dict = {}
    for i in range(n):
        truth, mu = Mesh(c.test[i], faces), data.evals["test"][i]
        nearest = int((w * ((train_evals - mu) / mu) ** 2).sum(1).argmin())
        for init_name, init in (("template", Mesh(train.mean(0), faces)), ("nearest", Mesh(train[nearest], faces))):
            rows.setdefault(f"{init_name}: start", []).append((shape_error(init.verts[None], truth.verts[None]), cubic_error(init, mu), 0.0))
            for name, kw in list(RECIPES.items())[:2]:
                if quick:
                    kw = dict(kw, steps=2)
                r = Isospectralize(**kw)(None, truth, init)
                rows.setdefault(f"{init_name}: {name}", []).append(
                    (shape_error(r.shape.verts[None], truth.verts[None]), cubic_error(r.shape, mu), r.info["seconds"]))
                print(i, init_name, name, rows[f"{init_name}: {name}"][-1], flush=True)
    return {k: dict(zip(("shape_error", "cubic_spectral_error", "seconds"), np.mean(v, axis=0).tolist())) for k, v in rows.items()}


def section(res: dict) -> str:
    lines = [BEGIN, f"`python benchmarks/isospectral.py --n {res['n']}` on {res['machine']}.", ""]
    rc = res.get("round_cuber")
    if rc:
        ref = rc["reference recipe (Cosmo et al.)"]
        lines += ["**The reference's own example**: `round_cuber` deformed toward the spectrum of `round_cuber_out` "
                  "(1000 vertices, one connectivity; shape error: mean squared per-vertex distance after a rigid "
                  "Procrustes alignment; spectral error: sum over k = 30 of relative errors of the cubic FEM spectrum, "
                  "beside each recipe's own, in its own discretization and stages).", "",
                  "| recipe | shape error | cubic spectral error | own spectral error, before -> after | steps | seconds | time / reference's |",
                  "|---|---|---|---|---|---|---|",
                  f"| start | {rc['start']['shape_error']:.3e} | {rc['start']['cubic_spectral_error']:.3f} | | | | |"]
        for name, r in rc.items():
            if name == "start":
                continue
            lines.append(f"| {name} | {r['shape_error']:.3e} | {r['cubic_spectral_error']:.3f} | {r['own_before']:.3f} -> "
                         f"{r['own_after']:.3f} | {r['steps']} | {r['seconds']:.1f} | {r['seconds'] / ref['seconds']:.3f} |")
        lines += ["", "![round_cuber deformed toward round_cuber_out's spectrum: the start, each recipe's answer, "
                  "and the target, bump up](images/isospectral_round_cuber.png)", ""]
    demo = res.get("demo")
    if demo:
        lines += [f"**Held-out shapes of the demo family** ({res['n']} shapes, 642 vertices; the Table-1 shape error, no alignment; "
                  "the cubic spectral error against the target's; from the mean training shape and from the training shape "
                  "nearest in eigenvalues):", "",
                  "| start, recipe | shape error | cubic spectral error | seconds per shape |", "|---|---|---|---|"]
        for name, r in demo.items():
            lines.append(f"| {name} | {r['shape_error']:.5f} | {r['cubic_spectral_error']:.3f} | {r['seconds']:.1f} |")
    lines.append(END)
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3, help="held-out shapes of the demo family")
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    images = ROOT / "docs" / "images" if not args.quick else Path("/tmp")
    res: dict = {"machine": machine(), "n": 1 if args.quick else args.n}
    if (DATA / "round_cuber.ply").exists():
        res["round_cuber"] = round_cuber(args.quick, images)
    else:
        print(f"skipping the reference's example: {DATA} is absent", file=sys.stderr)
    res["demo"] = demo_family(res["n"], args.quick)
    text = section(res)
    print(text)
    if not args.quick:
        out = ROOT / "benchmarks" / "results" / "isospectral.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=1))
        write_section(text, BEGIN, END, heading="Isospectralization: the reference recipe and hearshape's")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
