"""Evaluation: the paper's Table 1 metric, the spectrum-estimation error, and the nearest-neighbour baseline.

- shape error: mean over vertices of the squared Euclidean distance between a recovered shape and the
  ground truth, no alignment, averaged over the test shapes; for spectra from the full-resolution
  shapes and from their remeshed copies (1000, 500, 200 vertices), the ground truth staying the same;
- spectrum error: the sum over the k eigenvalues of the relative error, averaged over test shapes;
- the nearest-neighbour baseline answers with the training shape whose spectrum is closest (Euclidean
  distance of the raw eigenvalues), and for point clouds with the training shape whose points are
  closest (Chamfer distance) and its spectrum.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hearshape.data import RESOLUTIONS, unseen_job

__all__ = ["NearestNeighbour", "area_loss_error", "shape_error", "spectrum_error", "evaluate", "write_report"]

log = logging.getLogger(__name__)


def shape_error(pred: np.ndarray, true: np.ndarray) -> float:
    """Mean over shapes and vertices of ``||pred - true||^2``; (n, V, 3) each."""
    return float(((np.asarray(pred) - np.asarray(true)) ** 2).sum(axis=-1).mean())


def area_loss_error(true: np.ndarray, faces: np.ndarray, copies: list) -> float:
    """The shape error of the ground truth itself, each shape scaled about its centroid to the area of
    its remeshed copy: what an answer that reads a copy's size faithfully, and all else exactly, errs.

    A coarse remesh loses area (chords cut the curved surface, folds fuse), and its eigenvalues rise by
    about the area it lost (lam ~ 1 / area); an answer from that spectrum alone comes out that much
    smaller, unless it learned that remesher's loss. So this is the part of a copy's error that no
    spectrum-only answer can avoid honestly. ``true`` (n, V, 3) in the connectivity ``faces``;
    ``copies`` the n remeshed meshes.
    """
    from hearshape.shapes import Mesh

    true = np.asarray(true, dtype=np.float64)
    ratio = np.array([copy.area / Mesh(t, faces).area for t, copy in zip(true, copies)])
    centre = true.mean(axis=1, keepdims=True)
    return shape_error(centre + (true - centre) * np.sqrt(ratio)[:, None, None], true)


def spectrum_error(pred: np.ndarray, true: np.ndarray) -> float:
    """Mean over shapes of ``sum_k |pred - true| / true``; (n, k) each."""
    return float((np.abs(np.asarray(pred) - true) / true).sum(axis=1).mean())


class NearestNeighbour:
    """The baseline: the training shape whose spectrum (or point cloud) is closest to the query."""

    def __init__(self, evals: np.ndarray, verts: np.ndarray, points: np.ndarray | None = None):
        self.evals = np.asarray(evals, dtype=np.float64)  # (n, k)
        self.verts = np.asarray(verts, dtype=np.float64)  # (n, V, 3)
        self.points = points

    def index(self, evals: np.ndarray) -> np.ndarray:
        d = ((np.atleast_2d(evals)[:, None, :] - self.evals[None]) ** 2).sum(-1)  # (m, n)
        return d.argmin(axis=1)

    def recover(self, evals: np.ndarray) -> np.ndarray:
        """(m, k) spectra to (m, V, 3): the nearest training spectrum's shape."""
        return self.verts[self.index(evals)]

    def estimate_spectrum(self, points: np.ndarray) -> np.ndarray:
        """(m, N, 3) point clouds to (m, k): the spectrum of the training shape nearest in Chamfer distance."""
        from hearshape.model import chamfer

        ref = torch.as_tensor(self.verts, dtype=torch.float32)
        out = []
        for p in np.atleast_3d(points):
            q = torch.as_tensor(p, dtype=torch.float32)[None]
            # in chunks of training shapes: the distance tensor is (chunk, N, V), not (n_train, N, V)
            d = torch.cat([chamfer(q.expand(len(r), -1, -1), r) for r in ref.split(64)])
            out.append(int(d.argmin()))
        return self.evals[out]


def _seen_remeshers(model, c) -> set[str]:
    """Which of the evaluation's copies training read: what the checkpoint recorded of its own training
    data, not what the test data's options say (a warning where the two disagree); the data's in
    checkpoints before the record."""
    said = set(c.seen_remeshers)
    recorded = getattr(model, "seen_remeshers", None)
    if recorded is None:
        return said
    recorded = set(recorded)
    offered = {c.test_remeshed_by, *c.test_unseen} if c.test_remeshed else set(c.test_unseen)
    if recorded & offered != said:
        log.warning("hearshape: warning: this data's options would mark as seen in training %s, but the checkpoint's training read "
                    "copies by %s; the report's seen and unseen labels follow the checkpoint",
                    ", ".join(sorted(said)) or "no remesher", ", ".join(sorted(recorded)) or "no remesher")
    return recorded


def evaluate(model, data, point_model=None, fit_surface: int = 0) -> dict[str, Any]:
    """Table-1 metrics of ``model`` (and spectrum estimation of ``point_model``) on ``data``'s test split.

    ``fit_surface``: on this many of the test shapes (the first), also the error once ``D(pi(lam))``
    is fitted to the mesh its spectrum came from (:func:`hearshape.surface_fit.fit_surface`), beside
    the spectrum-only error on the same shapes, as ``surface_fit``.

    Returns the dict written as metrics.json (see docs/learning.md): ``shape_error`` for the model
    and the baseline at ``full`` and every resolution of the dataset's own remesher (seen in
    training), ``unseen`` (per remesher that training never used: the errors at each resolution,
    the copies' mean vertex count and how far they lie from the surface, :func:`hearshape.remesh.surface_gap`),
    ``spectrum_error`` when a point model and point samples are given, ``mean_shape`` (the error of
    the mean training shape, the answer that hears nothing) and ``n_test``.
    """
    data.setup("test")
    c = data.collection
    seen = _seen_remeshers(model, c)
    train_idx = data._train_idx
    nn = NearestNeighbour(data.evals["train"][train_idx], c.train[train_idx])
    true = c.test
    out: dict[str, Any] = {"shape_error": {"model": {}, "nearest_neighbour": {}}, "n_test": int(len(true)),
                           "remeshed_by": f"{c.test_remeshed_by} ({'seen' if c.test_remeshed_by in seen else 'unseen'})"}
    sources = {"full": (data.evals["test"], None)} | {
        r: (data.evals[f"test_{r}"], [m.n_points for m in c.test_remeshed[r]]) for r in c.test_remeshed if f"test_{r}" in data.evals}
    templated = c.template_kind == "mesh"  # shapes in the template's connectivity, whose areas the copies' compare with
    if templated and c.test_remeshed:
        out["area_loss"] = {}
    # the answer that hears nothing: the mean training shape, the same for every input
    out["mean_shape"] = shape_error(np.broadcast_to(c.train[train_idx].mean(axis=0), true.shape), true)
    for name, (evals, vertices) in sources.items():
        out["shape_error"]["model"][name] = shape_error(model.recover(evals, vertices), true)
        out["shape_error"]["nearest_neighbour"][name] = shape_error(nn.recover(evals), true)
        if templated and name != "full":
            out["area_loss"][name] = area_loss_error(true, c.faces, c.test_remeshed[name])
    if c.test_unseen:
        out["unseen"] = {}
        for remesher, copies in c.test_unseen.items():
            row = {"model": {}, "nearest_neighbour": {}, "vertices": {}, "area_loss": {},
                   "surface": dict(c.unseen_surface.get(remesher, {})), "seen": remesher in seen}
            for res, meshes in copies.items():
                evals, vertices = data.evals[unseen_job(remesher, res)], [m.n_points for m in meshes]
                row["model"][res] = shape_error(model.recover(evals, vertices), true)
                row["nearest_neighbour"][res] = shape_error(nn.recover(evals), true)
                row["vertices"][res] = float(np.mean(vertices))
                if templated:
                    row["area_loss"][res] = area_loss_error(true, c.faces, copies[res])
            out["unseen"][remesher] = row
    if fit_surface:
        out["surface_fit"] = surface_fit_rows(model, data, int(fit_surface))
    if point_model is not None and c.test_points is not None:
        from hearshape.shapes import PointCloud
        from hearshape.spectrum import spectrum

        truth = data.evals["test"]
        est = np.stack([point_model.estimate_spectrum(PointCloud(p)) for p in c.test_points])
        pcl = np.stack(
            [spectrum(PointCloud(p), "PointCloudLaplacian", k=data.k, normalize=data.normalize).eigenvalues for p in c.test_points]
        )
        nn_pts = nn.estimate_spectrum(c.test_points)
        out["spectrum_error"] = {
            "model": spectrum_error(est, truth),
            "point_cloud_laplacian": spectrum_error(pcl, truth),
            "nearest_neighbour": spectrum_error(nn_pts, truth),
        }
    return out


def surface_fit_rows(model, data, n: int) -> dict[str, Any]:
    """The shape error of ``D(pi(lam))`` and of its surface fit, on the first ``n`` test shapes, for
    every source of the evaluation (the full mesh and the dataset's own remesher's copies under
    ``own``, each unseen remesher's under its name), with the mean seconds a fit took."""
    import time

    from hearshape.shapes import Mesh
    from hearshape.surface_fit import fit_surface

    c = data.collection
    n = min(n, len(c.test))
    sources = {("own", "full"): [(Mesh(c.test[i].astype(np.float64), model.faces), data.evals["test"][i]) for i in range(n)]}
    for r, meshes in c.test_remeshed.items():
        if f"test_{r}" in data.evals:
            sources[("own", r)] = [(meshes[i], data.evals[f"test_{r}"][i]) for i in range(n)]
    for remesher, copies in c.test_unseen.items():
        for r, meshes in copies.items():
            sources[(remesher, r)] = [(meshes[i], data.evals[unseen_job(remesher, r)][i]) for i in range(n)]
    rows: dict[str, Any] = {"n": n, "spectrum_only": {}, "fitted": {}, "seconds": {}}
    for (who, r), pairs in sources.items():
        only, fitted, seconds = [], [], []
        for i, (mesh, lam) in enumerate(pairs):
            code = model.code_of(np.asarray(lam), mesh.n_points)
            only.append(model.vertices_of(code))
            t = time.perf_counter()
            fitted.append(fit_surface(model, mesh, code).vertices)
            seconds.append(time.perf_counter() - t)
        for key, value in (("spectrum_only", shape_error(np.stack(only), c.test[:n])),
                           ("fitted", shape_error(np.stack(fitted), c.test[:n])), ("seconds", float(np.mean(seconds)))):
            rows[key].setdefault(who, {})[r] = value
    return rows


def write_report(metrics: dict[str, Any], out_dir: str | Path, title: str = "hearshape evaluation") -> Path:
    """report.md (a Markdown table) and error_vs_resolution.png in ``out_dir``; returns the report's path."""
    out = Path(out_dir)
    se = metrics["shape_error"]
    cols = list(se["model"])
    run = metrics.get("run") or {}
    said = [f"{key}: `{run[key]}`" for key in ("checkpoint", "data") if run.get(key)]
    lines = [
        f"# {title}",
        "",
        *([", ".join(said), ""] if said else []),
        f"Shape-from-spectrum error on {metrics['n_test']} held-out shapes: mean over vertices of the squared",
        "Euclidean distance to the ground truth, no alignment, with spectra from the full-resolution shape",
        "and from remeshed copies (the ground truth stays the full mesh).",
        "",
        "| spectrum from | " + " | ".join(cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for who, label in (("model", "hearshape"), ("nearest_neighbour", "nearest neighbour")):
        lines.append(f"| {label} | " + " | ".join(f"{se[who][c]:.4g}" for c in cols) + " |")
    lines.append("| hearshape / nearest neighbour | " + " | ".join(f"{se['model'][c] / se['nearest_neighbour'][c]:.2f}" for c in cols) + " |")
    if "mean_shape" in metrics:  # metrics of earlier releases have no such row
        lines += ["", f"The mean training shape, the same answer for every input (a spectrum that told nothing), errs "
                      f"{metrics['mean_shape']:.4g}: hearshape's full-resolution error is {se['model']['full'] / metrics['mean_shape']:.2f}x of it."]
    if "200" in se["model"]:
        lines += ["", f"Error from 200-vertex remeshes over the full-resolution error: {se['model']['200'] / se['model']['full']:.2f}x."]
    if metrics.get("unseen"):
        lines += _unseen_table(metrics)
    if metrics.get("surface_fit"):
        lines += _surface_fit_table(metrics["surface_fit"], metrics.get("remeshed_by", "the dataset's own remesher"),
                                    {name for name, u in (metrics.get("unseen") or {}).items() if u.get("seen")})
    if "spectrum_error" in metrics:
        sp = metrics["spectrum_error"]
        lines += [
            "",
            "Spectrum from a point cloud (sum over k of relative errors against the surface's spectrum):",
            "",
            "| hearshape (rho(E(P))) | point-cloud Laplacian | nearest neighbour |",
            "|---|---|---|",
            f"| {sp['model']:.4g} | {sp['point_cloud_laplacian']:.4g} | {sp['nearest_neighbour']:.4g} |",
        ]
    if "seconds" in metrics:
        lines += ["", "Seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in metrics["seconds"].items()) + "."]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    try:
        _plot_resolution(metrics, out / "error_vs_resolution.png")
    except ImportError:  # matplotlib is optional
        pass
    return report


def _labelled(name: str, row: dict[str, Any]) -> str:
    """A remesher's row label: its name, and whether training reads copies by it."""
    return f"{name} ({'seen' if row.get('seen') else 'unseen'})"


def _unseen_table(metrics: dict[str, Any]) -> list[str]:
    """Seen and unseen remeshers in separate rows: each error, and over the model's own full-resolution error."""
    se, unseen = metrics["shape_error"], metrics["unseen"]
    res = [r for r in RESOLUTIONS if r in se["model"] or any(r in u["model"] for u in unseen.values())]
    if not res:  # a template of fewer vertices than every resolution: the remeshers only coarsen
        return ["", f"By remesher: no remeshed test copies (every resolution, {', '.join(RESOLUTIONS)} vertices, lies above "
                    "the template's vertex count, and the remeshers only coarsen)."]
    full = se["model"]["full"]
    lines = [
        "",
        "By remesher: **seen** marks a remesher whose copies training reads; **unseen** ones no part of",
        "training uses (other libraries' algorithms, their copies' vertices permuted and the shape moved",
        "rigidly). Each cell: the model's error, its ratio to the model's full-resolution error, and the",
        "nearest neighbour's error; the last column says how far the copies lie from the surface (area",
        "and boundary length over the full mesh's, at the coarsest resolution), where it was measured.",
        "",
        "| remesher | " + " | ".join(f"{r} vertices" for r in res) + " | surface at the coarsest |",
        "|---|" + "---|" * (len(res) + 1),
    ]

    def cell(model, nn, r):
        return f"{model[r]:.4g} ({model[r] / full:.2f}x; NN {nn[r]:.4g})" if r in model else "-"

    own = metrics.get("remeshed_by", "the dataset's own remesher (seen)")
    lines.append(f"| {own} | " + " | ".join(cell(se["model"], se["nearest_neighbour"], r) for r in res) + " | |")
    for name, u in unseen.items():
        last = list(u["surface"])[-1] if u["surface"] else None
        gap = (f"area {u['surface'][last]['area_ratio']:.3f}, boundary {u['surface'][last]['boundary_ratio']:.2f}"
               if last else "")
        lines.append(f"| {_labelled(name, u)} | " + " | ".join(cell(u["model"], u["nearest_neighbour"], r) for r in res) + f" | {gap} |")
    if any(r not in u["model"] for u in unseen.values() for r in res) or any(r not in se["model"] for r in res):
        lines += ["", "-: no copies at that resolution (a remesher that only coarsens, given shapes of fewer vertices)."]
    losses = {own: metrics.get("area_loss", {})} | {_labelled(name, u): u.get("area_loss", {}) for name, u in unseen.items()}
    if any(losses.values()):
        lines += [
            "",
            "The area a copy lost, alone: the error of the ground truth scaled to each copy's area (what an",
            "answer that reads the copy's size faithfully, and all else exactly, errs), and over the model's",
            "full-resolution error.",
            "",
            "| remesher | " + " | ".join(f"{r} vertices" for r in res) + " |",
            "|---|" + "---|" * len(res),
        ]
        for name, loss in losses.items():
            lines.append(f"| {name} | " + " | ".join(f"{loss[r]:.4g} ({loss[r] / full:.2f}x)" if r in loss else "-" for r in res) + " |")
    return lines


def _surface_fit_table(rows: dict[str, Any], own: str, seen: set[str] = frozenset()) -> list[str]:
    """The surface fit's errors beside the spectrum-only ones on the same shapes, each also over the
    spectrum-only full-resolution error."""
    only, fitted = rows["spectrum_only"], rows["fitted"]
    res = list(dict.fromkeys(r for who in only.values() for r in who))
    full = only["own"]["full"]
    lines = [
        "",
        f"Fitted to the input's surface (`superres --fit surface`), on the first {rows['n']} held-out shapes: each",
        "cell the error and its ratio to the spectrum-only full-resolution error on the same shapes.",
        "",
        "| remesher | answer | " + " | ".join(f"{r}" for r in res) + " |",
        "|---|---|" + "---|" * len(res),
    ]
    for who in only:
        for label, errs in (("spectrum only", only[who]), ("surface fit", fitted[who])):
            cells = [f"{errs[r]:.4g} ({errs[r] / full:.3g}x)" if r in errs else "-" for r in res]
            lines.append(f"| {own if who == 'own' else _labelled(who, {'seen': who in seen})} | {label} | " + " | ".join(cells) + " |")
    return lines


def _plot_resolution(metrics: dict[str, Any], path: Path) -> None:
    from hearshape.figures import error_plot

    se = metrics["shape_error"]
    series = {f"hearshape ({metrics.get('remeshed_by', 'seen remesher')})": se["model"], "nearest neighbour": se["nearest_neighbour"]}
    for name, u in (metrics.get("unseen") or {}).items():
        series[f"hearshape ({_labelled(name, u)})"] = {"full": se["model"]["full"], **u["model"]}
    error_plot(series, path,
               xlabel="spectrum computed from (vertices)", title="Shape from spectrum, held-out subject")
