"""Reading and writing shapes.

| extension | gives |
|---|---|
| .ply | Mesh, or PointCloud when the file has no faces |
| .obj .off | Mesh (trimesh, with ``process=False``: vertices kept as they are, in order) |
| .stl | Mesh; STL stores each triangle's corners apart, so corners at the same position are merged (in the order they first come) |
| .glb .gltf | Mesh (trimesh; a scene's meshes in their placed frames, as one); glTF splits a vertex wherever its normals or texture coordinates differ, so corners at the same position are merged as for STL; a scene of points only gives a PointCloud |
| .xyz .txt | PointCloud from the first three columns, or Contour from two columns |
| .xyzn .xyzrgb .pts | PointCloud from the first three columns (normals, colours, intensities dropped); a .pts count line is skipped |
| .pcd | PointCloud (open3d: ASCII, binary or compressed); written as binary PCD; an ASCII file's rows are checked (a row cut short or of words is refused with its line, where open3d read it as the point 0, 0, 0) |
| .npy | PointCloud from (N, 3), Contour from (N, 2) |
| .npz | Mesh from ``verts`` and ``faces``; PointCloud from ``points``; Contour from ``contour`` |
| .mat | Mesh from a MATLAB struct (or top-level variables) with ``VERT`` and 1-based ``TRIV`` |

In a file of points (any format), the points with a NaN or infinite coordinate (a depth sensor's
pixels without a return) are left out with a warning; a mesh's or a contour's are refused.

``force`` turns what a file holds into another shape type where that is well defined: ``"points"``
keeps a mesh's vertices, ``"contour"`` takes the boundary loop of a flat mesh.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hearshape.errors import InvalidShapeError, ShapeIOError
from hearshape.shapes import Contour, Mesh, PointCloud, Shape, boundary_contour

log = logging.getLogger(__name__)

__all__ = ["load", "save", "atomic_path", "READERS"]

FORCE = ("mesh", "points", "contour")


def load(path: str | os.PathLike, *, force: str | None = None) -> Shape:
    """Read a mesh, point cloud or contour from a file (see the module docstring for formats).

    Parameters
    ----------
    path : the file
    force : ``None`` (what the file holds), ``"mesh"``, ``"points"`` or ``"contour"``

    Raises
    ------
    ShapeIOError : missing, empty or unreadable file, unknown extension
    InvalidShapeError : a file whose arrays break the shape contracts (NaN, bad indices, ...)
    """
    if force is not None and force not in FORCE:
        raise InvalidShapeError(f"force should be one of {FORCE} or None, got {force!r}")
    if not isinstance(path, (str, os.PathLike)):
        raise ShapeIOError(f"load reads a file: expected a path (str or os.PathLike), got a {type(path).__name__}")
    p = Path(path)
    if not p.exists():
        raise ShapeIOError(f"{p}: no such file")
    if p.is_dir():
        raise ShapeIOError(f"{p}: is a folder, expected a shape file")
    if p.stat().st_size == 0:
        raise ShapeIOError(f"{p}: file is empty")
    ext = p.suffix.lower()
    if ext not in READERS:
        raise ShapeIOError(f"{p}: unknown format {ext or '(no extension)'}; expected one of {sorted(READERS)}")
    try:
        shape = READERS[ext](p)
    except (InvalidShapeError, ShapeIOError) as exc:
        raise type(exc)(f"{p}: {exc}") from None
    except Exception as exc:  # a reader's own error: the file is not what its extension says
        import re

        past = re.fullmatch(r"index (-?\d+) is out of bounds for axis 0 with size (\d+)", str(exc)) if isinstance(exc, IndexError) else None
        if past:  # a face that names a vertex the file does not hold (trimesh's IndexError, in words)
            raise ShapeIOError(f"{p}: cannot read as {ext[1:].upper()}: a face refers to vertex {int(past.group(1)) + (ext == '.obj')}"
                               f"{' (counted from 1)' if ext == '.obj' else ' (counted from 0)'} and the file holds {past.group(2)} "
                               "vertices: cut short, or not one mesh") from None
        raise ShapeIOError(f"{p}: cannot read as {ext[1:].upper()}: {type(exc).__name__}: {exc}") from None
    return _convert(shape, force, p)


def _convert(shape: Shape, force: str | None, p: Path) -> Shape:
    if force is None or force == shape.kind:
        return shape
    if force == "points":
        if isinstance(shape, Contour):
            raise InvalidShapeError(f"{p}: holds 2 columns, a planar contour; expected points of 3 columns (x y z)")
        return PointCloud(shape.points)
    if force == "contour" and isinstance(shape, Mesh):
        try:
            return boundary_contour(shape)
        except InvalidShapeError as exc:
            raise InvalidShapeError(f"{p}: {exc}") from None
    raise InvalidShapeError(f"{p}: holds a {shape.noun}, which cannot be read as a {force}")


def _trimesh(p: Path) -> Shape:
    from hearshape.interrupts import import_held

    trimesh = import_held("trimesh")  # hearshape.interrupts: Ctrl-C during its import

    loaded = trimesh.load(str(p), process=False, maintain_order=True)
    if isinstance(loaded, trimesh.Scene):
        if not loaded.geometry:
            raise ShapeIOError("file holds no geometry")
        placed = loaded.dump()  # every geometry in the frame its node puts it in
        meshes = [g for g in placed if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not meshes:  # a scene of points only (a glTF of mode POINTS, say)
            points = [np.asarray(g.vertices) for g in placed if len(getattr(g, "vertices", ()))]
            if not points:
                raise ShapeIOError("file holds no vertices")
            return _cloud(np.concatenate(points), p)
        loaded = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    if isinstance(loaded, trimesh.PointCloud):
        return _cloud(np.asarray(loaded.vertices), p)
    if len(loaded.faces) == 0:
        if len(loaded.vertices) == 0:
            raise ShapeIOError("file holds no vertices")
        return _cloud(np.asarray(loaded.vertices), p)
    return Mesh(np.asarray(loaded.vertices), np.asarray(loaded.faces))


def _merged(p: Path) -> Shape:
    """STL and glTF through trimesh, with corners at exactly the same position made one vertex
    (numbered in the order they first come). STL has no shared vertices: each triangle lists its
    three corners, so read as it is no edge would be shared. A glTF vertex carries its normal and
    texture coordinates, so exporters split a surface's vertex wherever those differ (UV seams, hard
    edges), which would cut the mesh into pieces along them; a glTF scene's meshes are placed by their
    node transforms and joined (``_trimesh``)."""
    return _merge_corners(_trimesh(p))


def _merge_corners(shape: Shape) -> Shape:
    """A mesh whose corners at exactly the same position become one vertex, numbered in the order
    they first come (a point cloud is returned as it is)."""
    if not isinstance(shape, Mesh):
        return shape
    _, first, inverse = np.unique(shape.verts, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # unique positions, by where each first comes
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return Mesh(shape.verts[first[order]], rank[inverse.ravel()][shape.faces])


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _ply(p: Path) -> Shape:
    """Binary PLY of vertices and triangles read with NumPy alone (trimesh's import costs a CLI call
    about 0.4 s); any other PLY (ASCII, polygons, extra list properties) goes to trimesh."""
    with open(p, "rb") as f:
        if f.readline().strip() != b"ply":
            return _trimesh(p)
        fmt, elements = None, []
        for raw in iter(f.readline, b""):
            words = raw.decode("ascii", "replace").split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "end_header":
                break
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and elements:
                elements[-1][2].append(words[1:])
        else:
            return _trimesh(p)
        order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
        names = [e[0] for e in elements]
        if order is None or names[:1] != ["vertex"] or names[1:] not in ([], ["face"]):
            return _trimesh(p)
        _, n_verts, props = elements[0]
        if any(pr[0] == "list" or pr[0] not in _PLY_TYPES for pr in props):
            return _trimesh(p)
        vdt = np.dtype([(pr[1], order + _PLY_TYPES[pr[0]]) for pr in props])
        if not {"x", "y", "z"} <= set(vdt.names):
            return _trimesh(p)
        v = np.fromfile(f, dtype=vdt, count=n_verts)
        if len(v) != n_verts:
            raise ShapeIOError(f"file ends inside its vertices: {len(v)} of {n_verts}")
        verts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
        if len(elements) == 1 or elements[1][1] == 0:
            if n_verts == 0:
                raise ShapeIOError("file holds no vertices")
            return _cloud(verts, p)
        _, n_faces, fprops = elements[1]
        if len(fprops) != 1 or fprops[0][0] != "list" or fprops[0][1] not in _PLY_TYPES or fprops[0][2] not in _PLY_TYPES:
            return _trimesh(p)
        fdt = np.dtype([("n", order + _PLY_TYPES[fprops[0][1]]), ("v", order + _PLY_TYPES[fprops[0][2]], 3)])
        start = f.tell()
        faces = np.fromfile(f, dtype=fdt, count=n_faces)
        if len(faces) != n_faces or np.any(faces["n"] != 3):
            f.seek(start)
            return _trimesh(p)  # polygons other than triangles, or a short file: trimesh says what it makes of it
    return Mesh(verts, faces["v"].astype(np.int64))


def _write_ply(path: Path, verts: np.ndarray, faces: np.ndarray | None) -> None:
    """Binary little-endian PLY: double x, y, z and, for a mesh, triangles as ``list uchar int``."""
    verts = np.ascontiguousarray(verts, dtype="<f8")
    header = ["ply", "format binary_little_endian 1.0", "comment written by hearshape", f"element vertex {len(verts)}",
              "property double x", "property double y", "property double z"]
    if faces is not None:
        header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    with open(path, "wb") as f:
        f.write(("\n".join(header + ["end_header"]) + "\n").encode("ascii"))
        f.write(verts.tobytes())
        if faces is not None:
            rec = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", 3)])
            rec["n"], rec["v"] = 3, faces
            f.write(rec.tobytes())


def _open3d_points(p: Path) -> Shape:
    from hearshape.pointclouds import open3d

    o3d = open3d()
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):  # its own "Read PCD failed" line: ours says it
        pcd = o3d.io.read_point_cloud(str(p), format="auto", remove_nan_points=False, remove_infinite_points=False)
    points = np.asarray(pcd.points, dtype=np.float64)
    if len(points) == 0:
        raise ShapeIOError(f"open3d read no points from it (not a {p.suffix[1:].upper()} point cloud, or an empty one)")
    if p.suffix.lower() == ".pcd":
        _check_ascii_pcd(p)
    return _cloud(points, p)


def _cloud(points: np.ndarray, p: Path) -> PointCloud:
    """A point cloud file's points, those with a NaN or infinite coordinate left out with a warning.

    Depth sensors mark the pixels without a return as NaN (PCL's organized clouds, and their
    exports to every format), so a file of points may hold them whatever its format; a mesh's or a
    contour's NaN is refused (the shape's own check), since their vertices are joined.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.dtype.kind not in "fiu":
        return PointCloud(points)  # the shape's own check says what is wrong
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        if not finite.any():
            raise ShapeIOError(f"every one of its {len(points)} points has a NaN or infinite coordinate")
        log.warning("hearshape: warning: %s: left out %d of %d points with NaN or infinite coordinates "
                    "(a depth sensor's pixels without a return)", p, int((~finite).sum()), len(points))
        points = points[finite]
    return PointCloud(points)


def _check_ascii_pcd(p: Path) -> None:
    """An ASCII PCD must hold the rows its header counts: open3d fills the rows a truncated file
    lacks with whatever memory held (values like 1e77), and says nothing."""
    with open(p, "rb") as f:
        head = f.read(4096)
    if b"DATA ascii" not in head:
        return
    lines = p.read_bytes().splitlines()
    end = next((i for i, line in enumerate(lines) if line.strip().startswith(b"DATA")), None)
    header = {line.split()[0].upper(): line.split()[1:] for line in lines[:end or 0] if line.strip() and not line.startswith(b"#")}
    try:
        expected = int(header[b"POINTS"][0])
    except (KeyError, IndexError, ValueError):
        return
    rows = [(i, line) for i, line in enumerate(lines[end + 1:], start=end + 2) if line.strip()]
    held = len(rows)
    if held < expected:
        raise ShapeIOError(f"its header says {expected} points and the file holds {held} rows: truncated")
    # a row of words where numbers belong became the point (0, 0, 0), without a word from open3d
    fields = header.get(b"FIELDS") or [b"x", b"y", b"z"]
    try:  # a field may hold several numbers (COUNT 1 1 1 33: a descriptor's histogram)
        width = sum(int(c) for c in header[b"COUNT"]) if b"COUNT" in header else len(fields)
    except ValueError:
        return
    try:
        numbers = np.array(b" ".join(line for _, line in rows).split(), dtype=np.float64)
        whole = numbers.size == width * held
    except ValueError:
        whole = False
    if not whole:
        for i, line in rows:
            words = line.split()
            try:
                [float(w) for w in words]
            except ValueError:
                words = []
            if len(words) != width:
                shown = line.decode("utf-8", "replace").strip()
                raise ShapeIOError(f"line {i} should hold {width} numbers ({', '.join(w.decode() for w in fields)}), "
                                   f"got {shown[:60]!r}")


def _points_array(a: np.ndarray, p: Path) -> Shape:
    if a.ndim != 2 or a.shape[1] < 2:
        raise InvalidShapeError(f"expected an (N, 3) point array or an (N, 2) contour, got shape {a.shape}")
    if a.shape[1] == 2:
        return Contour(a)
    return _cloud(a[:, :3], p)


def _loadtxt(p: Path, **kw) -> np.ndarray:
    import warnings

    with warnings.catch_warnings():  # numpy's "input contained no data": ours below says it in one line
        warnings.simplefilter("ignore", UserWarning)
        return np.loadtxt(p, ndmin=2, comments=("#", "//"), **kw)


def _text(p: Path) -> Shape:
    a = _loadtxt(p)
    if a.size == 0:
        raise ShapeIOError("file holds no points")
    return _points_array(a, p)


def _pts(p: Path) -> Shape:
    """Columns x y z [...], after an optional first line that holds the number of points (open3d's PTS)."""
    with open(p) as f:
        first = f.readline().split()
    skip = 1 if len(first) == 1 and first[0].isdigit() else 0
    a = _loadtxt(p, skiprows=skip)
    if a.size == 0:
        raise ShapeIOError("file holds no points")
    return _points_array(a, p)


def _npy(p: Path) -> Shape:
    return _points_array(np.load(p, allow_pickle=False), p)


def _npz(p: Path) -> Shape:
    with np.load(p, allow_pickle=False) as z:
        keys = set(z.files)
        if {"verts", "faces"} <= keys:
            return Mesh(z["verts"], z["faces"])
        if "points" in keys:
            return _cloud(z["points"], p)
        if "contour" in keys:
            return Contour(z["contour"])
    raise InvalidShapeError(
        f"expected arrays 'verts' and 'faces' (a mesh), 'points' (a point cloud) or 'contour', "
        f"got {sorted(keys)}"
    )


def _mat(p: Path) -> Shape:
    import scipy.io

    try:
        data = scipy.io.loadmat(p, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:
        raise ShapeIOError("MATLAB v7.3 (HDF5) files are not read; save it with -v7 in MATLAB") from None
    candidates = [data] + [v for k, v in data.items() if not k.startswith("__")]
    for c in candidates:
        get = c.get if isinstance(c, dict) else lambda key, c=c: getattr(c, key, None)
        vert, triv = get("VERT"), get("TRIV")
        if vert is not None and triv is not None:
            triv = np.asarray(triv)
            if triv.size and np.asarray(triv).min() < 1:
                raise InvalidShapeError(
                    f"TRIV should hold 1-based MATLAB indices, got a minimum index of {int(triv.min())}"
                )
            return Mesh(np.asarray(vert, dtype=np.float64), triv.astype(np.int64) - 1)
    names = sorted(k for k in data if not k.startswith("__"))
    raise InvalidShapeError(f"expected a struct (or variables) with fields VERT and TRIV, got variables {names}")


READERS = {
    ".ply": _ply,
    ".obj": _trimesh,
    ".off": _trimesh,
    ".stl": _merged,
    ".glb": _merged,
    ".gltf": _merged,
    ".xyz": _text,
    ".txt": _text,
    ".pts": _pts,
    ".xyzn": _text,
    ".xyzrgb": _text,
    ".pcd": _open3d_points,
    ".npy": _npy,
    ".npz": _npz,
    ".mat": _mat,
}


def cannot_write(path: str | os.PathLike, exc: OSError) -> ShapeIOError:
    """The error for a file or folder that cannot be written where it was asked (no permission, a
    read-only or full disk), in one line."""
    return ShapeIOError(f"cannot write {path}: {exc.strerror or exc}")


def new_file_mode(replacing: Path | None = None, *, folder: bool = False) -> int:
    """The permission bits a file (or ``folder``) written now should get: those of the one it replaces,
    else what the umask leaves of 0666 (0777 for a folder; 0644 and 0755 under 022)."""
    if replacing is not None and replacing.exists():
        return replacing.stat().st_mode & 0o777
    return (0o777 if folder else 0o666) & ~_umask()


def _umask() -> int:
    """This process's umask (read by setting it, so set back at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | os.PathLike, *, overwrite: bool = False) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces it only when the block succeeds.

    Refuses to replace an existing file unless ``overwrite``; on an error nothing is left behind.
    """
    dest = Path(path)
    if dest.is_dir():
        raise ShapeIOError(f"{dest} is a folder; name a file to write (in it, or beside it)")
    if dest.exists() and not overwrite:
        raise ShapeIOError(f"{dest} exists; pass overwrite=True (CLI: --overwrite true) to replace it")
    if not dest.parent.exists():
        raise ShapeIOError(f"{dest.parent}: no such folder")
    try:
        fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=dest.suffix)
    except OSError as exc:
        raise cannot_write(dest, exc) from None
    try:
        # mkstemp makes the file private (0600); a written file gets the mode of the file it replaces, or
        # the mode any new file would (0644 under a umask of 022), so that outputs and a shared cache
        # are as readable as the user's umask says
        if hasattr(os, "fchmod"):  # POSIX
            os.fchmod(fd, new_file_mode(dest))
    finally:
        os.close(fd)
    try:
        yield Path(tmp)
        try:
            os.replace(tmp, dest)
        except OSError as exc:  # said of the file the user named, not of the temporary one
            raise cannot_write(dest, exc) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


#: what each kind of shape can be written as (a mesh's faces or a contour's order would be lost otherwise)
WRITES = {Mesh: (".ply", ".obj", ".off", ".stl", ".npz"), PointCloud: (".ply", ".pcd", ".xyz", ".txt", ".npz"),
          Contour: (".xyz", ".txt", ".npz")}


def save(path: str | os.PathLike, shape: Shape, *, overwrite: bool = False) -> Path:
    """Write a shape: meshes and point clouds as PLY (binary, NumPy), OBJ, OFF or STL (trimesh), point
    clouds as PCD (open3d), point clouds and contours as XYZ/TXT columns, any shape as NPZ."""
    if isinstance(path, Shape) and isinstance(shape, (str, os.PathLike)):
        raise InvalidShapeError(f"save(path, shape): the path comes first, got save({path.noun}, {str(shape)!r})")
    if not isinstance(shape, Shape):
        raise InvalidShapeError(f"save: expected a Mesh, PointCloud or Contour to write, got a {type(shape).__name__}"
                                + (" (wrap points in hearshape.PointCloud)" if isinstance(shape, np.ndarray) else ""))
    dest = Path(path)
    ext = dest.suffix.lower()
    formats = next(f for kind, f in WRITES.items() if isinstance(shape, kind))
    if ext not in formats:
        raise ShapeIOError(f"{dest}: a {shape.noun} is written as {', '.join(formats)}; got {ext or 'no extension'}")
    with atomic_path(dest, overwrite=overwrite) as tmp:
        if ext == ".npz":
            if isinstance(shape, Mesh):
                np.savez(tmp, verts=shape.verts, faces=shape.faces)
            elif isinstance(shape, Contour):
                np.savez(tmp, contour=shape.points)
            else:
                np.savez(tmp, points=shape.points)
        elif ext in (".xyz", ".txt") and isinstance(shape, (PointCloud, Contour)):
            np.savetxt(tmp, shape.points, fmt="%.17g")
        elif ext == ".pcd":  # a point cloud: WRITES refused the others
            from hearshape.pointclouds import open3d

            o3d = open3d()
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(shape.points, dtype=np.float64)))
            if not o3d.io.write_point_cloud(str(tmp), pcd, write_ascii=False):
                raise ShapeIOError(f"{dest}: open3d could not write it")
        elif ext == ".ply":  # a mesh or a point cloud
            _write_ply(tmp, shape.verts if isinstance(shape, Mesh) else shape.points,
                       shape.faces if isinstance(shape, Mesh) else None)
        else:  # .obj, .off, .stl: a mesh
            from hearshape.interrupts import import_held

            trimesh = import_held("trimesh")  # hearshape.interrupts: Ctrl-C during its import

            trimesh.Trimesh(shape.verts, shape.faces, process=False).export(str(tmp), file_type=ext[1:])
    return dest
