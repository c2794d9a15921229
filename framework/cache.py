"""A content-addressed cache of spectra on disk, beside the math rather than inside it.

One ``.npz`` file per entry, named by the sha256 of the shape's content and the full configuration.
Each entry carries a checksum of its arrays; an entry that cannot be read or whose checksum does not
match is treated as missing (and replaced when recomputed). Writes go to a temporary file that is
renamed into place, so a reader never sees half an entry.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from hearshape.shapes import Shape
from hearshape.spectrum import Spectrum

__all__ = ["SpectrumCache", "spectrum_key", "CACHE_VERSION"]

CACHE_VERSION = 1
log = logging.getLogger(__name__)


def spectrum_key(shape: Shape, discretization, config: dict[str, Any]) -> str:
    """sha256 of the shape's content and everything that changes its spectrum."""
    cls = type(discretization)
    payload = {
        "version": CACHE_VERSION,
        "shape": shape.digest(),
        "discretization": f"{cls.__module__}.{cls.__qualname__}",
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
    """Spectra stored under ``root``, one file per key."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.npz"

    def get(self, key: str) -> Spectrum | None:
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
        except Exception as exc:  # a truncated, corrupt or foreign file: compute again
            log.warning("ignoring corrupt cache entry %s (%s)", path, exc)
            return None
        arrays["eigenvalues"].setflags(write=False)
        return Spectrum(
            eigenvalues=arrays["eigenvalues"],
            eigenvectors=arrays.get("eigenvectors"),
            vertices=arrays.get("vertices"),
            **info,
        )

    def put(self, key: str, spec: Spectrum) -> Path:
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"eigenvalues": spec.eigenvalues}
        if spec.eigenvectors is not None:
            arrays["eigenvectors"] = spec.eigenvectors
        if spec.vertices is not None:
            arrays["vertices"] = spec.vertices
        info = {
            k: getattr(spec, k)
            for k in ("discretization", "options", "k", "normalize", "n_vertices", "n_dofs", "area", "seconds")
        }
        meta = json.dumps(info, default=str)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
        os.close(fd)
        try:
            np.savez(tmp, meta=meta, checksum=_checksum(arrays, meta), **arrays)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return path
