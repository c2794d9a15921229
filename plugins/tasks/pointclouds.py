"""Point clouds from meshes and meshes from point clouds, without a model: sampling, depth scans, reconstruction."""

from __future__ import annotations

from typing import Literal

import numpy as np

from hearshape.errors import InvalidShapeError
from hearshape.task import Result, Task, as_shape


def _draw(before, after, titles):
    def draw(path):
        from hearshape.figures import shape_grid

        shape_grid([before, after], path, titles=titles, centre="shared")  # one frame: where the points lie on the mesh

    return draw


class _FromMesh(Task):
    """A task that takes one mesh file and no model."""

    needs_model = "none"
    out_kind = "shape"

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("mesh", help="the mesh")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        return (as_shape(cfg.mesh),)

    @classmethod
    def input_files(cls, cfg) -> list:
        return [cfg.mesh]


class Sample(_FromMesh):
    """Points on a mesh's surface (open3d): Poisson-disk or uniform by area, seeded.

    Parameters
    ----------
    n : the number of points
    method : even spacing (poisson_disk) or random by area (uniform)
    seed : the random seed
    """

    command = "sample"
    sidecar = None  # a shape alone: nothing beside it
    pieces = "whole"  # every piece of the surface is sampled
    out_help = "the points ({points})"
    out_shape = "points"

    def __init__(self, n: int = 2048, method: Literal["poisson_disk", "uniform"] = "poisson_disk", seed: int = 0):
        self.n, self.method, self.seed = n, method, seed

    def __call__(self, model, mesh) -> Result:
        from hearshape.pointclouds import sample

        mesh = as_shape(mesh)
        points = sample(mesh, self.n, self.method, seed=self.seed)
        return Result("Sample", shapes={"points": points}, draw=_draw(mesh, points, ["mesh", f"{points.n_points} points"]),
                      message=f"{points.n_points} points ({self.method}) on a mesh of {mesh.n_points} vertices")


class Scan(_FromMesh):
    """What virtual depth cameras around a mesh see (open3d's RaycastingScene): a partial, noisy point cloud.

    One view sees the near side of a closed surface; ``views`` cameras spread evenly around it see
    more. ``noise`` moves each point along its ray (a fraction of the shape's size).

    Parameters
    ----------
    views : how many cameras (1 looks down from +z)
    resolution : rays per side of each camera's image
    noise : depth noise, a fraction of the shape's size
    distance : the cameras' distance from the centre, in bounding radii
    seed : the noise's random seed
    """

    command = "scan"
    sidecar = None  # a shape alone: nothing beside it
    pieces = "whole"  # the cameras see every piece
    out_help = "the scan ({points})"
    out_shape = "points"

    def __init__(self, views: int = 1, resolution: int = 64, noise: float = 0.0, distance: float = 6.0, seed: int = 0):
        self.views, self.resolution, self.noise, self.distance, self.seed = views, resolution, noise, distance, seed

    def __call__(self, model, mesh) -> Result:
        from hearshape.pointclouds import scan

        mesh = as_shape(mesh)
        points = scan(mesh, self.views, self.resolution, self.noise, distance=self.distance, seed=self.seed)
        plural = "s" if self.views != 1 else ""
        return Result("Scan", shapes={"scan": points},
                      draw=_draw(mesh, points, ["mesh", f"{self.views} view{plural}, {points.n_points} points"]),
                      message=f"{points.n_points} points seen by {self.views} view{plural} (noise {self.noise:g})")


class Remesh(_FromMesh):
    """A mesh remeshed to fewer vertices: hearshape's decimation or another library's (open3d).

    Test what a model does with meshes from remeshers it never saw: ``open3d-quadric`` (quadric
    error decimation) and ``open3d-clustering`` (vertex clustering, repaired to a manifold) are
    the remeshers no part of training uses; ``hearshape`` (quadric collapse onto the surface) and
    ``hearshape-isotropic`` (even edges) are the ones training copies come from by default, and
    ``hearshape-quadric`` (the mesh decimated by its own quadrics, vertices off the surface) one they
    may come from.

    Parameters
    ----------
    vertices : the target vertex count (reached within 3%, or the closest the remesher gets)
    method : the remesher (:data:`hearshape.remesh.REMESHERS`); open3d's quadric decimation by default, an
        unseen remesher, where :func:`hearshape.remesh.remesh` defaults to hearshape's own
    """

    command = "remesh"
    pieces = "first"  # what it makes is for spectra, which refuse pieces: refused before the work
    out_help = "the remeshed mesh ({mesh})"
    out_shape = "mesh"

    def __init__(self, vertices: int = 500,
                 method: Literal["hearshape", "hearshape-isotropic", "hearshape-quadric", "open3d-quadric", "open3d-clustering"] = "open3d-quadric"):
        self.vertices, self.method = vertices, method

    def __call__(self, model, mesh) -> Result:
        from hearshape.remesh import remesh, surface_gap

        from hearshape.shapes import Mesh

        mesh = as_shape(mesh)
        if not isinstance(mesh, Mesh):
            raise InvalidShapeError(f"remesh takes a mesh, got a {mesh.noun} (hearshape reconstruct makes a mesh of points)")
        out = remesh(mesh, self.vertices, self.method)
        gap = surface_gap(out, mesh)
        if len(mesh.boundary_edges()):
            boundary = f"boundary {gap['boundary_ratio']:.2f}x the input's"
        else:  # a closed input has no boundary length to compare with
            boundary = "closed, as the input" if not len(out.boundary_edges()) else "open, where the input is closed"
        return Result("Remesh", shapes={"mesh": out}, info={"method": self.method, **gap},
                      draw=_draw(mesh, out, [f"{mesh.n_points} vertices", f"{self.method}, {out.n_points} vertices"]),
                      message=f"{self.method}: {out.n_points} vertices from {mesh.n_points}; area {gap['area_ratio']:.3f}x the "
                              f"input's, {boundary}")


class Reconstruct(Task):
    """A mesh from a point cloud (open3d): normals estimated and oriented, then screened Poisson reconstruction.

    So a scan can take the mesh route too: its FEM spectrum, then pi (``hearshape recover --mesh``).

    Parameters
    ----------
    depth : octree depth of the reconstruction
    n_neighbors : neighbours for the normals
    trim : fraction of the lowest-density vertices cut away
    """

    command = "reconstruct"
    sidecar = None  # a shape alone: nothing beside it
    needs_model = "none"
    out_kind = "shape"
    out_help = "the mesh ({mesh})"
    out_shape = "mesh"

    def __init__(self, depth: int = 8, n_neighbors: int = 30, trim: float = 0.02):
        from hearshape.pointclouds import check_depth

        self.depth, self.n_neighbors, self.trim = check_depth(depth), n_neighbors, trim

    def __call__(self, model, points) -> Result:
        from hearshape.pointclouds import reconstruct
        from hearshape.shapes import PointCloud

        points = as_shape(points)
        if not isinstance(points, PointCloud):
            points = PointCloud(np.asarray(points.points))
        mesh = reconstruct(points, self.depth, n_neighbors=self.n_neighbors, trim=self.trim)
        return Result("Reconstruct", shapes={"mesh": mesh},
                      draw=_draw(points, mesh, [f"{points.n_points} points", f"reconstruction, {mesh.n_points} vertices"]),
                      message=f"a mesh of {mesh.n_points} vertices and {len(mesh.faces)} triangles from {points.n_points} points")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("points", help="the point cloud (.pcd, .ply, .xyz, ...; a mesh gives its vertices)")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        from hearshape.io import load

        return (load(cfg.points, force="points"),)

    @classmethod
    def input_files(cls, cfg) -> list:
        return [cfg.points]
