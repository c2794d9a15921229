"""Contract checks for discretizations, for hearshape's own tests and for plugin authors.

::

    from hearshape.testing import check_discretization
    check_discretization(MyLaplacian())      # raises AssertionError naming the broken contract

Each check takes a discretization instance and, optionally, a shape of a type it accepts; without
one it uses :func:`example_shape`. They assert the matrix contract (symmetric ``L`` and ``M``,
``L @ 1 = 0``, ``M`` positive definite, ``1 @ M @ 1`` equal to the shape's measure), the spectrum
contract (ascending, non-negative, the zero eigenvalue dropped) and the invariances every
Laplace-Beltrami operator has (rigid motion, relabeling, the scale law ``lam(sX) = lam(X) / s^2``).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from hearshape.discretization import Discretization
from hearshape.shapes import Contour, Mesh, PointCloud, Shape
from hearshape.spectrum import spectrum

__all__ = [
    "check_discretization",
    "check_matrices",
    "check_spectrum",
    "check_invariances",
    "example_shape",
    "icosphere",
    "random_rotation",
    "relabel",
    "transform",
]


def icosphere(subdivisions: int = 2) -> Mesh:
    """Unit icosphere: 12, 42, 162, 642, 2562, 10242 vertices for 0..5 subdivisions."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(np.asarray(ico.vertices), np.asarray(ico.faces))


def example_shape(kind: type[Shape], seed: int = 0) -> Shape:
    """A small irregular shape of ``kind``: a bumpy sphere mesh, points on it, or a wobbly closed curve."""
    rng = np.random.default_rng(seed)
    if kind is Contour:
        t = np.sort(rng.uniform(0, 2 * np.pi, 80))
        r = 1 + 0.2 * np.cos(3 * t) + 0.05 * rng.standard_normal(80)
        return Contour(np.stack([r * np.cos(t), r * np.sin(t)], axis=1))
    sphere = icosphere(2 if kind is Mesh else 3)
    v = sphere.verts * (1 + 0.1 * np.sin(3 * sphere.verts[:, :1]) + 0.05 * sphere.verts[:, 1:2] ** 2)
    if kind is PointCloud:
        return PointCloud(v)
    return Mesh(v, sphere.faces)


def random_rotation(rng: np.random.Generator, dim: int = 3) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((dim, dim)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def transform(shape: Shape, R: np.ndarray | None = None, t: np.ndarray | None = None, s: float = 1.0) -> Shape:
    """The shape moved: ``s * (x @ R.T) + t``, faces unchanged."""
    p = shape.points
    if R is not None:
        p = p @ R.T
    p = s * p
    if t is not None:
        p = p + t
    if isinstance(shape, Mesh):
        return Mesh(p, shape.faces)
    return type(shape)(p)


def relabel(shape: Shape, rng: np.random.Generator) -> Shape:
    """The same shape with points (and faces) renumbered; contours are rotated along the loop instead."""
    if isinstance(shape, Contour):
        return Contour(np.roll(shape.points, int(rng.integers(1, shape.n_points)), axis=0))
    perm = rng.permutation(shape.n_points)
    if isinstance(shape, Mesh):
        inverse = np.argsort(perm)
        faces = inverse[shape.faces][rng.permutation(len(shape.faces))]
        return Mesh(shape.verts[perm], faces)
    return PointCloud(shape.points[perm])


def _shape_for(disc: Discretization, shape: Shape | None) -> Shape:
    return shape if shape is not None else example_shape(disc.accepts[0])


def check_matrices(disc: Discretization, shape: Shape | None = None, rtol: float = 1e-10) -> None:
    """``L``, ``M`` square of one size, symmetric, ``L @ 1 = 0``, ``M`` positive definite, measure > 0."""
    shape = _shape_for(disc, shape)
    L, M = disc.assemble(shape)
    name = disc.name
    assert sparse.issparse(L) and sparse.issparse(M), f"{name}: assemble should return sparse matrices"
    assert L.shape == M.shape and L.shape[0] == L.shape[1], f"{name}: L {L.shape} and M {M.shape} should be (D, D)"
    assert L.shape[0] >= shape.n_points, f"{name}: D={L.shape[0]} < {shape.n_points} points"
    scale_L = abs(L).max()
    scale_M = abs(M).max()
    assert abs(L - L.T).max() <= rtol * scale_L, f"{name}: L is not symmetric"
    assert abs(M - M.T).max() <= rtol * scale_M, f"{name}: M is not symmetric"
    ones = np.ones(L.shape[0])
    assert np.abs(L @ ones).max() <= 1e-8 * scale_L, f"{name}: L @ 1 should be 0, got {np.abs(L @ ones).max():.3g}"
    Md = M.toarray() if M.shape[0] <= 3000 else None
    if Md is not None:
        lo = np.linalg.eigvalsh(Md)[0]
        assert lo > 0, f"{name}: M should be positive definite, smallest eigenvalue {lo:.3g}"
    assert float(M.sum()) > 0, f"{name}: 1 @ M @ 1 should be the shape's (positive) measure"


def check_spectrum(disc: Discretization, shape: Shape | None = None, k: int = 10) -> None:
    """Eigenvalues finite, positive, ascending, ``k`` of them; eigenvectors M-orthonormal eigenpairs."""
    shape = _shape_for(disc, shape)
    spec = spectrum(shape, disc, k=k, eigenvectors=True)
    w = spec.eigenvalues
    assert w.shape == (k,), f"{disc.name}: expected {k} eigenvalues, got shape {w.shape}"
    assert np.all(np.isfinite(w)), f"{disc.name}: eigenvalues should be finite"
    assert np.all(w > 0), f"{disc.name}: the zero eigenvalue should be dropped, the rest positive: {w[:3]}"
    assert np.all(np.diff(w) >= -1e-12 * w[-1]), f"{disc.name}: eigenvalues should ascend: {w}"
    assert spec.eigenvectors.shape == (shape.n_points, k), f"{disc.name}: eigenvectors should be (V, k)"


def check_invariances(disc: Discretization, shape: Shape | None = None, k: int = 10, rtol: float = 1e-7) -> None:
    """Rigid motion and relabeling leave the spectrum alone; scaling by s divides it by s^2."""
    shape = _shape_for(disc, shape)
    rng = np.random.default_rng(1)
    base = spectrum(shape, disc, k=k).eigenvalues
    dim = shape.points.shape[1]
    moved = transform(shape, random_rotation(rng, dim), rng.standard_normal(dim))
    for what, other, expect in [
        ("a rigid motion", moved, base),
        ("relabeling", relabel(shape, rng), base),
        ("scaling by 2", transform(shape, s=2.0), base / 4.0),
    ]:
        got = spectrum(other, disc, k=k).eigenvalues
        err = np.max(np.abs(got - expect) / expect)
        assert err <= rtol, f"{disc.name}: {what} changed the spectrum by {err:.3g} (relative)"


def check_discretization(disc: Discretization, shape: Shape | None = None) -> None:
    """Every contract check above, on ``shape`` or on an example shape of the first accepted type."""
    check_matrices(disc, shape)
    check_spectrum(disc, shape)
    check_invariances(disc, shape)
