"""Isospectralization: the reference recipe of Cosmo et al. against hearshape's, on the reference's own example
and on held-out shapes of the demo family; writes its section of docs/benchmarks.md and its figure.

    python benchmarks/isospectral.py [--n 3] [--parts cuber demo face] [--face-model PATH] [--face-n 2] [--quick]

- The reference's 3D example: ``round_cuber`` deformed toward the spectrum of ``round_cuber_out``
  (../shared/data/spectral_tutorial; one connectivity, so the shape error is per vertex after a
  rigid Procrustes alignment). Recipes: ``cosmo`` (the reference's: lumped linear FEM, its loss,
  regularizers and schedule, stages k = 9, 19, 29 of 2000 Adam steps), hearshape's default
  (Levenberg-Marquardt on its own objective, stages 10, 20, 30 of at most 10 trials, the first
  two on linear FEM and the last on cubic FEM), the same with every stage on cubic FEM,
  and the same objective, with the same weights, by Adam (100 steps a stage, the solver before;
  the weights before are ``spectra.ADAM``'s). The spectral error of each
  result is measured in one yardstick, the cubic FEM spectrum (k = 30), beside each recipe's own.
- The demo family (SyntheticShapes 600/48, cubic FEM k = 30): ``--n`` held-out shapes, each from the
  mean training shape (a template) and from the training shape nearest in eigenvalues (the
  dataset's cached spectra, weighted by 1/i), by both recipes; the Table-1 shape error (no
  alignment: the family shares one frame) and the cubic spectral error.

- The CoMA-like face (with the model of ``make bench-coma``): ``--face-n`` held-out faces, each
  recipe polishing the network's answer toward the true face; the Table-1 shape error.
- Remeshed starts (``--parts remeshed``): the mean training face of the CoMA-like family, whole and
  remeshed by hearshape's decimation and by open3d's quadric decimation (1000 and 500 vertices),
  deformed toward ``--face-n`` held-out faces' cubic spectra by hearshape's default (early stages
  on linear FEM, Ritz trials), with every stage cubic, and with a Lanczos run every trial: whether
  the start's linear/cubic ratio still corrects linear FEM where it is further from cubic FEM,
  and what the Ritz trials give on the face's topology.

Figure: docs/images/isospectral_round_cuber.png (the start, each recipe's answer, the target).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import ADAM, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- isospectral:begin -->", "<!-- isospectral:end -->"
PARTS = ("cuber", "demo", "face", "remeshed")
DATA = ROOT.parent / "shared" / "data" / "spectral_tutorial"
REFERENCE, DEFAULT, ADAM_SOLVER = ("reference recipe (Cosmo et al.)", "hearshape default (Levenberg-Marquardt)",
                                   "hearshape objective, Adam (100 steps a stage)")
CUBIC_ONLY = "hearshape default, every stage on cubic FEM (early_stages='same')"
LANCZOS = "hearshape default, a Lanczos run every trial (ritz_rtol=0)"
RECIPES = {REFERENCE: dict(recipe="cosmo"), DEFAULT: dict(), LANCZOS: dict(ritz_rtol=0), CUBIC_ONLY: dict(early_stages="same"),
           ADAM_SOLVER: dict(solver="adam")}


def cubic_error(mesh, ref: np.ndarray) -> float:
    """The spectral error (sum over k of relative errors, hearshape.evaluate's) of the mesh's cubic FEM spectrum."""
    import hearshape
    from hearshape.evaluate import spectrum_error

    return spectrum_error(hearshape.spectrum(mesh, "CubicFEM", k=len(ref)).eigenvalues[None], ref[None])


def round_cuber(quick: bool, images: Path) -> dict:
    import hearshape
    from hearshape.align import procrustes
    from hearshape.evaluate import shape_error
    from hearshape.figures import shape_grid
    from hearshape.tasks import Isospectralize

    start, target = hearshape.load(DATA / "round_cuber.ply"), hearshape.load(DATA / "round_cuber_out.ply")

    def aligned(x):
        T = procrustes(np.asarray(x), target.verts, "rigid")
        return shape_error(T(np.asarray(x))[None], target.verts[None])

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
               titles=["start (round_cuber)", "reference recipe", "hearshape default", "a Lanczos run every trial",
                       "every stage cubic", "hearshape objective, Adam", "target (round_cuber_out)"])
    return rows


def demo_family(n: int, quick: bool) -> dict:
    from hearshape.evaluate import shape_error
    from hearshape.demo import demo_data
    from hearshape.shapes import Mesh
    from hearshape.tasks import Isospectralize

    data = demo_data(120 if quick else 600, 8 if quick else 48)
    c, idx = data.collection, data._train_idx
    train, train_evals, faces = c.train[idx], data.evals["train"][idx], c.faces
    w = 1.0 / np.arange(1, train_evals.shape[1] + 1)
    rows: dict = {}
    for i in range(n):
        truth, mu = Mesh(c.test[i], faces), data.evals["test"][i]
        nearest = int((w * ((train_evals - mu) / mu) ** 2).sum(1).argmin())
        for init_name, init in (("template", Mesh(train.mean(0), faces)), ("nearest", Mesh(train[nearest], faces))):
            rows.setdefault(f"{init_name}: start", []).append((shape_error(init.verts[None], truth.verts[None]), cubic_error(init, mu), 0.0))
            for name in (REFERENCE, DEFAULT):
                kw = RECIPES[name]
                if quick:
                    kw = dict(kw, steps=2)
                r = Isospectralize(**kw)(None, truth, init)
                rows.setdefault(f"{init_name}: {name}", []).append(
                    (shape_error(r.shape.verts[None], truth.verts[None]), cubic_error(r.shape, mu), r.info["seconds"]))
                print(i, init_name, name, rows[f"{init_name}: {name}"][-1], flush=True)
    return {k: dict(zip(("shape_error", "cubic_spectral_error", "seconds"), np.mean(v, axis=0).tolist())) for k, v in rows.items()}


def face_polish(n: int, model_path: Path, quick: bool) -> dict:
    """From the CoMA-like face model's recovery of ``n`` held-out faces: both recipes toward the true face."""
    from coma_like import face_family

    from hearshape.data import PAPER_RECIPE
    from hearshape.evaluate import shape_error
    from hearshape.shapes import Mesh
    from hearshape.tasks import Isospectralize
    from hearshape.training import load_model

    model = load_model(model_path)
    data = face_family(600, 40, **(PAPER_RECIPE if model_path.stem == "paper" else {}))
    faces, lam, truth = data.collection.faces, data.evals["test"], data.collection.test
    recipes = {"the network's answer": None, REFERENCE: dict(recipe="cosmo", stages=[29]),
               DEFAULT: dict(stages=[30]), "hearshape objective, Adam, the weights before (30 steps)": dict(stages=[30], steps=30, **ADAM)}
    rows: dict = {}
    for i in range(n):
        rec = Mesh(model.recover(lam[i])[0], faces)
        for name, kw in recipes.items():
            if kw is None:
                out, seconds = rec, 0.0
            else:
                r = Isospectralize(**(dict(kw, steps=2) if quick else kw))(None, Mesh(truth[i], faces), rec)
                out, seconds = r.shape, r.info["seconds"]
            rows.setdefault(name, []).append((shape_error(out.verts[None], truth[i:i + 1]), cubic_error(out, lam[i]), seconds))
            print(i, name, rows[name][-1], flush=True)
    return {k: dict(zip(("shape_error", "cubic_spectral_error", "seconds"), np.mean(v, axis=0).tolist())) for k, v in rows.items()}


def remeshed_starts(n: int, quick: bool) -> dict:
    """hearshape's default from the mean face and its remeshes: early stages linear (with Ritz trials,
    the default), every stage cubic, and a Lanczos run every trial."""
    from coma_like import face_family

    from hearshape.data import PAPER_RECIPE
    from hearshape.remesh import remesh
    from hearshape.shapes import Mesh
    from hearshape.tasks import Isospectralize

    data = face_family(600, 40, **PAPER_RECIPE)
    lam, template = data.evals["test"], Mesh(data.collection.train.mean(0), data.collection.faces)
    starts = [(f"the mean face, {len(template.verts)} vertices", template)]
    starts += [(f"{method}, {n_vertices} vertices", remesh(template, n_vertices, method))
               for method in ("hearshape", "open3d-quadric") for n_vertices in (1000, 500)]
    variants = {"default": {}, "early stages same": dict(early_stages="same"), "a Lanczos run every trial": dict(ritz_rtol=0)}
    rows: dict = {}
    for name, start in starts:
        for variant, kw in variants.items():
            for i in range(n):
                r = Isospectralize(**kw, **({"steps": 2} if quick else {}))(None, lam[i], start)
                row = rows.setdefault(f"{name}, {variant}", [])
                row.append((r.info["spectral_error_before"], cubic_error(r.shape, lam[i]), r.info["seconds"]))
                print(name, variant, i, row[-1], flush=True)
    return {k: dict(zip(("before", "cubic_spectral_error", "seconds"), np.mean(v, axis=0).tolist())) for k, v in rows.items()}


KEYS = {"cuber": "round_cuber", "demo": "demo", "face": "face", "remeshed": "remeshed"}  # --parts to the results' keys


def _commit() -> str:
    """The checkout's commit, with a + where it has uncommitted changes."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+" if dirty else "")


TITLES = {"round_cuber": "**The reference's own example**", "demo": "**Held-out shapes of the demo family**",
          "face": "**The CoMA-like face**", "remeshed": "**Remeshed starts**"}
KEPT = " (kept from an earlier run: not rerun by the run above)"


def previous_blocks(text: str) -> dict:
    """The blocks of the section now in docs/benchmarks.md, by part: what a run that leaves a part
    out keeps (its results are not in a fresh clone's benchmarks/results)."""
    if BEGIN not in text or END not in text:
        return {}
    lines = text.split(BEGIN, 1)[1].split(END, 1)[0].strip("\n").splitlines()
    blocks: dict = {}
    part = None
    for line in lines:
        part = next((p for p, title in TITLES.items() if line.startswith(title)), part)
        if part is not None:
            blocks.setdefault(part, []).append(line)
    return {p: "\n".join(b).strip("\n").splitlines() for p, b in blocks.items()}


def section(res: dict, previous: dict | None = None) -> str:
    """The section's text: each part from ``res``, or, where ``res`` lacks it, from ``previous``
    (:func:`previous_blocks`), marked as kept."""
    previous = previous or {}
    blocks = {p: block(p, res) if res.get(p) else None for p in TITLES}
    parts = "" if set(res.get("parts", PARTS)) == set(PARTS) else f" --parts {' '.join(res['parts'])}"
    lines = [BEGIN, f"`python benchmarks/isospectral.py --n {res['n']}{parts}` on {res['machine']}.", ""]
    ran = res.get("ran", {})
    this_run = {KEYS[q] for q in res.get("parts", PARTS)}
    for p in TITLES:
        b, note = blocks[p], ""
        if b is not None and p not in this_run:  # from the results of an earlier run
            note = f" (from an earlier run, {ran.get(p, 'date unknown')})"
        elif b is None and p in previous:
            b = previous[p]
            note = "" if KEPT in b[0] else KEPT
        if b:
            lines += [TITLES[p] + note + b[0][len(TITLES[p]):]] + b[1:] + [""]
    if lines[-1] == "":
        lines.pop()
    lines.append(END)
    return "\n".join(lines)


def block(part: str, res: dict) -> list[str]:
    """One part's lines."""
    lines: list[str] = []
    if part == "round_cuber":
        rc = res["round_cuber"]
        ref = rc[REFERENCE]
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
                  "and the target, bump up](images/isospectral_round_cuber.png)"]
    elif part == "demo":
        lines += [f"**Held-out shapes of the demo family** ({res['n']} shapes, 642 vertices; the Table-1 shape error, no alignment; "
                  "the cubic spectral error against the target's; from the mean training shape and from the training shape "
                  "nearest in eigenvalues):", "",
                  "| start, recipe | shape error | cubic spectral error | seconds per shape |", "|---|---|---|---|"]
        for name, r in res["demo"].items():
            lines.append(f"| {name} | {r['shape_error']:.5f} | {r['cubic_spectral_error']:.3f} | {r['seconds']:.1f} |")
    elif part == "face":
        lines += [f"**The CoMA-like face** (`{res['face_model']}`, the first {res['face_n']} held-out faces, 3931 vertices; each "
                  "recipe polishes the network's answer toward the true face, the reference's in one stage of k = 29; shape "
                  "error x 1e-5 m^2):", "",
                  "| start, recipe | shape error | cubic spectral error | seconds per face |", "|---|---|---|---|"]
        for name, r in res["face"].items():
            lines.append(f"| {name} | {1e5 * r['shape_error']:.3f} | {r['cubic_spectral_error']:.3f} | {r['seconds']:.1f} |")
    else:
        lines += [f"**Remeshed starts** (`--parts remeshed`: the mean CoMA-like face and its remeshes, deformed by hearshape's "
                  f"default toward the cubic spectra of the first {res['remeshed_n']} held-out faces; the default (early stages "
                  "on linear FEM, Ritz trials), every stage cubic, and a Lanczos run every trial; means):", "",
                  "| start, variant | cubic spectral error, before -> after | seconds |", "|---|---|---|"]
        for name, r in res["remeshed"].items():
            lines.append(f"| {name} | {r['before']:.3f} -> {r['cubic_spectral_error']:.4f} | {r['seconds']:.1f} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3, help="held-out shapes of the demo family")
    ap.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS),
                    help="what to run; the others' results come from the last run's benchmarks/results/isospectral.json")
    ap.add_argument("--face-model", default=str(ROOT / "benchmarks" / "results" / "coma_like" / "paper.ckpt"),
                    help="a model of the CoMA-like face (make bench-coma); the face part is skipped without it")
    ap.add_argument("--face-n", type=int, default=2, help="held-out faces")
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    images = ROOT / "docs" / "images" if not args.quick else Path("/tmp")
    out = ROOT / "benchmarks" / "results" / "isospectral.json"
    res: dict = json.loads(out.read_text()) if out.exists() and not args.quick else {}
    res.update(machine=machine(), n=1 if args.quick else args.n, parts=[])
    ran = res.setdefault("ran", {})  # when each part's results were made: a later run of other parts keeps them

    def made(part: str) -> None:  # a part that ran (not one skipped for want of its data)
        res["parts"].append(part)
        ran[KEYS[part]] = f"{time.strftime('%Y-%m-%d %H:%M')}, commit {_commit()}"

    if "cuber" in args.parts:
        if (DATA / "round_cuber.ply").exists():
            res["round_cuber"] = round_cuber(args.quick, images)
            made("cuber")
        else:
            print(f"skipping the reference's example: {DATA} is absent", file=sys.stderr)
    if "demo" in args.parts:
        res["demo"] = demo_family(res["n"], args.quick)
        made("demo")
    face_model = Path(args.face_model)
    if "face" in args.parts:
        if face_model.exists():
            res.update(face=face_polish(1 if args.quick else args.face_n, face_model, args.quick),
                       face_model=face_model.name, face_n=1 if args.quick else args.face_n)
            made("face")
        else:
            print(f"skipping the face: no model at {face_model} (make bench-coma)", file=sys.stderr)
    if "remeshed" in args.parts:
        if (DATA.parent / "coma").exists():
            res.update(remeshed=remeshed_starts(1 if args.quick else args.face_n, args.quick), remeshed_n=1 if args.quick else args.face_n)
            made("remeshed")
        else:
            print(f"skipping the remeshed starts: {DATA.parent / 'coma'} is absent", file=sys.stderr)
    from spectra import DOC

    text = section(res, previous_blocks(DOC.read_text()) if DOC.exists() and not args.quick else {})
    print(text)
    if not args.quick:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=1))
        write_section(text, BEGIN, END, heading="Isospectralization: the reference recipe and hearshape's")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
