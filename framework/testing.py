"""Contract checks for discretizations, for hearshape's own tests and for plugin authors.

::

    from hearshape.testing import check_discretization
    check_discretization(MyLaplacian())      # raises AssertionError naming the broken contract

Each check takes a discretization instance and, optionally, a shape of a type it accepts; without
one it uses :func:`example_shape`. They assert the matrix contract (symmetric ``L`` and ``M``,
``L @ 1 = 0``, ``L`` positive semi-definite, ``M`` positive definite, ``1 @ M @ 1`` positive), the
spectrum contract (exactly the eigenvalues a dense solve of ``L u = lam M u`` finds, none missed, the
zero one dropped; eigenvectors in the right eigenspaces) and the invariances every Laplace-Beltrami
operator has (rigid motion, reflection, relabeling, the scale law ``lam(sX) = lam(X) / s^2``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy import sparse

from hearshape import eigen
from hearshape.discretization import Discretization
from hearshape.shapes import Contour, Mesh, PointCloud, Shape, icosphere  # icosphere: re-exported for tests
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


DENSE_CHECK_LIMIT = 3000  # degrees of freedom up to which the checks compare with a dense solve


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
    if M.shape[0] <= DENSE_CHECK_LIMIT:
        Md = M.toarray()
        lo = np.linalg.eigvalsh(Md)[0]
        assert lo > 0, f"{name}: M should be positive definite, smallest eigenvalue {lo:.3g}"
        Ld = L.toarray()
        lo, norm = np.linalg.eigvalsh(Ld)[0], np.abs(Ld).sum(axis=1).max()
        assert lo >= -1e-10 * norm, f"{name}: L should be positive semi-definite, smallest eigenvalue {lo:.3g}"
    assert float(M.sum()) > 0, f"{name}: 1 @ M @ 1 should be the shape's (positive) measure"


def _clusters(w: np.ndarray, rtol: float) -> list[np.ndarray]:
    """Indices of runs of (nearly) equal values in an ascending array."""
    breaks = np.flatnonzero(np.diff(w) > rtol * np.abs(w[1:])) + 1
    return np.split(np.arange(len(w)), breaks)


def check_spectrum(disc: Discretization, shape: Shape | None = None, k: int = 10, rtol: float = 1e-8) -> None:
    """``k`` finite eigenvalues, those of a dense solve of ``L u = lam M u`` after its one zero
    (none missed, none added, in order), and eigenvectors (V, k) in the matching eigenspaces,
    M-orthonormal. Above :data:`DENSE_CHECK_LIMIT` degrees of freedom the eigenpairs are checked
    by their residuals ``|L u - lam M u|`` instead."""
    shape = _shape_for(disc, shape)
    name = disc.name
    spec = spectrum(shape, disc, k=k, eigenvectors=True)
    w, V = spec.eigenvalues, shape.n_points
    assert w.shape == (k,), f"{name}: expected {k} eigenvalues, got shape {w.shape}"
    assert np.all(np.isfinite(w)), f"{name}: eigenvalues should be finite"
    assert spec.eigenvectors.shape == (V, k), f"{name}: eigenvectors should be (V, k) = {(V, k)}"
    L, M = disc.assemble(shape)
    D = L.shape[0]
    if D > DENSE_CHECK_LIMIT:
        pairs = eigen.laplace_eigenpairs(L, M, k, dim=disc.dim, vectors=True, what=name)
        U = pairs.eigenvectors
        assert np.array_equal(pairs.eigenvalues, w), f"{name}: spectrum() should be laplace_eigenpairs' eigenvalues"
        resid = np.abs(L @ U - (M @ U) * pairs.eigenvalues).max() / np.abs(M @ U).max()
        assert resid <= 1e-7 * w[-1], f"{name}: eigenpairs have residuals |L u - lam M u| up to {resid:.3g}"
        orth = np.abs(U.T @ (M @ U) - np.eye(k)).max()
        assert orth <= 1e-8, f"{name}: eigenvectors should be M-orthonormal, off by {orth:.3g}"
        return
    n = min(D - 1, 2 * k + 1)  # beyond k, so that the eigenspace of the k-th eigenvalue is whole
    lam, U = scipy.linalg.eigh(L.toarray(), M.toarray(), subset_by_index=[0, n])
    assert abs(lam[0]) <= 1e-8 * lam[k], f"{name}: the smallest eigenvalue should be 0 (the constants), got {lam[0]:.3g}"
    err = np.max(np.abs(w - lam[1 : k + 1]) / lam[1 : k + 1])
    assert err <= rtol, (
        f"{name}: spectrum() differs from a dense solve by {err:.3g} (relative; an eigenvalue missed?):\n"
        f"  spectrum(): {w}\n  dense:      {lam[1 : k + 1]}"
    )
    for J in _clusters(lam[1:], 1e-4):  # one eigenspace each
        mine = J[J < k]
        if not len(mine) or (J[-1] == n - 1 and n < D - 1):  # past k, or perhaps cut off by the subset
            continue
        A, B = U[:V, 1 + J], spec.eigenvectors[:, mine]
        c = np.linalg.lstsq(A, B, rcond=None)[0]
        off = np.linalg.norm(A @ c - B) / np.linalg.norm(B)
        assert off <= 1e-6, f"{name}: eigenvectors {mine.tolist()} are not in their eigenspace (off by {off:.3g})"
        orth = np.abs(c.T @ c - np.eye(len(mine))).max()
        assert orth <= 1e-6, f"{name}: eigenvectors {mine.tolist()} should be M-orthonormal, off by {orth:.3g}"


def check_invariances(disc: Discretization, shape: Shape | None = None, k: int = 10, rtol: float = 1e-7) -> None:
    """Rigid motion, reflection (faces reoriented or not) and relabeling leave the spectrum alone;
    scaling by s divides it by s^2."""
    shape = _shape_for(disc, shape)
    rng = np.random.default_rng(1)
    base = spectrum(shape, disc, k=k).eigenvalues
    dim = shape.points.shape[1]
    moved = transform(shape, random_rotation(rng, dim), rng.standard_normal(dim))
    mirrored = transform(shape, random_rotation(rng, dim) * np.r_[-1.0, np.ones(dim - 1)])  # det -1
    cases = [
        ("a rigid motion", moved, base),
        ("a reflection", mirrored, base),
        ("relabeling", relabel(shape, rng), base),
        ("scaling by 2", transform(shape, s=2.0), base / 4.0),
    ]
    if isinstance(shape, Mesh):
        cases.append(("a reflection with faces reoriented", Mesh(mirrored.points, shape.faces[:, ::-1]), base))
    for what, other, expect in cases:
        got = spectrum(other, disc, k=k).eigenvalues
        err = np.max(np.abs(got - expect) / expect)
        assert err <= rtol, f"{disc.name}: {what} changed the spectrum by {err:.3g} (relative)"


def check_documented(cls: type) -> None:
    """Every ``__init__`` option of ``cls`` has a help text as the command line reads it (jsonargparse's
    reading of the docstring's ``Parameters``: the name on its line, the text indented below)."""
    import inspect

    import logging

    from jsonargparse._optionals import parse_docs

    params = [p for p, v in inspect.signature(cls.__init__).parameters.items()
              if p != "self" and v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)]
    quiet = logging.getLogger("hearshape.testing.docs")
    # where jsonargparse looks: the class's docstring, and __init__'s own
    docs = {**parse_docs(cls.__init__, cls, quiet), **{k: v for k, v in parse_docs(cls, None, quiet).items() if v}}
    missing = [p for p in params if not docs.get(p)]
    assert not missing, (f"{cls.__name__}: no help for {missing} as the command line reads the docstring; write each as "
                         "'name' on its own line in Parameters, its text on the indented lines below")


def check_discretization(disc: Discretization, shape: Shape | None = None) -> None:
    """Every contract check above, on ``shape`` or on an example shape of the first accepted type
    (the options' help is :func:`check_documented`'s, a check of its own)."""
    check_matrices(disc, shape)
    check_spectrum(disc, shape)
    check_invariances(disc, shape)
