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

__all__ = ["Remeshing", "decimate"]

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
