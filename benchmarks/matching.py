"""Matching on real pairs whose correspondence is known: hearshape's functional maps (pyfmaps' pipeline
on hearshape's eigenpairs) against pyfmaps' own pipeline on the same inputs, and the descriptor
baseline; writes its section of docs/benchmarks.md and a figure.

    python benchmarks/matching.py [--pyfm-landmarks PATH] [--quick] [--k-final K] [--faust-pairs 4]

FAUST: pairs of the registered bodies of ../shared/data/faust (one connectivity, so vertex i of one
is vertex i of the other), the first remeshed by open3d's quadric decimation to 3000 vertices and
the second by hearshape's remesher to 2500, so no vertex is shared; the truth of a vertex of the
first remesh is its nearest original vertex's twin on the second body, taken to its nearest vertex
of the second remesh. With landmarks: 5 farthest-point vertices of the first remesh and their
truth. Error: the Princeton protocol, geodesic distance on the second remesh between the matched
and the true vertex, over sqrt(area); mean and the fraction under 0.05.

Lion to cat (../shared/data/animals, 5000 and 7207 vertices, not isometric): pyfmaps publishes 20
landmark pairs for this pair (cat vertex, lion vertex, its examples/data/landmarks.txt), which
hearshape does not ship; given with ``--pyfm-landmarks``, the error is measured at them (the first
5 used as landmarks, the other 15 held out), a sparse stand-in for the dense ground truth.

pyfmaps' own pipeline is its documented example: its own cotangent Laplacian with lumped mass, 100
WKS energies keeping every 5th, a 35 x 35 map with weights 1 / 1e-2 / 1e-1 / 0 (descriptors,
Laplacian commutativity, descriptor commutativity, orientation), then 15 ZoomOut steps.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import DATA, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- matching:begin -->", "<!-- matching:end -->"
FAUST_PAIRS = [("tr_reg_000", "tr_reg_043"), ("tr_reg_000", "tr_reg_089"), ("tr_reg_043", "tr_reg_090"),
               ("tr_reg_089", "tr_reg_090")]


def pyfm_reference(a, b, landmarks=None) -> np.ndarray:
    """pyfmaps' documented pipeline on its own Laplacian: each vertex of ``a`` to a vertex of ``b``."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    mesh1 = TriMesh(np.asarray(b.verts), np.asarray(b.faces), area_normalize=True, center=True)
    mesh2 = TriMesh(np.asarray(a.verts), np.asarray(a.faces), area_normalize=True, center=True)
    fm = FunctionalMapping(mesh1, mesh2)
    fm.preprocess(n_descr=100, descr_type="WKS", landmarks=None if landmarks is None else landmarks[:, ::-1],
                  subsample_step=5, k_process=200)
    fm.fit(K=(35, 35), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=0)
    return np.asarray(fm.get_p2p(FM=fm.zoomout_refine(FM=fm.FM_12, nit=15)), dtype=np.int64)


def farthest_points(mesh, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    idx = [int(rng.integers(len(mesh.verts)))]
    d = np.linalg.norm(mesh.verts - mesh.verts[idx[0]], axis=1)
    for _ in range(n - 1):
        idx.append(int(d.argmax()))
        d = np.minimum(d, np.linalg.norm(mesh.verts - mesh.verts[idx[-1]], axis=1))
    return np.asarray(idx)


def faust_pair(first: str, second: str, n_a: int, n_b: int):
    """The two remeshes and the true map between them."""
    from scipy.spatial import cKDTree

    import hearshape
    from hearshape.remesh import remesh

    A, B = (hearshape.load(DATA / "faust" / f"{n}.off") for n in (first, second))
    a, b = remesh(A, n_a, "open3d-quadric"), remesh(B, n_b, "hearshape")
    truth = cKDTree(b.verts).query(B.verts[cKDTree(A.verts).query(a.verts)[1]])[1]
    return a, b, truth


def methods(k_final: int | None = None):
    from hearshape.tasks import Match

    opts = {} if k_final is None else {"k_final": k_final}
    return {
        "hearshape fmap": lambda a, b, lm: Match(method="fmap", **opts)(None, a, b)["p2p"],
        "hearshape fmap, 5 landmarks": lambda a, b, lm: Match(method="fmap", **opts)(None, a, b, landmarks=lm)["p2p"],
        "pyfmaps' pipeline": lambda a, b, lm: pyfm_reference(a, b),
        "pyfmaps' pipeline, 5 landmarks": lambda a, b, lm: pyfm_reference(a, b, lm),
        "descriptors (HKS + WKS)": lambda a, b, lm: Match(method="descriptors")(None, a, b)["p2p"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pyfm-landmarks", default=None, help="pyfmaps' examples/data/landmarks.txt (cat, lion), if you have it")
    ap.add_argument("--quick", action="store_true", help="one FAUST pair at 1000 / 800 vertices (no doc update)")
    ap.add_argument("--k-final", type=int, default=None, help="hearshape's --k_final (default: Match's own); given, no doc update")
    ap.add_argument("--faust-pairs", type=int, default=len(FAUST_PAIRS), help="how many FAUST pairs; fewer, no doc update")
    args = ap.parse_args(argv)
    import hearshape
    from hearshape.figures import correspondence_figure
    from hearshape.plugins.tasks.match import geodesic_errors

    out = ROOT / "benchmarks" / "results" / "matching"
    out.mkdir(parents=True, exist_ok=True)
    pairs = FAUST_PAIRS[:1] if args.quick else FAUST_PAIRS[:args.faust_pairs]
    partial = args.quick or args.k_final is not None or len(pairs) < len(FAUST_PAIRS)
    n_a, n_b = (1000, 800) if args.quick else (3000, 2500)
    res: dict = {"faust": {}, "lion_cat": {}}
    errors: dict[str, list] = {}
    for first, second in pairs:
        a, b, truth = faust_pair(first, second, n_a, n_b)
        lm_a = farthest_points(a, 5)
        lm = np.stack([lm_a, truth[lm_a]], axis=1)
        held = np.setdiff1d(np.arange(len(a.verts)), lm_a)
        for name, run in methods(args.k_final).items():
            t = time.perf_counter()
            p2p = run(a, b, lm)
            seconds = time.perf_counter() - t
            e = geodesic_errors(p2p[held], truth[held], b)
            errors.setdefault(name, []).append(e)
            res["faust"].setdefault(name, []).append({"pair": [first, second], "mean": float(e.mean()), "seconds": seconds})
            print(first, second, name, round(float(e.mean()), 4), f"{seconds:.1f}s", flush=True)
            if name == "hearshape fmap" and (first, second) == pairs[0] and not partial:
                correspondence_figure(a, b, p2p, out / "faust_pair.png")
    if args.pyfm_landmarks:
        from hearshape.plugins.tasks.match import read_landmarks

        lion, cat = (hearshape.load(DATA / "animals" / f"{n}-00.off") for n in ("lion", "cat"))
        pairs_lc = read_landmarks(args.pyfm_landmarks, len(cat.verts), len(lion.verts))[:, ::-1]  # lion, cat
        for name, run in methods(args.k_final).items():
            if name.startswith("descriptors"):
                continue
            t = time.perf_counter()
            p2p = run(lion, cat, pairs_lc[:5])
            seconds = time.perf_counter() - t
            eval_rows = pairs_lc[5:] if "landmarks" in name else pairs_lc
            e = geodesic_errors(p2p[eval_rows[:, 0]], eval_rows[:, 1], cat)
            res["lion_cat"][name] = {"mean": float(e.mean()), "n_points": len(eval_rows), "seconds": seconds}
            print("lion cat", name, round(float(e.mean()), 4), f"{seconds:.1f}s", flush=True)
            if name == "hearshape fmap" and not partial:
                correspondence_figure(lion, cat, p2p, out / "lion_cat.png")
    if partial:
        return 0
    _plot(errors, out / "faust_curves.png")
    (out / "matching.json").write_text(json.dumps(res, indent=1))
    images = ROOT / "docs" / "images"  # the figures docs/matching.md and benchmarks.md show
    shutil.copyfile(out / "faust_curves.png", images / "match_faust_curves.png")
    shutil.copyfile(out / "faust_pair.png", images / "match_faust_pair.png")
    rows = []
    for name, runs in res["faust"].items():
        e = np.concatenate(errors[name])
        lc = res["lion_cat"].get(name)
        rows.append(f"| {name} | {e.mean():.4f} | {100 * (e < 0.05).mean():.0f}% | "
                    f"{np.median([r['seconds'] for r in runs]):.1f} | {'' if lc is None else format(lc['mean'], '.4f')} |")
    lc_note = ("Lion to cat: not measured in this run (pass `--pyfm-landmarks`)." if not res["lion_cat"] else
               "Lion to cat: mean geodesic error at pyfmaps' 20 published landmark pairs (at the 15 held out where 5 guide the map).")
    section = f"""{BEGIN}
`python benchmarks/matching.py{' --pyfm-landmarks PATH' if res['lion_cat'] else ''}` on {machine()}.
FAUST: {len(pairs)} pairs of different bodies, the first remeshed by open3d's quadric decimation to {n_a} vertices, the second by
hearshape's remesher to {n_b}; Princeton geodesic error over sqrt(area), over every vertex of the first (the landmarks left out).
{lc_note}

| method | FAUST mean error | FAUST under 0.05 | seconds per pair (median) | lion to cat |
|---|---|---|---|---|
{chr(10).join(rows)}

![Princeton curves of the FAUST pairs](images/match_faust_curves.png)
{END}"""
    write_section(section, BEGIN, END, heading="Matching real pairs")
    print(section)
    return 0


def _plot(errors: dict, path: Path) -> None:
    from hearshape.figures import matching_curves_figure
    from hearshape.plugins.tasks.match import cumulative_curve

    curves = {name: cumulative_curve(np.concatenate(es)) for name, es in errors.items()}
    matching_curves_figure(curves, path, title="FAUST pairs, different remeshers")


if __name__ == "__main__":
    raise SystemExit(main())
