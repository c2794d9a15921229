"""Trained models on disk: reading a checkpoint (no Lightning), and the ``models`` table of registry.yaml.

``load_model`` takes a checkpoint path or a registered name, checks a registered file's sha256, and
returns a :class:`hearshape.model.SpectralModel` in eval mode: plain ``torch.load`` and the model's
own classes, so ``hearshape recover`` and the tasks start without importing Lightning.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from hearshape.errors import HearshapeError, ShapeIOError, UnknownComponentError

__all__ = ["check_ckpt_path", "ckpt_hyperparameters", "load_model", "read_ckpt", "register_model", "sha256"]

#: the names Lightning resolves itself for ``--ckpt_path``
LIGHTNING_CKPT_NAMES = ("last", "best", "hpc", "registry")


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_model(name_or_path: str | os.PathLike, *, registry_path: str | os.PathLike | None = None):
    """A trained SpectralModel, in eval mode, from a checkpoint path or a name in registry.yaml.

    A registered model's file is checked against its sha256; a mismatch or an unreadable file is a
    clear error.
    """
    from hearshape.model import read_checkpoint
    from hearshape.registry import read_registry, registry_file

    if not isinstance(name_or_path, (str, os.PathLike)):
        raise HearshapeError(f"load_model takes a checkpoint's path or a registered model's name, got a {type(name_or_path).__name__}")
    path = Path(name_or_path)
    expected = None
    if path.suffix != ".ckpt" and not path.exists():
        reg_file = Path(registry_path) if registry_path else registry_file()
        models = read_registry(reg_file)["models"]
        if str(name_or_path) not in models:
            known = ", ".join(sorted(models)) or "(none)"
            raise UnknownComponentError(
                f"no model named {str(name_or_path)!r} in {reg_file} and no such checkpoint file; registered models: {known}"
            )
        entry = models[str(name_or_path)]
        path = Path(entry["file"])
        if not path.is_absolute():
            path = reg_file.parent / path
        expected = entry.get("sha256")
        if expected is not None and not (isinstance(expected, str) and re.fullmatch(r"[0-9a-f]{64}", expected)):
            raise HearshapeError(
                f"{reg_file}: model {str(name_or_path)!r} has sha256 {expected!r}; expected 64 hex digits, quoted in YAML"
            )
    if not path.exists():
        raise ShapeIOError(f"{path}: no such checkpoint")
    if expected and sha256(path) != expected:
        raise HearshapeError(f"{path}: sha256 {sha256(path)} does not match the registry's {expected}; the file changed or is corrupt")
    return read_checkpoint(path)


def register_model(name: str, checkpoint: str | os.PathLike, *, registry_path: str | os.PathLike | None = None,
                   overwrite: bool = False) -> dict:
    """Add a trained model to registry.yaml's ``models``: its file, sha256, dataset, discretization and k.

    The file is stored relative to the registry when it lies under the registry's folder. An existing
    name is replaced only with ``overwrite``; the rest of the file, comments included, is kept.
    """
    import yaml

    from hearshape.io import atomic_path
    from hearshape.registry import read_registry, registry_file

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise HearshapeError(f"a model name should be letters, digits, '_', '.' or '-', got {name!r}")
    reg_file = Path(registry_path) if registry_path else registry_file(writing=True)
    models = dict(read_registry(reg_file)["models"])  # a malformed file: one line, and it stays as it is
    model = load_model(checkpoint)  # a clear error for anything that is not a hearshape checkpoint
    if model.spec is None:
        raise HearshapeError(f"{checkpoint}: this checkpoint carries no dataset or discretization (not trained on a hearshape dataset)")
    text = reg_file.read_text() if reg_file.exists() else ""
    if name in models and not overwrite:
        raise HearshapeError(f"{reg_file}: a model named {name!r} is registered already; pass overwrite=True (CLI: --overwrite true) to replace it")
    ckpt = Path(checkpoint).resolve()
    try:
        file = str(ckpt.relative_to(reg_file.resolve().parent))
    except ValueError:
        file = str(ckpt)
    entry = {
        "file": file,
        "sha256": sha256(ckpt),
        "dataset": model.dataset,
        "discretization": model.spec.config(),
        "normalize": model.spec.normalize,
        "k": model.k,
        "n_vertices": model.n_vertices,
        "encoder": type(model.encoder).__name__,
    }
    new = _with_model(text, name, entry)
    try:
        kept = yaml.safe_load(new)["models"] == {**models, name: entry}
    except yaml.YAMLError:
        kept = False
    if not kept:  # a layout the line edit does not know: the models block written anew
        new = _with_model(text, name, entry, keep_entries=False)
    with atomic_path(reg_file, overwrite=True) as tmp:
        tmp.write_text(new)
    return entry


def _with_model(text: str, name: str, entry: dict, *, keep_entries: bool = True) -> str:
    """registry.yaml's text with ``models[name] = entry``, every other line as it was.

    The entry replaces the lines of an entry of that name, or follows the last entry; only a
    ``models:`` in flow style (``models: {}``) or empty is written anew, as a block.
    """
    import yaml

    lines = text.splitlines(keepends=True)
    root = yaml.compose(text) if text.strip() else None
    found = [(k, v) for k, v in root.value if k.value == "models"] if isinstance(root, yaml.MappingNode) else []
    if not found:
        block = yaml.safe_dump({"models": {name: entry}}, sort_keys=False)
        return text + ("" if not text or text.endswith("\n") else "\n") + block
    key, value = found[0]
    entries = value.value if isinstance(value, yaml.MappingNode) and not value.flow_style else []
    if not entries or not keep_entries:  # written anew, as a block (a flow mapping holds no comments to keep)
        current = yaml.safe_load(text)["models"] or {}
        block = yaml.safe_dump({"models": {**current, name: entry}}, sort_keys=False)
        return _joined(lines[:key.start_mark.line], block, lines[_last_line(lines, key.start_mark.line, value.end_mark) + 1:])
    indent = " " * entries[0][0].start_mark.column
    own = "".join(indent + line + "\n" for line in yaml.safe_dump({name: entry}, sort_keys=False).splitlines())
    same = [(k, v) for k, v in entries if k.value == name]
    if same:
        k, v = same[0]
        first, last = k.start_mark.line, _last_line(lines, k.start_mark.line, v.end_mark)
    else:
        first = last = _last_line(lines, entries[-1][0].start_mark.line, entries[-1][1].end_mark)
        first += 1
    return _joined(lines[:first], own, lines[last + 1:])


def _joined(before: list[str], block: str, after: list[str]) -> str:
    head = "".join(before)
    return head + ("\n" if head and not head.endswith("\n") else "") + block + "".join(after)


def _last_line(lines: list[str], first: int, end) -> int:
    """The last line of a YAML node that starts on line ``first`` and whose parser mark ends at ``end``:
    the mark of a block node stands at the next token, past the comments and blank lines that follow."""
    last = end.line if end.line < len(lines) and lines[end.line][:end.column].strip() else end.line - 1
    while last > first and lines[last].strip()[:1] in ("", "#"):
        last -= 1
    return last


def read_ckpt(path: str | os.PathLike) -> dict:
    """A Lightning checkpoint's contents, or one line that says why not (``--ckpt_path`` in the message).

    hearshape's checkpoints carry their networks' classes, so they load as :func:`hearshape.model.read_checkpoint`
    loads them (``weights_only=False``: a checkpoint is trusted like the code that trains it).
    """
    import torch

    where = f"--ckpt_path {path}"
    if not Path(path).is_file():
        raise ShapeIOError(f"{where}: no such checkpoint file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise ShapeIOError(f"{where}: not a readable checkpoint ({type(exc).__name__})") from None
    if not isinstance(ckpt, dict) or not isinstance(ckpt.get("state_dict"), dict):
        raise ShapeIOError(f"{where}: not a Lightning checkpoint (no state_dict)")
    return ckpt


def ckpt_hyperparameters(ckpt: dict) -> dict:
    """The model options a checkpoint was trained with, as a config would give them: network classes
    (what ``hearshape demo`` and the Python API store) as ``class_path`` entries, unset networks left
    to the config."""
    out = {}
    for key, value in dict(ckpt.get("hyper_parameters") or {}).items():
        if key == "_instantiator" or value is None:
            continue
        out[key] = {"class_path": f"{value.__module__}.{value.__qualname__}"} if isinstance(value, type) else value
    return out


def check_ckpt_path(path: str | os.PathLike, model, datamodule=None, ckpt: dict | None = None) -> list[str]:
    """Refuse, in one line, a ``--ckpt_path`` that Lightning would fail on with a traceback; return the
    warnings to print (a checkpoint whose spectra differ from the data's).

    Lightning's own checks come late and long: a missing file, a file that is not a checkpoint, or a
    checkpoint of other networks (another k, latent size or width) end in a FileNotFoundError, an
    unpickling error or a ``size mismatch`` traceback. Here they are a :class:`ShapeIOError` or a
    :class:`HearshapeError` that names the file and, for other networks, the first parameter that
    differs and how to get the networks that fit (the config of the run that wrote it). ``ckpt``: the
    file's contents where they were read already (:func:`read_ckpt`).
    """
    where = f"--ckpt_path {path}"
    ckpt = read_ckpt(path) if ckpt is None else ckpt
    state = ckpt["state_dict"]
    own = model.state_dict()
    wrong = [(k, tuple(state[k].shape), tuple(v.shape)) for k, v in own.items()
             if k in state and hasattr(state[k], "shape") and tuple(state[k].shape) != tuple(v.shape)]
    missing = [k for k in own if k not in state]
    if wrong or missing:
        what = (f"{wrong[0][0]} is {wrong[0][1]} in the checkpoint and {wrong[0][2]} here" if wrong
                else f"it has no {missing[0]}")
        more = len(wrong) + len(missing) - 1
        raise HearshapeError(
            f"{where}: its networks do not fit the model this command builds: {what}"
            + (f" (and {more} more)" if more > 0 else "")
            + "; give the config the checkpoint was trained with (config.yaml in its run folder)"
        )
    warnings = []
    meta = ckpt.get("hearshape") or {}
    if datamodule is not None and meta.get("spectrum") and hasattr(datamodule, "discretization"):
        from hearshape.model import SpectrumSpec

        trained = SpectrumSpec.from_dict(meta["spectrum"])
        d = datamodule.discretization
        here = SpectrumSpec(d.name, dict(d.options), datamodule.k, datamodule.normalize)
        if here != trained:
            warnings.append(f"{where} was trained on {trained.describe()} spectra and this data computes "
                            f"{here.describe()} ones: its errors here measure that change too")
    return warnings
