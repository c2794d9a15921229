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
    components
        ``"error"`` refuses meshes of several connected components (a head with separate eyeballs);
        ``"largest"`` keeps the component of largest area of the first mesh, the same vertices of
        every shape (they share one connectivity), renumbered in their order
    """

    def __init__(self, path: str, test_pattern: str = "*test*", n_points: int = 500,
                 align: Literal["none", "translation", "rigid", "similarity"] = "rigid",
                 components: Literal["error", "largest"] = "error", **kwargs):
        super().__init__(align=align, **kwargs)
        self.path = str(path)
        self.test_pattern = test_pattern
        self.n_points = int(n_points)
        if components not in ("error", "largest"):
            raise InvalidOptionError(f"components should be 'error' or 'largest', got {components!r}")
        self.components = components
        self._files: list[Path] | None = None

    def files(self) -> list[Path]:
        """The mesh files, sorted (found once: the skipped files are said once)."""
        if self._files is None:
            self._files = self._find()
        return self._files

    def _find(self) -> list[Path]:
        p = Path(self.path)
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in MESH_SUFFIXES)
            others = sorted(f.name for f in p.iterdir() if f.is_file() and f.suffix.lower() not in MESH_SUFFIXES)
            folders = sorted(f.name for f in p.iterdir() if f.is_dir())
            if not found:
                held = f"; it holds {len(others)} other file{'s' * (len(others) != 1)} ({', '.join(others[:3])}{', ...' if len(others) > 3 else ''})" if others else ""
                sub = f"{'; and' if others else '; it holds'} folders ({', '.join(folders[:3])}{', ...' if len(folders) > 3 else ''}), which are not read" if folders else ""
                raise InvalidOptionError(f"MeshFolder: no mesh files ({', '.join(MESH_SUFFIXES)}) in {self.path!r}{held}{sub}; "
                                         f"a glob reads other files that hold meshes, such as '{Path(self.path) / '*.npz'}'")
            skipped = others + [f"{name}/" for name in folders]
            if skipped:  # notes, point clouds, spectra, folders beside the meshes: not part of the collection
                log.warning("hearshape: warning: MeshFolder: skipped %d entr%s of %s that %s not a mesh file (%s): %s",
                            len(skipped), "ies" if len(skipped) > 1 else "y", self.path, "are" if len(skipped) > 1 else "is",
                            ", ".join(MESH_SUFFIXES), ", ".join(skipped[:5]) + (", ..." if len(skipped) > 5 else ""))
        elif p.is_file():
            found = [p]
        elif not glob.has_magic(self.path):
            where = "" if p.is_absolute() else f" (read from the current folder, {Path.cwd()})"
            raise InvalidOptionError(f"MeshFolder: {self.path!r} does not exist{where}: give a folder of meshes or a glob such as 'scans/*.off'")
        else:
            found = sorted(Path(f) for f in glob.glob(self.path) if Path(f).is_file())
        if not found:
            raise InvalidOptionError(f"MeshFolder: no mesh files ({', '.join(MESH_SUFFIXES)}) at {self.path!r}")
        return found

    @property
    def n_vertices(self) -> int:
        first = self._load(self.files()[0])
        cut = self._one_component(self.files()[0], first, quiet=True)  # the build's rule: its kept vertices
        return len(first.verts) if cut is None else len(cut[1])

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
        faces = self._one_component(files[0], first)  # the first mesh's largest, as n_vertices counts it
        if faces is not None:
            faces, kept = faces
            verts = verts[:, kept]
        else:
            faces = first.faces
        test = np.array([fnmatch.fnmatch(f.name, self.test_pattern) for f in files])
        if test.all() or not test.any():
            raise InvalidOptionError(
                f"MeshFolder: test_pattern {self.test_pattern!r} matches {int(test.sum())} of {len(files)} files; "
                "both splits need at least one (the test files' names should match it: set test_pattern, CLI --data.test_pattern)"
            )
        rng = np.random.default_rng(self.seed)
        n = min(self.n_points, verts.shape[1])
        points = np.stack([v[rng.choice(len(v), n, replace=False)] for v in verts])
        return Collection(
            faces=faces, train=verts[~test], test=verts[test],
            train_points=points[~test], test_points=points[test],
            names={"train": [str(f) for f, t in zip(files, test) if not t], "test": [str(f) for f, t in zip(files, test) if t]},
        )

    def _one_component(self, first: Path, mesh: Mesh, quiet: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """Where the shapes have several components (or parts that meet only at a vertex): the largest
        one's faces and vertices (``components="largest"``), or the refusal; None where there is one."""
        from hearshape.shapes import largest_component

        labels = mesh.parts()
        if len(mesh.faces) == 0 or labels.max(initial=0) == 0:
            return None
        n = int(labels.max()) + 1
        if self.components == "error":
            raise InvalidShapeError(
                f"{first}: has {n} connected components (or parts that meet only at a vertex); every shape of the folder "
                "shares them. Pass components='largest' (CLI: --data.components largest) to keep the largest, "
                "the same vertices of every shape"
            )
        cut, kept = largest_component(mesh)
        if not quiet:
            log.warning("hearshape: warning: MeshFolder: kept the largest of %d components, %d of %d vertices of every shape",
                        n, len(kept), len(mesh.verts))
        return cut.faces, kept
