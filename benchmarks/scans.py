"""Spectra from scans: the point-cloud model trained on scans against the point-cloud Laplacian and
reconstruction + cubic FEM, from full samples and from one- and three-view scans with and without
depth noise; writes its section of docs/benchmarks.md.

    python benchmarks/scans.py [--family demo|coma] [--n-eval 12] [--steps 2000] [--transform standardize] [--lr-schedule cosine] [--point-samples 1] [--seed S] [--fit-prior 0.3] [--print-only]

``--family demo``: the demo's synthetic family (600 training shapes); ``--family coma``: the
CoMA-like family on the real face (600 training shapes, 40 held out, cubic FEM, as in
benchmarks/coma_like.py). A PointNet model trained with
``point_sampling="mixed"`` (per input, Poisson-disk samples or a scan of 1 to 3 random views with
0.5% depth noise; ``--point-samples`` such inputs for each training shape, one at random each time
the shape is batched) for ``--steps`` steps. On ``--n-eval`` held-out shapes, each input (500 Poisson-disk samples; a
one-view and a three-view scan, at noise 0 and 0.5% of the shape's size) gets a spectrum by five
routes: the model's rho(E(P)); rho at the code fitted to the points (``estimate-spectrum --fit
surface``: :func:`hearshape.surface_fit.fit_surface`), without the code prior and with
``--fit-prior``; the PointCloudLaplacian of the same points; and CubicFEM of the
mesh that ``hearshape.reconstruct`` rebuilds from them, beside the nearest neighbour (the spectrum
of the training shape nearest to the points in Chamfer distance). The model is the demo's point-cloud
recipe unless told: rho learns standardized spectra (the face's raw eigenvalues reach about 1e4
m^-2) and the learning rate decays (cosine, 1e-3 to 1e-5). Error: the sum over k of relative errors
against the true surface's cubic FEM spectrum.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import machine, write_section  # noqa: E402

MARKERS = {"demo": ("<!-- scans:begin -->", "<!-- scans:end -->"),
           "coma": ("<!-- scans-coma:begin -->", "<!-- scans-coma:end -->")}
FAMILY = {"demo": "the demo family", "coma": "the CoMA-like face"}


def point_inputs(mesh, n: int, seed: int, noises=(0.0, 0.005)) -> dict:
    """The point clouds a user brings of ``mesh``, by name: ``n`` Poisson-disk samples, and one-view and
    three-view scans (cameras drawn from ``seed``) with each depth noise of ``noises``, resampled to ``n``."""
    import hearshape
    from hearshape.shapes import PointCloud

    inputs = {"full samples": hearshape.sample(mesh, n, seed=seed)}
    for views in (1, 3):
        for noise in noises:
            s = hearshape.scan(mesh, views=np.random.default_rng(seed).standard_normal((views, 3)), resolution=96,
                               noise=noise, seed=seed)
            idx = np.random.default_rng(seed).choice(s.n_points, n, replace=s.n_points < n)
            inputs[f"{views}-view scan, noise {100 * noise:g}%"] = PointCloud(s.points[idx])
    return inputs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=sorted(MARKERS), default="demo")
    ap.add_argument("--n-eval", type=int, default=12)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--transform", choices=["raw", "log", "standardize"], default="standardize", help="what rho learns")
    ap.add_argument("--lr-schedule", choices=["constant", "cosine"], default="cosine")
    ap.add_argument("--point-samples", type=int, default=1, help="point inputs drawn per training shape")
    ap.add_argument("--seed", type=int, default=None, help="the network's seed (its start and batch order; default: the data's)")
    ap.add_argument("--fit-prior", type=float, default=0.3, help="the code prior's weight of the second fitted route")
    ap.add_argument("--print-only", action="store_true", help="print the section, leave docs/benchmarks.md alone")
    args = ap.parse_args()
    import hearshape
    from hearshape.surface_fit import check_fit_prior

    check_fit_prior(args.fit_prior, "--fit-prior")  # before the training, not after it
    from hearshape.demo import train
    from hearshape.evaluate import NearestNeighbour, shape_error, spectrum_error
    from hearshape.shapes import Mesh
    from hearshape.surface_fit import fit_surface

    points = {"point_sampling": "mixed", "scan_views": 3, "scan_noise": 0.005, "point_samples": args.point_samples}
    if args.family == "coma":
        from coma_like import face_family

        data = face_family(600, 40, **points)
    else:
        from hearshape.demo import demo_data

        data = demo_data(**points)
    out = Path(f"runs/bench-scans-{args.family}")
    out.mkdir(parents=True, exist_ok=True)
    model = train(data, encoder="PointNetEncoder", max_steps=args.steps, out=out, name="scans", progress=False,
                  spectrum_transform=args.transform, lr_schedule=args.lr_schedule, seed=args.seed)
    c = data.collection
    nn = NearestNeighbour(data.evals["train"], c.train)
    n_points = c.train_points.shape[1]
    k = data.k
    rows: dict[str, dict[str, list[float]]] = {}
    shapes: dict[str, dict[str, list[float]]] = {}  # each route's shape error, D of its code against the truth
    fitted = f"model + fit, prior {args.fit_prior:g}"
    for i in range(args.n_eval):
        mesh = Mesh(c.test[i], c.faces)
        truth = data.evals["test"][i]
        inputs = point_inputs(mesh, n_points, i)
        for name, pts in inputs.items():
            r = rows.setdefault(name, {"model": [], "model + fit": [], fitted: [], "point-cloud Laplacian": [],
                                       "reconstruction + CubicFEM": [], "nearest neighbour": []})
            code = model.code_of(pts)  # E(P), once: the one pass's spectrum and shape, and both fits' start
            r["model"].append(spectrum_error(model.spectrum_of_code(code)[None], truth[None]))
            g = shapes.setdefault(name, {m: [] for m in ("model", "model + fit", fitted)})
            g["model"].append(shape_error(model.vertices_of(code)[None], c.test[i][None]))
            for route, prior in (("model + fit", 0.0), (fitted, args.fit_prior)):
                found = fit_surface(model, pts, code, prior=prior)
                r[route].append(spectrum_error(model.spectrum_of_code(found.code)[None], truth[None]))
                g[route].append(shape_error(found.vertices[None], c.test[i][None]))
            r["nearest neighbour"].append(spectrum_error(nn.estimate_spectrum(pts.points[None]), truth[None]))
            pcl = hearshape.spectrum(pts, "PointCloudLaplacian", k=k).eigenvalues
            r["point-cloud Laplacian"].append(spectrum_error(pcl[None], truth[None]))
            try:
                rebuilt = hearshape.reconstruct(pts, depth=7)
                fem = hearshape.spectrum(rebuilt, "CubicFEM", k=k).eigenvalues
                r["reconstruction + CubicFEM"].append(spectrum_error(fem[None], truth[None]))
            except hearshape.HearshapeError as exc:
                print(f"shape {i}, {name}: reconstruction failed: {exc}", file=sys.stderr)
        print(i, {n: {m: round(float(np.mean(v)), 3) for m, v in r.items()} for n, r in rows.items()}, flush=True)
    routes = ("model", "model + fit", fitted)
    base = {m: float(np.mean(rows["full samples"][m])) for m in routes}
    table = "\n".join(
        f"| {name} | " + " | ".join(f"{np.mean(v):.3g}" for v in r.values()) + " | "
        + " / ".join(f"{np.mean(r[m]) / base[m]:.2f}x" for m in routes) + " |"
        for name, r in rows.items())
    one = {m: float(np.mean(rows["1-view scan, noise 0%"][m])) / base[m] for m in routes}
    shape_table = "\n".join(f"| {name} | " + " | ".join(f"{np.mean(v):.3g}" for v in g.values()) + " |" for name, g in shapes.items())
    begin, end = MARKERS[args.family]
    seed = "" if args.seed is None else f" --seed {args.seed}"
    section = f"""{begin}
`python benchmarks/scans.py --family {args.family} --n-eval {args.n_eval} --steps {args.steps} --transform {args.transform} --lr-schedule {args.lr_schedule} --point-samples {args.point_samples}{seed} --fit-prior {args.fit_prior:g}` on {machine()}: a PointNet model of {FAMILY[args.family]} trained on a mix of Poisson-disk
samples and 1- to 3-view scans with 0.5% depth noise, {args.point_samples} drawn per training shape (rho's target spectra: {args.transform}; learning rate: {args.lr_schedule}); the sum over k = {k} of relative eigenvalue errors on {args.n_eval} held-out shapes, mean,
{n_points} points per input.

| input | model rho(E(P)) | model + fit | {fitted} | point-cloud Laplacian | reconstruction + CubicFEM | nearest neighbour | against full samples (model / + fit / + prior) |
|---|---|---|---|---|---|---|---|
{table}

The model errs {one["model"]:.2f}x on one-view scans what it errs on full samples (goal at most 1.2x);
fitted to the points, {one["model + fit"]:.2f}x, and with the code prior {one[fitted]:.2f}x (each against its own full-sample error).

The shapes of the same codes (`recover --points`, with `--fit surface` and `--fit_prior`): the mean
squared distance of the decoded vertices to the truth's, in the template's correspondence:

| input | D(E(P)) | fitted | fitted, prior {args.fit_prior:g} |
|---|---|---|---|
{shape_table}
{end}"""
    if not args.print_only:
        write_section(section, begin, end, heading=f"Spectra from scans, {FAMILY[args.family]}")
    print(section)


if __name__ == "__main__":
    main()
