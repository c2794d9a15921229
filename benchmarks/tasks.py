"""The tasks on the demo's held-out subject, side by side with their baselines; writes docs/benchmarks.md's section.

    python benchmarks/tasks.py [--models runs/demo] [--n-iso 4] [--iso-steps 100] [--pairs 8] [--latent-steps 120] [--quick]

Uses the demo's dataset (SyntheticShapes 600/48, cubic FEM, k = 30) and its two models (from
``--models`` when ``make demo`` wrote them, else trained here exactly as the demo trains them):

- shape from spectrum: hearshape's one forward pass against isospectralization from the template
  (the mean training shape; stages k = 10, 20, 30, ``--iso-steps`` Adam steps each) and against
  hearshape followed by an isospectral polish (k = 30, 30 steps) or by its latent refinement (the
  code z optimized from pi(lam), k = 30, ``--latent-steps`` steps): the Table-1 shape error, the
  spectral error of the result's own cubic FEM spectrum, and seconds per shape;
- matching: pairs of held-out shapes remeshed to 1000 and 500 vertices (the true map is known: the
  same point of the sphere), hearshape through the template with and without ZoomOut, the
  nearest-neighbour model through the same pipeline, descriptors alone and a descriptor functional
  map with ZoomOut; Princeton geodesic errors;
- style transfer on pairs of held-out shapes whose true result is known by construction (the style
  donor's identity parameters with the pose donor's expression);
- super-resolution and point-cloud spectra, as ``hearshape test`` reports them.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import ADAM, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- tasks:begin -->", "<!-- tasks:end -->"


def models(args, data, out: Path):
    from hearshape.demo import train_demo_models
    from hearshape.training import load_model

    src = Path(args.models)
    if (src / "model.ckpt").exists() and (src / "pointcloud.ckpt").exists():
        try:
            return load_model(src / "model.ckpt"), load_model(src / "pointcloud.ckpt"), f"{src}/model.ckpt and pointcloud.ckpt"
        except Exception as exc:  # an older demo's checkpoint: train afresh
            print(f"not using {src}: {exc}", file=sys.stderr)
    steps = 300 if args.quick else 2000
    dense, points = train_demo_models(data, steps=steps, out=out, progress=False)
    return dense, points, f"trained here, {steps} steps each"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default=str(ROOT / "runs" / "demo"))
    ap.add_argument("--n-iso", type=int, default=4)
    ap.add_argument("--iso-steps", type=int, default=100)
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--latent-steps", type=int, default=120, help="Adam steps of the latent refinement (k = 30)")
    ap.add_argument("--quick", action="store_true", help="a small run that checks the script (no doc update)")
    args = ap.parse_args(argv)
    if args.quick:
        args.n_iso, args.iso_steps, args.pairs, args.latent_steps = 1, 3, 2, 3

    import torch
    from scipy.spatial import cKDTree

    from hearshape.demo import demo_data
    from hearshape.evaluate import NearestNeighbour, evaluate, shape_error, spectrum_error
    from hearshape.plugins.datasets.synthetic import N_IDENTITY, fibonacci_sphere
    from hearshape.plugins.tasks.match import cumulative_curve, geodesic_errors
    from hearshape.tasks import EditSpectrum, Isospectralize, Match, StyleTransfer
    from hearshape.shapes import Mesh
    from hearshape.spectrum import spectrum

    out = ROOT / "benchmarks" / "results" / "tasks"
    out.mkdir(parents=True, exist_ok=True)
    n_train, n_test = (120, 8) if args.quick else (600, 48)
    data = demo_data(n_train, n_test)
    dense, points, source = models(args, data, out)
    c = data.collection
    torch.set_num_threads(1)
    res: dict = {"models": source}

    # -- shape from spectrum: one forward pass against optimization ------------------------------------
    faces, lam = c.faces, data.evals["test"]
    own = lambda v: spectrum(Mesh(v, faces), "CubicFEM", k=30).eigenvalues  # noqa: E731
    rows = {"hearshape": [], "isospectralization": [], "hearshape + polish": [], "hearshape + latent refinement": []}
    template = Mesh(c.train[data._train_idx].mean(0), faces)
    for i in range(args.n_iso):
        t = time.perf_counter()
        for _ in range(20):
            rec = dense.recover(lam[i])[0]
        t_net = (time.perf_counter() - t) / 20
        rows["hearshape"].append((shape_error(rec[None], c.test[i:i + 1]), spectrum_error(own(rec)[None], lam[i:i + 1]), t_net))
        r = Isospectralize("CubicFEM", stages=[10, 20, 30], steps=args.iso_steps, **ADAM)(None, lam[i], template)
        iso, info = r.shape, r.info
        rows["isospectralization"].append((shape_error(iso.verts[None], c.test[i:i + 1]), info["spectral_error_after"], info["seconds"]))
        r = Isospectralize("CubicFEM", stages=[30], steps=30, **ADAM)(None, lam[i], Mesh(rec, faces))
        pol, info = r.shape, r.info
        rows["hearshape + polish"].append((shape_error(pol.verts[None], c.test[i:i + 1]), info["spectral_error_after"],
                                           t_net + info["seconds"]))
        r = Isospectralize("CubicFEM", stages=[30], steps=args.latent_steps, mode="latent")(dense, lam[i])
        rows["hearshape + latent refinement"].append((shape_error(r.shape.verts[None], c.test[i:i + 1]),
                                                      r.info["spectral_error_after"], t_net + r.info["seconds"]))
        print(i, {k: v[-1] for k, v in rows.items()}, flush=True)
    res["recovery"] = {k: dict(zip(("shape_error", "spectral_error", "seconds"), np.mean(v, axis=0).tolist())) for k, v in rows.items()}
    res["recovery"]["template"] = {"shape_error": shape_error(np.repeat(template.verts[None], args.n_iso, 0), c.test[:args.n_iso]),
                                   "spectral_error": spectrum_error(own(template.verts)[None], lam[:args.n_iso])}
    res["iso_steps"] = 3 * args.iso_steps
    res["latent_steps"] = args.latent_steps

    # -- matching -------------------------------------------------------------------------------------------
    truth = cKDTree(fibonacci_sphere(500)).query(fibonacci_sphere(1000))[1]
    nn = NearestNeighbour(data.evals["train"][data._train_idx], c.train[data._train_idx])
    class NearestAnswer:  # the nearest neighbour answers shape_of(mesh) as the model would
        def shape_of(self, mesh):
            return nn.recover(dense.spectrum_of(mesh)[None])[0]

    methods = {
        "hearshape": (Match(refine=False), dense),
        "hearshape + ZoomOut": (Match(), dense),
        "nearest-neighbour model + ZoomOut": (Match(), NearestAnswer()),
        "descriptors (HKS + WKS)": (Match(method="descriptors"), None),
        "functional map + ZoomOut": (Match(method="fmap"), None),
    }
    errs = {name: [] for name in methods}
    seconds = {name: 0.0 for name in methods}
    for p in range(args.pairs):
        a, b = c.test_remeshed["1000"][p], c.test_remeshed["500"][(p + 1) % len(c.test)]
        for name, (m, model) in methods.items():
            t = time.perf_counter()
            # the nearest neighbour is no SpectralModel: it goes past the model check of Match.__call__
            run = m if not isinstance(model, NearestAnswer) else functools.partial(type(m).__call__.__wrapped__, m)
            p2p = run(model, a, b)["p2p"]
            seconds[name] += time.perf_counter() - t
            errs[name].append(geodesic_errors(p2p, truth, b))
    res["matching"] = {}
    curves = {}
    for name, e in errs.items():
        e = np.concatenate(e)
        curves[name] = cumulative_curve(e)
        res["matching"][name] = {"mean": float(e.mean()), "under_0.05": float((e < 0.05).mean()),
                                 "under_0.1": float((e < 0.1).mean()), "seconds": seconds[name] / args.pairs}
    _plot_curves(curves, out / "matching.png")

    # -- style transfer ---------------------------------------------------------------------------------------
    train_t, test_t = data.parameters()
    st = {"style transfer": [], "pose donor's recovery": [], "style donor's recovery": []}
    transfer = StyleTransfer()
    for p in range(args.pairs):
        # pose donor: a held-out shape at 1000 vertices; style donor: a training identity, in its own random mesh
        i, j = p, int(data._train_idx[(7 * p) % len(data._train_idx)])
        want = data.generate(np.concatenate([train_t[j][:N_IDENTITY], test_t[i][N_IDENTITY:]])[None])
        pose, style = c.test_remeshed["1000"][i], c.train_alt[j]
        shape = transfer(dense, pose, style).shape
        st["style transfer"].append(shape_error(shape.verts[None], want))
        st["pose donor's recovery"].append(shape_error(dense.recover(lam[i])[0][None], want))
        st["style donor's recovery"].append(shape_error(dense.recover(data.evals["train"][j])[0][None], want))
    res["style_transfer"] = {k: float(np.mean(v)) for k, v in st.items()}

    # -- an edit of the spectrum, as an explorer makes one per slider move ------------------------------------
    times = []
    for r in range(50):
        t = time.perf_counter()
        EditSpectrum(scale=[f"0:10*{1 + 0.002 * r}"])(dense, lam[0])
        times.append(time.perf_counter() - t)
    res["edit_ms"] = 1e3 * float(np.median(times))

    # -- super-resolution and point clouds, as hearshape test reports them ----------------------------------------
    m = evaluate(dense, data, point_model=points)
    res["superres"], res["spectrum_error"] = m["shape_error"], m["spectrum_error"]
    (out / "tasks.json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))
    if not args.quick:
        write_doc(res, args)
    return 0


def _plot_curves(curves, path) -> None:
    from hearshape.figures import matching_curves_figure

    matching_curves_figure(curves, path, title="Matching 1000- to 500-vertex remeshes")


def write_doc(r: dict, args) -> None:
    rec = r["recovery"]
    net = rec["hearshape"]["seconds"]
    lines = [
        BEGIN,
        f"`python benchmarks/tasks.py --n-iso {args.n_iso} --iso-steps {args.iso_steps} --pairs {args.pairs}` on "
        f"{machine()}; models: {r['models']}; torch 1 thread.",
        "",
        f"**Shape from spectrum against optimization** ({args.n_iso} held-out shapes, 642 vertices, cubic FEM k = 30; "
        f"isospectralization from the mean training shape, {r['iso_steps']} Adam steps in stages k = 10, 20, 30, where "
        f"the reference runs 2000 per stage; the polish: 30 vertex steps at k = 30; the latent refinement: "
        f"{r['latent_steps']} steps on the code at k = 30):",
        "",
        "| method | shape error | spectral error | seconds per shape | x hearshape's time |",
        "|---|---|---|---|---|",
        f"| start: the template (mean training shape) | {rec['template']['shape_error']:.4g} | {rec['template']['spectral_error']:.3f} | | |",
    ]
    for name in ("hearshape", "isospectralization", "hearshape + polish", "hearshape + latent refinement"):
        v = rec[name]
        lines.append(f"| {name} | {v['shape_error']:.4g} | {v['spectral_error']:.3f} | {v['seconds']:.4g} | {v['seconds'] / net:,.0f}x |")
    lines += [
        "",
        f"**Matching** ({args.pairs} pairs of different held-out shapes, 1000 to 500 vertices; Princeton protocol: geodesic "
        "error over sqrt(area); the truth is the nearest vertex to the same sphere point). Cumulative curves: "
        "`benchmarks/results/tasks/matching.png`.",
        "",
        "| method | mean error | under 0.05 | under 0.1 | seconds per pair |",
        "|---|---|---|---|---|",
    ]
    for name, v in r["matching"].items():
        lines.append(f"| {name} | {v['mean']:.4f} | {v['under_0.05']:.3f} | {v['under_0.1']:.3f} | {v['seconds']:.2f} |")
    st = r["style_transfer"]
    lines += [
        "",
        f"**Style transfer** ({args.pairs} pairs: a held-out pose donor at 1000 vertices, a training shape's identity as the "
        "style donor, in its own random mesh; the truth is the family's shape with the style donor's identity and the pose "
        "donor's expression): shape error against it.",
        "",
        "| result | shape error |",
        "|---|---|",
    ] + [f"| {k} | {v:.4g} |" for k, v in st.items()]
    se = r["superres"]
    cols = list(se["model"])
    lines += [
        "",
        "**Super-resolution** (all held-out shapes; spectra from the remeshed copies, truth at full resolution):",
        "",
        "| from | " + " | ".join(cols) + " |",
        "|---|" + "---|" * len(cols),
        "| hearshape | " + " | ".join(f"{se['model'][c]:.4g}" for c in cols) + " |",
        "| nearest neighbour | " + " | ".join(f"{se['nearest_neighbour'][c]:.4g}" for c in cols) + " |",
        "",
        "**Point-cloud spectra** (sum over k of relative errors): "
        + ", ".join(f"{k.replace('_', ' ')} {v:.3f}" for k, v in r["spectrum_error"].items()) + ".",
        "",
        f"**Edit a spectrum** (`EditSpectrum`: check, scale a band, one forward pass): {r['edit_ms']:.2f} ms per edit, median of 50.",
        END,
    ]
    write_section("\n".join(lines), BEGIN, END, heading="Tasks against their baselines")


if __name__ == "__main__":
    raise SystemExit(main())
