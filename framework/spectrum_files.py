"""Spectrum files: reading every common way eigenvalues are stored, and writing hearshape's own.

| extension | holds |
|---|---|
| .npy | a (k,) array (one spectrum) or (n, k) (n spectra) |
| .npz | ``eigenvalues`` (k,) or (n, k), with ``config`` (JSON) as ``hearshape spectrum --out`` writes; or a single array |
| .json .jsonl | JSON lines as ``hearshape spectrum --format json`` writes (objects with ``eigenvalues``), or one JSON value: a list of numbers, a list of lists, or an object with ``eigenvalues`` |
| .txt .csv | one value per line |

Anything else, or a file whose content is not a spectrum, is a :class:`ShapeIOError` that says what
was expected and what came.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from hearshape.errors import ShapeIOError

__all__ = ["SPECTRUM_SUFFIXES", "read_spectra", "read_spectrum", "is_spectrum_file", "write_spectra"]

SPECTRUM_SUFFIXES = (".npy", ".npz", ".json", ".jsonl", ".txt", ".csv")
#: how a binary format's files begin: NumPy's magic string; a zip archive's first entry, or its end when it holds none
_MAGIC = {".npy": ((b"\x93NUMPY",), "a NumPy .npy file"), ".npz": ((b"PK\x03\x04", b"PK\x05\x06"), "a NumPy .npz file (a zip archive)")}


def _begins_as(p: Path, ext: str) -> bool:
    with open(p, "rb") as f:
        head = f.read(8)
    return head.startswith(_MAGIC[ext][0])


def _check(p: Path, evals, what: str) -> np.ndarray:
    try:
        a = np.asarray(evals, dtype=np.float64)
    except (TypeError, ValueError):
        raise ShapeIOError(f"{p}: expected numbers in {what}, got {str(evals)[:60]!r}") from None
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] == 0 or a.shape[0] == 0:
        raise ShapeIOError(f"{p}: expected a spectrum (k,) or spectra (n, k) in {what}, got shape {np.shape(evals)}")
    if not np.all(np.isfinite(a)):
        raise ShapeIOError(f"{p}: the eigenvalues in {what} hold NaN or inf")
    return a


def _json_records(p: Path, text: str) -> list[Any]:
    try:
        return [json.loads(text)]
    except json.JSONDecodeError:
        pass
    try:
        return [json.loads(line) for line in text.splitlines() if line.strip()]
    except json.JSONDecodeError as exc:
        raise ShapeIOError(f"{p}: not JSON or JSON lines ({exc})") from None


def read_spectra(path: str | os.PathLike) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """All spectra of a file, (n, k), and per spectrum what is known of its making (discretization, k, ...)."""
    p = Path(path)
    if not p.exists():
        raise ShapeIOError(f"{p}: no such file")
    if p.is_dir():
        raise ShapeIOError(f"{p}: is a folder, expected a spectrum file")
    ext = p.suffix.lower()
    if ext not in SPECTRUM_SUFFIXES:
        raise ShapeIOError(f"{p}: unknown spectrum format {ext or '(no extension)'}; expected one of {', '.join(SPECTRUM_SUFFIXES)}")
    if p.stat().st_size == 0:
        raise ShapeIOError(f"{p}: file is empty; expected a spectrum")
    if ext in _MAGIC and not _begins_as(p, ext):
        raise ShapeIOError(f"{p}: not {_MAGIC[ext][1]} (it does not begin as one does); a file cut short, or of another format")
    try:
        if ext == ".npy":
            return _check(p, np.load(p, allow_pickle=False), "the array"), []
        if ext == ".npz":
            with np.load(p, allow_pickle=False) as z:
                if "eigenvalues" in z.files:
                    evals = _check(p, z["eigenvalues"], "'eigenvalues'")
                    info = json.loads(str(z["config"])) if "config" in z.files else {}
                    paths = [str(x) for x in np.atleast_1d(z["paths"])] if "paths" in z.files else []
                    infos = [dict(info) for _ in evals]
                    if len(paths) == len(evals):
                        infos = [{**i, "path": path} for i, path in zip(infos, paths)]
                    if "n_vertices" in z.files and len(np.atleast_1d(z["n_vertices"])) == len(evals):
                        infos = [{**i, "n_vertices": int(n)} for i, n in zip(infos, np.atleast_1d(z["n_vertices"]))]
                    return evals, infos
                if len(z.files) == 1:
                    return _check(p, z[z.files[0]], f"{z.files[0]!r}"), []
                raise ShapeIOError(f"{p}: expected an array 'eigenvalues' (or a single array), got {sorted(z.files)}")
        if ext in (".json", ".jsonl"):
            records = _json_records(p, p.read_text())
            if len(records) == 1 and isinstance(records[0], list) and records[0] and isinstance(records[0][0], (list, dict)):
                records = records[0]  # one JSON list of spectra
            evals, infos = [], []
            for r in records:
                if isinstance(r, dict):
                    if "eigenvalues" not in r:
                        raise ShapeIOError(f"{p}: expected objects with 'eigenvalues', got keys {sorted(r)}")
                    evals.append(r["eigenvalues"])
                    infos.append({k: v for k, v in r.items() if k != "eigenvalues"})
                else:
                    evals.append(r)
                    infos.append({})
            if len({len(np.atleast_1d(e)) for e in evals}) > 1:
                raise ShapeIOError(f"{p}: its spectra have different lengths {sorted({len(e) for e in evals})}")
            return _check(p, evals, "the JSON"), infos
        # text: one value per line
        rows = [line.split("#", 1)[0].strip() for line in p.read_text().splitlines()]
        rows = [r for r in rows if r]
        if any(len(r.replace(",", " ").split()) != 1 for r in rows):
            raise ShapeIOError(f"{p}: expected one eigenvalue per line, got a line {next(r for r in rows if len(r.split()) != 1)!r}")
        return _check(p, [float(r.rstrip(",")) for r in rows], "the text"), []
    except ShapeIOError:
        raise
    except (OSError, ValueError, UnicodeDecodeError, EOFError, zipfile.BadZipFile) as exc:  # cut short, or another format
        raise ShapeIOError(f"{p}: cannot read as a {ext[1:]} spectrum file: {type(exc).__name__}: {exc}") from None


def read_spectrum(path: str | os.PathLike, index: int | None = 0) -> tuple[np.ndarray, dict[str, Any]]:
    """One spectrum of a file, (k,), and what is known of its making; ``index`` None: the file's only
    one (a file of several is refused, never read as its first)."""
    evals, infos = read_spectra(path)
    if index is None:
        if len(evals) > 1:
            raise ShapeIOError(f"{path}: holds {len(evals)} spectra; expected one here. Give the one you mean a file of its own "
                               "(hearshape spectrum SHAPE --out one.npz), or in Python read it with "
                               "hearshape.spectrum_files.read_spectrum(path, index); hearshape recover --spectrum "
                               "reads them all (--index I for one)")
        index = 0
    if not -len(evals) <= index < len(evals):
        raise ShapeIOError(f"{path}: holds {len(evals)} spectra, index {index} is out of range")
    return evals[index], (infos[index] if infos else {})


def is_spectrum_file(path: str | os.PathLike) -> bool:
    """Whether a file holds spectra rather than a shape: JSON, an NPZ with 'eigenvalues' (or one 1-D array), an NPY of
    one dimension (or of two, other than the (N, 3) points and (N, 2) contours), or text of one value
    per line. ``--spectrum FILE`` reads a file as spectra whatever this says."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext in (".json", ".jsonl"):
        return True
    try:
        if ext == ".npz":
            with np.load(p, allow_pickle=False) as z:
                return "eigenvalues" in z.files or (len(z.files) == 1 and z[z.files[0]].ndim == 1)
        if ext == ".npy":
            a = np.load(p, mmap_mode="r", allow_pickle=False)  # (N, 3) and (N, 2) are points and contours
            return a.ndim == 1 or (a.ndim == 2 and a.shape[1] not in (2, 3))
        if ext in (".txt", ".csv"):
            rows = [r.split("#", 1)[0].strip() for r in p.read_text().splitlines()]
            rows = [r for r in rows if r]
            return bool(rows) and all(len(r.replace(",", " ").split()) == 1 for r in rows)
    except (OSError, ValueError, UnicodeDecodeError, EOFError, zipfile.BadZipFile):
        return False
    return False


def write_spectra(path: str | os.PathLike, results: list, names: list[str], config: dict[str, Any], *,
                  overwrite: bool = False) -> Path:
    """Spectra (a list of :class:`hearshape.Spectrum`) to hearshape's NPZ, atomically: ``paths``,
    ``eigenvalues`` (n, k), ``n_vertices``, ``n_dofs``, ``area``, ``seconds`` and ``config`` (JSON)."""
    from hearshape.io import atomic_path

    with atomic_path(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as f:
            np.savez(
                f,
                paths=np.array(names),
                eigenvalues=np.stack([r.eigenvalues for r in results]),
                n_vertices=np.array([r.n_vertices for r in results]),
                n_dofs=np.array([r.n_dofs for r in results]),
                area=np.array([r.area for r in results]),
                seconds=np.array([r.seconds for r in results]),
                config=json.dumps(config),
            )
    return Path(path)
