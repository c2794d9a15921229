"""Shapes: triangle meshes, point clouds and closed contours.

The constructors check array contracts only (shapes, dtypes, finiteness, index ranges); geometric and
topological requirements (one component, manifold edges, no degenerate faces) belong to the
computations that need them, see :func:`mesh_problems`. Arrays are stored as read-only float64 /
int64 copies, so a shape is a value: its :meth:`Shape.digest` never changes.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from hearshape.errors import InvalidShapeError

__all__ = [
    "Shape",
    "Mesh",
    "PointCloud",
    "Contour",
    "boundary_contour",
    "icosphere",
    "largest_component",
    "repair",
    "area_samples",
    "polygon_area",
    "triangle_areas_2d",
]


def _as_points(array, name: str, dims: tuple[int, ...]) -> np.ndarray:
    given = array if isinstance(array, np.ndarray) else np.asarray(array) if isinstance(array, (list, tuple)) else None
    kind = None if given is None else given.dtype  # (a torch tensor converts below, as it is)
    if kind is not None and kind.kind not in "biuf":  # complex parts or strings are no coordinates to convert
        raise InvalidShapeError(f"{name} should hold real numbers, got an array of dtype {np.dtype(kind)}")
    try:
        a = np.array(array, dtype=np.float64)  # a copy: the caller's array stays writable and ours can't change
    except (TypeError, ValueError) as exc:
        raise InvalidShapeError(f"{name} should be a numeric array, got {type(array).__name__}: {exc}") from None
    want = " or ".join(f"(N, {d})" for d in dims)
    if a.ndim != 2 or a.shape[1] not in dims:
        raise InvalidShapeError(f"{name} should have shape {want}, got {a.shape}")
    if len(a) == 0:
        raise InvalidShapeError(f"{name} is empty: expected at least one point, got shape {a.shape}")
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        idx = np.flatnonzero(bad)
        raise InvalidShapeError(
            f"{name} should be finite, got NaN or inf in {idx.size} rows (first: {idx[:5].tolist()})"
        )
    a.setflags(write=False)
    return a


def _digest(kind: str, *arrays: np.ndarray) -> str:
    h = hashlib.sha256(kind.encode())
    for a in arrays:
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


class Shape:
    """Base of every shape. ``points`` holds the positions the shape's degrees of freedom start from."""

    kind: ClassVar[str] = "shape"
    noun: ClassVar[str] = "shape"  # for messages: "a point cloud"
    points: np.ndarray

    @property
    def n_points(self) -> int:
        return len(self.points)

    def digest(self) -> str:
        """sha256 of the shape's type and arrays: the key of every cache."""
        return _digest(self.kind, *self._arrays())

    def _arrays(self) -> tuple[np.ndarray, ...]:
        return (self.points,)


@dataclass(frozen=True, eq=False)
class Mesh(Shape):
    """Triangle mesh.

    Parameters
    ----------
    verts : (V, 3) float, or (V, 2) for flat shapes
    faces : (F, 3) int, 0-based indices into ``verts``
    """

    verts: np.ndarray
    faces: np.ndarray
    kind: ClassVar[str] = "mesh"
    noun: ClassVar[str] = "mesh"

    def __post_init__(self):
        verts = _as_points(self.verts, "verts", (3, 2))
        faces = np.asarray(self.faces)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise InvalidShapeError(f"faces should have shape (F, 3), got {faces.shape}")
        if len(faces) == 0:
            raise InvalidShapeError("faces is empty: a mesh needs at least one triangle, got shape (0, 3)")
        if not np.issubdtype(faces.dtype, np.integer):
            if not np.issubdtype(faces.dtype, np.floating) or not np.all(faces == np.round(faces)):
                raise InvalidShapeError(f"faces should hold integer indices, got dtype {faces.dtype}")
        if faces.size and (float(faces.max()) >= 2**63 or float(faces.min()) < -(2**63)):  # beyond int64: no index of any mesh
            raise InvalidShapeError(f"face indices should lie in [0, {len(verts) - 1}] for {len(verts)} vertices, "
                                    f"got indices up to {faces.max()}")
        faces = np.array(faces, dtype=np.int64)
        lo, hi = int(faces.min()), int(faces.max())
        if lo < 0 or hi >= len(verts):
            raise InvalidShapeError(
                f"face indices should lie in [0, {len(verts) - 1}] for {len(verts)} vertices, "
                f"got indices from {lo} to {hi}"
            )
        faces.setflags(write=False)
        object.__setattr__(self, "verts", verts)
        object.__setattr__(self, "faces", faces)

    @property
    def points(self) -> np.ndarray:
        return self.verts

    def _arrays(self):
        return (self.verts, self.faces)

    def __repr__(self) -> str:
        return f"Mesh(V={len(self.verts)}, F={len(self.faces)})"

    # -- derived quantities, computed on demand ------------------------------------------------------

    def face_areas(self) -> np.ndarray:
        """(F,) float64 triangle areas."""
        v = self.verts[self.faces]
        e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
        if v.shape[-1] == 2:
            return np.abs(triangle_areas_2d(v))
        return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)

    @property
    def area(self) -> float:
        return float(self.face_areas().sum())

    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Unique undirected edges and the edge of each face side.

        Returns
        -------
        edges : (E, 2) int64, sorted pairs ``u < v``, in lexicographic order
        face_edges : (F, 3) int64, index into ``edges`` of the sides (0, 1), (1, 2), (2, 0) of each face
        """
        f = self.faces
        sides = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
        lo, hi = sides.min(axis=1), sides.max(axis=1)
        key = lo * len(self.verts) + hi
        uniq, inverse = np.unique(key, return_inverse=True)
        edges = np.stack([uniq // len(self.verts), uniq % len(self.verts)], axis=1)
        return edges, inverse.reshape(-1, 3)

    def components(self) -> np.ndarray:
        """(V,) int64 connected-component label of each vertex (through faces)."""
        f = self.faces
        rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
        cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
        n = len(self.verts)
        from scipy import sparse
        from scipy.sparse import csgraph

        graph = sparse.coo_array((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n, n))
        _, labels = csgraph.connected_components(graph, directed=False)
        return labels.astype(np.int64)

    def parts(self, face_edges: np.ndarray | None = None) -> np.ndarray:
        """(F,) int64 label of each face's part: faces joined through shared edges. Parts that meet only
        at single vertices (a pinch, two spheres touching at a point) are two parts of one component
        (:meth:`components`): in the limit they are two surfaces, each with its own zero eigenvalue.
        ``face_edges``: :meth:`edges`' second answer, where the caller has it."""
        from scipy import sparse
        from scipy.sparse import csgraph

        if face_edges is None:
            _, face_edges = self.edges()
        n_faces, n_edges = len(self.faces), int(face_edges.max()) + 1
        rows = np.repeat(np.arange(n_faces), 3)
        graph = sparse.coo_array((np.ones(rows.size, dtype=np.int8), (rows, n_faces + face_edges.ravel())),
                                 shape=(n_faces + n_edges, n_faces + n_edges))
        _, labels = csgraph.connected_components(graph, directed=False)
        _, parts = np.unique(labels[:n_faces], return_inverse=True)
        return parts.astype(np.int64)

    def boundary_edges(self) -> np.ndarray:
        """(B, 2) int64 directed boundary edges (sides that belong to one face only)."""
        edges, face_edges = self.edges()
        count = np.bincount(face_edges.ravel(), minlength=len(edges))
        f = self.faces
        sides = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
        return sides[count[face_edges.ravel()] == 1]


@dataclass(frozen=True, eq=False)
class PointCloud(Shape):
    """Unordered points sampling a surface.

    Parameters
    ----------
    points : (N, 3) float
    """

    points: np.ndarray
    kind: ClassVar[str] = "points"
    noun: ClassVar[str] = "point cloud"

    def __post_init__(self):
        object.__setattr__(self, "points", _as_points(self.points, "points", (3,)))

    def __repr__(self) -> str:
        return f"PointCloud(N={len(self.points)})"


@dataclass(frozen=True, eq=False)
class Contour(Shape):
    """Closed curve: points in order, the last joined back to the first.

    Parameters
    ----------
    points : (N, 2) or (N, 3) float, in order along the curve, the closing point not repeated
    """

    points: np.ndarray
    kind: ClassVar[str] = "contour"
    noun: ClassVar[str] = "contour"
    closed: bool = field(default=True, init=False)

    def __post_init__(self):
        pts = _as_points(self.points, "contour points", (2, 3))
        if len(pts) < 3:
            raise InvalidShapeError(f"a closed contour needs at least 3 points, got {len(pts)}")
        object.__setattr__(self, "points", pts)

    def segments(self) -> np.ndarray:
        """(N, 2) int64 consecutive point pairs, closing the loop."""
        i = np.arange(len(self.points))
        return np.stack([i, np.roll(i, -1)], axis=1)

    def segment_lengths(self) -> np.ndarray:
        s = self.segments()
        return np.linalg.norm(self.points[s[:, 1]] - self.points[s[:, 0]], axis=1)

    @property
    def length(self) -> float:
        return float(self.segment_lengths().sum())

    def __repr__(self) -> str:
        return f"Contour(N={len(self.points)})"


def icosphere(subdivisions: int = 2) -> Mesh:
    """Unit icosphere: 12, 42, 162, 642, 2562, 10242 vertices for 0..5 subdivisions."""
    from hearshape.interrupts import import_held

    trimesh = import_held("trimesh")  # hearshape.interrupts: Ctrl-C during its import

    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(np.asarray(ico.vertices), np.asarray(ico.faces))


def area_samples(mesh: Mesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) points uniformly distributed over a mesh's area, and the face each lies on (n,)."""
    areas = mesh.face_areas()
    face = rng.choice(len(areas), n, p=areas / areas.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    a, b, c = (mesh.verts[mesh.faces[face, i]] for i in range(3))
    return a + u[:, None] * (b - a) + v[:, None] * (c - a), face


def polygon_area(points: np.ndarray) -> float:
    """The signed area of the closed polygon ``points`` (N, 2) (the shoelace formula): positive when
    it runs counter-clockwise."""
    p = np.asarray(points, dtype=np.float64)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def triangle_areas_2d(corners: np.ndarray) -> np.ndarray:
    """(F,) signed areas of planar triangles ``corners`` (F, 3, 2): positive when counter-clockwise."""
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


# -- helpers that change a mesh on request, never on their own ------------------------------------


def largest_component(mesh: Mesh) -> tuple[Mesh, np.ndarray]:
    """The connected component of largest area; of components whose parts meet only at single
    vertices (:meth:`Mesh.parts`), the part of largest area. Vertices on no face are left out; a mesh
    of one part with every vertex on a face comes back whole (``kept`` is then every vertex).

    Returns
    -------
    mesh : Mesh, the component, vertices renumbered in their original order
    kept : (V',) int64 indices of the kept vertices in the input mesh
    """
    face_label = mesh.parts()  # through shared edges: parts that meet only at a vertex are apart
    area = np.bincount(face_label, weights=mesh.face_areas())
    best = int(np.argmax(area))
    return _submesh(mesh, mesh.faces[face_label == best])


def _submesh(mesh: Mesh, faces: np.ndarray) -> tuple[Mesh, np.ndarray]:
    kept = np.unique(faces)
    remap = np.full(len(mesh.verts), -1, dtype=np.int64)
    remap[kept] = np.arange(len(kept))
    return Mesh(mesh.verts[kept], remap[faces]), kept


def repair(mesh: Mesh) -> Mesh:
    """Merge vertices at identical positions, drop degenerate faces and unreferenced vertices.

    The explicit fix for the problems that :func:`mesh_problems` reports; hearshape never applies it
    on its own. ``mesh``: a Mesh, or a path that :func:`hearshape.load` reads as one.
    """
    if isinstance(mesh, (str, os.PathLike)):
        from hearshape.io import load

        mesh = load(mesh)
    if not isinstance(mesh, Mesh):
        raise InvalidShapeError(f"repair fixes meshes; got a {getattr(mesh, 'noun', None) or type(mesh).__name__}"
                                + (" (a point cloud has no faces to repair; hearshape.spectrum(points, repair=True) merges its repeated points)"
                                   if isinstance(mesh, PointCloud) else ""))
    return _repair(mesh)[0]


def _repair(mesh: Mesh) -> tuple[Mesh, np.ndarray]:
    """:func:`repair`, and for each vertex of the repaired mesh the input vertex it is (the first of
    the ones merged into it). The vertices keep the input's order: a clean mesh comes back as it was."""
    _, first, inverse = np.unique(mesh.verts, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    order = np.argsort(first)  # the distinct positions in the order of their first occurrence
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    source = first[order]  # merged vertex -> input vertex
    faces = rank[inverse][mesh.faces]
    merged = Mesh(mesh.verts[source], faces)
    ok = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])
    ok &= merged.face_areas() > _area_tolerance(merged)
    if not ok.any():
        raise InvalidShapeError("repair removed every face: all faces of the mesh are degenerate")
    faces = faces[ok]
    # drop repeated faces (the same three vertices in any order)
    _, first_face = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    faces = faces[np.sort(first_face)]
    out, kept = _submesh(merged, faces)
    return out, source[kept]


def _area_tolerance(mesh: Mesh) -> float:
    extent = np.ptp(mesh.verts, axis=0).max()
    return 1e-14 * float(extent) ** 2


def _count_repeated_rows(a: np.ndarray) -> int:
    """How many rows equal an earlier row (after sorting): len(a) - len(unique rows), without np.unique's copy."""
    order = np.lexsort(a.T[::-1])
    s = a[order]
    return int(np.all(s[1:] == s[:-1], axis=1).sum())


def _plural(n: int, one: str, many: str) -> str:
    return one if n == 1 else many


def mesh_problems(mesh: Mesh, *, manifold: bool = True, repair_flag: str = "--repair",
                  components_flag: str = "--components largest") -> list[str]:
    """What keeps a mesh from being a valid FEM domain, as sentences; empty when it is valid.

    Checked in order: unreferenced vertices, degenerate faces, vertices at identical positions,
    non-manifold edges (when ``manifold``), several connected components, parts that meet only at
    single vertices (:meth:`Mesh.parts`). Only the first problem found
    is reported, since later checks are meaningless on such a mesh. ``repair_flag`` and
    ``components_flag``: how the command line that reads the mesh spells the way out (a dataset's
    ``--data.init_args.repair true``).
    """
    n = len(mesh.verts)
    used = np.zeros(n, dtype=bool)
    used[mesh.faces.ravel()] = True
    if not used.all():
        idx = np.flatnonzero(~used)
        return [
            f"mesh has {idx.size} unreferenced {_plural(idx.size, 'vertex', 'vertices')} (first: {idx[:5].tolist()}); "
            f"remove them with hearshape.repair(mesh) or {repair_flag}"
        ]
    f = mesh.faces
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    degenerate = repeated | (mesh.face_areas() <= _area_tolerance(mesh))
    if degenerate.any():
        idx = np.flatnonzero(degenerate)
        return [
            f"mesh has {idx.size} zero-area {_plural(idx.size, 'face', 'faces')} (first: {idx[:5].tolist()}); "
            f"remove them with hearshape.repair(mesh) or {repair_flag}"
        ]
    n_distinct = n - _count_repeated_rows(mesh.verts)
    if n_distinct < n:
        return [
            f"mesh has {n - n_distinct} {_plural(n - n_distinct, 'vertex', 'vertices')} at the same position as another vertex "
            f"({n} vertices, {n_distinct} distinct positions): the surface is cut along seams; "
            f"merge them with hearshape.repair(mesh) or {repair_flag}"
        ]
    edges, face_edges = mesh.edges()
    if manifold:
        count = np.bincount(face_edges.ravel(), minlength=len(edges))
        bad = np.flatnonzero(count > 2)
        if bad.size:
            shown = ", ".join(f"({u}, {v})" for u, v in edges[bad[:5]])
            repeated = len(mesh.faces) - len(np.unique(np.sort(mesh.faces, axis=1), axis=0))
            hint = (f"; {repeated} faces are repeats of others, which hearshape.repair(mesh) (CLI: {repair_flag}, where a "
                    "command takes it) removes") if repeated else ""
            return [f"mesh has {bad.size} non-manifold {_plural(bad.size, 'edge', 'edges')} shared by more than two faces (first: {shown}){hint}"]
    parts = mesh.parts(face_edges)  # one part is one component (every vertex is on a face, checked above)
    n_parts = int(parts.max()) + 1
    n_comp = 1 if n_parts == 1 else int(mesh.components().max()) + 1
    if n_comp > 1:
        return [
            f"mesh has {n_comp} connected components; expected one. Pass components='largest' "
            f"(CLI: {components_flag}) to use the largest, or split the mesh first"
        ]
    if n_parts > 1:
        # the pinch vertices: those whose faces lie in more than one part
        corner = np.unique(np.stack([mesh.faces.ravel(), np.repeat(parts, 3)], axis=1), axis=0)
        pinch = np.unique(corner[:, 0][np.r_[False, corner[1:, 0] == corner[:-1, 0]]])
        return [
            f"mesh has {n_parts} parts that meet only at single vertices ({pinch.size} such {'vertex' if pinch.size == 1 else 'vertices'}, first: "
            f"{pinch[:5].tolist()}); expected one surface: the operator would join them through those points, and "
            f"its spectrum would hold an eigenvalue near zero for each part beyond the first. Pass "
            f"components='largest' (CLI: {components_flag}) to use the largest part, or split the mesh first"
        ]
    return []


def boundary_contour(mesh: Mesh, *, loop: str = "only") -> Contour:
    """The boundary loop of a flat mesh as a closed contour.

    Parameters
    ----------
    mesh : a mesh with a boundary
    loop : ``"only"`` (the mesh must have exactly one boundary loop) or ``"longest"``

    Returns
    -------
    Contour with points (N, 2) for flat meshes (z = 0 or 2D vertices), else (N, 3), in boundary order.
    """
    if loop not in ("only", "longest"):
        raise InvalidShapeError(f"loop should be 'only' or 'longest', got {loop!r}")
    b = mesh.boundary_edges()
    if len(b) == 0:
        raise InvalidShapeError("mesh has no boundary: a closed surface has no boundary contour")
    nxt = {}
    for u, v in b:
        if u in nxt:
            raise InvalidShapeError(f"boundary is not a simple loop: vertex {u} starts two boundary edges")
        nxt[int(u)] = int(v)
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        cycle, cur = [], start
        while cur not in seen:
            seen.add(cur)
            cycle.append(cur)
            if cur not in nxt:
                raise InvalidShapeError(f"boundary is not closed at vertex {cur}")
            cur = nxt[cur]
        loops.append(cycle)
    if len(loops) > 1 and loop == "only":
        raise InvalidShapeError(
            f"mesh has {len(loops)} boundary loops; expected one. Pass loop='longest' to take the longest"
        )
    pts = mesh.verts
    lengths = [np.linalg.norm(np.diff(pts[c + c[:1]], axis=0), axis=1).sum() for c in loops]
    cycle = np.asarray(loops[int(np.argmax(lengths))])
    out = pts[cycle]
    if out.shape[1] == 3 and np.ptp(out[:, 2]) <= 1e-12 * max(np.ptp(out).item(), 1e-300):
        out = out[:, :2]
    return Contour(out)
