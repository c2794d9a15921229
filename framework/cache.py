"""A content-addressed cache of spectra on disk, beside the math rather than inside it.

One ``.npz`` file per entry, named by the sha256 of the shape's content and the full configuration,
holding named arrays and a JSON metadata dict; what they mean (a :class:`hearshape.spectrum.Spectrum`)
is the caller's business, so the cache knows nothing of spectra. Each entry carries a checksum of
its arrays and metadata; an entry that cannot be read or whose checksum does not match is treated as
missing (and replaced when recomputed). Writes go through :func:`hearshape.io.atomic_path`, a
temporary file renamed into place, so a reader never sees half an entry.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hearshape.io import atomic_path
from hearshape.shapes import Shape

__all__ = ["SpectrumCache", "spectrum_key", "code_digest", "CACHE_VERSION"]

CACHE_VERSION = 1
log = logging.getLogger(__name__)
# the modules of the core that every spectrum goes through; the discretization's own modules (its
# class and bases) join them in code_digest
SPECTRUM_MODULES = ("hearshape.eigen", "hearshape.fem", "hearshape.spectrum", "hearshape.shapes", "hearshape.discretization")


@functools.lru_cache(maxsize=None)
def code_digest(cls: type) -> str:
    """sha256 of the source of the code that computes ``cls``'s spectra: the modules of ``cls`` and
    its bases, and the core's :data:`SPECTRUM_MODULES`. It is part of every cache key, so a new
    version of that code (an upgrade of hearshape, an edit of one's own discretization) computes its
    spectra again instead of reading the old code's (joblib's ``Memory`` keys on a function's code
    alike). It reads the source as it is on disk when first asked in a process; a class without a
    module file (defined in a notebook) is keyed on its own source. The libraries a discretization
    calls (robust_laplacian, scipy) are not keyed: after upgrading them, pass ``cache=False`` once."""
    names = dict.fromkeys([*(c.__module__ for c in cls.__mro__ if c.__module__ not in ("builtins", "abc")), *SPECTRUM_MODULES])
    h = hashlib.sha256()
    for name in names:
        module = sys.modules.get(name) or importlib.import_module(name)  # loaded already: never run again
        try:
            source = inspect.getsource(module)
        except (OSError, TypeError):  # no file (a notebook's __main__, a frozen module): the class's own source
            try:
                source = inspect.getsource(cls) if name == cls.__module__ else name
            except (OSError, TypeError):
                source = name
        h.update(name.encode())
        h.update(source.encode())
    return h.hexdigest()


def spectrum_key(shape: Shape, discretization, config: dict[str, Any]) -> str:
    """sha256 of the shape's content and everything that changes its spectrum: the discretization,
    its options, the configuration, and the code that computes it (:func:`code_digest`)."""
    cls = type(discretization)
    payload = {
        "version": CACHE_VERSION,
        "shape": shape.digest(),
        "discretization": f"{cls.__module__}.{cls.__qualname__}",
        "code": code_digest(cls),
        "options": discretization.options,
        **{k: config[k] for k in ("k", "normalize", "eigenvectors", "components", "repair")},
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def _checksum(arrays: dict[str, np.ndarray], meta: str) -> str:
    h = hashlib.sha256(meta.encode())
    for name in sorted(arrays):
        h.update(name.encode())
        h.update(np.ascontiguousarray(arrays[name]).tobytes())
    return h.hexdigest()


class SpectrumCache:
    """Entries stored under ``root``, one file per key: named arrays and a JSON-ready metadata dict."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self.unwritable = False  # said once: a cache that cannot be written is skipped, never fatal

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.npz"

    def get(self, key: str) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
        """The arrays and metadata stored under ``key``, or None when missing, unreadable or corrupt."""
        path = self.path(key)
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = str(z["meta"])
                arrays = {n: z[n] for n in z.files if n not in ("meta", "checksum")}
                if str(z["checksum"]) != _checksum(arrays, meta):
                    raise ValueError("checksum mismatch")
            info = json.loads(meta)
        except Exception:  # a truncated, corrupt or foreign file: compute again
            log.warning("hearshape: warning: the cache entry %s cannot be read (truncated or not hearshape's); "
                        "computing it again", path)
            return None
        return arrays, info

    def writable(self) -> bool:
        """Whether entries can be written under ``root`` (the folder made if need be, a file written and removed)."""
        import tempfile

        try:
            self.root.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=self.root, prefix=".probe."):
                pass
        except OSError:
            return False
        return True

    def put(self, key: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path | None:
        """Store ``arrays`` (names other than ``meta`` and ``checksum``) and ``meta`` under ``key``,
        replacing what was there; None (and one warning per cache) where the folder cannot be written
        (a file in its place, no permission, a full disk): the answer is computed either way."""
        if {"meta", "checksum"} & set(arrays):
            raise ValueError(f"array names 'meta' and 'checksum' are the cache's own, got {sorted(arrays)}")
        path = self.path(key)
        text = json.dumps(meta, default=str)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path, overwrite=True) as tmp:
                np.savez(tmp, meta=text, checksum=_checksum(arrays, text), **arrays)
        except OSError as exc:
            if not self.unwritable:
                log.warning("hearshape: warning: the spectrum cache %s cannot be written (%s: %s); computing without it "
                            "(set HEARSHAPE_CACHE_DIR to a folder you can write, or pass --cache false)",
                            self.root, type(exc).__name__, exc.strerror or exc)
            self.unwritable = True
            return None
        return path
