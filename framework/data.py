"""Shape collections with their spectra, as Lightning data modules.

A :class:`ShapeDataModule` owns the discretization. Subclasses say what the shapes are
(:meth:`ShapeDataModule.build`); the base computes every spectrum once, in parallel and cached, with
a progress bar, and serves batches. Under DDP each rank computes its share of the spectra into the
shared cache, waits for the others, then reads them all.
"""

from __future__ import annotations

import abc
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import lightning as L
import numpy as np
import torch

from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.model import SpectrumSpec
from hearshape.shapes import Mesh, Shape
from hearshape.spectrum import rank_threads, resolve_discretization, spectra

log = logging.getLogger(__name__)

__all__ = ["ShapeDataModule", "Collection", "RESOLUTIONS", "PAPER_RECIPE"]

RESOLUTIONS = ("1000", "500", "200")

POSE_ANGLE, POSE_MOVE = 20.0, 0.5  # degrees, sizes: a collection's poses beyond these, unaligned, is warned of

#: the paper's recipe: pi reads every shape's own spectrum, nothing else (the data module's defaults
#: are hearshape's recipe, which also reads remeshed, jittered copies and noisy spectra)
PAPER_RECIPE = {"alt_fraction": 0.0, "n_train_remeshes": 0, "remesh_jitter": 0.0, "spectrum_noise": 0.0}


@dataclass
class Collection:
    """What a dataset is made of: shapes in one connectivity, and what is known about them.

    Attributes
    ----------
    faces : (F, 3) the template's faces; (0, 3) for a collection of many connectivities
    train, test : (n, V, 3) vertices in the template's order, or point samples of each surface
        (the reconstruction targets of a point-cloud model) when ``faces`` is empty
    train_alt
        per training shape, the same surface in another connectivity (pi is trained on
        their spectra part of the time, for resolution robustness), or empty
    test_remeshed
        resolution name -> per test shape, a remeshed copy with its own connectivity
        (the dataset's own remesher)
    test_remeshed_by, test_remeshed_seen : what made ``test_remeshed``, and whether training reads
        copies by the same remesher (the report's label)
    test_unseen
        remesher name -> resolution name -> per test shape, a copy remeshed by another
        library's algorithm that no part of training uses, vertices permuted and moved rigidly
        (and further copies of the dataset's own, such as the sphere's random Delaunay meshes)
    seen_copies
        the names in ``test_unseen`` whose remesher training does use (the report marks them seen)
    unseen_surface
        remesher name -> resolution name -> how far those copies lie from the surface
        (:func:`hearshape.remesh.surface_gap`, mean over up to 8 shapes, measured before the move)
    train_points, test_points : (n, N, 3) point samples of each surface (the point encoder's input)
    train_point_pool : (n, S, N, 3) further draws of the training shapes' point inputs, or None;
        a training batch takes one of them at random for each shape (``train_points`` is the first)
    train_meshes, test_meshes : the surfaces whose spectra are computed, when they are not
        ``Mesh(train[i], faces)`` (a collection of many connectivities)
    names : ``"train"`` / ``"test"`` -> a name per shape (its file), used in error messages

    A collection of closed contours (planar curves in one sampling: ``train``/``test`` hold their
    points with z = 0, ``faces`` is empty and ``train_meshes``/``test_meshes`` the Contours whose
    spectra are computed) has :attr:`template_kind` ``"contour"``; its ``test_remeshed`` are the
    contours resampled to other point counts.
    """

    faces: np.ndarray
    train: np.ndarray
    test: np.ndarray
    train_alt: list[Mesh] = field(default_factory=list)
    test_remeshed: dict[str, list[Mesh]] = field(default_factory=dict)
    test_remeshed_by: str = "hearshape decimation"
    test_remeshed_seen: bool = True
    test_unseen: dict[str, dict[str, list[Mesh]]] = field(default_factory=dict)
    seen_copies: set[str] = field(default_factory=set)
    unseen_surface: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    train_points: np.ndarray | None = None
    test_points: np.ndarray | None = None
    train_point_pool: np.ndarray | None = None
    train_meshes: list[Mesh] = field(default_factory=list)
    test_meshes: list[Mesh] = field(default_factory=list)
    names: dict[str, list[str]] = field(default_factory=dict)

    @property
    def seen_remeshers(self) -> list[str]:
        """The names of the evaluation's copies whose remesher training reads (the report's seen rows)."""
        return sorted(({self.test_remeshed_by} if self.test_remeshed and self.test_remeshed_seen else set()) | set(self.seen_copies))

    @property
    def template_kind(self) -> str:
        """``"mesh"`` (one connectivity), ``"contour"`` (closed curves in one sampling) or ``"points"`` (many connectivities)."""
        from hearshape.shapes import Contour

        if self.train_meshes and isinstance(self.train_meshes[0], Contour):
            return "contour"
        return "mesh" if len(self.faces) else "points"

    def unit_outliers(self, factor: float = 10.0) -> list[tuple[str, float]]:
        """The shapes whose size (RMS distance of their points to their centroid) lies ``factor`` or
        more from the median size of the collection, as (name, size over the median): in one template
        family that is another unit (millimetres among metres), not another shape."""
        def size(a):  # in chunks: a full dataset's copy of its shapes would cost gigabytes
            return np.concatenate([np.sqrt(((a[i:i + 256] - a[i:i + 256].mean(axis=1, keepdims=True)) ** 2).sum(axis=2).mean(axis=1))
                                   for i in range(0, len(a), 256)]) if len(a) else np.zeros(0)

        sizes = np.concatenate([size(self.train), size(self.test)])
        median = float(np.median(sizes))
        if not median > 0:
            return []
        names = self.names.get("train", []) + self.names.get("test", [])
        names = names if len(names) == len(sizes) else [f"shape {i}" for i in range(len(sizes))]
        ratio = sizes / median
        return [(names[i], float(ratio[i])) for i in np.flatnonzero((ratio >= factor) | (ratio <= 1 / factor))]

    def pose_spread(self, sample: int = 64) -> tuple[float, float]:
        """How far the training shapes' poses lie apart: the median angle (degrees) of the rotation and
        the median distance of the centroids (over the median size) that bring each of up to ``sample``
        of them onto the first by rigid Procrustes. A registered family lies at a few degrees and a
        small fraction of its size; a collection in random poses at tens of degrees or several sizes."""
        from hearshape.align import procrustes

        train = self.train[np.linspace(0, len(self.train) - 1, min(sample, len(self.train))).astype(int)]
        if len(train) < 2:
            return 0.0, 0.0
        first = train[0]
        size = float(np.median([np.sqrt(((x - x.mean(0)) ** 2).sum(1).mean()) for x in train]))
        angles = [np.degrees(np.arccos(np.clip((np.trace(procrustes(x, first).rotation) - 1) / 2, -1, 1))) for x in train[1:]]
        moves = [float(np.linalg.norm(x.mean(0) - first.mean(0))) for x in train[1:]]
        return float(np.median(angles)), float(np.median(moves)) / max(size, 1e-300)

    def check(self, source: str) -> None:
        for name in ("faces", "train", "test"):
            a = getattr(self, name)
            if not isinstance(a, np.ndarray):
                raise InvalidShapeError(f"{source}: the collection's {name} should be a NumPy array, got a {type(a).__name__}")
        V = self.train.shape[1] if self.train.ndim == 3 else None
        for name in ("train", "test"):
            a = getattr(self, name)
            if a.ndim != 3 or a.shape[1:] != (V, 3):
                want = f"(n, {V}, 3)" if V is not None else "(n, V, 3): n shapes of V vertices"
                raise InvalidShapeError(f"{source}: {name} shapes should be {want}, got {a.shape}")
            if len(a) == 0:
                raise InvalidShapeError(f"{source}: the {name} split is empty")
            if not np.all(np.isfinite(a)):
                bad = np.flatnonzero(~np.isfinite(a).all(axis=(1, 2)))
                raise InvalidShapeError(f"{source}: {name} shapes {bad[:5].tolist()} hold NaN or inf")
        if len(self.faces):  # the template's faces, named with the dataset (a mesh built from them said it without)
            f = self.faces
            if f.ndim != 2 or f.shape[1] != 3:
                raise InvalidShapeError(f"{source}: the template's faces should be an (F, 3) array of vertex indices, got shape {f.shape}")
            if f.min() < 0 or f.max() >= V:
                raise InvalidShapeError(f"{source}: the template's face indices should lie in [0, {V - 1}] for its {V} vertices, "
                                        f"got indices from {f.min()} to {f.max()}")
        for name in ("train", "test"):
            meshes = getattr(self, f"{name}_meshes")
            if meshes and len(meshes) != len(getattr(self, name)):
                raise InvalidShapeError(f"{source}: {len(meshes)} {name} meshes for {len(getattr(self, name))} {name} shapes")
            if len(self.faces) == 0 and not meshes:
                raise InvalidShapeError(f"{source}: a collection without template faces needs its {name} meshes")
        if self.train_alt and len(self.train_alt) != len(self.train):
            raise InvalidShapeError(f"{source}: {len(self.train_alt)} alternative meshes for {len(self.train)} training shapes")
        for res, meshes in self.test_remeshed.items():
            if len(meshes) != len(self.test):
                raise InvalidShapeError(f"{source}: {len(meshes)} remeshed copies at {res} for {len(self.test)} test shapes")
        for name, copies in self.test_unseen.items():
            for res, meshes in copies.items():
                if len(meshes) != len(self.test):
                    raise InvalidShapeError(f"{source}: {len(meshes)} {name} copies at {res} for {len(self.test)} test shapes")


ROTATE = ("none", "z", "so3")
POINT_SAMPLING = ("dataset", "poisson_disk", "uniform", "scan", "mixed")


def unseen_job(remesher: str, res: str) -> str:
    """The key of the spectra of ``remesher``'s test copies at ``res`` in :attr:`ShapeDataModule.evals`."""
    return f"test_{remesher}@{res}"


def turned(points, R):
    """``points`` (N, 3), a NumPy array or a tensor, turned by ``R`` (3, 3) about their centroid."""
    centre = points.mean(0)
    return (points - centre) @ R.T + centre


def random_rotation(rng: np.random.Generator, mode: str) -> np.ndarray:
    """A (3, 3) rotation: about z by a uniform angle, or uniform over SO(3) (QR of a Gaussian matrix)."""
    if mode == "z":
        a = rng.uniform(0, 2 * np.pi)
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _train_remeshing(template: Mesh, kind: str, n_vertices: int, error: InvalidShapeError | None = None):
    """One connectivity of the training copies by ``kind`` (a name of :data:`hearshape.remesh.IN_HOUSE`);
    where that kind cannot remesh this template at this size (or already failed on a shape, ``error``;
    the remeshers of :data:`hearshape.remesh.PER_SHAPE`), hearshape's other remesher, with a warning."""
    import warnings

    from hearshape.remesh import IN_HOUSE

    if error is None:
        try:
            return IN_HOUSE[kind](template, n_vertices)
        except InvalidShapeError as e:
            error = e
    for other, remesher in IN_HOUSE.items():
        if other == kind:
            continue
        try:
            out = remesher(template, n_vertices)
        except InvalidShapeError:
            continue
        warnings.warn(f"training copies: {error}; this connectivity comes from the {other!r} remesher instead", stacklevel=3)
        return out
    raise error


def _is_fraction(v) -> bool:
    """Whether ``v`` is a number (not a bool) in [0, 1]."""
    return not isinstance(v, bool) and isinstance(v, (int, float)) and 0 <= v <= 1


def _jitter(mesh: Mesh, amount: float, rng: np.random.Generator) -> Mesh:
    """``mesh`` with each vertex moved in a random direction by up to ``amount`` times the mean edge length;
    the unmoved mesh when a move would leave a face degenerate."""
    from hearshape.shapes import mesh_problems

    edges, _ = mesh.edges()
    h = float(np.linalg.norm(mesh.verts[edges[:, 0]] - mesh.verts[edges[:, 1]], axis=1).mean())
    d = rng.standard_normal(mesh.verts.shape)
    d *= (amount * h * rng.random(len(d)) / np.linalg.norm(d, axis=1).clip(1e-12))[:, None]
    moved = Mesh(mesh.verts + d, mesh.faces)
    return mesh if mesh_problems(moved, manifold=False) else moved


class _Split(torch.utils.data.Dataset):
    def __init__(self, tensors: dict[str, torch.Tensor], alt: torch.Tensor | None, alt_fraction: float, seed: int,
                 rotate: str = "none", noise: float = 0.0, alt_vertices: torch.Tensor | None = None,
                 point_pool: torch.Tensor | None = None):
        self.t = tensors
        self.point_pool = point_pool
        self.alt = alt
        self.alt_fraction = alt_fraction
        self.rotate = rotate
        self.noise = noise
        self.alt_vertices = alt_vertices
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.t["verts"])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = {k: v[i] for k, v in self.t.items()}
        if self.point_pool is not None:  # one of the shape's point inputs, a fresh pick each time
            item["points"] = self.point_pool[i, self.rng.integers(self.point_pool.shape[1])]
        use_alt = self.alt is not None and self.rng.random() < self.alt_fraction
        item["evals_in"] = self.alt[i] if use_alt else item["evals"]
        item["vertices_in"] = self.alt_vertices[i] if use_alt else torch.tensor(float(item["verts"].shape[0]))
        if use_alt and self.noise > 0:  # a coarse copy's spectrum is a noisy one; the shape's own stays exact
            level = self.noise * self.rng.random()
            g = torch.as_tensor(self.rng.standard_normal(len(item["evals_in"])), dtype=item["evals_in"].dtype)
            item["evals_in"] = item["evals_in"] * (1 + level * g).clamp_min(0.5)
        if self.rotate != "none" and "points" in item:  # the point encoder sees any pose; targets stay aligned
            item["points"] = turned(item["points"], torch.as_tensor(random_rotation(self.rng, self.rotate), dtype=item["points"].dtype))
        return item


class ShapeDataModule(L.LightningDataModule, abc.ABC):
    """A collection of shapes in one connectivity, their spectra, and the batches to train on.

    Parameters
    ----------
    discretization
        registered name or instance; every spectrum of the dataset comes from it
    k
        eigenvalues per spectrum
    normalize
        ``"none"`` or ``"area"``, as :func:`hearshape.spectrum`
    batch_size
        shapes per batch
    spectra_workers
        processes computing spectra
    cache
        the spectrum cache (see :func:`hearshape.spectra`)
    val_fraction
        training shapes held out for validation (at least one, when above 0); 0 holds none out, so
        no validation runs and the checkpoint's confidence has no held-out inputs to rank among
    alt_fraction
        how often pi reads the spectrum of a remeshed copy instead of the shape's own
    remesh
        when the dataset gives no remeshed copies of its own, make them by decimating the mean
        training shape (:func:`hearshape.remesh.decimate`): test copies at 1000, 500 and 200 vertices
        (those below the template's count) and, for the training shapes, copies in one of
        ``n_train_remeshes`` connectivities of ``remesh_min`` to ``remesh_max`` vertices, drawn at random
    n_train_remeshes
        coarse connectivities the training copies are spread over
    train_remeshers
        hearshape's own remeshers that make those connectivities, taken in turn: of
        :data:`hearshape.remesh.IN_HOUSE`, ``"hearshape"`` (quadric collapse of the mean shape,
        vertices on its surface where it bends) and ``"hearshape-isotropic"`` (even edges), one
        connectivity carried to every shape; of :data:`hearshape.remesh.PER_SHAPE`,
        ``"hearshape-quadric"`` (each shape decimated by its own quadrics, new vertices at the
        quadric optimum, as most decimators leave them); copies of several kinds teach pi less of one
        remesher's bias
    remesh_min
        the training copies' vertex counts are drawn log-uniformly from this to ``remesh_max``
    remesh_max
        the training copies' largest vertex count (at most the template's count less one)
    remesh_jitter
        each training copy's vertices moved at random, by up to this fraction of the copy's
        mean edge length (the fraction drawn per copy, the directions per vertex): copies whose
        vertices do not sit exactly where one remesher puts them, so that pi learns to ignore how a
        surface was discretized rather than one remesher's bias (0: no jitter)
    spectrum_noise
        each remeshed copy's spectrum that pi reads multiplied by ``1 + s * g``, ``g`` a
        standard normal per eigenvalue and ``s`` drawn per sample up to this value; the shape's own
        spectrum stays exact (0: none)
    test_remeshers
        remeshers of other libraries (names of :data:`hearshape.remesh.REMESHERS`) that
        make further test copies at 1000, 500 and 200 vertices, each vertex order permuted and the
        copy moved rigidly at random; no part of training uses them, and the evaluation reports them
        apart, as unseen (``[]``: none)
    align
        template collections only: ``"translation"``, ``"rigid"`` or ``"similarity"`` Procrustes
        to the mean, iterated (:mod:`hearshape.align`), before anything else; the shapes, their point
        samples and copies, and so every recovery, are in that aligned frame (centroid at the origin);
        run against a checkpoint (``test``, ``validate``, ``predict``, a resumed ``fit``), every shape
        is aligned to that model's frame instead (:meth:`use_frame`), so that adding, removing or
        renaming a file cannot move it
    rotate
        the point encoder's training inputs turned at random, ``"z"`` (about the vertical) or
        ``"so3"`` (any rotation), for scans in any pose; the reconstruction targets stay aligned
    point_sampling
        where the point encoder's inputs come from: ``"dataset"`` (the dataset's own,
        e.g. random vertices), ``"poisson_disk"`` or ``"uniform"`` surface samples, or ``"scan"``:
        what ``scan_views`` depth cameras in random directions see (open3d), with ``scan_noise``; or
        ``"mixed"``: per shape at random, Poisson-disk samples or a scan of 1 to ``scan_views`` views;
        every sample has the dataset's point count (scans are resampled to it)
    scan_views
        the depth cameras of ``point_sampling="scan"`` (at most this many with ``"mixed"``)
    scan_noise
        the depth noise of those scans, a fraction of the shape's size
    point_samples
        with ``point_sampling`` other than ``"dataset"``: how many inputs are drawn for each training
        shape (each its own samples, or its own scan with its own cameras); every time a shape comes
        in a training batch, one of them at random. 1: one fixed input a shape. Validation and test
        shapes keep one
    seed
        every random choice of the dataset
    """

    def __init__(
        self,
        discretization: str | Discretization = "CubicFEM",
        k: int = 30,
        normalize: str = "none",
        batch_size: int = 16,
        spectra_workers: int = 2,
        cache: bool | str = True,
        val_fraction: float = 0.05,
        alt_fraction: float = 0.5,
        remesh: bool = True,
        n_train_remeshes: int = 24,
        train_remeshers: tuple[str, ...] | list[str] = ("hearshape", "hearshape-isotropic"),
        remesh_min: int = 200,
        remesh_max: int = 1000,
        remesh_jitter: float = 0.3,
        spectrum_noise: float = 0.05,
        test_remeshers: tuple[str, ...] | list[str] = ("open3d-quadric", "open3d-clustering"),
        align: Literal["none", "translation", "rigid", "similarity"] = "none",
        rotate: Literal["none", "z", "so3"] = "none",
        point_sampling: Literal["dataset", "poisson_disk", "uniform", "scan", "mixed"] = "dataset",
        scan_views: int = 1,
        scan_noise: float = 0.0,
        point_samples: int = 1,
        seed: int = 0,
    ):
        super().__init__()
        from hearshape.task import check_positive

        self.discretization = resolve_discretization(discretization)
        self.k = int(k)
        self.normalize = normalize
        self.batch_size = check_positive("batch_size", batch_size)
        self.spectra_workers = check_positive("spectra_workers", spectra_workers)
        self.cache = cache
        if not _is_fraction(val_fraction) or val_fraction == 1:  # every shape held out: nothing left to train on
            raise InvalidOptionError(f"val_fraction should be a fraction in [0, 1), got {val_fraction!r}")
        if not _is_fraction(alt_fraction):
            raise InvalidOptionError(f"alt_fraction should be a fraction in [0, 1], got {alt_fraction!r}")
        if not scan_noise >= 0:
            raise InvalidOptionError(f"scan_noise should be at least 0, got {scan_noise!r}")
        check_positive("scan_views", scan_views)
        check_positive("n_train_remeshes", n_train_remeshes, 0)
        self.val_fraction = float(val_fraction)
        self.alt_fraction = float(alt_fraction)
        self.remesh = bool(remesh)
        self.n_train_remeshes = int(n_train_remeshes)
        self.remesh_jitter, self.spectrum_noise = float(remesh_jitter), float(spectrum_noise)
        self.remesh_min = check_positive("remesh_min", remesh_min, 4)
        self.remesh_max = int(remesh_max)
        if self.remesh_max < self.remesh_min:
            raise InvalidOptionError(f"remesh_max should be at least remesh_min ({remesh_min}), got {remesh_max}")
        if self.remesh_jitter < 0 or self.spectrum_noise < 0:
            raise InvalidOptionError(f"remesh_jitter and spectrum_noise should be at least 0, got {remesh_jitter} and {spectrum_noise}")
        from hearshape.remesh import IN_HOUSE, PER_SHAPE, REMESHERS

        own = {**IN_HOUSE, **PER_SHAPE}
        self.train_remeshers = tuple(train_remeshers)
        if not self.train_remeshers or any(r not in own for r in self.train_remeshers):
            raise InvalidOptionError(f"train_remeshers should name one or more of {sorted(own)}, got {list(self.train_remeshers)}")
        self.test_remeshers = tuple(test_remeshers)
        unknown = [r for r in self.test_remeshers if r not in REMESHERS or r in own]
        if unknown:
            raise InvalidOptionError(f"test_remeshers should name remeshers of other libraries, {sorted(set(REMESHERS) - set(own))}, got {unknown}")
        from hearshape.align import ALIGN

        if align not in ALIGN:
            raise InvalidOptionError(f"align should be one of {ALIGN}, got {align!r}")
        if rotate not in ROTATE:
            raise InvalidOptionError(f"rotate should be one of {ROTATE}, got {rotate!r}")
        self.align, self.rotate = align, rotate
        if point_sampling not in POINT_SAMPLING:
            raise InvalidOptionError(f"point_sampling should be one of {POINT_SAMPLING}, got {point_sampling!r}")
        self.point_sampling, self.scan_views, self.scan_noise = point_sampling, int(scan_views), float(scan_noise)
        if isinstance(point_samples, bool) or int(point_samples) != point_samples or point_samples < 1:
            raise InvalidOptionError(f"point_samples should be a whole number of at least 1, got {point_samples!r}")
        self.point_samples = int(point_samples)
        self.seed = int(seed)
        self._collection: Collection | None = None
        self.frame: np.ndarray | None = None  # a trained model's mean shape, the frame to align to (use_frame)
        self._limit_val = (None, None)  # the trainer whose limit_val_batches setup set to 0, and its own value
        self.evals: dict[str, np.ndarray] = {}

    # -- what subclasses give --------------------------------------------------------------------------

    @abc.abstractmethod
    def build(self) -> Collection:
        """The shapes. Called once, lazily; deterministic given the hyperparameters."""

    @property
    @abc.abstractmethod
    def n_vertices(self) -> int:
        """V of the template, known without building the collection."""

    # -- shared machinery ------------------------------------------------------------------------------

    @property
    def collection(self) -> Collection:
        if self._collection is None:
            c = self._built()
            c.check(type(self).__name__)
            odd = c.unit_outliers() if len(c.faces) else []
            if odd:
                shown = ", ".join(f"{Path(n).name} {r:.0f}x" if r > 1 else f"{Path(n).name} 1/{1 / r:.0f}" for n, r in odd[:4]) + (f" and {len(odd) - 4} more" if len(odd) > 4 else "")
                log.warning("hearshape: warning: %s: %d of %d shapes lie an order of magnitude or more from the median size (%s): "
                            "another unit? A spectrum scales as 1/size^2, so they dominate training (align: similarity would scale every "
                            "shape to the mean size, a unit of none); rescale them to one unit",
                            type(self).__name__, len(odd), len(c.train) + len(c.test), shown)
            if self.align != "none" and len(c.faces):
                self._align(c)
            elif len(c.faces) and c.template_kind == "mesh":
                angle, moved = c.pose_spread()
                if angle > POSE_ANGLE or moved > POSE_MOVE:  # a spectrum cannot hear a pose: the model would have to guess it
                    log.warning("hearshape: warning: %s: the training shapes lie in different poses (a median %.0f degrees and %.2g "
                                "of their size apart) and align is none: a spectrum hears no pose, so the model would learn to "
                                "answer their average; align: rigid (CLI: --data.init_args.align rigid) aligns them first",
                                type(self).__name__, angle, moved)
            if self.point_sampling != "dataset" and c.train_points is not None:
                self._sample_points(c)
            # the remeshed copies take a while on a large template (half a minute on the CoMA face): a bar on a terminal
            from hearshape.spectrum import _progress

            own = self.remesh and len(c.faces) > 0  # hearshape's copies: a step per training connectivity and test resolution
            unseen = bool(self.test_remeshers) and c.template_kind != "contour"  # other libraries' surface remeshers
            steps = (self.n_train_remeshes + len(RESOLUTIONS)) * own + len(self.test_remeshers) * len(RESOLUTIONS) * unseen
            trainer = getattr(self, "trainer", None)
            with _progress(steps, trainer is None or trainer.global_rank == 0, desc="remeshed copies", unit="set") as bar:
                if own:
                    self._add_remeshed(c, bar.update)
                if unseen:
                    self._add_unseen(c, bar.update)
            if not (c.train_alt and self.alt_fraction > 0):  # then no remesher is seen in training
                c.test_remeshed_seen, c.seen_copies = False, set()
            self._collection = c
        return self._collection

    def _built(self) -> Collection:
        """:meth:`build`, with a plugin's mistakes in one line that names it: its own exception
        (chained, for its traceback), or something other than a :class:`Collection`."""
        from hearshape.errors import plugin_call

        return plugin_call(type(self), "build", self.build, Collection, "a hearshape.data.Collection (faces, train and test arrays)")

    def _n_val(self, n: int) -> int:
        """How many of ``n`` training shapes the validation split holds out."""
        return max(1, int(round(self.val_fraction * n))) if n > 1 and self.val_fraction > 0 else 0  # 0: no validation split

    def _check_training_size(self, n: int, world: int = 1) -> None:
        """Refuse, when training starts, a batch of one shape or a collection that leaves fewer than two
        training shapes a process: pi's batch norm normalizes over a batch's shapes (a traceback at the
        first step before). Testing and prediction take any size."""
        why = "batch norm, in pi, normalizes over a batch's shapes"
        if self.batch_size < 2:
            raise InvalidOptionError(f"batch_size should be at least 2 for training, got {self.batch_size}: {why}")
        n_val = self._n_val(n)
        if n - n_val < 2 * world:
            held = f" after holding {n_val} out for validation (val_fraction {self.val_fraction:g})" if n_val else ""
            each = f" ({world} processes: 2 each)" if world > 1 else ""
            way = "add training shapes" + (", or set val_fraction 0 (CLI: --data.val_fraction 0) to train on every one" if n_val and n >= 2 * world else "")
            raise InvalidOptionError(f"{type(self).__name__}: {n - n_val} training shape{'s' * (n - n_val != 1)}{held}; "
                                     f"training needs at least {2 * world}{each} ({why}): {way}")

    def use_frame(self, mean_shape) -> None:
        """Align to a trained model's frame: its (V, 3) mean training shape, onto which every shape is
        aligned once, instead of this collection's own mean (iterated Procrustes starts from the first
        training shape's orientation, so a folder with a file added, removed or renamed would come out
        in another frame than the model's, and its errors measured in the wrong one). Only where
        ``align`` is not ``"none"`` and before the collection is built; a mean of another size is left
        to the checkpoint's own checks."""
        mean_shape = np.asarray(mean_shape, dtype=np.float64)
        if self.align == "none" or mean_shape.shape != (self.n_vertices, 3):
            return
        if self._collection is not None:
            raise InvalidOptionError(f"{type(self).__name__}: use_frame comes before the collection is built")
        self.frame = mean_shape

    def _align(self, c: Collection) -> None:
        """Procrustes of the training shapes to their mean, the test shapes to that mean; everything that
        belongs to a shape (its points, its copies) moves with it."""
        from hearshape.align import align_collection

        if self.frame is not None:  # a trained model's frame: each shape once onto its mean shape
            c.train, moves, mean = align_collection(c.train, self.align, reference=self.frame)
        else:
            c.train, moves, mean = align_collection(c.train, self.align)
        c.test, test_moves, _ = align_collection(c.test, self.align, reference=mean)
        for name, ts in (("train_points", moves), ("test_points", test_moves)):
            pts = getattr(c, name)
            if pts is not None:
                setattr(c, name, np.stack([t(p) for t, p in zip(ts, pts)]))
        c.train_alt = [Mesh(t(m.verts), m.faces) for t, m in zip(moves, c.train_alt)]
        c.test_remeshed = {res: [Mesh(t(m.verts), m.faces) for t, m in zip(test_moves, ms)] for res, ms in c.test_remeshed.items()}
        c.test_unseen = {name: {res: [Mesh(t(m.verts), m.faces) for t, m in zip(test_moves, ms)] for res, ms in copies.items()}
                         for name, copies in c.test_unseen.items()}  # a dataset's own further copies (the sphere's)

    def _sample_points(self, c: Collection) -> None:
        """The point encoder's inputs as surface samples or depth scans of each shape (open3d), seeded;
        ``point_samples`` draws for each training shape."""
        rng = np.random.default_rng(self.seed + 3)
        for part in ("train", "test"):
            n = getattr(c, f"{part}_points").shape[1]
            meshes = list(getattr(c, f"{part}_meshes")) or [Mesh(v, c.faces) for v in getattr(c, part)]
            setattr(c, f"{part}_points", np.stack([self._draw_points(m, n, rng, self.seed + i) for i, m in enumerate(meshes)]))
            if part == "train" and self.point_samples > 1:
                more = np.random.default_rng(self.seed + 5)
                draws = [[self._draw_points(m, n, more, int(np.random.SeedSequence([self.seed, s, i]).generate_state(1)[0] >> 1))
                          for s in range(1, self.point_samples)] for i, m in enumerate(meshes)]
                c.train_point_pool = np.concatenate([c.train_points[:, None], np.array(draws)], axis=1)

    def _draw_points(self, m: Mesh, n: int, rng: np.random.Generator, seed: int) -> np.ndarray:
        """One point input of ``n`` points for the surface ``m``, as ``point_sampling`` says."""
        from hearshape.pointclouds import sample, scan

        how = self.point_sampling
        if how == "mixed":
            how = "poisson_disk" if rng.random() < 1 / (self.scan_views + 1) else "scan"
        if how == "scan":
            n_views = self.scan_views if self.point_sampling == "scan" else int(rng.integers(1, self.scan_views + 1))
            views = rng.standard_normal((n_views, 3))
            pts = scan(m, views, resolution=96, noise=self.scan_noise, seed=seed).points
            return pts[rng.choice(len(pts), n, replace=len(pts) < n)]
        return sample(m, n, how, seed=seed).points

    def _add_remeshed(self, c: Collection, step=lambda n=1: None) -> None:
        from hearshape.remesh import PER_SHAPE, decimate

        V = c.train.shape[1]
        template = Mesh(c.train.mean(axis=0), c.faces)
        own_test = not c.test_remeshed  # the test copies by hearshape's decimation, made here
        if not c.test_remeshed:
            for res in RESOLUTIONS:
                if int(res) < V:
                    r = decimate(template, int(res))
                    c.test_remeshed[res] = [r.apply(v) for v in c.test]
                step()
        else:  # the dataset's own
            step(len(RESOLUTIONS))
        hi = min(self.remesh_max, V - 1)
        lo = min(self.remesh_min, hi)
        if not c.train_alt and self.n_train_remeshes > 0 and not hi > lo and self.alt_fraction > 0:
            log.warning("hearshape: warning: %s: the template has %d vertices, no more than remesh_min %d: training gets no "
                        "remeshed copies (the remeshers only coarsen), so alt_fraction %g has no effect%s; lower remesh_min "
                        "(CLI: --data.remesh_min) to have them", type(self).__name__, V, self.remesh_min, self.alt_fraction,
                        "" if c.test_remeshed else ", and the evaluation has no remeshed test copies")
        if not c.train_alt and self.n_train_remeshes > 0 and hi > lo:
            rng = np.random.default_rng(self.seed + 2)
            # log-uniform targets, off the test resolutions' exact counts
            targets = np.exp(rng.uniform(np.log(lo), np.log(hi), self.n_train_remeshes)).astype(int)
            kinds = [self.train_remeshers[j % len(self.train_remeshers)] for j in range(len(targets))]
            remeshings = []
            for kind, n in zip(kinds, targets):
                remeshings.append(None if kind in PER_SHAPE else _train_remeshing(template, kind, int(n)))
                if kind not in PER_SHAPE:  # a per-shape kind's step comes with its copies, below
                    step()
            which = rng.integers(0, len(remeshings), len(c.train))
            fallback: dict[int, object] = {}

            def copy(j: int, v: np.ndarray) -> Mesh:
                if remeshings[j] is not None:
                    return remeshings[j].apply(v)
                try:  # a remesher of each shape on its own
                    return PER_SHAPE[kinds[j]](Mesh(v, c.faces), int(targets[j]))
                except InvalidShapeError as e:
                    if j not in fallback:
                        fallback[j] = _train_remeshing(template, kinds[j], int(targets[j]), error=e)
                    return fallback[j].apply(v)

            c.train_alt = [copy(j, v) for j, v in zip(which, c.train)]
            step(sum(kind in PER_SHAPE for kind in kinds))
            if own_test:  # those copies are seen only where training's remeshers include the decimation
                c.test_remeshed_seen = "hearshape" in kinds
            if self.remesh_jitter > 0:
                c.train_alt = [_jitter(m, self.remesh_jitter * rng.random(), rng) for m in c.train_alt]
        else:  # the dataset's own copies, or none to make
            step(self.n_train_remeshes)

    def _add_unseen(self, c: Collection, step=lambda n=1: None) -> None:
        """Test copies by other libraries' remeshers, permuted and moved: what a user's own meshes look like."""
        from hearshape.align import Similarity
        from hearshape.remesh import RemeshError, mean_surface_gap, remesh_family

        meshes = list(c.test_meshes) or [Mesh(v, c.faces) for v in c.test]
        template = Mesh(c.train.mean(axis=0), c.faces) if len(c.faces) else None
        rng = np.random.default_rng(self.seed + 4)
        for name in self.test_remeshers:
            copies = {}
            for res in RESOLUTIONS:
                step()
                if all(int(res) < len(m.verts) for m in meshes):
                    out = []
                    try:
                        coarse = remesh_family(meshes, int(res), name, template=template)
                    except RemeshError as exc:  # one odd mesh of a user's folder: that row of the report goes, not the run
                        given = c.names.get("test", [])
                        shape = given[exc.index] if exc.index < len(given) else f"test shape {exc.index}"
                        log.warning("hearshape: warning: no %s copies at %s vertices for the evaluation: %s: %s; that row is left out",
                                    name, res, shape, exc.reason)
                        continue
                    # how far the copies lie from the surface, before they move (8 shapes are enough to say)
                    c.unseen_surface.setdefault(name, {})[res] = mean_surface_gap(coarse[:8], meshes[:8])
                    for m in coarse:
                        order = rng.permutation(len(m.verts))
                        move = Similarity(random_rotation(rng, "so3"), 1.0, rng.normal(0, 1, 3) * np.sqrt(m.area))
                        out.append(Mesh(move(m.verts[order]), np.argsort(order)[m.faces]))
                    copies[res] = out
            c.test_unseen[name] = copies

    def _names(self, job: str, n: int) -> list[str]:
        given = self.collection.names.get(job.split("_")[0], [])
        suffix = "" if job in ("train", "test") else f" ({job.split('_', 1)[1]} copy)"
        return [f"{given[i]}{suffix}" if i < len(given) else f"{job} shape {i}" for i in range(n)]

    def _jobs(self) -> dict[str, list[Shape]]:
        c = self.collection
        jobs = {
            "train": list(c.train_meshes) or [Mesh(v, c.faces) for v in c.train],
            "test": list(c.test_meshes) or [Mesh(v, c.faces) for v in c.test],
        }
        if c.train_alt and self.alt_fraction > 0:
            jobs["train_alt"] = list(c.train_alt)
        for res, meshes in c.test_remeshed.items():
            jobs[f"test_{res}"] = list(meshes)
        for name, copies in c.test_unseen.items():
            for res, meshes in copies.items():
                jobs[unseen_job(name, res)] = list(meshes)
        return jobs

    def _spectra(self, shapes: list[Shape], names: list[str], progress: bool = True, **share) -> list:
        return spectra(
            shapes, self.discretization, k=self.k, normalize=self.normalize,
            workers=self.spectra_workers, cache=self.cache, progress=progress, names=names, **share,
        )

    def prepare_data(self) -> None:
        """Nothing to download; spectra are computed in :meth:`setup`, split across ranks."""

    def setup(self, stage: str | None = None) -> None:
        trainer = getattr(self, "trainer", None)
        world = trainer.world_size if trainer is not None else 1
        if stage == "fit":  # before any spectrum: a run that cannot train says so at once
            self._check_training_size(len(self.collection.train), world)
            if trainer is not None and self._n_val(len(self.collection.train)) == 0:
                # val_fraction 0: no validation, said by the option; Lightning's "Total length of DataLoader
                # across ranks is zero. Please make sure this was your intention." would ask it again
                self._limit_val = (trainer, trainer.limit_val_batches)  # given back at the fit's end (teardown)
                trainer.limit_val_batches = 0
        if self.evals:
            return
        jobs = self._jobs()
        rank = trainer.global_rank if trainer is not None else 0
        names = {job: self._names(job, len(shapes)) for job, shapes in jobs.items()}
        flat = [s for shapes in jobs.values() for s in shapes]
        flat_names = [n for job in jobs for n in names[job]]
        share = {}
        if world > 1:  # each rank fills its share of the cache, waits for the others, then reads everything
            # the ranks on this machine share its cores (Lightning's launcher leaves each library every core)
            share = dict(rank=rank, world_size=world, barrier=lambda: trainer.strategy.barrier("hearshape-spectra"),
                         threads=rank_threads(world, local=getattr(trainer, "num_devices", None)))
        from hearshape.spectrum import progress_kind

        # a bar on a terminal, lines in a log; none where the run turned its progress bar off
        shown = rank == 0 and (trainer is None or getattr(trainer, "progress_bar_callback", None) is not None)
        out = iter(self._spectra(flat, flat_names, progress=shown and progress_kind(), **share))
        self.evals = {job: np.stack([next(out).eigenvalues for _ in shapes]) for job, shapes in jobs.items()}
        c = self.collection
        n = len(c.train)
        order = np.random.default_rng(self.seed).permutation(n)
        n_val = self._n_val(n)
        self._val_idx, self._train_idx = np.sort(order[:n_val]), np.sort(order[n_val:])

    def teardown(self, stage: str | None = None) -> None:
        trainer, limit = self._limit_val
        if trainer is not None:  # the trainer's own setting again, for whatever it runs next
            trainer.limit_val_batches, self._limit_val = limit, (None, None)

    def _split(self, idx: np.ndarray, part: str, alt: bool) -> _Split:
        c = self.collection
        verts = c.train if part == "train" else c.test
        t = {
            "verts": torch.as_tensor(verts[idx], dtype=torch.float32),
            "evals": torch.as_tensor(self.evals[part][idx], dtype=torch.float32),
        }
        pts = c.train_points if part == "train" else c.test_points
        if pts is not None:
            t["points"] = torch.as_tensor(pts[idx], dtype=torch.float32)
        alt_evals = alt_vertices = None
        if alt and "train_alt" in self.evals:
            alt_evals = torch.as_tensor(self.evals["train_alt"][idx], dtype=torch.float32)
            alt_vertices = torch.tensor([float(c.train_alt[i].n_points) for i in idx])
        pool = None  # the training loader (alt) draws among each shape's point inputs; the others keep the first
        if alt and c.train_point_pool is not None:
            pool = torch.as_tensor(c.train_point_pool[idx], dtype=torch.float32)
        return _Split(t, alt_evals, self.alt_fraction, self.seed, rotate=self.rotate if alt else "none",
                      noise=self.spectrum_noise if alt else 0.0, alt_vertices=alt_vertices, point_pool=pool)

    def _loader(self, ds, shuffle: bool):
        trainer = getattr(self, "trainer", None)
        world = trainer.world_size if trainer is not None else 1
        # a last batch of one shape would break batch norm; drop the remainder when a full batch is left
        drop_last = shuffle and len(ds) // world > self.batch_size
        return torch.utils.data.DataLoader(ds, batch_size=self.batch_size, shuffle=shuffle, drop_last=drop_last)

    def train_dataloader(self):
        return self._loader(self._split(self._train_idx, "train", alt=True), shuffle=True)

    def val_dataloader(self):
        return self._loader(self._split(self._val_idx, "train", alt=False), shuffle=False)

    def test_dataloader(self):
        return self._loader(self._split(np.arange(len(self.collection.test)), "test", alt=False), shuffle=False)

    def predict_dataloader(self):
        return self.test_dataloader()

    def calibration_data(self, point_input: bool = False) -> dict[str, np.ndarray]:
        """What a model ranks later inputs against: the training shapes it encodes (points for a
        point encoder) and the validation split's spectra, held out from training, with those of
        their remeshed copies (what a low-resolution input of the family looks like); for a point
        encoder also the validation split's point inputs (``heldout_points``: every draw of each
        shape, in the poses training gives them), what a point cloud of the family looks like."""
        c = self.collection
        points = point_input and c.train_points is not None
        inputs = (c.train_points if points else c.train)[self._train_idx]
        held = [self.evals["train"][self._val_idx]]
        vertices = [np.full(len(self._val_idx), float(c.train.shape[1]))]
        if "train_alt" in self.evals:
            held.append(self.evals["train_alt"][self._val_idx])
            vertices.append(np.array([float(c.train_alt[i].n_points) for i in self._val_idx]))
        out = {"train_inputs": inputs, "heldout_spectra": np.concatenate(held), "heldout_vertices": np.concatenate(vertices)}
        if points and len(self._val_idx):
            pool = c.train_points[self._val_idx, None] if c.train_point_pool is None else c.train_point_pool[self._val_idx]
            clouds = pool.reshape(-1, *pool.shape[2:])
            if self.rotate != "none":  # the poses training shows the encoder (its loader's rotations)
                rng = np.random.default_rng(self.seed + 5)
                clouds = np.stack([turned(p, random_rotation(rng, self.rotate)) for p in clouds])
            out["heldout_points"] = clouds
        return out

    def model_info(self) -> dict[str, Any]:
        """What a model trained on this data records: template, centring, spectra, discretization."""
        c = self.collection
        train = c.train[self._train_idx]
        d = self.discretization
        return {
            "mean_shape": train.mean(axis=0),
            "spectra": self.evals["train"][self._train_idx],
            "faces": c.faces,
            "template_kind": c.template_kind,
            "spectrum": SpectrumSpec(d.name, dict(d.options), self.k, self.normalize),
            "dataset": type(self).__name__,
            "seen_remeshers": c.seen_remeshers,
            "align": self.align if len(c.faces) else "none",
            "train_shapes": train,
            # a few spectra to start from, for the explorer: names are the split and the index
            "examples": {f"{part} {i}": self.evals[part][i].tolist()
                         for part, idx in (("train", self._train_idx[:16]), ("test", np.arange(min(16, len(c.test)))))
                         for i in idx},
        }

