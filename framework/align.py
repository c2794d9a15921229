"""Aligning a collection of shapes in one connectivity: generalized Procrustes to the mean.

``align_collection(shapes, "rigid")`` rotates and translates every shape onto the mean shape,
recomputes the mean and repeats until the mean stops moving. ``"translation"`` only centres,
``"similarity"`` also scales (the mean keeps the collection's average size). The aligned frame has
its centroid at the origin and the first shape's orientation, so the result does not depend on how
the input was placed. Rotations are proper (no reflections): a mirrored shape stays mirrored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hearshape.errors import InvalidOptionError

__all__ = ["ALIGN", "Similarity", "procrustes", "align_collection"]

ALIGN = ("none", "translation", "rigid", "similarity")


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
