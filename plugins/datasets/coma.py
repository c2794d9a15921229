"""CoMA faces (Ranjan et al., ECCV 2018) from the official layout, without eyeballs, as in the paper."""

from __future__ import annotations

from typing import Literal

from pathlib import Path

import numpy as np

from hearshape.data import Collection, ShapeDataModule
from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError
from hearshape.shapes import Mesh

__all__ = ["CoMA", "remove_eyes", "FLAME_VERTICES", "EYELESS_VERTICES"]

FLAME_VERTICES = 5023  # the FLAME / CoMA topology
EYELESS_VERTICES = 3931  # its first 3931 vertices are the face and head, the rest the two eyeballs


def remove_eyes(mesh: Mesh, source: str = "mesh") -> Mesh:
    """The paper's eyeless face: the first 3931 vertices of a FLAME mesh and the faces that use only them."""
    if len(mesh.verts) != FLAME_VERTICES:
        already = (f"; with {EYELESS_VERTICES} it looks eyeless already: pass remove_eyes=False (CLI: --data.remove_eyes false)"
                   if len(mesh.verts) == EYELESS_VERTICES else "")
        raise InvalidShapeError(f"{source}: a CoMA/FLAME mesh has {FLAME_VERTICES} vertices, got {len(mesh.verts)}{already}")
    keep = (mesh.faces < EYELESS_VERTICES).all(axis=1)
    return Mesh(mesh.verts[:EYELESS_VERTICES], mesh.faces[keep])


class CoMA(ShapeDataModule):
    """The CoMA dataset in its official layout: ``path/<subject>/<expression>/<expression>.<frame>.ply``.

    Every ``frame_step``-th frame of each sequence (the paper: every 10th, 1853 training shapes from
    11 subjects), eyeballs removed (3931 vertices, :func:`remove_eyes`), one subject held out as the
    test split. Point samples are random subsets of ``point_fraction`` of the vertices (the paper:
    about 20%). Remeshed copies come from the data module's ``remesh``.

    Parameters
    ----------
    path
        the dataset's root folder
    test_subject
        the held-out subject's folder name; None for the last in sorted order (the paper's 12th)
    frame_step
        keep every n-th frame of each sequence
    remove_eyes
        False keeps the meshes as they are: frames already eyeless (3931 vertices), or the full
        5023-vertex FLAME topology, whose three components (head and eyeballs) every discretization
        refuses, so the paper removes the eyeballs
    point_fraction
        share of the vertices in each point sample
    align
        Procrustes of the collection to its mean before anything else (default rigid); every shape,
        and so every recovery, comes in that aligned frame, centroid at the origin
    """

    def __init__(self, path: str, test_subject: str | None = None, frame_step: int = 10, remove_eyes: bool = True,
                 point_fraction: float = 0.2, align: Literal["none", "translation", "rigid", "similarity"] = "rigid", **kwargs):
        super().__init__(align=align, **kwargs)
        if frame_step < 1:
            raise InvalidOptionError(f"frame_step should be at least 1, got {frame_step}")
        if not 0 < point_fraction <= 1:
            raise InvalidOptionError(f"point_fraction should be in (0, 1], got {point_fraction}")
        self.path = str(path)
        self.test_subject = test_subject
        self.frame_step = int(frame_step)
        self.remove_eyes = bool(remove_eyes)
        self.point_fraction = float(point_fraction)

    @property
    def n_vertices(self) -> int:
        return EYELESS_VERTICES if self.remove_eyes else FLAME_VERTICES

    def files(self) -> dict[str, list[Path]]:
        """Subject name -> its sampled frame files, in order."""
        root = Path(self.path)
        if not root.is_dir():
            raise ShapeIOError(f"CoMA: {self.path!r} is not a folder; expected the dataset root with one folder per subject")
        out = {}
        for subject in sorted(p for p in root.iterdir() if p.is_dir()):
            frames = []
            for expression in sorted(p for p in subject.iterdir() if p.is_dir()):
                frames += sorted(expression.glob("*.ply"))[:: self.frame_step]
            if frames:
                out[subject.name] = frames
        if len(out) < 2:
            raise ShapeIOError(
                f"CoMA: found {len(out)} subject folders with <expression>/*.ply frames under {self.path!r}; "
                "expected at least 2 (one is held out for testing)"
            )
        test = self.test_subject or sorted(out)[-1]
        if test not in out:
            raise InvalidOptionError(f"CoMA: test_subject {test!r} is not among the subjects {sorted(out)}")
        return out

    def _read(self, f: Path) -> Mesh:
        from hearshape.io import load

        try:
            mesh = load(f)
        except InvalidShapeError as exc:  # non-finite or malformed arrays: say which file
            raise InvalidShapeError(f"{f}: {exc}") from None
        if not isinstance(mesh, Mesh):
            raise InvalidShapeError(f"{f}: expected a mesh, got a {mesh.noun}")
        return remove_eyes(mesh, str(f)) if self.remove_eyes else mesh

    def build(self) -> Collection:
        files = self.files()
        test_subject = self.test_subject or sorted(files)[-1]
        first = None
        verts = {"train": [], "test": []}
        names = {"train": [], "test": []}
        for subject, frames in files.items():
            for f in frames:
                m = self._read(f)
                if first is None:
                    first, first_file = m, f
                elif len(m.verts) != len(first.verts) or not np.array_equal(m.faces, first.faces):
                    raise InvalidShapeError(f"{f}: its connectivity differs from {first_file}'s; CoMA frames share one")
                part = "test" if subject == test_subject else "train"
                verts[part].append(m.verts)
                names[part].append(str(f))
        train, test = np.stack(verts["train"]), np.stack(verts["test"])
        rng = np.random.default_rng(self.seed)
        n = max(1, int(round(self.point_fraction * train.shape[1])))
        points = lambda a: np.stack([v[rng.choice(len(v), n, replace=False)] for v in a])  # noqa: E731
        return Collection(faces=first.faces, train=train, test=test, train_points=points(train), test_points=points(test), names=names)
