"""Tasks: the paper's applications, each a plain callable in Python and a subcommand of ``hearshape``.

A task is built with what it needs once (a trained model, options) and then called on shapes,
spectra or latent codes; what it returns is the input of the next task, so composing tasks is plain
Python::

    model = hearshape.load_model("runs/demo/model.ckpt")
    high = SuperResolution(model)(hearshape.load("low.ply"))
    frames = Interpolate(model, steps=5)(high, hearshape.load("other.ply"))

On the command line each registered task is the subcommand ``Task.command``: its options come from
:meth:`Task.add_arguments` and :meth:`Task.run` turns parsed options into files (PLY meshes, NPZ
arrays and, with ``--figure``, a PNG). Registered through ``hearshape_register_tasks``.
"""

from __future__ import annotations

import abc
import json
from pathlib import Path
from typing import Any, ClassVar, Optional

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError

__all__ = [
    "Task", "model_spectrum", "as_shape", "read_spectrum", "check_spectrum_info", "is_spectrum_file",
    "add_model", "add_out", "check_free", "template_mesh", "write_npz",
]


class Task(abc.ABC):
    """One application of a trained model (or of none, for baselines).

    Subclasses set ``command`` (the subcommand's name) and implement ``__call__``,
    :meth:`add_arguments` and :meth:`run`.
    """

    command: ClassVar[str]

    @abc.abstractmethod
    def __call__(self, *args, **kwargs) -> Any:
        """Run the task on shapes, spectra or codes; returns shapes, arrays or dicts of them."""

    @classmethod
    @abc.abstractmethod
    def add_arguments(cls, parser) -> None:
        """Add the subcommand's options to a jsonargparse parser (``--out`` and ``--overwrite`` come from the base)."""

    @classmethod
    @abc.abstractmethod
    def run(cls, cfg) -> int:
        """Run from parsed options, writing the outputs; return the exit code."""

    @classmethod
    def summary(cls) -> str:
        doc = (cls.__doc__ or "").strip().splitlines()
        return doc[0] if doc else cls.command


def as_shape(shape):
    """A Shape from a Shape or a file path."""
    from hearshape.io import load
    from hearshape.shapes import Shape

    if isinstance(shape, Shape):
        return shape
    if isinstance(shape, (str, Path)):
        return load(shape)
    raise InvalidShapeError(f"expected a Mesh, PointCloud or a file path, got {type(shape).__name__}")


def model_spectrum(model, shape) -> np.ndarray:
    """The spectrum that ``model`` reads, of a shape of any connectivity: the model's own discretization, k
    and normalization. A point cloud needs a point-cloud model, whose estimate rho(E(P)) is used."""
    from hearshape.shapes import Mesh, PointCloud
    from hearshape.spectrum import spectrum

    shape = as_shape(shape)
    if isinstance(shape, PointCloud):
        if not model.point_input:
            raise InvalidShapeError(
                f"got a point cloud ({shape.n_points} points) and a dense model, which reads "
                f"{model.discretization.name} spectra of meshes; use a point-cloud model (PointNetEncoder)"
            )
        return model.estimate_spectrum(shape)
    if not isinstance(shape, Mesh):
        raise InvalidShapeError(f"expected a mesh or a point cloud, got a {shape.noun}")
    return spectrum(shape, model.discretization, k=model.hparams.k, normalize=model.info.get("normalize", "none")).eigenvalues


def check_positive(name: str, value, minimum: int = 1) -> int:
    if int(value) != value or value < minimum:
        raise InvalidOptionError(f"{name} should be an integer of at least {minimum}, got {value!r}")
    return int(value)


# -- inputs and outputs shared by recover, explore and the tasks' subcommands -----------------------


def read_spectrum(path: str, index: int = 0) -> tuple[np.ndarray, dict]:
    """Eigenvalues and what is known of their making, from ``hearshape spectrum``'s JSON lines or NPZ."""
    p = Path(path)
    if not p.exists():
        raise ShapeIOError(f"{p}: no such file")
    if p.suffix.lower() == ".npz":
        with np.load(p, allow_pickle=False) as z:
            if "eigenvalues" not in z.files:
                raise ShapeIOError(f"{p}: expected an array 'eigenvalues', got {sorted(z.files)}")
            evals = np.atleast_2d(z["eigenvalues"])
            info = json.loads(str(z["config"])) if "config" in z.files else {}
    else:
        try:
            records = [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
        except json.JSONDecodeError as exc:
            raise ShapeIOError(f"{p}: not JSON lines as hearshape spectrum --format json writes ({exc})") from None
        if not records or not all(isinstance(r, dict) and "eigenvalues" in r for r in records):
            raise ShapeIOError(f"{p}: expected JSON objects with 'eigenvalues', one per line")
        evals = np.array([r["eigenvalues"] for r in records], dtype=float)
        info = records[min(index, len(records) - 1)]
    if not 0 <= index < len(evals):
        raise ShapeIOError(f"{p}: holds {len(evals)} spectra, --index {index} is out of range")
    return np.asarray(evals[index], dtype=float), info


def check_spectrum_info(info: dict, model, source) -> None:
    """A spectrum file made with another discretization, k or normalization than the model's is an error."""
    want = {"discretization": model.discretization.name, "k": model.hparams.k, "normalize": model.info.get("normalize", "none")}
    for key, value in want.items():
        if key in info and info[key] != value:
            raise InvalidOptionError(f"{source}: the spectrum's {key} is {info[key]!r}, the model was trained on {value!r}")


def is_spectrum_file(path) -> bool:
    """Whether a file holds spectra (JSON lines, or an NPZ with 'eigenvalues') rather than a shape."""
    p = Path(path)
    if p.suffix.lower() in (".json", ".jsonl"):
        return True
    if p.suffix.lower() != ".npz":
        return False
    try:
        with np.load(p, allow_pickle=False) as z:
            return "eigenvalues" in z.files
    except (OSError, ValueError):
        return False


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
