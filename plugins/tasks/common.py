"""What the built-in tasks share on the command line: the model, the inputs, the outputs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np

from hearshape.errors import InvalidOptionError, ShapeIOError


def add_model(parser) -> None:
    parser.add_argument("--model", type=str, required=True, help="a checkpoint (.ckpt) or a model named in registry.yaml")


def add_out(parser, what: str = "the result (.ply)") -> None:
    parser.add_argument("--out", type=str, required=True, help=what)
    parser.add_argument("--overwrite", type=bool, default=False, help="replace --out if it exists")
    parser.add_argument("--figure", type=Optional[str], default=None, help="also draw the result to this PNG")


def check_free(*paths: Optional[str], overwrite: bool) -> None:
    """Refuse before any work when an output exists and may not be replaced."""
    for p in paths:
        if p is not None and Path(p).exists() and not overwrite:
            raise ShapeIOError(f"{p} exists; pass --overwrite true to replace it")


def load_model(name: str):
    from hearshape.training import load_model as _load

    return _load(name)


def template_mesh(model, verts: np.ndarray):
    """The model's output as a shape: a mesh in the template's connectivity, or points without a template."""
    from hearshape.shapes import Mesh, PointCloud

    faces = model.faces
    return Mesh(verts, faces) if len(faces) else PointCloud(verts)


def write_npz(path: str | Path, *, overwrite: bool, **arrays) -> Path:
    from hearshape.io import atomic_path

    with atomic_path(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **{k: (np.asarray(v) if not isinstance(v, dict) else json.dumps(v)) for k, v in arrays.items()})
    return Path(path)


def parse_index_values(items: list[str] | None, what: str, sep: str) -> list[tuple[str, float]]:
    """``["3=12.5", "0:10*1.1"]``-style options to (left, value) pairs, with a clear error."""
    out = []
    for item in items or []:
        left, s, right = str(item).partition(sep)
        try:
            if not s:
                raise ValueError
            out.append((left.strip(), float(right)))
        except ValueError:
            raise InvalidOptionError(f"{what}: expected 'INDEX{sep}VALUE', got {item!r}") from None
    return out
