"""The paper's CoMA setup on a CoMA-like family, with the paper's recipe and hearshape's, from seen and
unseen remeshers; writes its section of docs/benchmarks.md.

    python benchmarks/coma_like.py [--minutes 25] [--n-train 1853] [--n-test 100] [--recipes paper hearshape hearshape-exact] [--quick]

The synthetic generator deforms the real CoMA face (../shared/data/coma/pose.mat, 3931 vertices,
the paper's eyeless FLAME topology) in metres; 1853 training shapes and a held-out subject of 100,
30 cubic FEM eigenvalues each. Test copies: hearshape's decimation at about 1000, 500 and 200
vertices (the remesher of the training copies), and open3d's quadric decimation and vertex
clustering at the same counts, vertices permuted and moved rigidly (no part of training uses them).
The network is the paper's exactly: the 3931-vertex MLP autoencoder, pi and rho, Adam at 1e-4,
batch 16, the reference's loss weights, trained for ``--minutes`` of wall time on this CPU per recipe:
- ``paper``: the paper's recipe, pi reads each shape's own spectrum only (``hearshape.data.PAPER_RECIPE``);
- ``hearshape``: the data module's defaults, pi reads, part of the time, spectra of remeshed,
  jittered training copies and spectra with multiplicative noise;
- ``hearshape-exact``: the same, with ``exact_pi``: a second mapper learns the exact spectra alone,
  and answers the spectra of template-resolution meshes that it and pi agree on (docs/learning.md).
Reported beside the paper's Table 1 (x 1e-5 m^2).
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

BEGIN, END = "<!-- coma:begin -->", "<!-- coma:end -->"
PAPER = {"model": {"full": 1.61, "1000": 1.62, "500": 1.71, "200": 2.13},
         "nearest_neighbour": {"full": 4.47, "1000": 4.63, "500": 4.01, "200": 2.65}}


def face_family(n_train: int, n_test: int, discretization: str = "CubicFEM", k: int = 30, oracle: str | None = None, **options):
    """The CoMA-like family on the real face, its spectra computed (cached; cubic FEM, k = 30 unless
    told); ``options`` are the data module's (a recipe). ``oracle``: a remesher of
    ``hearshape.remesh.REMESHERS`` that makes the training copies instead of the data module's own
    (each training shape remeshed on its own, to one of 24 vertex counts from 200 to 1000): what a recipe
    could reach if it had seen the test's remesher, a bound, never a recipe."""
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    cls = SyntheticShapes if oracle is None else _oracle_copies(SyntheticShapes, oracle)
    data = cls(template=str(DATA / "coma" / "pose.mat"), units="template", n_train=n_train, n_test=n_test,
                           discretization=discretization, k=k, batch_size=16, spectra_workers=2, **options)
    data.setup("fit")
    return data


def _oracle_copies(base, remesher: str):
    """``base`` with its training copies made by ``remesher`` (each shape its own connectivity)."""
    import numpy as np

    from hearshape.remesh import remesh_family
    from hearshape.shapes import Mesh

    class Oracle(base):
        def _add_remeshed(self, c):
            if not c.train_alt and self.n_train_remeshes > 0:
                # 24 vertex counts, log-uniform, each searched once on the mean shape (remesh_family)
                rng = np.random.default_rng(self.seed + 2)
                targets = np.exp(rng.uniform(np.log(200), np.log(1000), 24)).astype(int)
                which = rng.integers(0, len(targets), len(c.train))
                template = Mesh(c.train.mean(axis=0), c.faces)
                c.train_alt = [None] * len(c.train)
                for j, n in enumerate(targets):
                    idx = np.flatnonzero(which == j)
                    for i, m in zip(idx, remesh_family([Mesh(c.train[i], c.faces) for i in idx], int(n), remesher, template)):
                        c.train_alt[i] = m
            super()._add_remeshed(c)

    return Oracle


def run(recipe: str, args, out: Path) -> dict:
    import lightning as L
    from lightning.pytorch.loggers import CSVLogger

    from recipes import RECIPES  # one definition of each recipe, recipes.py's

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.evaluate import evaluate, write_report

    data_options, model_options = RECIPES[recipe]
    seconds = {}
    t = time.perf_counter()
    data = face_family(args.n_train, args.n_test, **data_options)
    seconds["spectra"] = time.perf_counter() - t
    L.seed_everything(0, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=30, latent_dim=30, lr=1e-4, **model_options)
    trainer = L.Trainer(
        max_time={"minutes": args.minutes}, max_epochs=-1, logger=CSVLogger(out / "logs", name=recipe),
        enable_checkpointing=False, enable_model_summary=False, check_val_every_n_epoch=25, accelerator="cpu", devices=1,
    )
    t = time.perf_counter()
    trainer.fit(model, datamodule=data)
    seconds["train"] = time.perf_counter() - t
    trainer.save_checkpoint(out / f"{recipe}.ckpt")  # first: saving calibrates the model (its confidence, its gate)
    model.eval()
    metrics = evaluate(model, data, fit_surface=args.fit_surface)
    metrics.update(seconds=seconds, epochs=int(trainer.current_epoch), steps=int(trainer.global_step), recipe=recipe,
                   remeshed_vertices={r: len(m[0].verts) for r, m in data.collection.test_remeshed.items()})
    if args.fit_surface and recipe == args.recipes[0] and not args.quick:
        draw_surface_fit(model, data, ROOT / "docs" / "images" / "coma_surface_fit.png")
    (out / recipe).mkdir(parents=True, exist_ok=True)
    write_report(metrics, out / recipe, title=f"CoMA-like family, {recipe} recipe")
    return metrics


def reevaluate(args, out: Path) -> dict:
    """The last run's checkpoints evaluated again (the evaluation changed, the training did not): every
    row of its metrics but the training's own figures (steps, epochs, seconds); the figure drawn again."""
    from hearshape.evaluate import evaluate
    from hearshape.model import read_checkpoint

    results = json.loads((out / "metrics.json").read_text())
    data = face_family(args.n_train, args.n_test)
    data.setup("test")
    for recipe in results:
        model = read_checkpoint(out / f"{recipe}.ckpt").eval()
        results[recipe].update(evaluate(model, data, fit_surface=args.fit_surface))
        if recipe == next(iter(results)) and args.fit_surface:
            draw_surface_fit(model, data, ROOT / "docs" / "images" / "coma_surface_fit.png")
    return results


def draw_surface_fit(model, data, path: Path, remesher: str = "open3d-quadric", index: int = 0) -> Path:
    """One held-out face from an unseen remesher's copies: the inputs (moved back by the fit's
    motion), the spectrum-only answers and the fitted ones, coloured by their error in mm."""
    from hearshape.data import unseen_job
    from hearshape.figures import shape_grid
    from hearshape.shapes import Mesh
    from hearshape.surface_fit import fit_surface

    c = data.collection
    truth, faces = c.test[index], model.faces
    inputs, only, fitted = [], [], []
    for r, meshes in c.test_unseen[remesher].items():
        low = meshes[index]
        code = model.code_of(data.evals[unseen_job(remesher, r)][index], low.n_points)
        fit = fit_surface(model, low, code)
        inputs.append(fit.registered(low))
        only.append(Mesh(model.vertices_of(code), faces))
        fitted.append(Mesh(fit.vertices, faces))
    err = lambda m: np.linalg.norm(m.verts - truth, axis=1) * 1e3  # noqa: E731
    return shape_grid([inputs, only, fitted], path, titles=[[f"{remesher}, {m.n_points} vertices" for m in inputs], [""] * len(only), [""] * len(fitted)],
                      values=[[None] * len(inputs), [err(m) for m in only], [err(m) for m in fitted]],
                      label="vertex error (mm)", row_titles=["input, registered", "spectrum only", "surface fit"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=25.0, help="training wall time per recipe")
    ap.add_argument("--n-train", type=int, default=1853)
    ap.add_argument("--n-test", type=int, default=100)
    ap.add_argument("--recipes", nargs="+", choices=["paper", "hearshape", "hearshape-exact"],
                    default=["paper", "hearshape", "hearshape-exact"])
    ap.add_argument("--fit-surface", type=int, default=10,
                    help="also fit each answer to its input's surface (superres --fit surface) on this many held-out shapes")
    ap.add_argument("--reevaluate", action="store_true",
                    help="no training: evaluate the last run's checkpoints in --out again (its training figures kept)")
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "coma_like"))
    args = ap.parse_args(argv)
    template = DATA / "coma" / "pose.mat"
    if not template.exists():
        print(f"skipped: {template} is not here", file=sys.stderr)
        return 0
    if args.quick:
        args.n_train, args.n_test, args.minutes, args.fit_surface = 60, 8, 0.3, min(args.fit_surface, 2)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.reevaluate:
        results = reevaluate(args, out)
    else:
        results = {recipe: run(recipe, args, out) for recipe in args.recipes}
    (out / "metrics.json").write_text(json.dumps(results, indent=1))
    print(json.dumps({r: {"shape_error": m["shape_error"], "unseen": {u: v["model"] for u, v in m.get("unseen", {}).items()}}
                      for r, m in results.items()}, indent=1))
    if not args.quick:
        write_doc(results, args)
    return 0


def write_doc(results: dict, args) -> None:
    e5 = lambda x: f"{x * 1e5:.2f}"  # noqa: E731
    cols = ["full", "1000", "500", "200"]
    any_m = next(iter(results.values()))
    lines = [
        BEGIN,
        f"`python benchmarks/coma_like.py --n-train {args.n_train} --n-test {args.n_test} --minutes {args.minutes:g} --recipes {' '.join(results)}`"
        + (f", evaluated again (`--reevaluate`) from that run's checkpoints on {machine()}." if args.reevaluate else f" on {machine()}."),
        "",
        f"{args.n_train} training shapes and a held-out subject of {any_m['n_test']}, deformed from the real CoMA face",
        "(3931 vertices) in metres; cubic FEM, k = 30. Each recipe trains the paper's network for "
        f"{args.minutes:g} minutes; " + "; ".join(
            f"{r}: {m['steps']} steps, {m['epochs']} epochs, spectra {m['seconds']['spectra'] / 60:.1f} min" for r, m in results.items()) + ".",
        "Seen: hearshape's decimation, whose other connectivities the hearshape recipe's training copies use;",
        "unseen: open3d's quadric decimation and vertex clustering, vertices permuted, shape moved rigidly.",
        "",
        "| shape error, x 1e-5 m^2 | full | 1000 | 500 | 200 | 500 / full | 200 / full |",
        "|---|---|---|---|---|---|---|",
    ]

    def row(label, errs, full):
        return (f"| {label} | " + " | ".join(e5(errs[c]) if c in errs else "-" for c in cols)
                + f" | {errs['500'] / full:.2f} | {errs['200'] / full:.2f} |")

    for recipe, m in results.items():
        se, full = m["shape_error"], m["shape_error"]["model"]["full"]
        lines.append(row(f"{recipe} recipe, seen remesher", se["model"], full))
        for name, u in m.get("unseen", {}).items():
            lines.append(row(f"{recipe} recipe, {name} (unseen)", {"full": full, **u["model"]}, full))
    m = next(iter(results.values()))
    se = m["shape_error"]
    lines.append(row("nearest neighbour, seen remesher", se["nearest_neighbour"], se["nearest_neighbour"]["full"]))
    for name, u in m.get("unseen", {}).items():
        nn_full = se["nearest_neighbour"]["full"]
        lines.append(row(f"nearest neighbour, {name} (unseen)", {"full": nn_full, **u["nearest_neighbour"]}, nn_full))
    if "area_loss" in m:
        for name, loss in [("seen remesher", m["area_loss"])] + [(f"{u} (unseen)", v["area_loss"]) for u, v in m.get("unseen", {}).items()]:
            lines.append(f"| area lost alone, {name} | - | " + " | ".join(e5(loss[c]) for c in cols[1:]) + " | - | - |")
    lines.append("| paper, CoMA, k = 30 (own remesher) | " + " | ".join(f"{PAPER['model'][c]:.2f}" for c in cols)
                 + f" | {1.71 / 1.61:.2f} | {2.13 / 1.61:.2f} |")
    lines.append("| paper, nearest neighbour | " + " | ".join(f"{PAPER['nearest_neighbour'][c]:.2f}" for c in cols)
                 + f" | {4.01 / 4.47:.2f} | {2.65 / 4.47:.2f} |")
    surf = m.get("unseen", {})
    if surf:
        lines += ["", "How far the unseen copies lie from the surface (mean over 8 test shapes; area and boundary length",
                  "over the full mesh's, mean distance between the surfaces over sqrt(area)):", "",
                  "| remesher | " + " | ".join(f"{r} vertices" for r in cols[1:]) + " |", "|---|---|---|---|"]
        for name, u in surf.items():
            lines.append(f"| {name} | " + " | ".join(
                "area {area_ratio:.3f}, boundary {boundary_ratio:.2f}, distance {distance:.4f}".format(**u["surface"][r]) for r in cols[1:]) + " |")
    fits = {r: m["surface_fit"] for r, m in results.items() if m.get("surface_fit")}
    if fits:
        n = next(iter(fits.values()))["n"]
        lines += ["", ""
                  + f"Fitted to the input's surface (`superres --fit surface`, hearshape.surface_fit), the first {n} held-out",
                  "shapes, x 1e-5 m^2; the spectrum-only answer on the same shapes beside it, and each over the",
                  "recipe's spectrum-only full-resolution error on them; seconds per fit in the last column:", "",
                  "| recipe, remesher | answer | full | 1000 | 500 | 200 | 500 / full | 200 / full | s |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for recipe, f in fits.items():
            full = f["spectrum_only"]["own"]["full"]
            for who in f["fitted"]:
                for label, errs in (("spectrum only", f["spectrum_only"][who]), ("surface fit", f["fitted"][who])):
                    sec = np.mean(list(f["seconds"][who].values())) if label == "surface fit" else None
                    lines.append(f"| {recipe}, {'seen' if who == 'own' else who} | {label} | " + " | ".join(e5(errs[c]) if c in errs else "-" for c in cols)
                                 + f" | {errs['500'] / full:.2f} | {errs['200'] / full:.2f} | " + (f"{sec:.1f}" if sec else "") + " |")
    lines.append(END)
    write_section("\n".join(lines), BEGIN, END, heading="The paper's model on a CoMA-like family")


if __name__ == "__main__":
    raise SystemExit(main())
