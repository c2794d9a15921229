"""Segmentation transfer (IJCV): part labels on the template carried to any mesh or point cloud."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional

import numpy as np

from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError
from hearshape.task import Result, Task, as_input, confidence_report, mesh_spectra, reads_spectra, resolve_optional_discretization

METHODS = ("hearshape", "fmap")
ALIGN = ("auto", "rigid", "refine", "none")


def read_labels(path: str | Path, n: int | None = None) -> np.ndarray:
    """Per-vertex integer labels from a file: ``.npy`` (a (V,) array), ``.npz`` (its ``labels`` array)
    or text (``.txt``/``.csv``: one integer per line, ``#`` starts a comment). With ``n``, exactly
    ``n`` labels (the template's vertex count) are expected."""
    p = Path(path)
    if not p.is_file():
        raise ShapeIOError(f"{p}: no such labels file")
    ext = p.suffix.lower()
    if ext not in (".npy", ".npz", ".txt", ".csv"):
        raise ShapeIOError(f"{p}: labels are read from .npy, .npz, .txt or .csv, got {ext or 'no extension'}")
    try:
        if ext == ".npy":
            a = np.load(p, allow_pickle=False)
        elif ext == ".npz":
            with np.load(p, allow_pickle=False) as z:
                if "labels" not in z:
                    raise ShapeIOError(f"{p}: expected an array named 'labels', the file holds {sorted(z.files)}")
                a = z["labels"]
    except (ValueError, OSError) as exc:  # a pickled or broken file says so
        raise ShapeIOError(f"{p}: not a readable {ext} file of plain arrays: {exc}") from None
    if ext in (".txt", ".csv"):
        try:
            rows = [line.split("#", 1)[0].strip() for line in p.read_text().splitlines()]
            a = np.asarray([float(r) for r in rows if r])
        except ValueError as exc:
            raise ShapeIOError(f"{p}: expected one integer label per line: {exc}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ShapeIOError(f"{p}: cannot read labels: {exc}") from None
    return check_labels(a, n, where=str(p))


def check_labels(labels, n: int | None = None, where: str = "labels") -> np.ndarray:
    """(V,) non-negative integer labels, ``n`` of them when ``n`` is given."""
    a = np.asarray(labels)
    if a.ndim != 1 or len(a) == 0:
        raise InvalidOptionError(f"{where}: expected one label per template vertex, shape (V,), got shape {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        bad = ~np.isfinite(a) | (a != np.round(a)) if np.issubdtype(a.dtype, np.number) else np.ones(a.shape, bool)
        if bad.any():
            raise InvalidOptionError(f"{where}: labels should be integers, got {a.dtype} values such as {a[bad][0].item()!r}")
    a = a.astype(np.int64)
    if a.min() < 0:
        raise InvalidOptionError(f"{where}: labels should be at least 0, got {a.min()}")
    if n is not None and len(a) != n:
        raise InvalidOptionError(f"{where}: {len(a)} labels for a template of {n} vertices; expected one per vertex")
    return a


def geodesic_parts(mesh, n: int) -> np.ndarray:
    """(V,) labels 0..n-1: each vertex in the part of its geodesically nearest of ``n`` farthest-point
    seeds (potpourri3d's heat method, from vertex 0, so the same mesh gives the same parts). For a
    template without labels of its own."""
    from hearshape.plugins.tasks.match import farthest_vertices
    from hearshape.task import check_positive

    n = check_positive("parts", n)
    if n > len(mesh.verts):
        raise InvalidOptionError(f"parts: at most one part per vertex, got {n} parts for a mesh of {len(mesh.verts)} vertices")
    _, distances = farthest_vertices(mesh, n, distances=True)
    return np.argmin(distances, axis=0).astype(np.int64)


def transfer(labels: np.ndarray, source: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each of ``points`` (N, 3) takes the label of its nearest vertex of ``source`` (V, 3), whose labels are ``labels`` (V,)."""
    from scipy.spatial import cKDTree

    return np.asarray(labels)[cKDTree(source).query(points)[1]]


def carry_labels(labels: np.ndarray, recovered, points, align: str = "rigid"):
    """Labels of ``recovered`` (a Mesh in the template's connectivity, labels (V,) per vertex) carried
    to ``points`` (a Mesh, a PointCloud or (N, 3) points): first the points are registered onto the recovered surface
    (:func:`hearshape.align.register`, point-to-plane, on 50,000 samples of its faces) from any pose
    (``align="rigid"``: from their own pose and their principal axes) or from their own pose only
    (``"refine"``), or not moved (``"none"``); then each takes the label of the nearest recovered
    vertex. Returns the (N,) labels and the :class:`hearshape.align.Registration` (None without alignment)."""
    from hearshape.align import register_to_mesh

    if align not in ("rigid", "refine", "none"):
        raise InvalidOptionError(f"align should be 'rigid', 'refine' or 'none', got {align!r}")
    pts = np.asarray(points.points if hasattr(points, "points") else points, dtype=np.float64)
    if align == "none":
        return transfer(labels, recovered.verts, pts), None
    reg = register_to_mesh(points, recovered, starts="principal" if align == "rigid" else "identity")
    return transfer(labels, recovered.verts, reg.transform(pts)), reg


DEFAULT_PARTS = 8


class SegmentationTransfer(Task):
    """Part labels on the template carried to any mesh or point cloud, through its recovery.

    ``method="hearshape"``: the input is recovered in the template's connectivity (the one rule:
    a mesh of any connectivity through its spectrum and pi, a point cloud through the point encoder),
    the input is registered rigidly onto its recovery (``align``), and each of its points takes the
    label of the nearest recovered vertex, as ``Match`` maps through the template. ``align="auto"``:
    a mesh in any pose is registered from its own pose and its principal axes, the best fit kept
    (``rigid``: its spectrum says nothing of its pose); a point cloud from its own pose only
    (``refine``: the point encoder reads the pose, so the points come in the model's frame, and a
    partial scan would fit too many places of a whole surface from other starts).
    ``"fmap"``: a functional map between the input mesh and the template (``Match(method="fmap")``:
    wave kernel signatures, orientation, ZoomOut), the baseline that needs no model's recovery.
    Labels come from ``--labels`` (one integer per template vertex: .npy, .npz, .txt) or, without
    them, ``parts`` geodesic regions of the template. The result's array ``labels`` (N,) holds a label
    per input vertex or point; ``template_labels`` the template's.

    Parameters
    ----------
    method : ``hearshape`` (through the recovery) or ``fmap`` (a functional map to the template, the baseline; meshes only)
    align : how the input is registered onto its recovery before labels are read across: ``auto`` (rigid for meshes, refine for point clouds), ``rigid`` (from any pose), ``refine`` (from its own pose), ``none`` (trust that it lies in the model's frame)
    parts : without labels, split the template into this many geodesic parts (default 8); not with labels, which say the parts
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    """

    command = "segment"
    prepares_inputs = False  # its answer indexes the input's own vertices
    out_kind = "arrays"
    out_help = "the labels (.npz: labels, one per input vertex or point; template_labels)"

    def __init__(self, method: Literal["hearshape", "fmap"] = "hearshape", align: Literal["auto", "rigid", "refine", "none"] = "auto",
                 parts: Optional[int] = None, discretization: Optional[Discretization] = None):
        from hearshape.task import check_positive

        if method not in METHODS:
            raise InvalidOptionError(f"method should be one of {METHODS}, got {method!r}")
        if align not in ALIGN:
            raise InvalidOptionError(f"align should be one of {ALIGN}, got {align!r}")
        self.method, self.align = method, align
        self.parts = None if parts is None else check_positive("parts", parts, 2)
        self.discretization = resolve_optional_discretization(discretization)

    def template(self, model):
        """The model's template: its mean training shape in its faces."""
        from hearshape.shapes import Mesh

        faces = model.faces
        if not len(faces):
            answers = "contours" if getattr(model, "template_kind", "") == "contour" else "points"
            raise InvalidOptionError(f"segmentation transfer needs a model with a template mesh; this one answers {answers}")
        return Mesh(model.mean_shape.detach().cpu().numpy().astype(np.float64), faces)

    @reads_spectra
    def __call__(self, model, shape, labels=None, name: str = "the input") -> Result:
        from hearshape.shapes import Mesh, PointCloud

        x = as_input(shape)
        if not isinstance(x, (Mesh, PointCloud)):
            what = getattr(x, "noun", "spectrum")
            raise InvalidShapeError(f"segmentation transfer takes a mesh or a point cloud, got a {what}"
                                    + (" (it has no points to label)" if what == "spectrum" else ""))
        template = self.template(model)
        shown = x  # drawn in the model's frame, registered, when it was
        if labels is None:
            labels = geodesic_parts(template, DEFAULT_PARTS if self.parts is None else self.parts)
        elif self.parts is not None:
            raise InvalidOptionError(f"segmentation transfer takes the template's labels or a number of parts, not both "
                                     f"(labels given, and parts={self.parts}); the labels say the parts")
        labels = check_labels(labels, len(template.verts), where="the template's labels")
        info: dict = {"method": self.method, "parts": int(len(np.unique(labels)))}
        warnings: list[str] = []
        line = ""
        if self.method == "fmap":
            from hearshape.tasks import Match

            if not isinstance(x, Mesh):
                raise InvalidShapeError(f"method 'fmap' maps meshes; {name} is a point cloud (use method 'hearshape')")
            p2p = Match(method="fmap")(None, x, template, names=(name, "the template"))["p2p"]
            out = labels[p2p]
            recovered = None
        else:
            # a mesh's spectrum once, shared by its recovery and its confidence (each would solve it again)
            (given,), (vertices,) = mesh_spectra(model, [x], [name])
            recovered = Mesh(model.shape_of(given, vertices), template.faces)
            align = self.align if self.align != "auto" else ("rigid" if isinstance(x, Mesh) else "refine")
            out, reg = carry_labels(labels, recovered, x, align)
            info["align"] = align
            if reg is not None:
                info["align_rms"] = reg.rms
                shown = _moved(x, reg.transform)
            conf, line, warnings = confidence_report(model, [given], [name], [vertices])
            info.update(conf)
            line = f"\n{line}"

        def draw(path):
            from hearshape.figures import labels_figure

            where = " (registered)" if shown is not x else ""
            labels_figure([(template, labels, "the template's parts"), (shown, out, f"{name}{where}")], path)

        counts = np.bincount(out, minlength=int(labels.max()) + 1)
        message = (f"{len(out)} {'vertices' if isinstance(x, Mesh) else 'points'} labelled ({self.method}): "
                   f"{int((counts > 0).sum())} of {info['parts']} parts present{line}")
        return Result("SegmentationTransfer", arrays={"labels": out, "template_labels": labels}, info=info, draw=draw,
                      warnings=warnings, message=message)

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("shape", help="the mesh or point cloud to label")
        parser.add_argument("--labels", type=Optional[str], default=None,
                            help="the template's labels, one integer per vertex (.npy, .npz, .txt); default: --parts geodesic parts")
        parser.add_argument("--points", type=bool, default=False, help="read the file as a point cloud (a mesh file gives its vertices)")

    @classmethod
    def input_files(cls, cfg) -> list:
        return [cfg.shape]

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        from hearshape.io import load

        try:
            return (load(cfg.shape, force="points" if cfg.points else None),)
        except (ShapeIOError, InvalidShapeError) as exc:
            raise type(exc)(f"{cfg.shape}: {exc}") from None

    @classmethod
    def input_options(cls, cfg) -> dict:
        return {"name": Path(cfg.shape).stem, "labels": None if cfg.labels is None else read_labels(cfg.labels)}


def _moved(shape, transform):
    """The shape with its points moved by ``transform``."""
    from hearshape.shapes import Mesh, PointCloud

    return Mesh(transform(shape.verts), shape.faces) if isinstance(shape, Mesh) else PointCloud(transform(shape.points))
