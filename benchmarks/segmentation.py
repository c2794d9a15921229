"""Segmentation transfer: the template's parts carried to remeshed copies and point clouds, against the
nearest-neighbour model and a descriptor functional map with ZoomOut; writes its section of docs/benchmarks.md.

    python benchmarks/segmentation.py [--family demo|coma] [--n 8] [--parts 8]

``--family demo``: the demo family and its two models (runs/demo/model.ckpt, pointcloud.ckpt, from
``make demo``); ``--family coma``: the CoMA-like face and the paper-recipe model of
``benchmarks/coma_like.py`` (``make bench-coma``; by default the run of ``--n-train 600 --n-test 40``,
whose family it rebuilds from the spectrum cache). The template (the
model's mean shape) is split into ``--parts`` geodesic parts (``geodesic_parts``). Each of the first
``--n`` held-out shapes is remeshed at 1000, 500 and 200 vertices (those below its count) by
hearshape's decimation (seen when the model's training copies came from it) and by open3d's quadric
decimation (unseen), its vertices permuted and the copy moved
by a random rigid motion; each vertex's true label is the part of the nearest vertex of the true
shape. Point clouds (demo only, in the model's frame: its PointNet was trained without rotations):
1024 Poisson-disk samples and a one-view scan of the true surface. Methods: ``SegmentationTransfer``
(the recovery, rigid registration, nearest recovered vertex); the nearest-neighbour model (the
training shape nearest in eigenvalues, or in Chamfer distance for points, through the same
registration); ``SegmentationTransfer(method="fmap")`` (WKS functional map with the orientation
term and ZoomOut to 50, meshes only). Per-point accuracy, mean over shapes, and seconds per shape.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import ROOT, machine, write_section  # noqa: E402

MARKERS = {"demo": ("<!-- segmentation:begin -->", "<!-- segmentation:end -->"),
           "coma": ("<!-- segmentation-coma:begin -->", "<!-- segmentation-coma:end -->")}
MODELS = {"demo": ROOT / "runs" / "demo" / "model.ckpt", "coma": ROOT / "benchmarks" / "results" / "coma_like" / "paper.ckpt"}


def family(name: str, n_train: int, n_test: int, paper: bool):
    if name == "coma":
        from coma_like import face_family

        from hearshape.data import PAPER_RECIPE

        return face_family(n_train, n_test, **(PAPER_RECIPE if paper else {}))
    from hearshape.demo import demo_data

    return demo_data()


def moved(mesh, rng):
    """The mesh with its vertices permuted and moved rigidly, and the permutation."""
    from hearshape.align import Similarity
    from hearshape.data import random_rotation
    from hearshape.shapes import Mesh

    order = rng.permutation(len(mesh.verts))
    move = Similarity(random_rotation(rng, "so3"), 1.0, rng.normal(0, 1, 3) * np.sqrt(mesh.area))
    return Mesh(move(mesh.verts[order]), np.argsort(order)[mesh.faces]), order


def chamfer_nearest(points: np.ndarray, train: np.ndarray) -> int:
    """The training shape (n, V, 3) nearest to ``points`` (N, 3) in Chamfer distance."""
    import torch

    from hearshape.model import chamfer

    q = torch.as_tensor(points, dtype=torch.float32)[None]
    best = []
    for chunk in torch.split(torch.as_tensor(train, dtype=torch.float32), 64):
        best.append(chamfer(q.expand(len(chunk), -1, -1), chunk))
    return int(torch.cat(best).argmin())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=sorted(MARKERS), default="demo")
    ap.add_argument("--model", default=None, help="default: the family's model (see above)")
    ap.add_argument("--n-train", type=int, default=600, help="coma: the family the model was trained on (coma_like.py's --n-train)")
    ap.add_argument("--n-test", type=int, default=40)
    ap.add_argument("--n", type=int, default=8, help="held-out shapes")
    ap.add_argument("--parts", type=int, default=8)
    ap.add_argument("--no-fmap", action="store_true", help="skip the functional-map baseline (the slow one)")
    ap.add_argument("--figure", default=None, help="the figure of one copy (default: docs/images/segmentation_<family>.png)")
    ap.add_argument("--no-write", action="store_true", help="print, do not touch docs/benchmarks.md")
    args = ap.parse_args(argv)
    path = Path(args.model or MODELS[args.family])
    if not path.exists():
        print(f"no model at {path}: run {'make demo' if args.family == 'demo' else 'make bench-coma'} first", file=sys.stderr)
        return 2
    import torch

    from hearshape.figures import labels_figure
    from hearshape.plugins.tasks.segmentation import carry_labels, geodesic_parts, transfer
    from hearshape.pointclouds import sample, scan
    from hearshape.remesh import remesh_family
    from hearshape.shapes import Mesh, PointCloud
    from hearshape.tasks import SegmentationTransfer
    from hearshape.training import load_model

    torch.set_num_threads(1)
    model = load_model(path)
    points_model = None
    if args.family == "demo" and (path.parent / "pointcloud.ckpt").exists():
        points_model = load_model(path.parent / "pointcloud.ckpt")
    data = family(args.family, args.n_train, args.n_test, path.stem == "paper")
    c = data.collection
    train = c.train[data._train_idx]
    train_evals = data.evals["train"][data._train_idx]
    task = SegmentationTransfer()
    template = task.template(model)
    labels = geodesic_parts(template, args.parts)
    rng = np.random.default_rng(0)
    inputs: dict[str, list] = {}  # name -> [(shape, true labels, true shape index)]
    for i in range(args.n):
        truth = Mesh(c.test[i], c.faces)
        # hearshape's decimation is seen only by a model whose training copies it made (the coma family's hearshape recipe)
        for remesher, seen in (("hearshape", "seen" if c.test_remeshed_seen else "unseen"), ("open3d-quadric", "unseen")):
            for res in (1000, 500, 200):
                if res >= len(truth.verts):
                    continue
                copy = remesh_family([truth], res, remesher, template=template)[0]
                gt = transfer(labels, truth.verts, copy.verts)
                m, order = moved(copy, rng)
                inputs.setdefault(f"{remesher} remesh, {res} vertices ({seen}), moved", []).append((m, gt[order]))
        if points_model is not None:
            pts = sample(truth, 1024, "poisson_disk", seed=i)
            inputs.setdefault("1024 Poisson-disk points", []).append((pts, transfer(labels, truth.verts, pts.points)))
            one = scan(truth, views=1, resolution=64, seed=i)
            inputs.setdefault("one-view scan", []).append((one, transfer(labels, truth.verts, one.points)))
    methods = ["hearshape", "nearest neighbour"] + ([] if args.no_fmap else ["functional map + ZoomOut"])
    acc = {name: {m: [] for m in methods} for name in inputs}
    sec = {name: {m: 0.0 for m in methods} for name in inputs}
    example = None
    for name, items in inputs.items():
        for j, (shape, gt) in enumerate(items):
            is_points = isinstance(shape, PointCloud)
            use = points_model if is_points else model
            t = time.perf_counter()
            out = task(use, shape, labels=labels)["labels"]
            sec[name]["hearshape"] += time.perf_counter() - t
            acc[name]["hearshape"].append(float((out == gt).mean()))
            if example is None and "unseen" in name and "500" in name:
                example = (shape, out)
            t = time.perf_counter()
            if is_points:
                near = train[chamfer_nearest(shape.points, train)]
            else:
                lam = model.spectrum_of(shape)
                near = train[int(((train_evals - lam) ** 2).sum(1).argmin())]
            nn_out, _ = carry_labels(labels, Mesh(near, c.faces), shape, "refine" if is_points else "rigid")
            sec[name]["nearest neighbour"] += time.perf_counter() - t
            acc[name]["nearest neighbour"].append(float((nn_out == gt).mean()))
            if "functional map + ZoomOut" in methods and not is_points:
                t = time.perf_counter()
                fm = SegmentationTransfer(method="fmap")(model, shape, labels=labels)["labels"]
                sec[name]["functional map + ZoomOut"] += time.perf_counter() - t
                acc[name]["functional map + ZoomOut"].append(float((fm == gt).mean()))
            print(name, j, {m: round(v[-1], 3) for m, v in acc[name].items() if v}, flush=True)
    figure = Path(args.figure or ROOT / "docs" / "images" / f"segmentation_{args.family}.png")
    if example is not None:
        labels_figure([(template, labels, "template's parts"), (example[0], example[1], "unseen 500-vertex copy, moved")], figure)
    begin, end = MARKERS[args.family]
    if args.model and path.resolve() != MODELS[args.family].resolve():  # another model: a section of its own
        begin, end = (m.replace(":", f"-{path.stem}:") for m in (begin, end))
    what = "the demo family" if args.family == "demo" else "the CoMA-like face"
    given = "" if begin == MARKERS[args.family][0] else f" --model {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}"
    lines = [begin, f"`python benchmarks/segmentation.py --family {args.family}{given} --n {args.n} --parts {args.parts}` on {machine()}; "
             f"torch 1 thread. {what.capitalize()} ({len(c.test[0])} vertices), model {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}, "
             f"the template split into {args.parts} geodesic parts, the first {args.n} held-out shapes; per-point accuracy "
             "(mean over shapes), seconds per shape in brackets.", "",
             "| input | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for name in inputs:
        cells = [f"{np.mean(acc[name][m]):.3f} ({sec[name][m] / len(inputs[name]):.2g} s)" if acc[name][m] else "-" for m in methods]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", f"![the template's parts and an unseen copy's, carried over](images/{figure.name})", end]
    section = "\n".join(lines)
    print(section)
    if not args.no_write:
        write_section(section, begin, end, heading=f"Segmentation transfer ({what}{'' if begin == MARKERS[args.family][0] else ', ' + path.stem})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
