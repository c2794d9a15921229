"""Coarser connectivities on a template surface, carried to every shape of a collection.

Super-resolution and resolution robustness need the same surface in another, coarser connectivity.
For a collection in one connectivity it is enough to remesh once: :func:`decimate` simplifies the
template by quadric edge collapse, puts every new vertex back on the template surface and records it
as a barycentric combination of one template face. :meth:`Remeshing.apply` then gives the same
coarse connectivity on any shape of the collection, at the cost of one small matrix product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.shapes import Mesh, mesh_problems

__all__ = ["Remeshing", "decimate", "remesh", "remesh_family", "surface_gap", "REMESHERS", "UNSEEN"]

# quadric collapse sometimes leaves a non-manifold edge or a sliver; other aggressiveness settings
# and slightly different targets usually do not, so decimate tries these in turn
_AGGRESSIVENESS = (5, 3, 7, 4, 6, 2, 8)
_TARGET_SHIFTS = (0, 0.01, -0.01, 0.02, -0.02, 0.04, -0.04, 0.07, -0.07, 0.1, -0.1)


@dataclass(frozen=True)
class Remeshing:
    """A coarse connectivity whose vertices lie on the template's faces.

    Attributes
    ----------
    faces : (F', 3) the coarse faces
    face_index : (V',) the template face each coarse vertex lies on
    bary : (V', 3) its barycentric coordinates in that face
    template_faces : (F, 3) the template's faces
    """

    faces: np.ndarray
    face_index: np.ndarray
    bary: np.ndarray
    template_faces: np.ndarray

    @property
    def n_vertices(self) -> int:
        return len(self.bary)

    def apply(self, verts: np.ndarray) -> Mesh:
        """The coarse mesh of a shape given by its (V, 3) vertices in the template's order."""
        tri = np.asarray(verts, dtype=np.float64)[self.template_faces[self.face_index]]  # (V', 3, 3)
        return Mesh(np.einsum("vi,vij->vj", self.bary, tri), self.faces)


def decimate(template: Mesh, n_vertices: int) -> Remeshing:
    """Remesh ``template`` to about ``n_vertices`` vertices (quadric edge collapse, within 10%, usually 2%).

    The result is checked as a FEM domain (manifold, no degenerate faces, no more components than
    the template); deterministic for a given template.
    """
    import fast_simplification
    import trimesh
    from scipy.spatial import cKDTree

    n_vertices = int(n_vertices)
    V = len(template.verts)
    if not 4 <= n_vertices < V:
        raise InvalidOptionError(f"decimate: the target should be between 4 and {V - 1} vertices (the template has {V}), got {n_vertices}")
    n_components = int(template.components().max()) + 1
    centroids = cKDTree(template.verts[template.faces].mean(axis=1))
    # collapse from the template, else in two stages through twice the target: both land on the template
    sources = [template.verts]
    if 2 * n_vertices < V:
        sources.append(None)
    for source in sources:
        if source is None:
            try:
                source = decimate(template, 2 * n_vertices).apply(template.verts)
            except InvalidShapeError:
                continue
            src_verts, src_faces = source.verts, source.faces
        else:
            src_verts, src_faces = template.verts, template.faces
        for agg in _AGGRESSIVENESS:
            for shift in _TARGET_SHIFTS:
                target = n_vertices * (1 + shift)
                v, f = fast_simplification.simplify(
                    src_verts.astype(np.float32), src_faces.astype(np.int32),
                    target_reduction=1 - target / len(src_verts), agg=agg,
                )
                if len(f) == 0 or abs(len(v) - target) > max(2, 0.03 * target):
                    continue
                face_index, on_surface = _closest_faces(template, centroids, np.asarray(v, dtype=np.float64))
                corners = template.verts[template.faces[face_index]]
                bary = trimesh.triangles.points_to_barycentric(corners, on_surface).clip(0, None)
                bary /= bary.sum(axis=1, keepdims=True)
                out = Remeshing(np.asarray(f, dtype=np.int64), face_index, bary, template.faces)
                try:
                    mesh = out.apply(template.verts)
                except InvalidShapeError:
                    continue
                problems = [p for p in mesh_problems(mesh) if "connected components" not in p]
                if not problems and int(mesh.components().max()) + 1 <= n_components:
                    return out
    raise InvalidShapeError(
        f"decimate: could not remesh the {V}-vertex template to about {n_vertices} vertices without "
        "non-manifold edges or degenerate faces; is the template itself a clean manifold mesh?"
    )


def _closest_faces(template: Mesh, centroids, points: np.ndarray, candidates: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the template face nearest to it among the faces of the nearest centroids, and the closest point on it."""
    import trimesh

    k = min(candidates, len(template.faces))
    _, cand = centroids.query(points, k=k)
    cand = cand.reshape(len(points), k)
    tris = template.verts[template.faces[cand.ravel()]]
    near = trimesh.triangles.closest_point(tris, np.repeat(points, k, axis=0)).reshape(len(points), k, 3)
    best = ((near - points[:, None]) ** 2).sum(-1).argmin(axis=1)
    rows = np.arange(len(points))
    return cand[rows, best].astype(np.int64), near[rows, best]


# -- remeshers of other libraries: test copies that no part of training makes ------------------------

def _clean(o3d_mesh, name: str, n_components: int) -> Mesh:
    """open3d's output as a FEM domain: no degenerate or repeated faces, and no non-manifold edges.

    Faces at non-manifold edges are removed (open3d keeps the larger ones), and each hole that this
    removal opens is closed again by a fan around its centroid, so the repair changes no boundary of
    the surface; one connected piece is kept when the input has one.
    """
    from hearshape.shapes import largest_component, repair

    m = o3d_mesh
    m.remove_degenerate_triangles()
    m.remove_duplicated_triangles()
    m.remove_unreferenced_vertices()
    before = Mesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)) if len(m.triangles) else None
    m.remove_non_manifold_edges()
    v, f = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)
    if len(f) == 0 or before is None:
        raise InvalidShapeError(f"{name}: the remesher left no faces")
    if len(f) < len(before.faces):
        v, f = _close_opened_holes(v, f, before)
    out = repair(Mesh(v, f))
    if n_components == 1 and int(out.components().max()) > 0:
        out = largest_component(out)[0]
    problems = [p for p in mesh_problems(out) if "connected components" not in p]
    if problems:
        raise InvalidShapeError(f"{name}: {problems[0]}")
    return out


def _boundary_loops(faces: np.ndarray) -> list[list[int]]:
    """The boundary loops of a triangle mesh, each as its vertices in order: walks of half-edges whose
    reverse no face has (so, unlike :meth:`Mesh.boundary_edges`, a side that two faces traverse the
    same way counts, as vertex clustering's flipped faces leave them); a vertex where two loops touch
    ends the walk."""
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = {tuple(e) for e in half.tolist()}
    nxt: dict[int, int] = {}
    for a, b in half.tolist():
        if (b, a) not in key:
            nxt[a] = b
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        loop, u = [], start
        while u not in seen and u in nxt:
            seen.add(u)
            loop.append(u)
            u = nxt[u]
        if u == start and len(loop) >= 3:
            loops.append(loop)
    return loops


def _close_opened_holes(v: np.ndarray, f: np.ndarray, before: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Fill the boundary loops of (v, f) that no boundary of ``before`` runs along (the holes that
    removing faces opened): one new vertex at each loop's centroid, a fan of faces to it."""
    old_boundary = {tuple(sorted(e)) for e in before.boundary_edges().tolist()}
    uses = {}
    for a, b in np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]).tolist():
        e = (min(a, b), max(a, b))
        uses[e] = uses.get(e, 0) + 1
    verts, faces = [v], [f]
    n = len(v)
    for loop in _boundary_loops(f):
        ring = list(zip(loop, loop[1:] + loop[:1]))
        keys = [(min(a, b), max(a, b)) for a, b in ring]
        # a loop along an old boundary is the surface's own; one whose edges are not all free is pinched
        if any(e in old_boundary for e in keys) or any(uses.get(e, 0) != 1 for e in keys) or len(set(loop)) < len(loop):
            continue
        for e in keys:
            uses[e] += 1
        verts.append(v[loop].mean(axis=0, keepdims=True))
        faces.append(np.array([[b, a, n] for a, b in ring], dtype=np.int64))  # reversed: the fan continues the surface's orientation
        n += 1
    return np.concatenate(verts), np.concatenate(faces)


def _search(make, n_vertices: int, lo: float, hi: float, increasing: bool, name: str, steps: int = 24):
    """Bisect a remesher's one parameter until its output has about ``n_vertices`` vertices (within 3%);
    returns the mesh and the parameter."""
    best, best_gap, best_param = None, np.inf, None
    for _ in range(steps):
        mid = float(np.sqrt(lo * hi))
        try:
            mesh = make(mid)
        except InvalidShapeError:
            mesh = None
        n = len(mesh.verts) if mesh is not None else 0
        if mesh is not None and abs(n - n_vertices) < best_gap:
            best, best_gap, best_param = mesh, abs(n - n_vertices), mid
        if mesh is not None and best_gap <= max(2, 0.03 * n_vertices):
            break
        if (n < n_vertices) == increasing:
            lo = mid
        else:
            hi = mid
    if best is None or best_gap > 0.1 * n_vertices:
        raise InvalidShapeError(f"{name}: could not reach about {n_vertices} vertices (closest: {None if best is None else len(best.verts)})")
    return best, best_param


class _Open3dRemesher:
    """One of open3d's simplifiers with its one size parameter, searched for a vertex count."""

    name = ""
    increasing = True  # whether a larger parameter gives more vertices

    def simplify(self, o3d, mesh, param: float):
        raise NotImplementedError

    def bounds(self, mesh: Mesh, n_vertices: int) -> tuple[float, float]:
        raise NotImplementedError

    def _source(self, mesh: Mesh):
        """open3d's copy of ``mesh`` and its number of connected pieces, made once per mesh."""
        from hearshape.pointclouds import _legacy_mesh, open3d

        return open3d(), _legacy_mesh(mesh), int(mesh.components().max()) + 1

    def make(self, mesh: Mesh, param: float, source=None) -> Mesh:
        o3d, src, n_components = source or self._source(mesh)
        return _clean(self.simplify(o3d, src, param), self.name, n_components)

    def fit(self, mesh: Mesh, n_vertices: int) -> tuple[Mesh, float]:
        lo, hi = self.bounds(mesh, n_vertices)
        source = self._source(mesh)
        return _search(lambda p: self.make(mesh, p, source), n_vertices, lo, hi, self.increasing, self.name)

    def __call__(self, mesh: Mesh, n_vertices: int) -> Mesh:
        return self.fit(mesh, n_vertices)[0]


class _Open3dQuadric(_Open3dRemesher):
    """open3d's quadric error decimation (Garland and Heckbert; new vertices at the quadric optimum, off the surface)."""

    name = "open3d quadric decimation"

    def simplify(self, o3d, mesh, param):
        return mesh.simplify_quadric_decimation(int(round(param)))

    def bounds(self, mesh, n_vertices):
        ratio = len(mesh.faces) / len(mesh.verts)
        return 0.5 * ratio * n_vertices, 1.6 * ratio * n_vertices


class _Open3dClustering(_Open3dRemesher):
    """open3d's vertex clustering: the vertices in each cell of a voxel grid merge to their mean."""

    name = "open3d vertex clustering"
    increasing = False

    def simplify(self, o3d, mesh, param):
        return mesh.simplify_vertex_clustering(param, o3d.geometry.SimplificationContraction.Average)

    def bounds(self, mesh, n_vertices):
        extent = float(np.ptp(mesh.verts, axis=0).max())
        return extent / 400, extent / 2


open3d_quadric = _Open3dQuadric()
open3d_clustering = _Open3dClustering()


def hearshape_decimate(mesh: Mesh, n_vertices: int) -> Mesh:
    """:func:`decimate` applied to ``mesh`` itself (the remesher that training copies come from)."""
    return decimate(mesh, n_vertices).apply(mesh.verts)


def remesh_family(meshes: list[Mesh], n_vertices: int, method: str, template: Mesh | None = None) -> list[Mesh]:
    """Every mesh of a family remeshed to about ``n_vertices`` by ``method``.

    The size parameter is searched once, on ``template`` (default: the first mesh), and applied to
    every mesh; a mesh whose output misses the target by more than 10% is searched on its own.
    ``"hearshape"`` gives every mesh the template's coarse connectivity (:func:`decimate`), which
    needs the meshes in one connectivity.
    """
    _check_method(method)
    template = meshes[0] if template is None else template
    if method == "hearshape":
        r = decimate(template, n_vertices)
        return [r.apply(m.verts) for m in meshes]
    remesher = REMESHERS[method]
    _, param = remesher.fit(template, n_vertices)
    out = []
    for m in meshes:
        try:
            mesh = remesher.make(m, param)
        except InvalidShapeError:
            mesh = None
        if mesh is None or abs(len(mesh.verts) - n_vertices) > 0.1 * n_vertices:
            mesh = remesher(m, n_vertices)
        out.append(mesh)
    return out


def surface_gap(coarse: Mesh, full: Mesh, n_samples: int = 4000, seed: int = 0) -> dict[str, float]:
    """How far a remesh lies from the surface it remeshes: its area and boundary length over the full
    mesh's, and the mean distance between surface samples of the two (both ways) over sqrt(area).

    A remesher that converges to the surface brings all three to 1, 1 and 0 as its vertex count grows.
    """
    from scipy.spatial import cKDTree

    from hearshape.pointclouds import sample

    def boundary_length(m: Mesh) -> float:
        b = m.boundary_edges()
        return float(np.linalg.norm(m.verts[b[:, 0]] - m.verts[b[:, 1]], axis=1).sum())

    def samples(m: Mesh, seed: int) -> np.ndarray:
        return np.asarray(sample(m, n_samples, "uniform", seed=seed).points)

    def to_surface(points: np.ndarray, m: Mesh) -> np.ndarray:
        _, near = _closest_faces(m, cKDTree(m.verts[m.faces].mean(axis=1)), points)
        return np.linalg.norm(near - points, axis=1)

    d = (to_surface(samples(coarse, seed), full).mean() + to_surface(samples(full, seed + 1), coarse).mean()) / 2
    bl = boundary_length(full)
    return {
        "area_ratio": float(coarse.area / full.area),
        "boundary_ratio": float(boundary_length(coarse) / bl) if bl > 0 else float(boundary_length(coarse) == 0),
        "distance": float(d / np.sqrt(full.area)),
    }


REMESHERS = {
    "hearshape": hearshape_decimate,
    "open3d-quadric": open3d_quadric,
    "open3d-clustering": open3d_clustering,
}


def _check_method(method: str) -> None:
    if method not in REMESHERS:
        raise InvalidOptionError(f"remesh: method should be one of {sorted(REMESHERS)}, got {method!r}")


#: the remeshers that no part of training uses: the evaluation's unseen test copies
UNSEEN = ("open3d-quadric", "open3d-clustering")


def remesh(mesh: Mesh, n_vertices: int, method: str = "hearshape") -> Mesh:
    """``mesh`` remeshed to about ``n_vertices`` vertices by ``method``, a name of :data:`REMESHERS`.

    ``"hearshape"`` is :func:`decimate` (quadric edge collapse, new vertices put back on the surface),
    the remesher that datasets make their training copies with; ``"open3d-quadric"`` and
    ``"open3d-clustering"`` are open3d's two simplifiers, which no part of training uses (the unseen
    remeshers of :func:`hearshape.evaluate.evaluate`). The output is cleaned into a FEM domain
    (manifold, no degenerate faces, one connected piece when the input has one).
    """
    _check_method(method)
    if not 4 <= int(n_vertices) < len(mesh.verts):
        raise InvalidOptionError(f"remesh: the target should be between 4 and {len(mesh.verts) - 1} vertices (the mesh has {len(mesh.verts)}), got {n_vertices}")
    return REMESHERS[method](mesh, int(n_vertices))
