"""Closed planar contours in one sampling: a synthetic family, and contours read from files."""

from __future__ import annotations

import fnmatch
import glob
from pathlib import Path
from typing import Optional

import numpy as np

from hearshape.data import Collection, ShapeDataModule
from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.shapes import Contour, polygon_area

N_BUMPS = 6
N_PARAMS = 2 + N_BUMPS  # two scales, then the bumps' heights
CONTOUR_SUFFIXES = (".npy", ".txt", ".xyz", ".npz", ".ply", ".obj", ".off")


def resample(points: np.ndarray, n: int, start: float = 0.0) -> np.ndarray:
    """``n`` points evenly spaced by arc length along the closed polyline ``points`` (N, d), the first at
    the fraction ``start`` of its length from the first point; (n, d)."""
    p = np.asarray(points, dtype=np.float64)
    closed = np.vstack([p, p[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    t = (start + np.arange(n) / n) % 1.0 * s[-1]
    return np.stack([np.interp(t, s, closed[:, d]) for d in range(p.shape[1])], axis=1)


def counter_clockwise(points: np.ndarray) -> np.ndarray:
    """The closed polyline (N, 2) in counter-clockwise order, its first point kept first."""
    p = np.asarray(points)
    return p if polygon_area(p) >= 0 else np.vstack([p[:1], p[:0:-1]])


def _collection(train: np.ndarray, test: np.ndarray, copies: dict[str, list[Contour]], alt: list[Contour],
                names: dict | None = None) -> Collection:
    """A contour collection: points with z = 0, the Contours whose spectra are computed, the resampled copies."""
    lift = lambda a: np.concatenate([a, np.zeros(a.shape[:2] + (1,))], axis=2)  # noqa: E731
    return Collection(faces=np.zeros((0, 3), dtype=np.int64), train=lift(train), test=lift(test),
                      train_meshes=[Contour(c) for c in train], test_meshes=[Contour(c) for c in test],
                      train_alt=alt, test_remeshed=copies, test_remeshed_by="arc-length resampling",
                      test_remeshed_seen=bool(alt), names=names or {})


def _read_contour(f: Path, who: str) -> np.ndarray:
    """A contour file's planar points (N, 2), counter-clockwise from its first point."""
    from hearshape.io import load
    from hearshape.plugins.discretizations.planar_domain import planar_points

    shape = load(f, force="contour")
    if not isinstance(shape, Contour):
        raise InvalidShapeError(f"{f}: expected a contour (two columns, or a flat mesh with one boundary loop), got a {shape.noun}")
    return counter_clockwise(planar_points(shape, what=f"{who} ({f.name})"))


class _ContourData(ShapeDataModule):
    """What the contour datasets share: ``PlanarDomain`` spectra by default, no mesh remeshers, copies
    resampled to ``resolutions`` points (tests) and to random counts (training)."""

    def __init__(self, n_points: int, resolutions: list[int] | None, n_train_resamples: bool, **kwargs):
        super().__init__(**kwargs)  # test_remeshers: the base skips open3d's surface remeshers for contour collections
        if n_points < 8:
            raise InvalidOptionError(f"n_points should be at least 8, got {n_points}")
        self.n_points = int(n_points)
        self.resolutions = [int(r) for r in resolutions] if resolutions is not None else [self.n_points // 2, self.n_points // 4]
        bad = [r for r in self.resolutions if not 3 <= r < self.n_points]
        if bad:
            raise InvalidOptionError(f"resolutions should be point counts from 3 to n_points - 1 = {self.n_points - 1}, got {bad}")
        self.n_train_resamples = bool(n_train_resamples)

    @property
    def n_vertices(self) -> int:
        return self.n_points

    def _copies(self, train: np.ndarray, test: np.ndarray) -> tuple[dict[str, list[Contour]], list[Contour]]:
        """Test contours resampled by arc length to each resolution, and each training contour to a random
        count from the coarsest resolution to n_points (what pi reads part of the time), each from a
        random starting point: the sampling of the template is not what the copies keep."""
        rng = np.random.default_rng(self.seed + 2)
        copies = {str(r): [Contour(resample(c, r, rng.random())) for c in test] for r in self.resolutions}
        alt = []
        if self.n_train_resamples and self.alt_fraction > 0:
            lo = min(self.resolutions, default=self.n_points // 2)
            alt = [Contour(resample(c, int(rng.integers(lo, self.n_points)), rng.random())) for c in train]
        return copies, alt


class SyntheticContours(_ContourData):
    """Closed planar curves generated in code, in one sampling: the 2D family of the paper's contours.

    A curve is the template (the unit circle, or a contour of yours, centred and scaled to unit RMS
    radius) scaled by ``sx in [1.2, 1.6]`` and ``sy in [0.6, 0.9]`` (disjoint ranges) and pushed out
    along its radius by ``1 + sum_j h_j exp(-d(t, a_j)^2 / w)``: positive bumps at six fixed generic
    angles ``a_j`` of the point's polar angle ``t`` (so no curve's mirror image lies in the family),
    heights ``h_j in [0, 0.35]``. Point ``i`` is the template's point ``i`` (for the circle, at
    ``t = 2 pi i / n_points``), so points correspond across the family. The test split is a held-out region of parameter space (within
    ``test_radius`` of a centre, which no training curve comes within twice of). Test copies: every
    test curve resampled by arc length to each of ``resolutions`` points from a random start; the
    training copies pi reads part of the time, to random counts. Spectra: ``PlanarDomain``.

    Parameters
    ----------
    template
        None for the unit circle, or a contour file (a polyline, or a flat mesh whose boundary loop is taken), resampled by arc length to n_points
    n_train
        training curves (the validation split is taken from them)
    n_test
        held-out curves
    n_points
        points per curve (V)
    resolutions
        the test copies' point counts, each below n_points (default: n_points / 2 and n_points / 4)
    test_radius
        size of the held-out region in parameter space
    n_train_resamples
        give each training curve a resampled copy at a random count (pi reads it part of the time)
    discretization
        the spectra's discretization: PlanarDomain (the enclosed region), or ContourLaplacian (the curve's own, its length only)
    spectrum_noise
        multiplicative noise on the resampled copies' spectra that pi reads (0: none)
    """

    def __init__(self, template: Optional[str] = None, n_train: int = 600, n_test: int = 48, n_points: int = 100,
                 resolutions: Optional[list[int]] = None, test_radius: float = 0.15, n_train_resamples: bool = True,
                 discretization: str | Discretization = "PlanarDomain", spectrum_noise: float = 0.0, **kwargs):
        super().__init__(n_points, resolutions, n_train_resamples, discretization=discretization, spectrum_noise=spectrum_noise, **kwargs)
        self.template = template
        self._template: np.ndarray | None = None
        if n_train < 2 or n_test < 1:
            raise InvalidOptionError(f"n_train should be at least 2 and n_test at least 1, got {n_train} and {n_test}")
        if not 0 < test_radius <= 0.3:  # the training curves lie beyond twice the radius: beyond 0.3 there is little room left
            raise InvalidOptionError(f"test_radius should be in (0, 0.3], got {test_radius}")
        self.n_train, self.n_test, self.test_radius = int(n_train), int(n_test), float(test_radius)

    def parameters(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_train, 8) and (n_test, 8) parameters in [0, 1]; the test ones form the held-out region."""
        from hearshape.plugins.datasets.synthetic import held_out_region

        train, test = held_out_region(np.random.default_rng(self.seed), N_PARAMS, self.n_train, self.n_test, self.test_radius)
        return train, np.clip(test, 0, 1)

    def generate(self, thetas) -> np.ndarray:
        """(n, n_points, 2) curves for parameters (n, 8) in [0, 1]."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        if thetas.shape[1] != N_PARAMS:
            raise InvalidOptionError(f"parameters should have shape (n, {N_PARAMS}), got {thetas.shape}")
        base = self.template_points()  # (V, 2), unit RMS radius about its centroid
        t = np.arctan2(base[:, 1], base[:, 0])
        angles = np.array([0.3, 1.4, 2.2, 3.5, 4.1, 5.3])  # generic: no mirror symmetry among them
        d = np.angle(np.exp(1j * (t[None] - angles[:, None])))  # (6, V) signed angular distance
        bumps = np.exp(-(d**2) / 0.18)
        out = []
        for th in thetas:
            push = 1 + (0.35 * th[2:]) @ bumps  # (V,)
            out.append(base * push[:, None] * [1.2 + 0.4 * th[0], 0.6 + 0.3 * th[1]])
        return np.stack(out)

    def template_points(self) -> np.ndarray:
        """(n_points, 2) the template, centred on its centroid and scaled to unit RMS radius, counter-clockwise."""
        if self._template is None:
            if self.template is None:
                t = 2 * np.pi * np.arange(self.n_points) / self.n_points
                p = np.stack([np.cos(t), np.sin(t)], axis=1)
            else:
                p = resample(_read_contour(Path(self.template), "SyntheticContours template"), self.n_points)
                p -= p.mean(0)
                p /= np.sqrt((p**2).sum(1).mean())
            self._template = p
        return self._template

    def build(self) -> Collection:
        train_t, test_t = self.parameters()
        train, test = self.generate(train_t), self.generate(test_t)
        copies, alt = self._copies(train, test)
        return _collection(train, test, copies, alt)


class ContourFolder(_ContourData):
    """Closed contours read from files, each resampled by arc length to ``n_points`` (counter-clockwise,
    from its file's first point), split by a file-name pattern.

    A file is a polyline (``.npy`` (N, 2), ``.txt``/``.xyz`` two columns, ``.npz`` with ``contour``) or a
    flat triangulated 2D shape (``.ply``/``.obj``/``.off``), whose boundary loop is the contour (as
    ``hearshape spectrum --force contour``). Points correspond across the folder when the files start
    at corresponding points and run the same way round, as contours traced or registered by one tool
    do; ``resample=False`` keeps files that already hold ``n_points`` points in one sampling exactly.

    Parameters
    ----------
    path
        a folder (every contour file in it) or a glob such as ``"outlines/*.txt"``
    test_pattern
        files whose name matches this ``fnmatch`` pattern form the test split
    n_points
        points per contour (V)
    resample
        resample every contour by arc length (False: each file must hold n_points points already)
    resolutions
        the test copies' point counts, each below n_points (default: n_points / 2 and n_points / 4)
    n_train_resamples
        give each training contour a resampled copy at a random count
    discretization
        the spectra's discretization: PlanarDomain (the enclosed region), or ContourLaplacian (the curve's own, its length only)
    spectrum_noise
        multiplicative noise on the resampled copies' spectra that pi reads (0: none)
    """

    def __init__(self, path: str, test_pattern: str = "*test*", n_points: int = 100, resample: bool = True,
                 resolutions: Optional[list[int]] = None, n_train_resamples: bool = True,
                 discretization: str | Discretization = "PlanarDomain", spectrum_noise: float = 0.0, **kwargs):
        super().__init__(n_points, resolutions, n_train_resamples, discretization=discretization, spectrum_noise=spectrum_noise, **kwargs)
        self.path, self.test_pattern, self.resample = str(path), test_pattern, bool(resample)

    def files(self) -> list[Path]:
        p = Path(self.path)
        found = sorted(f for f in p.iterdir() if f.suffix.lower() in CONTOUR_SUFFIXES) if p.is_dir() else \
            sorted(Path(f) for f in glob.glob(self.path))
        if not found:
            raise InvalidOptionError(f"ContourFolder: no contour files at {self.path!r} (expected {', '.join(CONTOUR_SUFFIXES)})")
        return found

    def read(self, f: Path) -> np.ndarray:
        """The file's contour as (n_points, 2), counter-clockwise."""
        p = _read_contour(f, "ContourFolder")
        if self.resample:
            return resample(p, self.n_points)
        if len(p) != self.n_points:
            raise InvalidShapeError(f"{f}: has {len(p)} points, expected n_points = {self.n_points} (or resample: true)")
        return p

    def build(self) -> Collection:
        files = self.files()
        curves = np.stack([self.read(f) for f in files])
        test = np.array([fnmatch.fnmatch(f.name, self.test_pattern) for f in files])
        if test.all() or not test.any():
            raise InvalidOptionError(f"ContourFolder: test_pattern {self.test_pattern!r} matches {int(test.sum())} of "
                                     f"{len(files)} files; both splits need at least one")
        copies, alt = self._copies(curves[~test], curves[test])
        names = {"train": [str(f) for f, t in zip(files, test) if not t], "test": [str(f) for f, t in zip(files, test) if t]}
        return _collection(curves[~test], curves[test], copies, alt, names)
