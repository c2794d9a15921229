"""The planar region a closed contour encloses, triangulated from the contour's own points, with FEM on it."""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy import sparse

from hearshape import fem
from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.shapes import Contour, Mesh, polygon_area, triangle_areas_2d

MAX_SPLITS = 8  # rounds of boundary midpoints before a contour whose edges Delaunay misses is refused


def planar_points(contour: Contour, what: str = "PlanarDomain") -> np.ndarray:
    """(N, 2) points of a planar contour: its own 2D points; 3D points in a plane z = const as they lie;
    3D points in another plane, in coordinates of that plane (a rigid motion of the curve)."""
    p = np.asarray(contour.points, dtype=np.float64)
    if p.shape[1] == 2:
        return p
    size = max(float(np.ptp(p, axis=0).max()), 1e-300)
    if np.ptp(p[:, 2]) <= 1e-9 * size:
        return p[:, :2].copy()
    centred = p - p.mean(0)
    _, sv, axes = np.linalg.svd(centred, full_matrices=False)
    if sv[2] > 1e-9 * sv[0]:
        off = float(np.abs(centred @ axes[2]).max())
        raise InvalidShapeError(f"{what} takes a planar contour (2D points, or 3D ones in one plane); "
                                f"this one leaves its best plane by up to {off:.3g}")
    return centred @ axes[:2].T


def _segments_cross(p: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent segments of the closed polygon ``p`` (N, 2) that cross, or None."""
    a, b = p, np.roll(p, -1, axis=0)
    n = len(p)

    def orient(u, v, w):
        return np.sign((v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0]))

    for i in range(n):  # one row at a time: (N,) work each, no (N, N) arrays for long contours
        j = np.arange(i + 2, n if i > 0 else n - 1)
        if len(j) == 0:
            continue
        d1, d2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
        d3, d4 = orient(a[j], b[j], a[i][None]), orient(a[j], b[j], b[i][None])
        hit = np.flatnonzero((d1 * d2 < 0) & (d3 * d4 < 0))
        if len(hit):
            return i, int(j[hit[0]])
    return None


def _distance_to_polygon(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(M,) distance of each point of ``x`` (M, 2) to the closed polyline ``p`` (N, 2)."""
    a, e = p, np.roll(p, -1, axis=0) - p
    out = np.full(len(x), np.inf)
    for start in range(0, len(x), 2048):
        q = x[start:start + 2048, None, :] - a[None]  # (m, N, 2)
        t = np.clip((q * e[None]).sum(-1) / np.maximum((e**2).sum(-1), 1e-300)[None], 0, 1)
        out[start:start + 2048] = np.linalg.norm(q - t[..., None] * e[None], axis=-1).min(axis=1)
    return out


def fill(contour: Contour, density: float = 2.0) -> Mesh:
    """A triangulation of the region ``contour`` encloses: the contour's points first (in order, its
    boundary), then the midpoints of boundary segments that had to be split, then interior points on
    a hexagonal grid of spacing ``density`` x the mean segment length, aligned with the region's
    principal axes (so a moved contour gets the moved triangulation); Delaunay, the triangles
    outside the contour dropped. Vertices are (V, 3) with z = 0.
    """
    from matplotlib.path import Path
    from scipy.spatial import Delaunay

    p = planar_points(contour)
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    if seg.min() <= 1e-12 * seg.max():
        first = int(seg.argmin())
        hint = "; drop the repeated closing point (a contour's last point joins its first)" if first == len(p) - 1 else ""
        raise InvalidShapeError(f"PlanarDomain: the contour has zero-length segments (first at index {first}){hint}")
    _, first_seen, counts = np.unique(np.round(p / seg.max(), 12), axis=0, return_index=True, return_counts=True)
    if counts.max() > 1:
        again = int(np.sort(first_seen[counts > 1])[0])
        raise InvalidShapeError(f"PlanarDomain: the contour passes through point {again} twice; it encloses no simple region")
    crossing = _segments_cross(p)
    if crossing is not None:
        raise InvalidShapeError(f"PlanarDomain: the contour crosses itself (segments {crossing[0]} and {crossing[1]}); "
                                "it encloses no simple region")
    enclosed = abs(polygon_area(p))
    if enclosed <= 1e-9 * seg.sum() ** 2:
        raise InvalidShapeError("PlanarDomain: the contour encloses no area (its points lie on a line)")
    h = float(density * seg.mean())
    centre = p.mean(0)
    axes = np.linalg.svd(p - centre, full_matrices=False)[2]  # (2, 2) rows: principal directions
    local = (p - centre) @ axes.T
    lo, hi = local.min(0), local.max(0)
    xs = np.arange(lo[0], hi[0] + h, h)
    rows = np.arange(lo[1], hi[1] + h, h * np.sqrt(3) / 2)
    grid = np.concatenate([np.c_[xs + (r % 2) * h / 2, np.full(len(xs), y)] for r, y in enumerate(rows)])
    grid = grid @ axes + centre
    polygon = Path(p)
    grid = grid[polygon.contains_points(grid)]
    grid = grid[_distance_to_polygon(grid, p) > 0.6 * h]
    boundary = [tuple(x) for x in p]
    loop = list(range(len(p)))  # boundary order, indices into the boundary points
    for _ in range(MAX_SPLITS):
        pts = np.vstack([np.asarray(boundary), grid])
        tri = Delaunay(pts, qhull_options="Qbb Qc Qz Q12").simplices
        inside = polygon.contains_points(pts[tri].mean(axis=1))
        area = triangle_areas_2d(pts[tri])
        tri = tri[inside & (np.abs(area) > 1e-12 * h * h)]
        edges = {tuple(sorted(e)) for t in tri for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
        missing = [k for k in range(len(loop)) if tuple(sorted((loop[k], loop[(k + 1) % len(loop)]))) not in edges]
        if not missing:
            faces = np.asarray(tri, dtype=np.int64)
            flip = triangle_areas_2d(pts[faces]) < 0  # counter-clockwise triangles
            faces[flip] = faces[flip][:, [0, 2, 1]]
            return Mesh(np.c_[pts, np.zeros(len(pts))], faces)
        for k in sorted(missing, reverse=True):  # split each missing boundary segment at its midpoint
            u, v = loop[k], loop[(k + 1) % len(loop)]
            boundary.append(tuple((np.asarray(boundary[u]) + np.asarray(boundary[v])) / 2))
            loop.insert(k + 1, len(boundary) - 1)
    raise InvalidShapeError(f"PlanarDomain: could not triangulate the region of this contour of {len(p)} points "
                            f"({len(missing)} boundary segments still missing after {MAX_SPLITS} rounds of splitting)")


class PlanarDomain(Discretization):
    """The Laplacian of the planar region a closed contour encloses (Neumann), by FEM on a triangulation of it.

    The intrinsic Laplacian of a closed curve (``ContourLaplacian``) has the spectrum of a circle of
    the same length, ``(2 pi j / l)^2``, whatever the curve's shape; the region it bounds is what
    "hearing the shape of a drum" listens to. The region is triangulated from the contour's own
    points (:func:`fill`: they are the first degrees of freedom, in order), then LinearFEM-like
    (``order=1``) or CubicFEM-like (``order=3``) Lagrange elements on it, with natural (Neumann)
    conditions on the contour, so the first eigenvalue is 0 as on every other shape.
    ``normalize="area"`` multiplies by the enclosed area.

    Parameters
    ----------
    order
        1 (linear) or 3 (cubic) Lagrange elements on the triangles
    density
        interior points' spacing, in mean boundary segment lengths
    """

    accepts = (Contour,)
    dim = 2

    def __init__(self, order: Literal[1, 3] = 3, density: float = 2.0):
        if order not in (1, 3):
            raise InvalidOptionError(f"PlanarDomain order should be 1 or 3, got {order!r}")
        if not (isinstance(density, (int, float)) and 0.2 <= density <= 5):
            raise InvalidOptionError(f"PlanarDomain density should be a number from 0.2 to 5 (mean segment lengths), got {density!r}")
        self.order, self.density = int(order), float(density)

    def assemble(self, shape: Contour) -> tuple[sparse.csr_array, sparse.csr_array]:
        self.check_type(shape)
        mesh = fill(shape, self.density)
        L, M, _ = fem.assemble(mesh.verts[:, :2], mesh.faces, self.order)
        return L, M
