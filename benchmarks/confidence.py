"""How well a model's confidence tells its own family from everything else: AUROC of the cycle residual
and of the latent distance; writes its section of docs/benchmarks.md.

    python benchmarks/confidence.py [--model runs/demo/model.ckpt]

In-family: the held-out spectra of the demo's synthetic family (the test split, never trained on),
and the same shapes remeshed to 500 and 200 vertices. Out-of-family: the real meshes of
../shared/data (FAUST bodies, the SMAL horse, lion, cat, camel frames, CoMA faces, ShapeNet objects,
the isospectralization tutorial's closed shapes), and two synthetic families the model never saw
(ellipsoids with axes from 1.5:1 to 3:1, and spheres with fine random bumps). Every out-of-family
shape is scored twice: as it is, and scaled to the family's mean area, where raw eigenvalue size
gives nothing away. AUROC is the probability that an out-of-family shape scores higher than an
in-family one (1: perfect, 0.5: chance).

    python benchmarks/confidence.py --points-model runs/demo/pointcloud.ckpt [--points-data demo|scans] [--point-samples 1]

does the same for a point-cloud model and point clouds (its own section): Poisson-disk samples, one-view
and three-view scans of the held-out family and of every out-of-family shape, ranked among the held-out
point clouds of the checkpoint's calibration (recomputed from the data it trained on, ``--points-data``:
the demo's, or benchmarks/scans.py's mix of samples and scans, where a checkpoint predates it), and
beside it how many the spectra's reference (what every point cloud was ranked against before) flagged.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scans import point_inputs  # noqa: E402
from spectra import DATA, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- confidence:begin -->", "<!-- confidence:end -->"
POINTS_MARKERS = {data: (f"<!-- confidence-{tag}:begin -->", f"<!-- confidence-{tag}:end -->")  # a section for each --points-data
                  for data, tag in (("demo", "points"), ("scans", "points-scans"))}


def auroc(inside: np.ndarray, outside: np.ndarray) -> float:
    """P(outside > inside) + P(tie) / 2, the Mann-Whitney statistic."""
    inside, outside = np.asarray(inside, float), np.asarray(outside, float)
    greater = (outside[:, None] > inside[None]).mean()
    ties = (outside[:, None] == inside[None]).mean()
    return float(greater + ties / 2)


def real_meshes() -> list:
    import hearshape
    from hearshape.shapes import largest_component

    out = []
    for pattern in ("faust/*.off", "smal/*.off", "animals/*.off", "animals/camel_gallop/*.off", "shapenet/*.obj",
                    "spectral_tutorial/round_cuber*.ply", "spectral_tutorial/cube.off", "coma/*.mat", "coma/*.ply"):
        for path in sorted(DATA.glob(pattern)):
            try:
                m = hearshape.repair(hearshape.load(path))
                m = largest_component(m)[0]  # pieces, or parts that meet at a vertex (a ShapeNet bowl, repaired)
                out.append((path.relative_to(DATA).as_posix(), m))
            except hearshape.HearshapeError as exc:
                print(f"skipped {path.name}: {exc}", file=sys.stderr)
    return out


def other_families(n: int = 12) -> list:
    from hearshape.shapes import Mesh, icosphere

    rng = np.random.default_rng(7)
    s = icosphere(3)
    out = []
    for i in range(n):
        axes = np.sort(rng.uniform(1, 3, 3))[::-1] * [1, 1, 1 / 1.5]
        out.append((f"ellipsoid {i}", Mesh(s.verts * axes, s.faces)))
        bumps = 1 + 0.08 * np.sin(9 * s.verts[:, 0] + rng.uniform(0, 6)) * np.sin(9 * s.verts[:, 1] + rng.uniform(0, 6))
        out.append((f"bumpy sphere {i}", Mesh(s.verts * bumps[:, None], s.faces)))
    return out


def measure(model, data, outside: list) -> tuple[list, dict]:
    """The in-family rows (name, n, median cycle residual, fraction beyond the 99th percentile) and, for
    the out-of-family shapes as they are and scaled to the family's area, their scores
    ``{how: {"cycle": [...], "latent": [...], "in_cycle": [...], "in_latent": [...]}}``."""
    import hearshape
    from hearshape.shapes import Mesh

    inside = {"held-out, full": data.evals["test"]}
    for res in ("500", "200"):
        inside[f"held-out, {res} vertices"] = data.evals[f"test_{res}"]
    family_area = float(np.mean([Mesh(v, data.collection.faces).area for v in data.collection.train[:50]]))
    rows, scores_in = [], {"cycle": [], "latent": []}
    scores_out = {"as it is": {"cycle": [], "latent": []}, "scaled to the family's area": {"cycle": [], "latent": []}}
    for name, evals in inside.items():
        conf = [model.confidence(lam) for lam in evals]
        scores_in["cycle"] += [c["cycle_residual"] for c in conf]
        scores_in["latent"] += [c["latent_distance"] for c in conf]
        rows.append((name, len(conf), np.median([c["cycle_residual"] for c in conf]), np.mean([c["beyond_99th"] for c in conf])))
    for name, mesh in outside:
        for how in scores_out:
            m = mesh if how == "as it is" else Mesh(mesh.verts * np.sqrt(family_area / mesh.area), mesh.faces)
            try:
                c = model.confidence(m)
            except hearshape.HearshapeError as exc:
                print(f"skipped {name}: {exc}", file=sys.stderr)
                continue
            scores_out[how]["cycle"].append(c["cycle_residual"])
            scores_out[how]["latent"].append(c["latent_distance"])
    for s in scores_out.values():
        s["in_cycle"], s["in_latent"] = scores_in["cycle"], scores_in["latent"]
    return rows, scores_out


#: the point inputs of benchmarks/scans.py this measures (noiseless), and their rows' names here
POINT_KINDS = {"full samples": "samples", "1-view scan, noise 0%": "1-view scans", "3-view scan, noise 0%": "3-view scans"}


def measure_points(model, data, outside: list) -> tuple[list, list]:
    """In-family rows (kind, n, flagged) and out-of-family rows (how, kind, n, AUROC of the cycle
    residual and of the code distance, flagged, flagged against the spectra's reference)."""
    from hearshape.shapes import Mesh

    c = data.collection
    n = c.train_points.shape[1]
    spectra_q99 = float(np.quantile(model.calibration["heldout_cycle_residual"], 0.99))

    def scores(points) -> tuple[float, float, bool, bool]:
        f = model.confidence(points)
        cycle = np.inf if f["cycle_residual"] is None else f["cycle_residual"]
        return cycle, f["latent_distance"], f["beyond_99th"], bool(cycle > spectra_q99)

    inside: dict[str, list] = {}
    for i in range(len(c.test)):
        for name, pts in point_inputs(Mesh(c.test[i], c.faces), n, i, noises=(0.0,)).items():
            inside.setdefault(POINT_KINDS[name], []).append(scores(pts))
    family_area = float(np.mean([Mesh(v, c.faces).area for v in c.train[:50]]))
    out: dict[tuple, list] = {}
    for j, (name, mesh) in enumerate(outside):
        for how in ("as it is", "scaled to the family's area"):
            m = mesh if how == "as it is" else Mesh(mesh.verts * np.sqrt(family_area / mesh.area), mesh.faces)
            for name, pts in point_inputs(m, n, j, noises=(0.0,)).items():
                out.setdefault((how, POINT_KINDS[name]), []).append(scores(pts))
    rows_in = [(kind, len(v), np.mean([x[2] for x in v]), np.mean([x[3] for x in v])) for kind, v in inside.items()]
    rows_out = []
    for (how, kind), v in out.items():
        a, b = np.array(inside[kind], dtype=float), np.array(v, dtype=float)
        rows_out.append((how, kind, len(v), auroc(a[:, 0], b[:, 0]), auroc(a[:, 1], b[:, 1]), b[:, 2].mean(), b[:, 3].mean()))
    return rows_in, rows_out


def main_points(args, outside: list, real: list) -> None:
    import hearshape
    from hearshape.demo import demo_data

    model = hearshape.load_model(args.points_model)
    if not model.point_input:
        raise SystemExit(f"{args.points_model}: a dense model; --points-model takes a point-cloud one")
    options = {} if args.points_data == "demo" else {"point_sampling": "mixed", "scan_views": 3, "scan_noise": 0.005,
                                                     "point_samples": args.point_samples}
    data = demo_data(**options)
    recalibrated = "heldout_points_latent_distance" not in model.calibration
    if recalibrated:  # a checkpoint of before: its reference, from the data it trained on
        model.calibrate(**data.calibration_data(point_input=True))
    rows_in, rows_out = measure_points(model, data, outside)
    held = len(model.calibration["heldout_points_latent_distance"])
    trained = ("the demo's (`make demo`: Poisson-disk samples of the dataset)" if args.points_data == "demo" else
               f"benchmarks/scans.py's (samples and 1- to 3-view scans, {args.point_samples} a shape)")
    table_in = "\n".join(f"| {k} | {n} | {100 * f:.0f}% | {100 * g:.0f}% |" for k, n, f, g in rows_in)
    table_out = "\n".join(f"| {how}, {k} | {n} | {a:.3f} | {b:.3f} | {100 * f:.0f}% | {100 * g:.0f}% |" for how, k, n, a, b, f, g in rows_out)
    command = f"python benchmarks/confidence.py --points-model {args.points_model} --points-data {args.points_data}"
    command += f" --point-samples {args.point_samples}" if args.points_data == "scans" else ""
    begin, end = POINTS_MARKERS[args.points_data]
    section = f"""{begin}
`{command}` on {machine()}: a point-cloud model trained on {trained} point inputs; every point cloud
of 500 points, ranked among the checkpoint's {held} held-out point clouds{' (recomputed: the checkpoint predates them)' if recalibrated else ''}, and
flagged where its cycle residual or its code distance lies beyond their 99th percentile (what the
commands warn by); the last column, where its cycle residual lies beyond the held-out *spectra*'s
99th percentile (what every point cloud was ranked by before).

| in-family point clouds (held-out family) | n | flagged | flagged against the spectra |
|---|---|---|---|
{table_in}

| out-of-family point clouds ({len(outside)} shapes: {len(real)} real meshes, two synthetic families) | n | AUROC, cycle residual | AUROC, code distance | flagged | flagged against the spectra |
|---|---|---|---|---|---|
{table_out}
{end}"""
    write_section(section, begin, end, heading="Confidence for point clouds")
    print(section)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "runs" / "demo" / "model.ckpt"))
    ap.add_argument("--points-model", default=None, help="a point-cloud checkpoint: its point clouds' section instead")
    ap.add_argument("--points-data", choices=["demo", "scans"], default="demo", help="the data the point model trained on")
    ap.add_argument("--point-samples", type=int, default=1, help="with --points-data scans: the inputs drawn a shape")
    args = ap.parse_args()
    import hearshape

    if args.points_model is not None:
        if not Path(args.points_model).exists():
            raise SystemExit(f"{args.points_model}: no model; run make demo (or benchmarks/scans.py) first")
        real = real_meshes()
        main_points(args, real + other_families(), real)
        return
    if not Path(args.model).exists():
        raise SystemExit(f"{args.model}: no model; run make demo first")
    model = hearshape.load_model(args.model)
    from hearshape.demo import demo_data

    data = demo_data()
    real = real_meshes()
    outside = real + other_families()
    rows, scores_out = measure(model, data, outside)
    table = "\n".join(f"| {n} | {k} | {r:.3g} | {100 * b:.0f}% |" for n, k, r, b in rows)
    aurocs = "\n".join(
        f"| {how} | {len(s['cycle'])} | {auroc(s['in_cycle'], s['cycle']):.3f} | {auroc(s['in_latent'], s['latent']):.3f} | "
        f"{np.median(s['cycle']):.3g} |"
        for how, s in scores_out.items())
    section = f"""{BEGIN}
`python benchmarks/confidence.py` on {machine()}; the demo model (`make demo`), its held-out family
against {len(outside)} shapes it never saw ({len(real)} real meshes of ../shared/data and two
synthetic families).

| in-family spectra | n | median cycle residual | beyond the 99th percentile |
|---|---|---|---|
{table}

| out-of-family shapes | n | AUROC, cycle residual | AUROC, latent distance | median cycle residual |
|---|---|---|---|---|
{aurocs}

(goal: AUROC at least 0.95.)
{END}"""
    write_section(section, BEGIN, END, heading="Confidence: does the model know what it does not know?")
    print(section)


if __name__ == "__main__":
    main()
