"""Meshes of many connectivities, learned as point clouds: the paper's ShapeNet setup."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from hearshape.data import Collection, ShapeDataModule
from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError
from hearshape.io import READERS
from hearshape.shapes import Mesh, area_samples, mesh_problems
from hearshape.task import prepared

__all__ = ["ShapeNet", "sample_surface"]


def sample_surface(mesh: Mesh, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) points uniformly distributed over the surface's area."""
    return area_samples(mesh, n, rng)[0]


class ShapeNet(ShapeDataModule):
    """A folder of meshes with different connectivities (ShapeNet's watertight meshes, for example).

    No template: each shape's spectrum comes from its own mesh, and a point-cloud model
    (``PointNetEncoder``, Chamfer reconstruction) reads ``n_points`` points sampled on its surface
    and reconstructs ``n_target`` others. The paper: airplanes, boats, screens and chairs, watertight,
    remeshed to at most 10k vertices, 500 points per shape. Layout: ``path/<category>/<mesh files>``
    or a flat folder; ``test_fraction`` of each category (at least one shape) is the test split.

    Parameters
    ----------
    path
        the dataset's root folder
    categories
        the category folders to read; None for all
    n_points
        points per encoder input
    n_target
        points per reconstruction target (the decoder's output size)
    test_fraction
        share of each category in the test split
    repair
        merge repeated vertices and drop degenerate faces and unreferenced vertices of every mesh as it
        is read (:func:`hearshape.repair`; each shape has its own connectivity, so nothing else changes)
    components
        ``"error"`` (a mesh in several pieces is refused, naming its file) or ``"largest"`` (its
        largest piece is kept)
    """

    def __init__(self, path: str, categories: list[str] | None = None, n_points: int = 500, n_target: int = 2048,
                 test_fraction: float = 0.1, repair: bool = False, components: Literal["error", "largest"] = "error", **kwargs):
        super().__init__(**kwargs)
        if not isinstance(repair, (bool, np.bool_)):
            raise InvalidOptionError(f"repair should be true or false, got {repair!r}")
        if components not in ("error", "largest"):
            raise InvalidOptionError(f"components should be 'error' or 'largest', got {components!r}")
        self.repair, self.components = bool(repair), components
        if not 0 < test_fraction < 1:
            raise InvalidOptionError(f"test_fraction should be in (0, 1), got {test_fraction}")
        self.path = str(path)
        self.categories = categories
        self.n_points, self.n_target = int(n_points), int(n_target)
        self.test_fraction = float(test_fraction)

    @property
    def n_vertices(self) -> int:
        return self.n_target

    def files(self) -> dict[str, list[Path]]:
        root = Path(self.path)
        if not root.is_dir():
            raise ShapeIOError(f"ShapeNet: {self.path!r} is not a folder")
        mesh = lambda f: f.is_file() and f.suffix.lower() in READERS and f.suffix.lower() != ".npy"  # noqa: E731
        dirs = sorted(p for p in root.iterdir() if p.is_dir())
        found = {d.name: sorted(f for f in d.rglob("*") if mesh(f)) for d in dirs}
        found = {k: v for k, v in found.items() if v} or {root.name: sorted(f for f in root.iterdir() if mesh(f))}
        if self.categories is not None:
            missing = sorted(set(self.categories) - set(found))
            if missing:
                raise InvalidOptionError(f"ShapeNet: categories {missing} are not under {self.path!r} (found {sorted(found)})")
            found = {k: found[k] for k in self.categories}
        if sum(len(v) for v in found.values()) < 2:
            raise ShapeIOError(f"ShapeNet: fewer than 2 mesh files under {self.path!r}")
        return found

    def build(self) -> Collection:
        from hearshape.io import load

        rng = np.random.default_rng(self.seed)
        split = {"train": [], "test": []}
        names = {"train": [], "test": []}
        for files in self.files().values():
            n_test = max(1, int(round(self.test_fraction * len(files)))) if len(files) > 1 else 0
            test = set(rng.choice(len(files), n_test, replace=False).tolist())
            for i, f in enumerate(files):
                try:
                    mesh = load(f)
                except InvalidShapeError as exc:
                    raise InvalidShapeError(f"{f}: {exc}") from None
                if not isinstance(mesh, Mesh):
                    raise InvalidShapeError(f"{f}: expected a mesh, got a {mesh.noun}")
                try:
                    mesh = prepared(mesh, repair=self.repair, components=self.components)
                except InvalidShapeError as exc:
                    raise InvalidShapeError(f"{f}: {exc}") from None
                problems = mesh_problems(mesh, manifold=False, repair_flag="--data.init_args.repair true",
                                         components_flag="--data.init_args.components largest")
                if problems:  # said here, with this dataset's own options, rather than by the spectra later
                    raise InvalidShapeError(f"{f}: {problems[0]}")
                split["test" if i in test else "train"].append(mesh)
                names["test" if i in test else "train"].append(str(f))
        if not split["test"]:
            raise InvalidOptionError("ShapeNet: no category has 2 shapes, so there is no test split")
        target = {k: np.stack([sample_surface(m, self.n_target, rng) for m in v]) for k, v in split.items()}
        points = {k: np.stack([sample_surface(m, self.n_points, rng) for m in v]) for k, v in split.items()}
        return Collection(
            faces=np.zeros((0, 3), dtype=np.int64), train=target["train"], test=target["test"],
            train_points=points["train"], test_points=points["test"],
            train_meshes=split["train"], test_meshes=split["test"], names=names,
        )
