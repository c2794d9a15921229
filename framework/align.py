"""Aligning a collection of shapes in one connectivity: generalized Procrustes to the mean.

``align_collection(shapes, "rigid")`` rotates and translates every shape onto the mean shape,
recomputes the mean and repeats until the mean stops moving. ``"translation"`` only centres,
``"similarity"`` also scales (the mean keeps the collection's average size). The aligned frame has
its centroid at the origin and the first shape's orientation, so the result does not depend on how
the input was placed. Rotations are proper (no reflections): a mirrored shape stays mirrored.

``register(points, target)`` aligns shapes without correspondence (a user's mesh or scan onto a
model's answer): rigid ICP from several starts, the best fit kept.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from hearshape.errors import InvalidOptionError

__all__ = ["ALIGN", "Similarity", "procrustes", "align_collection", "register", "register_to_mesh", "surface_samples", "Registration"]

ALIGN = ("none", "translation", "rigid", "similarity")
SCREEN_STEPS, SCREEN_POINTS = 8, 300  # register(): ICP steps on this many points from every start, before the best three run on all


@dataclass(frozen=True)
class Similarity:
    """``x -> scale * x @ rotation.T + translation`` for points (N, 3)."""

    rotation: np.ndarray
    scale: float
    translation: np.ndarray

    def __call__(self, points: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(points) @ self.rotation.T + self.translation


def procrustes(source: np.ndarray, target: np.ndarray, mode: str = "rigid") -> Similarity:
    """The transform of ``mode`` that brings ``source`` (V, 3) closest to ``target`` (V, 3) in least squares."""
    if mode not in ALIGN:
        raise InvalidOptionError(f"align should be one of {ALIGN}, got {mode!r}")
    mu_s, mu_t = source.mean(0), target.mean(0)
    if mode == "none":
        return Similarity(np.eye(3), 1.0, np.zeros(3))
    if mode == "translation":
        return Similarity(np.eye(3), 1.0, mu_t - mu_s)
    a, b = source - mu_s, target - mu_t
    u, sig, vt = np.linalg.svd(b.T @ a)  # the Kabsch solution, a proper rotation
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    D = np.diag([1.0, 1.0, d])
    R = u @ D @ vt
    s = float((sig * np.diag(D)).sum() / (a**2).sum()) if mode == "similarity" else 1.0
    return Similarity(R, s, mu_t - s * mu_s @ R.T)


def align_collection(shapes: np.ndarray, mode: str = "rigid", *, iterations: int = 20, tol: float = 1e-10,
                     reference: np.ndarray | None = None) -> tuple[np.ndarray, list[Similarity], np.ndarray]:
    """Generalized Procrustes: (n, V, 3) shapes aligned to their mean, each shape's transform, and the mean.

    With ``reference`` (V, 3) every shape is aligned once to it instead (held-out shapes to the
    training mean).
    """
    shapes = np.asarray(shapes, dtype=np.float64)
    if mode not in ALIGN:
        raise InvalidOptionError(f"align should be one of {ALIGN}, got {mode!r}")
    if reference is not None:
        transforms = [procrustes(x, reference, mode) for x in shapes]
        return np.stack([t(x) for t, x in zip(transforms, shapes)]), transforms, reference
    size = float(np.sqrt(((shapes - shapes.mean(1, keepdims=True)) ** 2).sum(-1).mean()))
    mean = shapes[0] - shapes[0].mean(0)  # the first shape's orientation, centred
    for _ in range(iterations):
        transforms = [procrustes(x, mean, mode) for x in shapes]
        aligned = np.stack([t(x) for t, x in zip(transforms, shapes)])
        new = aligned.mean(0)
        new -= new.mean(0)
        if mode == "similarity":  # the mean keeps the collection's average size, or it would shrink
            new *= size / max(float(np.sqrt((new**2).sum(-1).mean())), 1e-300)
        moved = float(np.abs(new - mean).max())
        mean = new
        if moved <= tol * max(size, 1e-300):
            break
    transforms = [procrustes(x, mean, mode) for x in shapes]
    return np.stack([t(x) for t, x in zip(transforms, shapes)]), transforms, mean


@dataclass(frozen=True)
class Registration:
    """What :func:`register` found: the rigid ``transform`` of the points onto the target, and ``rms``,
    the root mean square distance of the moved points to their nearest target points."""

    transform: Similarity
    rms: float


def _principal_axes(x: np.ndarray) -> np.ndarray:
    """(3, 3) rows: the principal axes of centred points, largest variance first."""
    return np.linalg.svd(x - x.mean(0), full_matrices=False)[2]


def _rotation(omega: np.ndarray) -> np.ndarray:
    """The rotation by the axis-angle vector ``omega`` (3,) (Rodrigues)."""
    angle = float(np.linalg.norm(omega))
    if angle < 1e-15:
        return np.eye(3)
    k = omega / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _point_to_plane(p: np.ndarray, q: np.ndarray, n: np.ndarray) -> Similarity:
    """The small rigid motion that moves ``p`` (N, 3) towards the planes through ``q`` of normals ``n``
    (one linearized least-squares step of point-to-plane ICP, Chen and Medioni 1992)."""
    c = p.mean(0)  # linearized about the points' centroid, not the origin: far from it the small-angle step would fail
    A = np.hstack([np.cross(p - c, n), n])  # (N, 6): rotation omega, then translation
    b = ((q - p) * n).sum(1)
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    R = _rotation(x[:3])
    return Similarity(R, 1.0, c - c @ R.T + x[3:])


def register(points: np.ndarray, target: np.ndarray, normals: np.ndarray | None = None, *, iterations: int = 60,
             max_points: int = 2000, starts: str = "principal", seed: int = 0) -> Registration:
    """The proper rigid motion that brings ``points`` (N, 3) onto the surface sampled by ``target`` (M, 3),
    without correspondence: ICP (each point to its nearest target point) from several starts, the
    start of the lowest final ``rms`` kept.

    With the target's unit ``normals`` (M, 3), each step minimizes the distances to the tangent planes
    at those points (point-to-plane, which slides along a surface in a few steps); without them, to
    the points (Kabsch). ``starts="principal"``: the points as they lie, as they lie with their
    centroid moved onto the target's, and the 24 proper rotations that map the points' principal
    axes onto the target's in any order and sign (two axes of similar spread may swap, and the
    signs are unknown), each run a few steps and the best three to convergence; ``"centroid"``: the first two;
    ``"identity"``: the points as they lie (a refinement of a pose known roughly). A part
    of a surface (a one-view scan) registers onto the whole one, as every point has a partner there;
    up to ``max_points`` points (a seeded subsample) drive the fit. ``rms`` is the root mean square
    distance to the nearest target point.
    """
    from scipy.spatial import cKDTree

    if starts not in ("principal", "centroid", "identity"):
        raise InvalidOptionError(f"starts should be 'principal', 'centroid' or 'identity', got {starts!r}")
    p, q = np.asarray(points, dtype=np.float64), np.asarray(target, dtype=np.float64)
    for name, a in (("points", p), ("target", q)):
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 3:
            raise InvalidOptionError(f"register: {name} should be (n, 3) with n >= 3, got shape {a.shape}")
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != q.shape:
            raise InvalidOptionError(f"register: normals should be one per target point, {q.shape}, got {normals.shape}")
    if len(p) > max_points:
        p = p[np.random.default_rng(seed).choice(len(p), max_points, replace=False)]
    tree = cKDTree(q)
    mu_p, mu_q = p.mean(0), q.mean(0)
    moves = [Similarity(np.eye(3), 1.0, np.zeros(3))]
    if starts != "identity":
        rotations = [np.eye(3)]
        if starts == "principal":  # every proper map of the points' principal frame onto the target's:
            ap, aq = _principal_axes(p), _principal_axes(q)  # two axes of similar spread may come in either order
            for perm in itertools.permutations(range(3)):
                for signs in itertools.product((1, -1), repeat=3):
                    R = aq.T @ (np.eye(3)[list(perm)] * signs) @ ap
                    if np.linalg.det(R) > 0:
                        rotations.append(R)
        moves += [Similarity(R, 1.0, mu_q - mu_p @ R.T) for R in rotations]

    def icp(t: Similarity, steps: int, p: np.ndarray) -> Registration:
        d, nn = tree.query(t(p))
        here = Registration(t, float(np.sqrt((d**2).mean())))
        for _ in range(steps):
            if normals is None:
                t = procrustes(p, q[nn], "rigid")
            else:
                step = _point_to_plane(t(p), q[nn], normals[nn])
                t = Similarity(step.rotation @ t.rotation, 1.0, t.translation @ step.rotation.T + step.translation)
            d, nn = tree.query(t(p))
            rms = float(np.sqrt((d**2).mean()))
            if rms >= here.rms * (1 - 1e-6):  # no longer improving: keep the best so far
                return here if rms >= here.rms else Registration(t, rms)
            here = Registration(t, rms)
        return here

    # a few steps from every start on a few hundred of the points, then the three best on all of them
    few = p[np.random.default_rng(seed + 1).choice(len(p), min(len(p), SCREEN_POINTS), replace=False)]
    if len(moves) > 3:
        moves = [r.transform for r in sorted((icp(t, SCREEN_STEPS, few) for t in moves), key=lambda r: r.rms)[:3]]
    return min((icp(t, iterations, p) for t in moves), key=lambda r: r.rms)


def surface_samples(mesh, n: int = 50_000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points spread on a mesh's faces by area (seeded) and their faces' unit normals: dense
    enough that the distance to the nearest sample is the distance to the surface."""
    from hearshape.errors import InvalidShapeError
    from hearshape.shapes import area_samples

    if not mesh.face_areas().sum() > 0:
        raise InvalidShapeError("the mesh has no area to register on (every face is degenerate)")
    points, face = area_samples(mesh, n, np.random.default_rng(seed))
    tri = mesh.verts[mesh.faces[face]]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True).clip(1e-300)
    return points, normal


def register_to_mesh(shape, mesh, starts: str = "principal") -> Registration:
    """:func:`register` of ``shape`` (a Mesh, a PointCloud or (N, 3) points) onto the surface of
    ``mesh`` (a recovery, say), point-to-plane on 50,000 samples of its faces. A mesh registers by
    4000 samples spread evenly on its faces, not by its vertices, which a remesher may crowd: they
    would tilt its principal axes and weigh the fit."""
    from hearshape.shapes import Mesh

    target, normals = surface_samples(mesh)
    if isinstance(shape, Mesh):
        fit = surface_samples(shape, 4000, seed=1)[0]
    else:
        fit = np.asarray(shape.points if hasattr(shape, "points") else shape, dtype=np.float64)
    return register(fit, target, normals, starts=starts)
