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
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import DATA, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- confidence:begin -->", "<!-- confidence:end -->"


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
                if m.components().max() > 0:
                    m = largest_component(m)[0]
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "runs" / "demo" / "model.ckpt"))
    args = ap.parse_args()
    import hearshape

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
