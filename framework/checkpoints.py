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

__all__ = ["load_model", "register_model", "sha256"]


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
    import yaml

    from hearshape.model import read_checkpoint
    from hearshape.registry import registry_file

    path = Path(name_or_path)
    expected = None
    if path.suffix != ".ckpt" and not path.exists():
        reg_file = Path(registry_path) if registry_path else registry_file()
        models = (yaml.safe_load(reg_file.read_text()) or {}).get("models") or {} if reg_file.exists() else {}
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
    from hearshape.registry import registry_file

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise HearshapeError(f"a model name should be letters, digits, '_', '.' or '-', got {name!r}")
    reg_file = Path(registry_path) if registry_path else registry_file(writing=True)
    model = load_model(checkpoint)  # a clear error for anything that is not a hearshape checkpoint
    if model.spec is None:
        raise HearshapeError(f"{checkpoint}: this checkpoint carries no dataset or discretization (not trained on a hearshape dataset)")
    text = reg_file.read_text() if reg_file.exists() else ""
    models = dict((yaml.safe_load(text) or {}).get("models") or {})
    if name in models and not overwrite:
        raise HearshapeError(f"{reg_file}: a model named {name!r} is registered already; pass --overwrite true to replace it")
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
    models[name] = entry
    block = yaml.safe_dump({"models": models}, sort_keys=False)
    lines = text.splitlines(keepends=True)
    start = next((i for i, line in enumerate(lines) if re.match(r"models\s*:", line)), None)
    if start is None:
        new = text + ("" if not text or text.endswith("\n") else "\n") + block
    else:
        end = next((j for j in range(start + 1, len(lines)) if lines[j][:1] not in (" ", "\t", "\n", "")), len(lines))
        new = "".join(lines[:start]) + block + "".join(lines[end:])
    with atomic_path(reg_file, overwrite=True) as tmp:
        tmp.write_text(new)
    return entry
