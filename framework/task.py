"""Tasks: the applications of a trained model, each a plain callable in Python and a ``hearshape`` subcommand.

The contract, the same for every task:

- the constructor takes only options (no model, no data), so a task can be written in YAML
  (``class_path``/``init_args``) and printed with ``--print_config``;
- ``task(model, *inputs)`` runs it and returns a :class:`Result` (shapes, arrays, metadata,
  ``.save(path)`` and ``.figure(path)``); inputs are meshes of any connectivity, point clouds, spectra
  (k,), file paths, or the Result of another task;
- an input reaches the model by one rule, :meth:`hearshape.model.SpectralModel.code_of`: spectra and
  meshes through pi (a mesh through its spectrum), point clouds through the point encoder.

Composing tasks is plain Python::

    from hearshape.tasks import Interpolate, SuperResolution

    model = hearshape.load_model("runs/demo/model.ckpt")
    high = SuperResolution()(model, "low.ply")
    frames = Interpolate(steps=5)(model, high, "other.ply")
    frames.save("frames/")

On the command line, each registered task is the subcommand ``Task.command``: its options are
generated from the constructor's signature and docstring (jsonargparse), its inputs come from
:meth:`Task.add_inputs`, and :meth:`Task.main` is the one outline: refuse existing outputs, load the
model, read the inputs, call, save atomically, draw ``--figure``, print the summary.
"""

from __future__ import annotations

import abc
import contextlib
import functools
import inspect
import glob
import json
import os
import re
import shutil
import sys
import tempfile
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Optional

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError, SpectrumError, plugin_call

__all__ = ["Task", "Result", "as_input", "as_shape", "read_input", "check_free", "check_positive", "template_shape", "mesh_spectra",
           "model_discretization", "reads_spectra", "RESULT_MARKER"]

RESULT_MARKER = ".hearshape-result"  # in every folder a Result writes; only such a folder is ever replaced
SHAPE_SUFFIXES = (".ply", ".obj", ".off", ".stl", ".npz", ".xyz", ".txt", ".pcd")


@dataclass
class Result:
    """What a task produced: shapes, arrays and metadata, with one way to save and draw them.

    Attributes
    ----------
    task : the task's class name
    shapes : name -> Mesh or PointCloud, in order (``result.shape`` is the first)
    arrays : name -> array (spectra, maps, ...)
    info : name -> JSON-ready value (errors, distances, timings)
    message : the summary the command line prints
    warnings : one line each, printed to stderr (an input beyond what the model knows, ...)
    sidecar : the word in ``NAME.<sidecar>.npz``, where the arrays and info of a one-shape result go
    """

    task: str
    shapes: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    message: str = ""
    warnings: list[str] = field(default_factory=list)
    sidecar: str = "result"
    draw: Optional[Callable[[Path], Any]] = field(default=None, repr=False, compare=False)

    @property
    def shape(self):
        """The first (often the only) shape."""
        if not self.shapes:
            raise InvalidOptionError(f"the result of {self.task} holds no shape, only {sorted(self.arrays)}")
        return next(iter(self.shapes.values()))

    def __getitem__(self, name: str):
        if name in self.shapes:
            return self.shapes[name]
        if name in self.arrays:
            return self.arrays[name]
        if name in self.info:
            return self.info[name]
        raise KeyError(f"{self.task} result has no {name!r}; it has {sorted({**self.shapes, **self.arrays, **self.info})}")

    def layout(self, path: str | Path) -> list[Path]:
        """The files :meth:`save` writes for ``path``: one shape file (and its sidecar when there are
        arrays), one ``.npz`` when there are no shapes, else a folder."""
        p = Path(path)
        if len(self.shapes) == 1:
            return [p] + ([sidecar_path(p, self.sidecar)] if self.arrays or self.info else [])
        return [p]

    def save(self, path: str | Path, *, overwrite: bool = False) -> list[Path]:
        """Write the result; nothing half-written, nothing replaced without ``overwrite``.

        One shape: a shape file at ``path`` (PLY, OBJ, OFF, ...), the arrays and info beside it in
        ``NAME.<sidecar>.npz``. No shapes: an ``.npz`` of the arrays and info at ``path``. Several
        shapes: a new folder ``path`` with ``NAME.ply`` per shape (``NAME.txt`` for a contour) and ``result.npz``; an existing
        folder is replaced only with ``overwrite`` and only when an earlier Result wrote it.
        """
        from hearshape.io import atomic_path, cannot_write, new_file_mode, save

        p = Path(path)
        check_not_a_sidecar(p)
        if len(self.shapes) == 1:
            if p.suffix.lower() not in SHAPE_SUFFIXES:
                raise ShapeIOError(f"{p}: expected a shape file ({', '.join(SHAPE_SUFFIXES)}) for the {self.task} result")
            if self.arrays or self.info:
                check_sidecar(p, self.sidecar)
            check_free(*self.layout(p), overwrite=overwrite)
            written = [save(p, self.shape, overwrite=overwrite)]
            if self.arrays or self.info:
                written.append(write_npz(sidecar_path(p, self.sidecar), overwrite=overwrite, shape_file=p.name, **self._npz()))
            return written
        if not self.shapes:
            if not self.arrays and not self.info:
                raise ShapeIOError(f"{p}: the {self.task} result holds no shapes, arrays or info: nothing to write")
            if p.suffix.lower() != ".npz":
                held = f"arrays ({', '.join(self.arrays)})" if self.arrays else f"info ({', '.join(self.info)})"
                raise ShapeIOError(f"{p}: the {self.task} result holds {held} and no shape; expected an .npz path")
            return [write_npz(p, overwrite=overwrite, **self._npz())]
        if p.suffix.lower() in SHAPE_SUFFIXES:
            raise ShapeIOError(f"{p}: the {self.task} result holds {len(self.shapes)} shapes; give a folder, not a file name")
        check_free(p, overwrite=overwrite)
        if p.exists() and not (p.is_dir() and ((p / RESULT_MARKER).exists() or not any(p.iterdir()))):
            raise ShapeIOError(f"{p} holds other files than an earlier hearshape result's; give a new folder")
        foreign = _not_written_by_result(p) if p.is_dir() else []
        if foreign:  # the user's own files in an earlier result's folder: never deleted with it
            raise ShapeIOError(f"{p} holds files that the earlier hearshape result there did not write ({', '.join(foreign[:5])}"
                               f"{', ...' if len(foreign) > 5 else ''}); move them, or give a new folder")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(dir=p.parent, prefix=f".{p.name}."))
        except OSError as exc:
            raise cannot_write(p, exc) from None
        try:  # a new folder beside the old, which replaces it only when every file is there
            # mkdtemp's folder is private (0700): the result gets the old folder's mode, or the umask's
            tmp.chmod(new_file_mode(p, folder=True))
            for name, shape in self.shapes.items():
                save(tmp / f"{name}{shape_suffix(shape)}", shape)
            if self.arrays or self.info:
                with atomic_path(tmp / "result.npz") as t:
                    _savez(t, self._npz())
            (tmp / RESULT_MARKER).write_text(json.dumps({"task": self.task, "shapes": list(self.shapes)}) + "\n")
            if p.exists():
                shutil.rmtree(p)
            tmp.rename(p)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)
        return [p / f"{name}{shape_suffix(shape)}" for name, shape in self.shapes.items()]

    def _npz(self) -> dict[str, Any]:
        return {**self.arrays, **({"info": self.info} if self.info else {})}

    def figure(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Draw the result to an image (headless matplotlib; :data:`FIGURE_SUFFIXES`, by the suffix),
        atomically; an existing file is replaced only with ``overwrite``, as :meth:`save` does."""
        from hearshape.io import atomic_path

        if self.draw is None:
            raise InvalidOptionError(f"the {self.task} result has no figure")
        check_figure(path)
        with atomic_path(path, overwrite=overwrite) as tmp:
            self.draw(tmp)
        return Path(path)


def _not_written_by_result(folder: Path) -> list[str]:
    """The names in an earlier Result's folder that its marker does not account for (sorted)."""
    marker = folder / RESULT_MARKER
    if not marker.exists():
        return sorted(f.name for f in folder.iterdir())
    try:
        shapes = json.loads(marker.read_text()).get("shapes", [])
    except (OSError, ValueError, AttributeError):
        shapes = []
    ours = {RESULT_MARKER, "result.npz"} | {f"{name}{suffix}" for name in shapes for suffix in (".ply", ".txt")}
    return sorted(f.name for f in folder.iterdir() if f.name not in ours)


def shape_suffix(shape) -> str:
    """The file type a shape of a several-shape result is written as: PLY, or two-column text for a contour."""
    return ".txt" if getattr(shape, "kind", "") == "contour" else ".ply"


def sidecar_path(path: Path, word: str) -> Path:
    return path.with_name(f"{path.stem}.{word}.npz")


def _npz_keys(path: Path) -> tuple[set[str], str | None]:
    """An ``.npz``'s array names and the shape file it names as a sidecar (``shape_file``, else None);
    nothing for a file numpy cannot read as one."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return set(z.files), (str(z["shape_file"]) if "shape_file" in z.files else None)
    except Exception:  # noqa: BLE001 - any file that numpy cannot read as an .npz is not a sidecar
        return set(), None


def check_not_a_sidecar(path: str | Path) -> None:
    """Refuse, ``overwrite`` or not, to write an output over the sidecar of a shape file that is there
    (``--out body.result.npz`` beside ``body.ply``): the pair would lose its arrays."""
    p = Path(path)
    if not (p.is_file() and p.suffix.lower() == ".npz"):
        return
    of = _npz_keys(p)[1]
    if of is not None and (p.parent / of).exists() and p.name != of:
        raise ShapeIOError(f"{p} is the sidecar of {of} (its arrays and info); name this output otherwise")


def check_sidecar(path: str | Path, word: str) -> None:
    """Refuse, ``overwrite`` or not, to write the sidecar of ``path`` over a file that is no sidecar of
    it: one a user made, or the sidecar of another output of that stem (``body.ply`` and ``body.obj``
    share ``body.result.npz``; replacing it would pair ``body.ply`` with the other's arrays). A sidecar
    names its shape file (``shape_file``); one written before it did is taken as the sidecar of the
    only shape file of its stem beside it. A sidecar whose shape file is gone is replaced, with
    ``overwrite``, as any output is."""
    p = Path(path)
    side = sidecar_path(p, word)
    if not side.is_file():
        return
    files, of = _npz_keys(side)
    way_out = f"name the output otherwise, or move {side.name} away first"
    if of is None and "info" not in files:
        raise ShapeIOError(f"{side} exists and is no sidecar that hearshape wrote, and {p.name}'s {word} would go there "
                          f"(beside a shape file, NAME.{word}.npz); {way_out}")
    if of is None:  # written before sidecars named their shape file
        others = [q.name for q in p.parent.glob(f"{glob.escape(p.stem)}.*")  # shape files, not an .npz or .txt of its stem
                  if q.stem == p.stem and q.suffix.lower() in SHAPE_SUFFIXES and q.suffix.lower() not in (".npz", ".txt")
                  and q.name != p.name]
        of = others[0] if len(others) == 1 and not p.exists() else p.name
    if of != p.name and (p.parent / of).exists():  # an orphan (its shape file gone) is replaced as any result is
        raise ShapeIOError(f"{side} holds the {word} of {of}, and {p.name}'s would replace it (a sidecar is named by the stem "
                           f"alone); {way_out}")


def _savez(path: Path, arrays: dict[str, Any]) -> None:
    with open(path, "wb") as f:
        np.savez(f, **{k: (json.dumps(v) if isinstance(v, dict) else np.asarray(v)) for k, v in arrays.items()})


def write_npz(path: str | Path, *, overwrite: bool, **arrays) -> Path:
    """Arrays (and dicts, as JSON strings) to an .npz, atomically."""
    from hearshape.io import atomic_path

    with atomic_path(path, overwrite=overwrite) as tmp:
        _savez(tmp, arrays)
    return Path(path)


def as_input(x):
    """A task's input as a Shape or a (k,) spectrum: Shapes and arrays pass, a Result gives its shape,
    a path is read (a spectrum file as its spectrum, which must be its only one; anything else as a shape)."""
    from hearshape.shapes import Shape

    if isinstance(x, (Shape, np.ndarray)):
        return x
    if isinstance(x, Result):
        return x.shape
    if isinstance(x, (list, tuple)) and x and all(isinstance(v, (int, float, np.floating)) for v in x):
        return np.asarray(x, dtype=np.float64)
    if isinstance(x, (str, Path)):
        return read_input(x)
    raise InvalidShapeError(f"expected a Mesh, PointCloud, spectrum, Result or file path, got {type(x).__name__}")


def read_input(path, model=None, *, spectrum: bool = False, index: int | None = None):
    """A task's input file: a spectrum file (checked against ``model.spectrum_spec`` when a model is
    given) as its spectrum number ``index`` (None: the file must hold one), anything else as a shape;
    ``spectrum=True`` reads it as a spectrum whatever it looks like (``--spectrum FILE``)."""
    from hearshape.io import load
    from hearshape.spectrum_files import is_spectrum_file, read_spectrum

    if spectrum or is_spectrum_file(path):
        evals, info = read_spectrum(path, index)
        if model is not None:
            model.spectrum_spec.check(info, str(path))
        return evals
    return load(path)


def as_shape(x):
    """A task's input that must be a shape (not a spectrum)."""
    from hearshape.shapes import Shape

    s = as_input(x)
    if not isinstance(s, Shape):
        got = f"a spectrum of {len(s)} eigenvalues" if s.ndim == 1 else f"an array of shape {s.shape}"
        raise InvalidShapeError(f"expected a shape here (a Mesh, PointCloud, Result or file path), got {got}"
                                + ("; wrap vertex arrays as hearshape.Mesh(verts, faces) or hearshape.PointCloud(points)" if s.ndim == 2 else ""))
    return s


def as_model(model, task: type):
    """A task's model: a SpectralModel as it is, a checkpoint path or registered name loaded
    (:func:`hearshape.load_model`), None where the task can run without one; else a clear error."""
    from hearshape.model import SpectralModel

    if isinstance(model, (str, os.PathLike)):
        from hearshape.checkpoints import load_model

        return load_model(model)
    needs = getattr(task, "needs_model", "required")
    if model is None and needs == "required":
        raise InvalidOptionError(f"{task.__name__} needs a model: a SpectralModel, a checkpoint path or a registered name, got None")
    if model is not None and not isinstance(model, SpectralModel):
        raise InvalidOptionError(f"{task.__name__}: the model should be a SpectralModel, a checkpoint path or a registered name, "
                                 f"got a value of type {type(model).__name__}")
    if model is not None and needs == "none":
        raise InvalidOptionError(f"{task.__name__} runs without a model; pass None")
    return model


def _without_mesh_flags(text: str, command: str) -> str:
    """An error's way out through ``--repair`` or ``--components largest`` (what ``hearshape spectrum``
    and most tasks take) as a command without them can say it: fix the mesh first, in Python."""
    why = f"hearshape {command} takes no --repair or --components: its answer numbers each input's own vertices"
    text = text.replace("hearshape.repair(mesh) or --repair", f"hearshape.repair(mesh) and hearshape.save first ({why})")
    text = text.replace("(CLI: --repair, where a command takes it)", "(then hearshape.save)")
    text = text.replace("components='largest' (CLI: --components largest) keeps the largest piece",
                        f"hearshape.spectrum(..., components='largest') keeps the largest piece ({why})")
    return re.sub(r"Pass components='largest' \(CLI: --components largest\) to use the largest( part)?, or split the mesh first",
                  lambda m: f"Keep the largest{m.group(1) or ''} with hearshape.largest_component(mesh)[0] and hearshape.save, "
                            f"or split the mesh first ({why})", text)


def prepared(x, *, repair: bool = False, components: str = "error"):
    """An input as the command line's ``--repair`` and ``--components`` ask: a mesh repaired
    (:func:`hearshape.repair`) and cut to its largest piece where asked, as ``hearshape.spectrum``
    prepares it; a point cloud with its repeated points merged where repair is asked (its pieces are
    its operator's, which only the spectrum knows: ``hearshape.spectrum`` keeps the largest of them);
    anything else as it is."""
    from hearshape.spectrum import _prepare

    return _prepare(x, components, repair)[0]


def _prepared_named(x, name, cfg, *, refuse_pieces: bool = False):
    """:func:`prepared` as the command line asks, its refusal naming the input's file. ``refuse_pieces``:
    ``--components error`` refuses a mesh of several pieces here, for a command that computes no
    spectrum of it (whose own check would refuse it)."""
    from hearshape.shapes import Mesh

    try:
        x = prepared(x, repair=cfg.repair, components=cfg.components)
        if refuse_pieces and cfg.components == "error" and isinstance(x, Mesh) and len(x.faces):
            n = len(np.unique(x.components()[x.faces.ravel()]))  # pieces of the surface: a loose vertex is no piece
            if n > 1:
                raise InvalidShapeError(f"mesh has {n} connected components; expected one. Pass --components largest to "
                                        "use the largest, or split the mesh first")
        return x
    except InvalidShapeError as exc:
        if name and name not in str(exc):
            exc.args = (f"{name}: {exc}", *exc.args[1:])
        raise


def check_positive(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or int(value) != value or value < minimum:
        raise InvalidOptionError(f"{name} should be an integer of at least {minimum}, got {value!r}")
    return int(value)


def check_not_an_input(cfg, outputs: list, skip: tuple[str, ...] = ("out", "figure")) -> None:
    """Refuse an output that is one of the command's own input files (any option's value that names
    a file, or a file in a folder it names): ``--overwrite`` replaces an earlier answer, never the file
    the answer is made from."""
    def values(x):
        if isinstance(x, dict):
            for v in x.values():
                yield from values(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                yield from values(v)
        elif isinstance(x, (str, os.PathLike)):
            yield x

    outs = [Path(o) for o in outputs if o is not None and Path(o).is_file()]
    if not outs:
        return
    config = cfg.as_dict() if hasattr(cfg, "as_dict") else dict(vars(cfg))
    for v in values([v for k, v in config.items() if k not in skip]):
        try:
            p = Path(v)
            files = [p] if p.is_file() else [f for f in p.iterdir() if f.is_file()] if p.is_dir() else []
        except (OSError, ValueError):
            continue
        for out in outs:
            if any(os.path.samefile(f, out) for f in files):
                raise InvalidOptionError(f"{out} is also an input of this command; its answer would replace it: write it to another file")


def check_free(*paths, overwrite: bool) -> None:
    """Refuse before any work when an output exists and may not be replaced."""
    for p in paths:
        if p is not None and Path(p).is_dir() and Path(p).suffix.lower() in SHAPE_SUFFIXES + FIGURE_SUFFIXES:
            # named like a file: a folder there is a mistake (a folder --out of many results has no suffix)
            raise ShapeIOError(f"{p} is a folder; name a file to write (in it, or beside it)")
        if p is not None and Path(p).is_dir() and not overwrite:  # a folder of several results, or a file's name
            raise ShapeIOError(f"{p} exists, a folder: for one shape name a file ({', '.join(SHAPE_SUFFIXES)}); for "
                               "several, a new folder, or pass overwrite=True (CLI: --overwrite true) to replace an earlier result's folder")
        if p is not None and Path(p).exists() and not overwrite:
            raise ShapeIOError(f"{p} exists; pass overwrite=True (CLI: --overwrite true) to replace it")


def template_shape(model, verts: np.ndarray):
    """The model's output as a shape: a mesh in the template's connectivity, a closed contour in the
    template's point order (a contour model: its planar points, z dropped), or points without a template."""
    from hearshape.shapes import Contour, Mesh, PointCloud

    faces = model.faces
    if getattr(model, "template_kind", "mesh") == "contour":
        return Contour(np.asarray(verts)[:, :2])
    return Mesh(verts, faces) if len(faces) else PointCloud(verts)


def resolve_optional_discretization(discretization):
    """A task's ``discretization`` option: None (the model's own) or a Discretization from a name,
    class, instance or ``class_path``/``init_args`` dict."""
    if discretization is None:
        return None
    from hearshape.spectrum import resolve_discretization

    return resolve_discretization(discretization)


@contextlib.contextmanager
def model_discretization(model, discretization):
    """Within the block, ``model`` computes the spectra of meshes with ``discretization`` (its own k
    and normalization kept), and spectrum files are checked against it; yields the warning to report
    when that differs from the discretization the model was trained on (else None)."""
    if model is None or discretization is None:
        yield None
        return
    from dataclasses import replace

    own = model.spectrum_spec
    use = replace(own, discretization=discretization.name, options=dict(discretization.options), trained=own)
    warning = None
    if use != own:
        warning = (f"the model was trained on {own.label()} spectra and reads {use.label()} ones here: "
                   "its answers may be off (see the confidence)")
    model.spec = use
    try:
        yield warning
    finally:
        model.spec = own


def reads_spectra(call):
    """Decorate a task's ``__call__``: the model computes mesh spectra with the task's ``discretization``
    option (when it is not None), and the result warns when that is not the model's own."""

    @functools.wraps(call)
    def wrapper(self, model, *inputs, **kwargs):
        with model_discretization(model, self.discretization) as warning:
            result = call(self, model, *inputs, **kwargs)
        if warning:
            result.warnings.insert(0, warning)
        return result

    wrapper.reads_spectra = True
    return wrapper


def mesh_spectra(model, inputs: list, names: list[str] | None = None, *, workers: int = 1,
                 progress: bool = False) -> tuple[list, list]:
    """The inputs with every mesh (and contour) replaced by its spectrum as the model reads it, and
    each input's vertex count (a mesh's own, None for the rest): one eigensolve a mesh, which a task's
    codes and confidence then share (:func:`hearshape.spectrum.spectra`: cached, ``workers``
    processes, a progress bar where asked). Spectra and point clouds pass as they are."""
    from hearshape.shapes import Contour, Mesh

    inputs = list(inputs)
    if names is None:  # what an error calls an input
        names = ["the input"] if len(inputs) == 1 else [f"input {i + 1}" for i in range(len(inputs))]
    vertices = [x.n_points if isinstance(x, (Mesh, Contour)) else None for x in inputs]
    meshes = [i for i, x in enumerate(inputs) if isinstance(x, (Mesh, Contour))]
    if meshes:
        from hearshape.spectrum import spectra

        spec = model.spectrum_spec
        found = spectra([inputs[i] for i in meshes], spec.build(), k=spec.k, normalize=spec.normalize, workers=workers,
                        names=[names[i] for i in meshes], progress=progress)
        for i, s in zip(meshes, found):
            inputs[i] = model.at_training_size(s.eigenvalues, inputs[i])
    return inputs, vertices


def confidence_report(model, inputs: list, names: list[str], vertices: list | None = None) -> tuple[dict, str, list[str]]:
    """Each input's :meth:`~hearshape.model.SpectralModel.confidence` (``vertices``: each spectrum's
    mesh's vertex count, or None): the info to save, a summary line and a warning for each input
    beyond the 99th percentile of the held-out inputs (spectra, or point clouds for a point cloud)."""
    found = [model.confidence(x, v) for x, v in zip(inputs, vertices or [None] * len(inputs))]
    info = {"confidence": found[0] if len(found) == 1 else dict(zip(names, found))}

    def pct(v):
        return "" if v is None else f" (percentile {v:.0f} of held-out)"

    def residual(f):
        return "undefined (rho gives eigenvalues <= 0)" if f["cycle_residual"] is None else f"{f['cycle_residual']:.3g}"

    def numbers(c):
        dist = "" if c["latent_distance"] is None else f", latent distance {c['latent_distance']:.3g}{pct(c['latent_distance_percentile'])}"
        return f"cycle residual {residual(c)}{pct(c['cycle_residual_percentile'])}{dist}"

    c = found[0]
    line = f"confidence: {numbers(c)}"
    if len(found) > 1 and any(f["beyond_99th"] is not None for f in found):
        line = f"confidence: {sum(f['beyond_99th'] is False for f in found)} of {len(found)} inputs within the held-out inputs' 99th percentile"
    elif len(found) > 1:  # nothing ranks them: their numbers below, no count that reads as all flagged
        line = f"confidence of {len(found)} inputs:"
    size = c.get("reference_size")
    if not size:  # a model trained with val_fraction 0, or a checkpoint from before the calibration
        line += " (not ranked: the checkpoint holds no held-out inputs' values to rank among)"
    elif size < FEW_HELD_OUT:  # a checkpoint of a small run: its percentiles rank among a handful
        line += (f" (ranked among only {size} held-out {c.get('reference', 'spectra')}: a percentile of so few says little;"
                 " a larger validation split gives more)")
    if _ranked_by_distance(c):  # rho unlearned: what ranks the inputs instead
        line += f"\n  ({c['note']})"
    if len(found) > 1:  # then each input's own numbers, as one input's line gives them
        shown = min(len(found), SHOWN_INPUTS)
        line += "".join(f"\n  {n}: {numbers(f)}" for n, f in zip(names[:shown], found[:shown]))
        if shown < len(found):
            line += f"\n  ... and {len(found) - shown} more (every input's numbers are in result.npz's info)"
    warnings = []
    for n, x, f in zip(names, inputs, found):
        units = units_hint(model, x) if isinstance(x, np.ndarray) else None
        if f["beyond_99th"]:
            warnings.append(_beyond_warning(n, f, residual(f)) + (f"; {units}" if units else ""))
        elif units:
            warnings.append(f"{n}: {units}")
    return info, line, warnings


def units_hint(model, spectrum) -> str | None:
    """Where a spectrum's eigenvalues lie a hundredfold or more from the training spectra's (their
    geometric mean ratio to the training mean), what that says: a shape in another unit (eigenvalues
    scale as 1/size^2, so millimetres among metres put them a million times lower), and the factor
    that rescales it. None where they are of the training spectra's scale, or size is normalized out."""
    if model.spectrum_spec.normalize == "area":
        return None
    mean = model.spectrum_mean.detach().cpu().numpy().astype(np.float64)
    mean = np.exp(mean) if model.spectrum_transform == "log" else mean
    lam = np.asarray(spectrum, dtype=np.float64).ravel()[:len(mean)]
    if len(lam) != len(mean) or not (np.all(lam > 0) and np.all(mean > 0)):
        return None
    s = float(np.exp(np.mean(np.log(lam / mean))))
    if 1e-2 < s < 1e2:
        return None
    return (f"its eigenvalues are about {s:.3g}x the training spectra's, as a shape {1 / np.sqrt(s):.3g}x the training "
            f"shapes' size gives (eigenvalues scale as 1/size^2): another unit? Rescale the shape it comes from by about {np.sqrt(s):.3g}")


#: below this coverage, a surface fit without a prior is told that it read part of the surface only
PARTIAL_COVERAGE = 0.75


def partial_fit_warning(fitted, name: str) -> str | None:
    """One line where a surface fit without a code prior read a part of the surface only (a one-view
    scan covers about half of a closed shape): its free code may put the unseen part anywhere, and on
    the demo model's one-view scans it did on three of four shapes (docs/data.md)."""
    if fitted.prior > 0 or fitted.coverage >= PARTIAL_COVERAGE:
        return None
    return (f"{name}: the input lies near only {fitted.coverage:.0%} of the fitted surface (a partial scan): a fit without "
            "a prior places the rest where the decoder likes; fit_prior=0.3 (CLI: --fit_prior 0.3) keeps the code near "
            "its start there")


def frame_warning(model, points, name: str, fitted: bool = False) -> str | None:
    """One line where a point cloud given to the point encoder stands away from the training shapes'
    frame: its centroid farther from theirs than their size, or its size (the rms distance of its
    points from its centroid) off theirs by more than 2x. The encoder reads points where they stand,
    so a scan in a camera's frame or in millimetres is read as another shape. ``--fit surface`` fits
    the pose, rigidly: it is offered for a cloud that is only moved, and not again when ``fitted``;
    a cloud of another size is told to be rescaled, which no fit does. None where the cloud lies in
    the frame (a rotation within it is not seen here)."""
    def centre_and_size(x: np.ndarray) -> tuple[np.ndarray, float]:  # the centroid, and the rms distance from it
        c = x.mean(axis=0)
        return c, float(np.sqrt(((x - c) ** 2).sum(axis=1).mean()))

    centre, size = centre_and_size(model.mean_shape.detach().cpu().numpy().astype(np.float64))
    c, r = centre_and_size(np.asarray(points.points, dtype=np.float64))
    off, ratio = float(np.linalg.norm(c - centre)) / size, r / size
    sized = 0.5 <= ratio <= 2
    if off <= 1 and sized or sized and fitted:  # in the frame, or only moved and the fit took the pose
        return None
    where = (f"{name}: the points stand away from the training shapes' frame (centroid {off:.3g} of their size away, "
             f"{ratio:.3g}x their size): the point encoder reads them where they stand")
    if sized:
        return f"{where}, so give them in the training shapes' frame, or pass --fit surface, which fits their pose"
    return (f"{where}, and a fit moves them rigidly, with no scale: another unit? Rescale them by about {1 / ratio:.3g} "
            "to the training shapes' units" + ("" if off <= 1 or fitted else ", and --fit surface fits their pose"))


#: below this many held-out inputs, the confidence line says how few its percentiles rank among
FEW_HELD_OUT = 20
#: how many inputs' own confidence numbers a command prints (all of them go into its result's info)
SHOWN_INPUTS = 10


def _ranked_by_distance(found: dict) -> bool:
    """Whether :meth:`SpectralModel.confidence` ranked a spectrum by its code's distance, rho being
    unlearned (its ``note`` says so; a point cloud's note is of another kind, and has no residual)."""
    return found.get("reference") != "point clouds" and bool(found.get("note")) and found.get("cycle_residual") is not None


def _beyond_warning(name: str, found: dict, residual: str) -> str:
    """The one line for an input beyond the held-out 99th percentile: what lies beyond it, of what."""
    tail = "it lies outside what the model was trained on, and the answer may be far from the shape"
    if _ranked_by_distance(found):
        dist = found["latent_distance"]
        return (f"{name}: its code lies beyond the 99th percentile of the held-out spectra's distances to the training codes "
                f"(distance {dist:.3g}; rho is unlearned, so the cycle residual does not rank it): {tail}")
    if found.get("reference") != "point clouds":
        return f"{name}: pi and rho disagree on its spectrum beyond the 99th percentile of the held-out spectra (cycle residual {residual}): {tail}"
    def pct(key):  # a number that has none (rho gave no spectrum, no training codes) shows none
        v = found.get(f"{key}_percentile")
        return "" if v is None else f", percentile {v:.0f}"

    dist = "undefined" if found["latent_distance"] is None else f"{found['latent_distance']:.3g}"
    return (f"{name}: the point cloud lies beyond the 99th percentile of the held-out point clouds (code distance {dist}"
            f"{pct('latent_distance')}; cycle residual {residual}{pct('cycle_residual')}): {tail}")


def _docstring_parts(cls) -> tuple[str, dict[str, str]]:
    """A class docstring's text before its ``Parameters`` section, and each entry of it: ``name : text``
    on one line (hearshape's short form), or ``name`` alone with its text on the indented lines
    below (the NumPy form, for a longer text: a ``name : text`` line with more lines under it would
    give its first line to the type in jsonargparse's reading)."""
    doc = inspect.cleandoc(cls.__dict__.get("__doc__") or "")  # its own (inspect.getdoc would give Task's to a class without one)
    head, _, params = doc.partition("\nParameters\n----------\n")
    out: dict[str, str] = {}
    name = None
    for line in params.splitlines():
        if not line.strip():
            break
        if not line.startswith((" ", "\t")) and (" : " in line or line.strip().isidentifier()):
            name, _, text = line.partition(" : ")
            name = name.strip()
            out[name] = text.strip()
        elif name is not None:
            out[name] = (out[name] + " " + line.strip()).strip()
    return head.strip(), out


def _list_options(cls) -> set[str]:
    """Constructor options typed as lists: on the command line they take one or more values."""
    out = set()
    for name, hint in typing.get_type_hints(cls.__init__).items():
        args = (hint,) + typing.get_args(hint)
        if any(typing.get_origin(a) in (list, tuple) for a in args):
            out.add(name)
    return out


def _check_out_kind(cls, out) -> None:
    """Refuse an ``--out`` that the task's result cannot be written to (``Task.out_kind``)."""
    suffix = Path(str(out)).suffix.lower()
    if cls.out_kind == "shape":
        from hearshape.io import WRITES
        from hearshape.shapes import Mesh, PointCloud

        kind = {"mesh": Mesh, "points": PointCloud}.get(cls.out_shape)
        allowed = SHAPE_SUFFIXES if kind is None else WRITES[kind]
        if suffix not in allowed:
            what = {"mesh": "a mesh file", "points": "a point-cloud file"}.get(cls.out_shape, "a shape file")
            raise ShapeIOError(f"{out}: expected {what} ({', '.join(allowed)}) for the {cls.__name__} result"
                               + (f", {cls.out_text()}" if kind is None else ""))
    if cls.out_kind == "arrays" and suffix != ".npz":
        raise ShapeIOError(f"{out}: expected an .npz path for the {cls.__name__} result, {cls.out_text()}")


def check_folder(path) -> None:
    """Refuse, before any work, an output file whose folder does not exist or cannot be written (a
    read-only disk, no permission: found by writing a file there and removing it, since what the
    permission bits say is not what a read-only mount or an ACL does)."""
    import tempfile

    folder = Path(str(path)).parent
    if not folder.is_dir():
        raise ShapeIOError(f"{path}: its folder {folder} does not exist")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".hearshape-probe-")
    except OSError as exc:
        raise ShapeIOError(f"{path}: its folder {folder} cannot be written ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(probe)


FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def check_figure(path) -> None:
    """Refuse, before any work, a ``--figure`` that cannot be drawn to: its folder must exist and its
    suffix name an image format (:data:`FIGURE_SUFFIXES`; matplotlib draws by the suffix)."""
    p = Path(str(path))
    if p.suffix.lower() not in FIGURE_SUFFIXES:
        raise ShapeIOError(f"{path}: expected an image path ({', '.join(FIGURE_SUFFIXES)}) for a figure, got {p.suffix or 'no suffix'}")
    check_folder(p)


def _checking_hints(init):
    """A task's ``__init__`` that first checks its options against their simple type hints (numbers,
    flags, strings, choices, lists of them), as the command line does: in Python ``Match(refine="false")``
    was taken as True, and ``Isospectralize(stages=10)`` failed on a bare TypeError."""
    from hearshape.registry import check_hints, typed_signature

    signature = inspect.signature(init)

    @functools.wraps(init)
    def checked(self, *args, **kwargs):
        try:
            given = signature.bind(self, *args, **kwargs).arguments
        except TypeError:
            return init(self, *args, **kwargs)  # Python's own message for a missing or unknown option
        check_hints(type(self).__name__, init, given)  # `self` has no hint
        return init(self, *args, **kwargs)

    checked.checks_hints = True
    # an option without a hint shows and parses as the kind of its default on the command line too (jsonargparse
    # read it as "Union[int, Untyped]" and passed any string through); the class itself is left as it was
    checked.__signature__ = typed_signature(init)
    return checked


class Task(abc.ABC):
    """One application of a trained model (or of none, for baselines).

    Subclasses set ``command`` (the subcommand's name), ``needs_model`` (``"required"``, ``"optional"`` or
    ``"none"``) and ``out_help``, take their options in ``__init__`` (typed, documented in the
    NumPy docstring: the subcommand's options come from there), and implement ``__call__`` and
    :meth:`add_inputs` / :meth:`inputs`.
    """

    command: ClassVar[str]
    needs_model: ClassVar[str] = "required"
    #: whether the command offers ``--repair`` and ``--components`` for its input meshes: not where the
    #: result indexes the input's own vertices (a map, per-vertex labels), which repairing renumbers
    prepares_inputs: ClassVar[bool] = True
    #: what ``--components error`` (the default) does with an input mesh in several pieces: ``"spectrum"``,
    #: refused by the spectrum the command computes of it; ``"first"``, refused by the command before its
    #: work (one that computes no spectrum of it, such as a remesh); ``"whole"``, taken as it is (a
    #: command that works on any surface: sampling, scanning)
    pieces: ClassVar[Literal["spectrum", "first", "whole"]] = "spectrum"
    #: what ``--out`` receives, for its help; ``{mesh}`` and ``{points}`` stand for the suffixes those are written as
    out_help: ClassVar[str] = "the result (.ply)"
    #: what ``--out`` receives, so that a wrong path is refused before any work: ``"shape"`` (one
    #: shape file), ``"arrays"`` (an ``.npz``), or None where it depends on the inputs (one file or
    #: a folder); :meth:`Result.save` checks it again either way
    out_kind: ClassVar[Optional[str]] = None
    #: for ``out_kind = "shape"``, the kind of shape written (``"mesh"`` or ``"points"``), so that a
    #: refused ``--out`` lists the formats that shape is written as; None: any shape file
    out_shape: ClassVar[Optional[str]] = None
    #: the word of the sidecar its one-shape results write beside ``--out`` (:attr:`Result.sidecar`); None
    #: for a task whose results hold a shape alone (no arrays or info: no sidecar)
    sidecar: ClassVar[Optional[str]] = "result"
    #: the command line's default of a ``discretization`` option whose Python default is None, as a
    #: ``class_path``/``init_args`` dict, so that ``--discretization.OPTION VALUE`` alone refines it
    discretization_default: ClassVar[Optional[dict]] = None

    @abc.abstractmethod
    def __call__(self, model, *inputs) -> Result:
        """Run the task on shapes, spectra or codes; returns a Result."""

    def __init_subclass__(cls, **kwargs):
        # every task's __call__ takes its model as a SpectralModel, a checkpoint path or a registered
        # name, and says in words when it needs one and got none (or something else)
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is not None and not getattr(init, "checks_hints", False):
            cls.__init__ = _checking_hints(init)
        call = cls.__dict__.get("__call__")
        if call is None or getattr(call, "takes_model_names", False) or getattr(call, "__isabstractmethod__", False):
            return

        signature = inspect.signature(call)

        @functools.wraps(call)
        def checked(self, model, *inputs, **kw):
            try:  # the inputs as the task takes them: a missing or extra one in words, not a bare TypeError
                signature.bind(self, model, *inputs, **kw)
            except TypeError as exc:
                takes = ", ".join(str(p) for name, p in signature.parameters.items() if name != "self")
                raise InvalidOptionError(f"{type(self).__name__}: {exc}; it takes ({takes})") from None
            model = as_model(model, type(self))
            # a plugin's own bug, or a value that is no Result, in one line that names it
            return plugin_call(type(self), "__call__", lambda: call(self, model, *inputs, **kw), Result,
                               "a hearshape.task.Result (its shapes, arrays and info)")

        checked.takes_model_names = True
        cls.__call__ = checked

    @classmethod
    @abc.abstractmethod
    def add_inputs(cls, parser) -> None:
        """Add the subcommand's inputs (files) to a jsonargparse parser."""

    @classmethod
    @abc.abstractmethod
    def inputs(cls, cfg, model) -> tuple:
        """The parsed inputs, read, as the positional arguments of ``__call__`` after the model (None for
        a task run without one); spectrum files are checked against ``model.spectrum_spec`` here."""

    @classmethod
    def input_options(cls, cfg) -> dict:
        """Keyword arguments of ``__call__`` that come from the inputs (names of files, ...)."""
        return {}

    @classmethod
    def summary(cls) -> str:
        doc = (cls.__doc__ or "").strip().splitlines()
        return doc[0] if doc else cls.command

    # -- the command line -----------------------------------------------------------------------------

    @classmethod
    def options(cls) -> list[str]:
        return [p for p in inspect.signature(cls.__init__).parameters if p != "self"]

    @classmethod
    def parser(cls):
        """The subcommand's parser: ``--config``, the inputs, ``--model``, the constructor's options, ``--out``."""
        from jsonargparse import ActionConfigFile, ArgumentParser

        description, documented = _docstring_parts(cls)
        p = ArgumentParser(exit_on_error=False, description=description)
        p.add_argument("--config", action=ActionConfigFile, help="a YAML file (or string) of these options")
        cls.add_inputs(p)
        if cls.needs_model != "none":
            p.add_argument("--model", type=str if cls.needs_model == "required" else Optional[str], required=cls.needs_model == "required",
                           default=None, help="a checkpoint (.ckpt) or a model named in registry.yaml")
        p.add_class_arguments(cls, nested_key=None, fail_untyped=True)
        for group in p._action_groups:  # a class without a docstring: jsonargparse titles its group by repr
            if group.title and group.title.startswith("<class "):
                group.title = f"{cls.command} options"
        if cls.discretization_default is not None:
            p.set_defaults(discretization=cls.discretization_default)
        for action in p._actions:  # the options' help, from the docstring's Parameters
            if action.dest in documented:  # the whole text, whatever jsonargparse made of it
                action.help = documented[action.dest]
        if cls.prepares_inputs:
            p.add_argument("--repair", type=bool, nargs="?", const=True, default=False,
                           help="merge repeated vertices and drop degenerate faces of every input mesh first (hearshape.repair)")
            p.add_argument("--components", type=Literal["error", "largest"], default="error",
                           help="an input mesh in several pieces: refused (error), or its largest piece kept (largest)"
                           if cls.pieces != "whole" else "an input mesh in several pieces: taken whole (error, the default: this command needs no single "
                                "surface), or its largest piece kept (largest)")
        p.add_argument("--out", type=str, required=True, help=cls.out_text())
        p.add_argument("--overwrite", type=bool, nargs="?", const=True, default=False, help="replace --out if it exists")
        p.add_argument("--figure", type=Optional[str], default=None,
                       help="also draw the result to this PNG (or .pdf, .svg, .jpg), in a folder that exists")
        return p

    @classmethod
    def normalize_args(cls, args: list[str]) -> list[str]:
        """``--name a b c`` for a list option becomes ``--name [a, b, c]``, so lists read as they always did;
        ``--discretization.OPTION`` without ``--discretization NAME`` is refused in words where there is no
        default to refine (the model's own is known only once it is loaded)."""
        if "discretization" in cls.options() and cls.discretization_default is None:
            named = any(a == "--discretization" or a.startswith("--discretization=") for a in args)
            nested = [a for a in args if a.startswith("--discretization.") and not a.startswith("--discretization.help")]
            if nested and not named:
                raise InvalidOptionError(f"{nested[0].split('=')[0]} refines a discretization: name it first, "
                                         "--discretization NAME (hearshape list discretization)")
        lists = {f"--{n}" for n in _list_options(cls)}
        out, i = [], 0
        while i < len(args):
            out.append(args[i])
            if args[i] in lists and i + 1 < len(args) and not args[i + 1].lstrip().startswith("["):
                j = i + 1
                while j < len(args) and not args[j].startswith("--"):
                    j += 1
                out.append(json.dumps(args[i + 1:j]))
                i = j
                continue
            i += 1
        return out

    @classmethod
    def from_config(cls, cfg) -> Task:
        """The task built from parsed options (its constructor's arguments)."""
        return cls(**{name: cfg[name] for name in cls.options() if name in cfg})

    @classmethod
    def out_text(cls) -> str:
        """:attr:`out_help` with ``{mesh}`` and ``{points}`` as the suffixes those shapes are written as
        (:data:`hearshape.io.WRITES`), so that the help lists what ``--out`` takes."""
        from hearshape.io import WRITES
        from hearshape.shapes import Mesh, PointCloud

        return cls.out_help.replace("{mesh}", ", ".join(WRITES[Mesh])).replace("{points}", ", ".join(WRITES[PointCloud]))

    @classmethod
    def outputs(cls, cfg) -> list:
        """The paths the command writes, refused before any work when they exist."""
        return [cfg.out, cfg.figure]

    @classmethod
    def input_files(cls, cfg) -> list:
        """The shape files the command reads, where it reads one or more (their errors name them)."""
        return []

    @classmethod
    def input_names(cls, cfg, n: int) -> list:
        """What an error in preparing each of the ``n`` inputs calls it: its file, where
        :meth:`input_files` gives one per input (None for an input not given), else None for each."""
        files = cls.input_files(cfg)
        return [str(f) if f else None for f in files] if len(files) == n else [None] * n

    @classmethod
    def main(cls, cfg) -> int:
        """The command: refuse existing outputs, load the model, read the inputs, call, save, draw, print."""
        check_not_an_input(cfg, cls.outputs(cfg))
        check_free(*cls.outputs(cfg), overwrite=cfg.overwrite)
        check_not_a_sidecar(cfg.out)
        if cls.sidecar is not None and cls.out_kind != "arrays" and Path(str(cfg.out)).suffix.lower() in SHAPE_SUFFIXES:
            check_sidecar(cfg.out, cls.sidecar)  # before the work, as Result.save checks it again
        _check_out_kind(cls, cfg.out)
        check_folder(str(cfg.out).rstrip("/\\") or cfg.out)  # a file, or a folder of results: where it goes must exist
        if Path(str(cfg.out)).is_dir():  # a folder of results that is there already: it is written into too
            check_folder(Path(str(cfg.out)) / "result")
        if cfg.figure:
            check_figure(cfg.figure)
        task = cls.from_config(cfg)
        model = None
        if cls.needs_model != "none" and cfg.model:
            from hearshape.checkpoints import load_model

            model = load_model(cfg.model)
            suffix = Path(str(cfg.out)).suffix.lower()
            if cls.out_kind in ("shape", None) and suffix in SHAPE_SUFFIXES and getattr(model, "template_kind", None) == "mesh":
                from hearshape.io import WRITES
                from hearshape.shapes import Mesh

                if suffix not in WRITES[Mesh]:  # before the work: this model's answers are meshes
                    raise ShapeIOError(f"{cfg.out}: this model's answers are meshes, written as {', '.join(WRITES[Mesh])}; got {suffix}")
        # spectrum files are checked against the discretization the task reads with
        with model_discretization(model, task.discretization if getattr(cls.__call__, "reads_spectra", False) else None):
            inputs, options = cls.inputs(cfg, model), cls.input_options(cfg)
        files = [str(f) for f in cls.input_files(cfg) if f]
        try:
            if cls.prepares_inputs:
                inputs = tuple(_prepared_named(x, name, cfg, refuse_pieces=cls.pieces == "first")
                               for x, name in zip(inputs, cls.input_names(cfg, len(inputs))))
            result = task(model, *inputs, **options)
        except (InvalidShapeError, SpectrumError) as exc:  # a shape refused on its way: one input file, named
            if not cls.prepares_inputs:  # the way out a spectrum's error names is not this command's
                exc.args = (_without_mesh_flags(str(exc), cls.command), *exc.args[1:])
            if len(files) == 1 and files[0] not in str(exc):
                exc.args = (f"{files[0]}: {exc}", *exc.args[1:])
            raise
        from hearshape.io import atomic_path

        # the figure first, beside its place: a drawing that fails leaves no result, a save that fails no figure
        with atomic_path(cfg.figure, overwrite=cfg.overwrite) if cfg.figure else contextlib.nullcontext() as figure:
            if figure is not None:
                result.figure(figure, overwrite=True)  # the temporary file beside it
            result.save(cfg.out, overwrite=cfg.overwrite)
        print(result.message or f"{cfg.out}: {result.task} done")
        for line in result.warnings:
            print(f"hearshape: warning: {line}", file=sys.stderr)
        return 0
