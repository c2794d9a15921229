"""A folder (or glob) of meshes in one connectivity, such as registered FAUST bodies."""

from __future__ import annotations

from typing import Literal

import fnmatch
import glob
import logging
from pathlib import Path

import numpy as np

from hearshape.data import Collection, ShapeDataModule
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.io import load
from hearshape.shapes import Mesh

log = logging.getLogger(__name__)

#: what a folder's meshes may be written as; other files beside them (notes, .xyz or .pcd point clouds,
#: .npz spectra) are skipped. A glob reads what it matches (hearshape's own .npz meshes, say)
MESH_SUFFIXES = (".ply", ".obj", ".off", ".stl", ".glb", ".gltf", ".mat")


class MeshFolder(ShapeDataModule):
    """Meshes that share one connectivity, from a folder or a glob, split by a file-name pattern.

    Parameters
    ----------
    path
        a folder (every mesh file in it) or a glob such as ``"scans/*.off"``
    test_pattern
        files whose name matches this ``fnmatch`` pattern form the test split
    n_points
        points per point-cloud sample (random vertices of each shape)
    align
        Procrustes of the collection to its mean before anything else (default rigid); every shape,
        and so every recovery, comes in that aligned frame, centroid at the origin
    """

    def __init__(self, path: str, test_pattern: str = "*test*", n_points: int = 500,
                 align: Literal["none", "translation", "rigid", "similarity"] = "rigid", **kwargs):
        super().__init__(align=align, **kwargs)
        self.path = str(path)
        self.test_pattern = test_pattern
        self.n_points = int(n_points)

    def files(self) -> list[Path]:
        p = Path(self.path)
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in MESH_SUFFIXES)
            others = sorted(f.name for f in p.iterdir() if f.is_file() and f.suffix.lower() not in MESH_SUFFIXES)
            if others and found:  # notes, point clouds, spectra beside the meshes: not part of the collection
                log.warning("hearshape: warning: MeshFolder: skipped %d file%s of %s that %s not in a mesh format (%s): %s",
                            len(others), "s" * (len(others) > 1), self.path, "are" if len(others) > 1 else "is",
                            ", ".join(MESH_SUFFIXES), ", ".join(others[:5]) + (", ..." if len(others) > 5 else ""))
        elif p.is_file():
            found = [p]
        elif not glob.has_magic(self.path):
            raise InvalidOptionError(f"MeshFolder: {self.path!r} does not exist: give a folder of meshes or a glob such as 'scans/*.off'")
        else:
            found = sorted(Path(f) for f in glob.glob(self.path) if Path(f).is_file())
        if not found:
            raise InvalidOptionError(f"MeshFolder: no mesh files ({', '.join(MESH_SUFFIXES)}) at {self.path!r}")
        return found

    @property
    def n_vertices(self) -> int:
        return len(self._load(self.files()[0]).verts)

    @staticmethod
    def _load(f: Path) -> Mesh:
        mesh = load(f)
        if not isinstance(mesh, Mesh):
            raise InvalidShapeError(f"{f}: expected a mesh, got a {mesh.noun}")
        return mesh

    def build(self) -> Collection:
        files = self.files()
        first = self._load(files[0])
        verts = []
        for f in files:
            m = self._load(f)
            if len(m.verts) != len(first.verts):
                raise InvalidShapeError(f"{f}: has {len(m.verts)} vertices, expected {len(first.verts)} like {files[0].name}")
            if not np.array_equal(m.faces, first.faces):
                raise InvalidShapeError(f"{f}: its faces differ from {files[0].name}'s; every mesh needs one connectivity")
            verts.append(m.verts)
        verts = np.stack(verts)
        test = np.array([fnmatch.fnmatch(f.name, self.test_pattern) for f in files])
        if test.all() or not test.any():
            raise InvalidOptionError(
                f"MeshFolder: test_pattern {self.test_pattern!r} matches {int(test.sum())} of {len(files)} files; "
                "both splits need at least one"
            )
        rng = np.random.default_rng(self.seed)
        n = min(self.n_points, verts.shape[1])
        points = np.stack([v[rng.choice(len(v), n, replace=False)] for v in verts])
        return Collection(
            faces=first.faces, train=verts[~test], test=verts[test],
            train_points=points[~test], test_points=points[test],
            names={"train": [str(f) for f, t in zip(files, test) if not t], "test": [str(f) for f, t in zip(files, test) if t]},
        )
