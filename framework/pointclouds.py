"""Point clouds the way users get them, through open3d: surface samples, depth scans, and meshes rebuilt from points.

- :func:`sample`: ``n`` points on a mesh's surface, Poisson-disk (even spacing) or uniform by area;
- :func:`scan`: what virtual depth cameras around a shape see (open3d's ``RaycastingScene``): one
  view sees about half of a closed surface, with optional depth noise;
- :func:`reconstruct`: normals estimated and oriented, then screened Poisson reconstruction, so a
  scan can also take the mesh route (its FEM spectrum, then pi).

open3d is imported on first use (:func:`open3d`), so ``import hearshape`` and ``hearshape spectrum``
stay as fast as without it. Randomness is seeded: the same call gives the same points.
"""

from __future__ import annotations

import numpy as np

from hearshape.errors import HearshapeError, InvalidOptionError, InvalidShapeError

__all__ = ["open3d", "sample", "scan", "reconstruct", "SAMPLING"]

SAMPLING = ("poisson_disk", "uniform")


def open3d():
    """The open3d module, or one line that says what is missing and how to install it."""
    try:
        import open3d as o3d
    except ImportError as exc:
        if "libusb" in str(exc):
            raise HearshapeError(
                "open3d needs Debian's libusb-1.0-0 (libusb-1.0.so.0 is missing): run 'apt-get install -y libusb-1.0-0'"
            ) from None
        raise HearshapeError(f"open3d is not installed ({exc}); install hearshape's dependencies: make install") from None
    return o3d


def _legacy_mesh(mesh):
    o3d = open3d()
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(mesh.verts, dtype=np.float64)),
                                  o3d.utility.Vector3iVector(np.array(mesh.faces, dtype=np.int32)))
    return m


def _check_mesh(mesh, what: str):
    from hearshape.shapes import Mesh

    if not isinstance(mesh, Mesh):
        raise InvalidShapeError(f"{what} takes a mesh, got a {getattr(mesh, 'noun', type(mesh).__name__)}")
    if np.asarray(mesh.verts).shape[1] != 3:
        raise InvalidShapeError(f"{what} needs a 3D mesh, got vertices of shape {np.asarray(mesh.verts).shape}")


def sample(mesh, n: int, method: str = "poisson_disk", *, seed: int = 0):
    """``n`` points on the surface of ``mesh`` as a PointCloud (N = n, 3).

    Parameters
    ----------
    mesh : a Mesh
    n : the number of points
    method : ``"poisson_disk"`` (even spacing, open3d's sample elimination) or ``"uniform"`` (random by area)
    seed : open3d's random seed, so the same call gives the same points
    """
    from hearshape.shapes import PointCloud

    _check_mesh(mesh, "sample")
    if method not in SAMPLING:
        raise InvalidOptionError(f"method should be one of {SAMPLING}, got {method!r}")
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise InvalidOptionError(f"n should be a positive integer, got {n!r}")
    need, free = int(n) * SAMPLE_BYTES[method], _free_memory()
    if free is not None and need > free:  # refused in words, not killed by the system half-way
        raise InvalidOptionError(f"n={int(n)} points by {method} need about {need / 2**30:.1f} GiB, more than the "
                                 f"{free / 2**30:.1f} GiB free here; ask fewer points"
                                 + (" or method='uniform' (CLI: --method uniform)" if method != "uniform" else ""))
    from hearshape.task import check_positive

    check_positive("seed", seed, 0)
    o3d = open3d()
    o3d.utility.random.seed(int(seed))
    m = _legacy_mesh(mesh)
    pcd = m.sample_points_poisson_disk(int(n)) if method == "poisson_disk" else m.sample_points_uniformly(int(n))
    return PointCloud(np.asarray(pcd.points, dtype=np.float64))


#: about what open3d's sampling holds a point (measured: peak resident memory over a million points,
#: 2026-12-24; sample elimination keeps five candidates a point and their k-d tree)
SAMPLE_BYTES = {"poisson_disk": 700, "uniform": 64}


def _free_memory() -> int | None:
    """The bytes this machine can still give (Linux's MemAvailable), or None where it does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _view_directions(views) -> np.ndarray:
    """(n, 3) unit vectors from the shape's centre to each camera."""
    if isinstance(views, (int, np.integer)) and not isinstance(views, bool):
        if views < 1:
            raise InvalidOptionError(f"views should be at least 1, got {views}")
        if views == 1:
            return np.array([[0.0, 0.0, 1.0]])
        i = np.arange(views) + 0.5  # a Fibonacci sphere: evenly spread, deterministic
        z = 1 - 2 * i / views
        phi = np.pi * (1 + 5**0.5) * i
        r = np.sqrt(1 - z**2)
        return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    d = np.asarray(views, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3 or len(d) == 0 or not np.all(np.isfinite(d)):
        raise InvalidOptionError(f"views should be a count or (n, 3) camera directions, got shape {d.shape}")
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if np.any(norm == 0):
        raise InvalidOptionError("a camera direction is zero")
    return d / norm


def scan(mesh, views=1, resolution: int = 64, noise: float = 0.0, *, distance: float = 6.0, seed: int = 0):
    """The points that depth cameras around ``mesh`` see, as one PointCloud.

    Each camera looks at the shape's centre from ``distance`` bounding radii away along its direction,
    with a field of view that just holds the shape (from d of a sphere's own radii a camera sees
    ``(1 - 1/d) / 2`` of it; the bounding radius, half the box's diagonal, is sqrt(3) of a sphere's, so
    one view at the default 6 sees 45% of a sphere), and casts ``resolution x resolution`` rays (open3d's
    ``RaycastingScene``); every ray that hits gives a point. ``noise`` moves each point along its ray
    by a Gaussian of that standard deviation, as a fraction of the shape's size (its bounding-box
    diagonal), as depth sensors err.

    Parameters
    ----------
    mesh : a Mesh
    views : how many cameras (spread evenly on a sphere; 1 looks down from +z), or (n, 3) directions
    resolution : rays per side of each camera's image
    noise : depth noise, a fraction of the shape's size
    distance : the cameras' distance from the centre, in bounding radii (more than 1)
    seed : the noise's random seed

    Raises
    ------
    InvalidShapeError : no ray hit the shape (an empty scan)
    """
    from hearshape.shapes import PointCloud

    _check_mesh(mesh, "scan")
    if isinstance(resolution, bool) or int(resolution) != resolution or resolution < 2:
        raise InvalidOptionError(f"resolution should be an integer of at least 2, got {resolution!r}")
    if isinstance(noise, bool) or not isinstance(noise, (int, float, np.number)) or not (noise >= 0 and np.isfinite(noise)):
        raise InvalidOptionError(f"noise should be a finite, non-negative fraction of the shape's size, got {noise!r}")
    from hearshape.task import check_positive

    check_positive("seed", seed, 0)
    o3d = open3d()
    verts = np.asarray(mesh.verts, dtype=np.float64)
    lo, hi = verts.min(0), verts.max(0)
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(np.array(mesh.faces, dtype=np.uint32)))
    rng = np.random.default_rng(seed)
    if not (distance > 1 and np.isfinite(distance)):
        raise InvalidOptionError(f"distance should be a finite number of bounding radii above 1 (outside the shape), got {distance!r}")
    distance = float(distance) * radius
    fov = float(np.degrees(2 * np.arcsin(min(1.0, 1.05 * radius / distance))))
    out = []
    for d in _view_directions(views):
        eye = centre + distance * d
        up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            fov_deg=fov, center=centre.tolist(), eye=eye.tolist(), up=up.tolist(),
            width_px=int(resolution), height_px=int(resolution))
        hit = scene.cast_rays(rays)["t_hit"].numpy().reshape(-1)
        r = rays.numpy().reshape(-1, 6).astype(np.float64)
        ok = np.isfinite(hit)
        direction = r[ok, 3:] / np.linalg.norm(r[ok, 3:], axis=1, keepdims=True)
        depth = hit[ok] * np.linalg.norm(r[ok, 3:], axis=1)
        if noise:
            depth = depth + noise * 2 * radius * rng.standard_normal(len(depth))
        out.append(r[ok, :3] + depth[:, None] * direction)
    points = np.concatenate(out) if out else np.zeros((0, 3))
    if len(points) == 0:
        raise InvalidShapeError("the scan is empty: no ray hit the shape (is it degenerate, or are the views inside it?)")
    return PointCloud(np.unique(points, axis=0))


#: the octree depths open3d's Poisson reconstruction runs at: depth 1 aborts the process, depths past
#: 16 (65536 cells across) exhaust memory or crash it
DEPTHS = (2, 16)


def check_depth(depth) -> int:
    """A Poisson octree depth, checked before open3d sees it (a bad one aborts the process)."""
    lo, hi = DEPTHS
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or not lo <= depth <= hi:
        raise InvalidOptionError(f"depth should be an integer from {lo} to {hi} (8: about 256 cells across), got {depth!r}")
    return int(depth)


def reconstruct(points, depth: int = 8, *, n_neighbors: int = 30, trim: float = 0.02):
    """A mesh from a point cloud: normals estimated from ``n_neighbors`` neighbours and oriented
    consistently, then screened Poisson reconstruction (open3d) at octree ``depth``; the vertices of
    lowest sample density (the ``trim`` fraction, where Poisson extrapolates) are cut and the largest
    component kept.

    Parameters
    ----------
    points : a PointCloud (or a Mesh, whose vertices are used)
    depth : the octree depth of the reconstruction (8: about 256 cells across)
    n_neighbors : neighbours for the normals
    trim : fraction of the lowest-density vertices removed, in [0, 0.5)
    """
    from hearshape.shapes import Mesh, PointCloud, largest_component

    if isinstance(points, Mesh):
        points = PointCloud(points.verts)
    if not isinstance(points, PointCloud):
        raise InvalidShapeError(f"reconstruct takes a point cloud, got a {getattr(points, 'noun', type(points).__name__)}")
    if isinstance(n_neighbors, bool) or int(n_neighbors) != n_neighbors or n_neighbors < 3:
        raise InvalidOptionError(f"n_neighbors should be an integer of at least 3 (the points that give a normal), got {n_neighbors!r}")
    if points.n_points <= n_neighbors:
        raise InvalidShapeError(f"reconstruct needs more than n_neighbors={n_neighbors} points, got {points.n_points}")
    spread = np.linalg.svd(points.points - points.points.mean(0), compute_uv=False)
    if spread[2] <= 1e-9 * spread[0]:
        kind = "one point" if spread[0] == 0 else "a line" if spread[1] <= 1e-9 * spread[0] else "a plane"
        raise InvalidShapeError(f"the points lie on {kind}; reconstruct needs points that span three dimensions (a surface's samples)")
    if not 0 <= trim < 0.5:
        raise InvalidOptionError(f"trim should lie in [0, 0.5), got {trim!r}")
    depth = check_depth(depth)
    o3d = open3d()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(points.points, dtype=np.float64)))
    try:
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(int(n_neighbors)))
        pcd.orient_normals_consistent_tangent_plane(int(n_neighbors))
    except RuntimeError as exc:  # open3d's qhull, on points too nearly flat or repeated for its triangulation
        raise InvalidShapeError(f"open3d could not orient normals on these points ({str(exc).splitlines()[0][:120]}); "
                                "give points that sample a surface, without repeats") from None
    xyz, normals = np.asarray(pcd.points), np.asarray(pcd.normals)
    if np.mean(np.sum(normals * (xyz - xyz.mean(0)), axis=1)) < 0:  # consistent, but inward: Poisson wants outward
        pcd.normals = o3d.utility.Vector3dVector(-normals)
    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=int(depth))
    density = np.asarray(density)
    if trim:
        mesh.remove_vertices_by_mask(density < np.quantile(density, trim))
    mesh.remove_degenerate_triangles()
    mesh.remove_unreferenced_vertices()
    faces = np.asarray(mesh.triangles)
    if len(faces) == 0:
        raise InvalidShapeError("the reconstruction is empty; give more points or a lower depth")
    out = Mesh(np.asarray(mesh.vertices, dtype=np.float64), faces.astype(np.int64))
    return largest_component(out)[0]  # a trim can leave pieces, or parts joined at a vertex
