"""Coarser connectivities on a template surface, carried to every shape of a collection.

Super-resolution and resolution robustness need the same surface in another, coarser connectivity.
For a collection in one connectivity it is enough to remesh once: :func:`decimate` simplifies the
template by quadric edge collapse, puts every new vertex back on the template surface and records it
as a barycentric combination of one template face. :meth:`Remeshing.apply` then gives the same
coarse connectivity on any shape of the collection, at the cost of one small matrix product.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.shapes import Mesh, mesh_problems

__all__ = ["Remeshing", "decimate", "isotropic", "quadric", "remesh", "remesh_family", "surface_gap", "IN_HOUSE", "PER_SHAPE", "REMESHERS", "UNSEEN"]

# quadric collapse sometimes leaves a non-manifold edge or a sliver; other aggressiveness settings
# and slightly different targets usually do not, so decimate tries these in turn
_AGGRESSIVENESS = (5, 3, 7, 4, 6, 2, 8)
_TARGET_SHIFTS = (0, 0.01, -0.01, 0.02, -0.02, 0.04, -0.04, 0.07, -0.07, 0.1, -0.1)
_REPAIR_TRIES = 12  # decimations with non-manifold edges that decimate tries to repair, once none came clean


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


def _check_target(name: str, template: Mesh, n_vertices: int) -> int:
    n_vertices, V = int(n_vertices), len(template.verts)
    if not 4 <= n_vertices < V:
        raise InvalidOptionError(f"{name}: the target should be between 4 and {V - 1} vertices (the template has {V}), got {n_vertices}")
    return n_vertices


def _on_template(template: Mesh, centroids, points: np.ndarray, faces: np.ndarray) -> Remeshing:
    """The coarse mesh (points, faces) as a :class:`Remeshing`: each point as a barycentric point of its nearest template face."""
    from hearshape.interrupts import import_held

    trimesh = import_held("trimesh")  # hearshape.interrupts: Ctrl-C during its import

    face_index, on_surface = _closest_faces(template, centroids, np.asarray(points, dtype=np.float64))
    corners = template.verts[template.faces[face_index]]
    bary = trimesh.triangles.points_to_barycentric(corners, on_surface).clip(0, None)
    bary /= bary.sum(axis=1, keepdims=True)
    return Remeshing(np.asarray(faces, dtype=np.int64), face_index, bary, template.faces)


def decimate(template: Mesh, n_vertices: int) -> Remeshing:
    """Remesh ``template`` to about ``n_vertices`` vertices (quadric edge collapse, within 10%, usually 2%).

    The result is checked as a FEM domain (manifold, no degenerate faces, no more components than
    the template); deterministic for a given template.
    """
    from scipy.spatial import cKDTree

    n_vertices = _check_target("decimate", template, n_vertices)
    V = len(template.verts)
    n_components = int(template.components().max()) + 1
    centroids = cKDTree(template.verts[template.faces].mean(axis=1))

    def on_template(v, f):  # every output lands on the template's surface
        out = _on_template(template, centroids, v, f)
        return out if _fits(out, template, n_components) else None

    def finer():
        return decimate(template, 2 * n_vertices).apply(template.verts)

    out = _collapse_search(template, n_vertices, on_template, finer if 2 * n_vertices < V else None)
    if out is None:
        raise InvalidShapeError(
            f"decimate: could not remesh the {V}-vertex template to about {n_vertices} vertices without "
            "non-manifold edges or degenerate faces; is the template itself a clean manifold mesh? "
            "(the remeshers 'hearshape-isotropic' and 'open3d-quadric' may still remesh it)"
        )
    return out


def quadric(mesh: Mesh, n_vertices: int) -> Mesh:
    """``mesh`` decimated on its own geometry by quadric edge collapse (within 10%, usually 2%).

    Unlike :func:`decimate`, which remeshes a template once and carries that connectivity to every
    shape, this simplifies each mesh by its own quadrics and leaves the new vertices at the quadric
    optimum, off the surface, where most decimators leave them. Tried and checked as :func:`decimate`
    does (other settings, then two stages through twice the target, then the closest outputs with
    their non-manifold edges repaired); deterministic for a given mesh.
    """
    n_vertices = _check_target("quadric", mesh, n_vertices)
    n_components = int(mesh.components().max()) + 1

    def as_it_is(v, f):
        if abs(len(v) - n_vertices) > 0.1 * n_vertices:
            return None
        try:
            out = Mesh(v, f)
        except InvalidShapeError:
            return None
        return out if _is_domain(out, n_components) else None

    def finer():
        return quadric(mesh, 2 * n_vertices)

    out = _collapse_search(mesh, n_vertices, as_it_is, finer if 2 * n_vertices < len(mesh.verts) else None)
    if out is None:
        raise InvalidShapeError(
            f"quadric: every setting left non-manifold edges or degenerate faces when decimating the "
            f"{len(mesh.verts)}-vertex mesh to about {n_vertices} vertices; the remeshers 'hearshape' and "
            "'hearshape-isotropic' may still remesh it"
        )
    return out


def _collapse_search(source: Mesh, n_vertices: int, accept, finer=None):
    """The first output of fast_simplification's quadric collapses that ``accept(v, f)`` takes (it
    returns the result, or None to refuse), or None.

    Tried in turn: ``source`` at every aggressiveness and target shift (an output within 3% of its
    shifted target); where none is taken and ``finer`` is given, the same from ``finer()`` (the
    remesher's own output at twice the target; skipped where it raises InvalidShapeError); last, the
    outputs of either within 10% of ``n_vertices`` that were not taken, their non-manifold edges
    repaired (:func:`_manifold`).
    """
    import fast_simplification

    later: list[tuple[np.ndarray, np.ndarray]] = []
    for stage in (lambda: source, finer):
        if stage is None:
            continue
        try:
            mesh = stage()
        except InvalidShapeError:
            continue
        verts, faces = mesh.verts.astype(np.float32), mesh.faces.astype(np.int32)
        for agg in _AGGRESSIVENESS:
            for shift in _TARGET_SHIFTS:
                target = n_vertices * (1 + shift)
                v, f = fast_simplification.simplify(verts, faces, target_reduction=1 - target / len(verts), agg=agg)
                if len(f) == 0:
                    continue
                v, f = np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
                if abs(len(v) - target) <= max(2, 0.03 * target):
                    out = accept(v, f)
                    if out is not None:
                        return out
                if abs(len(v) - n_vertices) <= 0.1 * n_vertices:
                    later.append((v, f))
    for v, f in later[:_REPAIR_TRIES]:
        try:
            v, f = _manifold(v, f)
        except InvalidShapeError:
            continue
        if abs(len(v) - n_vertices) <= 0.1 * n_vertices:
            out = accept(v, f)
            if out is not None:
                return out
    return None


def _is_domain(mesh: Mesh, n_components: int) -> bool:
    """Whether ``mesh`` is a FEM domain (manifold, no degenerate faces) of at most ``n_components`` pieces."""
    problems = [p for p in mesh_problems(mesh) if "connected components" not in p]
    return not problems and int(mesh.components().max()) + 1 <= n_components


def _fits(out: Remeshing, template: Mesh, n_components: int) -> bool:
    """Whether ``out`` on the template is a FEM domain with no more pieces than the template."""
    try:
        mesh = out.apply(template.verts)
    except InvalidShapeError:
        return False
    return _is_domain(mesh, n_components)


def _manifold(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v, f) with no non-manifold edge: fins and, at each edge of more than two faces, the smallest
    faces removed until two remain; the holes this opens closed again (:func:`_close_opened_holes`)."""
    before = Mesh(v, f)
    _, inverse, counts = np.unique(np.sort(f, axis=1), axis=0, return_inverse=True, return_counts=True)
    keep = counts[inverse.ravel()] == 1  # fins: both faces of each back-to-back pair
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    edge_faces: dict[tuple[int, int], list[int]] = {}
    for i, t in enumerate(f.tolist()):
        if keep[i]:
            for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
                edge_faces.setdefault((min(a, b), max(a, b)), []).append(i)
    for faces in edge_faces.values():
        alive = [i for i in faces if keep[i]]
        if len(alive) > 2:
            for i in sorted(alive, key=lambda i: area[i])[: len(alive) - 2]:
                keep[i] = False
    if not keep.any():
        raise InvalidShapeError("no faces left after removing the non-manifold ones")
    v, f = _close_opened_holes(v, f[keep], before)
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    index = np.cumsum(used) - 1
    return v[used], index[f]


def _closest_faces(template: Mesh, centroids, points: np.ndarray, candidates: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the template face nearest to it among the faces of the nearest centroids, and the closest point on it."""
    from hearshape.interrupts import import_held

    trimesh = import_held("trimesh")  # hearshape.interrupts: Ctrl-C during its import

    k = min(candidates, len(template.faces))
    _, cand = centroids.query(points, k=k)
    cand = cand.reshape(len(points), k)
    tris = template.verts[template.faces[cand.ravel()]]
    near = trimesh.triangles.closest_point(tris, np.repeat(points, k, axis=0)).reshape(len(points), k, 3)
    best = ((near - points[:, None]) ** 2).sum(-1).argmin(axis=1)
    rows = np.arange(len(points))
    return cand[rows, best].astype(np.int64), near[rows, best]


# -- hearshape's isotropic remesher: a second kind of training copy ----------------------------------

def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The cross product of two 3-vectors (np.cross costs 20 times more on one pair)."""
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])


#: the cosine of the dihedral angle (30 degrees) beyond which an edge is a crease that edits keep
_FEATURE_COS = float(np.cos(np.radians(30)))


class _Editable:
    """A triangle mesh under local edits (split, collapse, flip): faces in a list with a live flag and,
    for each vertex, the set of its live faces."""

    def __init__(self, verts: np.ndarray, faces: np.ndarray):
        self.p = [np.asarray(v, dtype=np.float64) for v in verts]
        self.f = [list(map(int, t)) for t in faces]
        self.live = [True] * len(self.f)
        self.vf: list[set[int]] = [set() for _ in self.p]
        for i, t in enumerate(self.f):
            for v in t:
                self.vf[v].add(i)
        self.gone = [False] * len(self.p)

    def edge_faces(self, a: int, b: int) -> list[int]:
        return [i for i in self.vf[a] if b in self.f[i]]

    def neighbours(self, a: int) -> set[int]:
        return {v for i in self.vf[a] for v in self.f[i]} - {a}

    def boundary_vertices(self) -> set[int]:
        out = set()
        for a in range(len(self.p)):
            if self.gone[a]:
                continue
            for b in self.neighbours(a):
                if len(self.edge_faces(a, b)) == 1:
                    out.add(a)
                    break
        return out

    def edges(self) -> list[tuple[int, int]]:
        es = set()
        for i, t in enumerate(self.f):
            if self.live[i]:
                for k in range(3):
                    a, b = t[k], t[(k + 1) % 3]
                    es.add((min(a, b), max(a, b)))
        return sorted(es)

    def normal(self, t) -> np.ndarray:
        a, b, c = (self.p[v] for v in t)
        return _cross(b - a, c - a)

    def add_face(self, t: list[int]) -> None:
        self.f.append(t)
        self.live.append(True)
        for v in t:
            self.vf[v].add(len(self.f) - 1)

    def kill_face(self, i: int) -> None:
        self.live[i] = False
        for v in self.f[i]:
            self.vf[v].discard(i)

    def split(self, a: int, b: int) -> None:
        m = len(self.p)
        self.p.append((self.p[a] + self.p[b]) / 2)
        self.vf.append(set())
        self.gone.append(False)
        for i in self.edge_faces(a, b):
            t = self.f[i]
            k = next(k for k in range(3) if {t[k], t[(k + 1) % 3]} == {a, b})
            u, v, w = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
            self.kill_face(i)
            self.add_face([u, m, w])
            self.add_face([m, v, w])

    def collapse(self, a: int, b: int, at: np.ndarray, boundary: set[int], longest: float) -> bool:
        """Merge ``a`` into ``b``, placed at ``at``, when that keeps the mesh manifold, every face facing
        as before, and no edge longer than ``longest``."""
        shared = self.edge_faces(a, b)
        on_boundary = len(shared) == 1
        if (a in boundary or b in boundary) and not on_boundary:
            return False  # an interior edge between boundary vertices would pinch the surface
        if len(self.neighbours(a) & self.neighbours(b)) != len(shared):
            return False  # the link condition
        moved = [i for i in self.vf[a] | self.vf[b] if i not in shared]
        for i in moved:
            t = [b if v == a else v for v in self.f[i]]
            before = self.normal(self.f[i])
            q = [at if v == b else self.p[v] for v in t]
            after = _cross(q[1] - q[0], q[2] - q[0])
            if np.dot(before, after) <= _FEATURE_COS * np.linalg.norm(before) * np.linalg.norm(after):
                return False  # a face would turn over or cut across a fold
            if max(np.linalg.norm(at - self.p[v]) for v in t if v != b) > longest:
                return False
        if len(self.neighbours(a) | self.neighbours(b)) <= 3:
            return False
        for i in shared:
            self.kill_face(i)
        for i in list(self.vf[a]):
            t = [b if v == a else v for v in self.f[i]]
            self.kill_face(i)
            self.add_face(t)
        self.p[b] = at
        self.gone[a] = True
        return True

    def flip(self, a: int, b: int, boundary: set[int]) -> bool:
        """Flip edge (a, b) when that brings the four vertices' valences nearer 6 (4 on the boundary)."""
        shared = self.edge_faces(a, b)
        if len(shared) != 2:
            return False
        t1, t2 = (self.f[i] for i in shared)
        c = next(v for v in t1 if v not in (a, b))
        d = next(v for v in t2 if v not in (a, b))
        if d in self.neighbours(c):
            return False
        val = {v: len(self.neighbours(v)) for v in (a, b, c, d)}
        target = {v: 4 if v in boundary else 6 for v in (a, b, c, d)}
        dev = sum((val[v] - target[v]) ** 2 for v in val)
        val[a] -= 1
        val[b] -= 1
        val[c] += 1
        val[d] += 1
        if sum((val[v] - target[v]) ** 2 for v in val) >= dev or min(val[a], val[b]) < 3:
            return False
        k = next(k for k in range(3) if t1[k] == a and t1[(k + 1) % 3] == b or t1[k] == b and t1[(k + 1) % 3] == a)
        u, v = t1[k], t1[(k + 1) % 3]  # t1 runs u -> v -> c, t2 runs v -> u -> d
        n1, n2 = [c, u, d], [d, v, c]
        if np.dot(self.normal(t1), self.normal(t2)) <= _FEATURE_COS * np.linalg.norm(self.normal(t1)) * np.linalg.norm(self.normal(t2)):
            return False  # a crease: flipping would cut across it
        ref = self.normal(t1) + self.normal(t2)
        if any(np.dot(self.normal(n), ref) <= 0 for n in (n1, n2)):
            return False
        for i in shared:
            self.kill_face(i)
        self.add_face(n1)
        self.add_face(n2)
        return True

    def compact(self) -> Mesh:
        keep = [i for i, g in enumerate(self.gone) if not g]
        remap = np.full(len(self.p), -1, dtype=np.int64)
        remap[keep] = np.arange(len(keep))
        faces = np.array([self.f[i] for i in range(len(self.f)) if self.live[i]], dtype=np.int64)
        return Mesh(np.array([self.p[i] for i in keep]), remap[faces])


def _project(template: Mesh, centroids, boundary_segments, tree_b, points: np.ndarray, on_boundary: np.ndarray) -> np.ndarray:
    """Points back onto the template: its surface, and for boundary vertices its boundary polyline."""
    out = _closest_faces(template, centroids, points)[1]
    if on_boundary.any():
        q = points[on_boundary]
        k = min(8, len(boundary_segments))
        _, cand = tree_b.query(q, k=k)
        cand = cand.reshape(len(q), k)
        s0, s1 = boundary_segments[cand, 0], boundary_segments[cand, 1]  # (n, k, 3)
        d = s1 - s0
        t = (((q[:, None] - s0) * d).sum(-1) / (d * d).sum(-1).clip(1e-300)).clip(0, 1)
        near = s0 + t[..., None] * d
        best = ((near - q[:, None]) ** 2).sum(-1).argmin(axis=1)
        out[on_boundary] = near[np.arange(len(q)), best]
    return out


def _isotropic_pass(m: _Editable, length: float, project, rounds: int) -> None:
    """Botsch and Kobbelt's loop: split edges over 4/3 of the target length, collapse those under 4/5,
    flip towards valence 6, relax each vertex in its tangent plane, project back onto the surface."""
    hi, lo = 4 / 3 * length, 4 / 5 * length
    for _ in range(rounds):
        for a, b in m.edges():
            if np.linalg.norm(m.p[a] - m.p[b]) > hi:
                m.split(a, b)
        boundary = m.boundary_vertices()
        for a, b in m.edges():
            if m.gone[a] or m.gone[b] or not m.edge_faces(a, b):
                continue
            if np.linalg.norm(m.p[a] - m.p[b]) < lo:
                if a in boundary and b not in boundary:
                    a, b = b, a
                at = m.p[b] if (b in boundary) != (a in boundary) else (m.p[a] + m.p[b]) / 2
                m.collapse(a, b, at, boundary, hi)
        boundary = m.boundary_vertices()
        for a, b in m.edges():
            if not (m.gone[a] or m.gone[b]):
                m.flip(a, b, boundary)
        alive = [v for v in range(len(m.p)) if not m.gone[v]]
        P = np.array([m.p[v] for v in alive])
        index = {v: i for i, v in enumerate(alive)}
        faces = np.array([[index[v] for v in m.f[j]] for j in range(len(m.f)) if m.live[j]])

        def normals_of(X):
            return np.cross(X[faces[:, 1]] - X[faces[:, 0]], X[faces[:, 2]] - X[faces[:, 0]])

        normals = np.zeros_like(P)
        for k in range(3):
            np.add.at(normals, faces[:, k], normals_of(P))
        target = P.copy()
        for i, v in enumerate(alive):
            nbrs = m.neighbours(v)
            if v in boundary:
                ring = [u for u in nbrs if u in boundary and len(m.edge_faces(u, v)) == 1]
                if len(ring) == 2:
                    target[i] = (m.p[ring[0]] + m.p[ring[1]]) / 2
            elif nbrs:
                target[i] = np.mean([m.p[u] for u in nbrs], axis=0)
        n = normals / np.linalg.norm(normals, axis=1, keepdims=True).clip(1e-300)
        step = target - P
        on_b = np.array([v in boundary for v in alive])
        step[~on_b] -= (step[~on_b] * n[~on_b]).sum(1, keepdims=True) * n[~on_b]
        new = project(P + 0.5 * step, on_b)
        # undo the move of every vertex of a face that it would turn over
        bad = (normals_of(P) * normals_of(new)).sum(1) <= 0
        new[np.unique(faces[bad])] = P[np.unique(faces[bad])]
        for i, v in enumerate(alive):
            m.p[v] = new[i]


def isotropic(template: Mesh, n_vertices: int, rounds: int = 8) -> Remeshing:
    """Remesh ``template`` to about ``n_vertices`` vertices of even spacing (isotropic remeshing).

    Starting from :func:`decimate`'s mesh (or, where it finds none, a finer one or the template itself), Botsch and Kobbelt's loop (split, collapse, flip towards
    valence 6, tangential relaxation, projection onto the template surface and its boundary) evens
    out the edges at the length that ``n_vertices`` equilateral triangles would have; the vertices
    are kept as barycentric points of template faces, so :meth:`Remeshing.apply` carries the
    connectivity to every shape of a collection. Where quadric collapse keeps vertices where the
    surface bends, this one spreads them evenly: two kinds of coarse copy for training.
    """
    from scipy.spatial import cKDTree

    n_vertices = _check_target("isotropic", template, n_vertices)
    V = len(template.verts)
    n_components = int(template.components().max()) + 1
    centroids = cKDTree(template.verts[template.faces].mean(axis=1))
    b = template.boundary_edges()
    segments = template.verts[b]  # (B, 2, 3)
    tree_b = cKDTree(segments.mean(axis=1)) if len(b) else None

    def project(points, on_boundary):
        return _project(template, centroids, segments, tree_b, points, on_boundary & (tree_b is not None))

    start = template  # when quadric collapse finds no clean mesh, the loop's own collapses start from the template
    for n_start in (n_vertices, 2 * n_vertices, 4 * n_vertices):
        if n_start < V:
            try:
                start = decimate(template, n_start).apply(template.verts)
                break
            except InvalidShapeError:
                continue
    length = float(np.sqrt(2 * template.area / (np.sqrt(3) * n_vertices)))
    best = None
    for _ in range(4):  # the length that gives about n_vertices
        m = _Editable(start.verts, start.faces)
        _isotropic_pass(m, length, project, rounds)
        mesh = m.compact()
        if best is None or abs(len(mesh.verts) - n_vertices) < abs(len(best.verts) - n_vertices):
            best = mesh
        if abs(len(mesh.verts) - n_vertices) <= 0.03 * n_vertices:
            break
        length *= np.sqrt(len(mesh.verts) / n_vertices)
    out = _on_template(template, centroids, best.verts, best.faces)
    mesh = out.apply(template.verts)
    problems = [p for p in mesh_problems(mesh) if "connected components" not in p]
    if problems or int(mesh.components().max()) + 1 > n_components or abs(len(mesh.verts) - n_vertices) > 0.1 * n_vertices:
        raise InvalidShapeError(
            f"isotropic: could not remesh the {V}-vertex template to about {n_vertices} even vertices "
            f"({problems[0] if problems else f'{len(mesh.verts)} vertices'}); is the template a clean manifold mesh?"
        )
    return out


# -- remeshers of other libraries: test copies that no part of training makes ------------------------

def _clean(o3d_mesh, name: str, n_components: int) -> Mesh:
    """open3d's output as a FEM domain: no degenerate or repeated faces, and no non-manifold edges.

    Vertex clustering folds thin parts into sheets that meet along edges of three or more faces, and
    into fins (two faces on the same three vertices, back to back). Fins are removed, then the faces
    at non-manifold edges (open3d keeps the larger ones), and every hole that these removals open is
    closed again (:func:`_close_opened_holes`), so the repair changes no boundary of open3d's output;
    one part is kept when the input has one piece (the largest: pieces apart, and parts that meet
    only at a vertex, :meth:`Mesh.parts`).
    """
    from hearshape.shapes import largest_component, repair

    m = o3d_mesh
    m.remove_degenerate_triangles()
    m.remove_duplicated_triangles()
    m.remove_unreferenced_vertices()
    if len(m.triangles) == 0:
        raise InvalidShapeError(f"{name}: the remesher left no faces")
    before = Mesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64))
    _, inverse, counts = np.unique(np.sort(before.faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    m.remove_triangles_by_mask(counts[inverse.ravel()] > 1)  # fins: both faces of each back-to-back pair
    m.remove_non_manifold_edges()
    v, f = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)
    if len(f) < len(before.faces):
        v, f = _close_opened_holes(v, f, before)
    if len(f) == 0:
        raise InvalidShapeError(f"{name}: the remesher left no faces")
    out = repair(Mesh(v, f))
    if n_components == 1:  # pieces, or parts that a fused fold joins at a vertex: the largest part
        out = largest_component(out)[0]
    problems = [p for p in mesh_problems(out) if "connected components" not in p and "parts that meet only" not in p]
    if problems:
        raise InvalidShapeError(f"{name}: {problems[0]}")
    return out


def _free_edges(faces: np.ndarray) -> np.ndarray:
    """The edges (sorted vertex pairs) that exactly one face has."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return edges[counts == 1]


def _holes(cycle: list[int], old: set, lost: dict[int, set[int]]) -> list[list[int]]:
    """The holes to fill in a simple cycle of free edges: none when it is all the surface's own
    boundary (``old``); the cycle itself when it has none of it; else, for each run of new edges from
    p to q, the run closed by the boundary edges that the removals took away between q and p
    (``lost``, searched breadth first), so that filling the hole gives the boundary back."""
    ring = list(zip(cycle, cycle[1:] + cycle[:1]))
    is_old = [(min(a, b), max(a, b)) in old for a, b in ring]
    if all(is_old):
        return []
    if not any(is_old):
        return [cycle]
    k = is_old.index(True)
    ring, is_old = ring[k:] + ring[:k], is_old[k:] + is_old[:k]  # start on an old edge
    holes, run = [], []
    for (a, b), o in zip(ring + ring[:1], is_old + is_old[:1]):
        if not o:
            run.append((a, b))
            continue
        if run:
            p, q = run[0][0], run[-1][1]
            back = _shortest_path(lost, q, p)
            if back is not None and len(run) + len(back) - 1 >= 3:
                holes.append([edge[0] for edge in run] + back[:-1])
            run = []
    return holes


def _shortest_path(graph: dict[int, set[int]], source: int, target: int, limit: int = 64) -> list[int] | None:
    """The vertices from ``source`` to ``target`` (both included) along ``graph``'s edges, fewest edges first."""
    if source == target:
        return None
    parent, frontier = {source: None}, [source]
    for _ in range(limit):
        nxt = []
        for u in frontier:
            for w in graph.get(u, ()):
                if w not in parent:
                    parent[w] = u
                    if w == target:
                        path = [w]
                        while parent[path[-1]] is not None:
                            path.append(parent[path[-1]])
                        return path[::-1]
                    nxt.append(w)
        if not nxt:
            return None
        frontier = nxt
    return None


def _close_opened_holes(v: np.ndarray, f: np.ndarray, before: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Close the holes of (v, f) that no boundary of ``before`` runs along (those that removing faces opened).

    Faces left with no neighbour are dropped first. The free edges then form closed walks (every
    vertex has an even number of them), which may pass a vertex more than once where the removal
    pinched the surface; each walk is cut into simple cycles at its repeated vertices, and each cycle
    is filled: a triangle for three edges, else a fan around a new vertex at its centroid. Each new
    face runs against its neighbour across the rim, as the surface's orientation goes.
    """
    free = {tuple(e) for e in _free_edges(f).tolist()}
    alone = np.array([all((min(a, b), max(a, b)) in free for a, b in ((x, y), (y, z), (z, x))) for x, y, z in f.tolist()], dtype=bool)
    f = f[~alone]
    old = {tuple(e) for e in _free_edges(before.faces).tolist()}
    direction = {(min(a, b), max(a, b)): (a, b) for a, b in np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]).tolist()}
    adjacent: dict[int, set[int]] = {}
    for a, b in _free_edges(f).tolist():
        adjacent.setdefault(a, set()).add(b)
        adjacent.setdefault(b, set()).add(a)

    # the surface's own boundary edges that the removals took away, to give them back
    lost: dict[int, set[int]] = {}
    for a, b in old - set(direction):
        lost.setdefault(a, set()).add(b)
        lost.setdefault(b, set()).add(a)

    def against(a: int, b: int, c: int) -> list[int]:
        if (min(a, b), max(a, b)) not in direction:  # a given-back boundary edge: follow the fan's order
            return [a, b, c]
        x, y = direction[(min(a, b), max(a, b))]
        return [y, x, c]

    verts, new_faces, n = [v], [], len(v)
    for start in sorted(adjacent):
        path, at = [start], {start: 0}
        while path:
            u = path[-1]
            if not adjacent[u]:  # this walk is done (or, with an odd count, ends here unfilled)
                at.pop(path.pop(), None)
                continue
            w = min(adjacent[u])
            adjacent[u].discard(w)
            adjacent[w].discard(u)
            if w not in at:
                at[w] = len(path)
                path.append(w)
                continue
            cycle = path[at[w]:]  # back at a vertex of the walk: a simple cycle
            for x in cycle[1:]:
                del at[x]
            del path[at[w] + 1:]
            for hole in _holes(cycle, old, lost):
                ring = list(zip(hole, hole[1:] + hole[:1]))
                if len(hole) == 3:
                    new_faces.append(against(*hole))
                else:
                    verts.append(v[hole].mean(axis=0, keepdims=True))
                    new_faces.extend(against(a, b, n) for a, b in ring)
                    n += 1
    if new_faces:
        f = np.concatenate([f, np.asarray(new_faces, dtype=np.int64)])
    return np.concatenate(verts), f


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


def hearshape_isotropic(mesh: Mesh, n_vertices: int) -> Mesh:
    """:func:`isotropic` applied to ``mesh`` itself."""
    return isotropic(mesh, n_vertices).apply(mesh.verts)


#: hearshape's own remeshers, which training copies may come from: each gives a :class:`Remeshing`
#: of a template, carried to every shape of a collection
IN_HOUSE = {"hearshape": decimate, "hearshape-isotropic": isotropic}

#: hearshape's own remeshers that training copies may also come from, each shape remeshed on its own
#: (a :class:`Mesh` per shape, its own connectivity)
PER_SHAPE = {"hearshape-quadric": quadric}


def remesh_family(meshes: list[Mesh], n_vertices: int, method: str, template: Mesh | None = None) -> list[Mesh]:
    """Every mesh of a family remeshed to about ``n_vertices`` by ``method``.

    The size parameter is searched once, on ``template`` (default: the first mesh), and applied to
    every mesh; a mesh whose output misses the target by more than 10% is searched on its own.
    hearshape's own remeshers (:data:`IN_HOUSE`) give every mesh the template's coarse connectivity,
    which needs the meshes in one connectivity; those of :data:`PER_SHAPE` remesh each mesh on its own.
    """
    _check_method(method)
    template = meshes[0] if template is None else template
    if method in IN_HOUSE:
        r = IN_HOUSE[method](template, n_vertices)
        return [r.apply(m.verts) for m in meshes]
    remesher, param = REMESHERS[method], None
    if method not in PER_SHAPE:  # a size parameter, searched once on the template
        try:
            _, param = remesher.fit(template, n_vertices)
        except InvalidShapeError:  # the template's own search failed: every mesh searches its own
            pass
    out = []
    for i, m in enumerate(meshes):
        try:
            mesh = remesher.make(m, param) if param is not None else None
        except InvalidShapeError:
            mesh = None
        if mesh is None or abs(len(mesh.verts) - n_vertices) > 0.1 * n_vertices:
            try:
                mesh = remesher(m, n_vertices)
            except InvalidShapeError as exc:
                raise RemeshError(i, str(exc)) from None
        out.append(mesh)
    return out


class RemeshError(InvalidShapeError):
    """A mesh of a family that a remesher could not bring to the vertex count asked: ``index`` says which."""

    def __init__(self, index: int, message: str):
        super().__init__(f"mesh {index} of the family: {message}")
        self.index, self.reason = index, message


def surface_gap(coarse: Mesh, full: Mesh, n_samples: int = 4000, seed: int = 0) -> dict[str, float]:
    """How far a remesh lies from the surface it remeshes: its area and boundary length over the full
    mesh's, and the mean distance between surface samples of the two (both ways) over sqrt(area).

    A remesher that converges to the surface brings all three to 1, 1 and 0 as its vertex count grows.
    """
    from scipy.spatial import cKDTree

    from hearshape.pointclouds import sample

    coarse, full = _a_mesh(coarse, "surface_gap"), _a_mesh(full, "surface_gap")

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


def mean_surface_gap(copies: list[Mesh], meshes: list[Mesh], n_samples: int = 1000) -> dict[str, float]:
    """:func:`surface_gap` of each copy against its mesh, averaged: how far a remesher's copies lie from the surface."""
    gaps = [surface_gap(m, f, n_samples=n_samples) for m, f in zip(copies, meshes)]
    return {k: float(np.mean([g[k] for g in gaps])) for k in gaps[0]}


REMESHERS = {
    "hearshape": hearshape_decimate,
    "hearshape-isotropic": hearshape_isotropic,
    "hearshape-quadric": quadric,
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

    ``"hearshape"`` is :func:`decimate` (quadric edge collapse, new vertices put back on the surface)
    and ``"hearshape-isotropic"`` is :func:`isotropic` (even edges), the two remeshers that datasets
    make their training copies with by default; ``"hearshape-quadric"`` is :func:`quadric` (each mesh
    by its own quadrics, new vertices off the surface), which they may also use; ``"open3d-quadric"`` and
    ``"open3d-clustering"`` are open3d's two simplifiers, which no part of training uses (the unseen
    remeshers of :func:`hearshape.evaluate.evaluate`). The output is cleaned into a FEM domain
    (manifold, no degenerate faces, one connected piece when the input has one).
    """
    _check_method(method)
    mesh = _a_mesh(mesh, "remesh")
    if isinstance(n_vertices, bool) or not isinstance(n_vertices, (int, np.integer)) or not 4 <= n_vertices < len(mesh.verts):
        raise InvalidOptionError(f"remesh: the target should be a whole number of vertices between 4 and {len(mesh.verts) - 1} "
                                 f"(the mesh has {len(mesh.verts)}), got {n_vertices!r}")
    return REMESHERS[method](mesh, int(n_vertices))


def _a_mesh(mesh, what: str) -> Mesh:
    """A Mesh, or a path :func:`hearshape.load` reads as one; anything else refused, naming what came."""
    if isinstance(mesh, (str, os.PathLike)):
        from hearshape.io import load

        mesh = load(mesh)
    if not isinstance(mesh, Mesh):
        noun = getattr(mesh, "noun", None) or type(mesh).__name__
        raise InvalidShapeError(f"{what} takes a mesh, got a {noun}" + (" (hearshape.reconstruct makes a mesh of points)"
                                                                        if noun == "point cloud" else ""))
    return mesh
