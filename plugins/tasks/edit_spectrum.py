"""Edit a spectrum and get the shape back: the function behind an interactive explorer."""

from __future__ import annotations

from typing import Optional

import numpy as np

from hearshape.errors import InvalidOptionError
from hearshape.task import Task, model_spectrum, add_model, add_out, check_free, template_mesh, write_npz
from hearshape.training import load_model


class EditSpectrum(Task):
    """Scale bands of eigenvalues or set single ones, then ``D(pi(lam))``: milliseconds per edit.

    ``scale={(lo, hi): factor}`` multiplies eigenvalues ``lo..hi-1`` (0-based, the zero eigenvalue
    already dropped); ``set={i: value}`` replaces one. The edited spectrum must stay positive and
    ascending. Returns ``(shape, edited eigenvalues)``.
    """

    command = "edit-spectrum"

    def __init__(self, model):
        self.model = model

    def edit(self, evals, scale: dict | None = None, set: dict | None = None) -> np.ndarray:  # noqa: A002
        lam = np.array(self.model.check_spectrum(evals)[0], dtype=np.float64)
        k = len(lam)
        for (lo, hi), factor in (scale or {}).items():
            if not 0 <= lo < hi <= k:
                raise InvalidOptionError(f"a band should be lo:hi with 0 <= lo < hi <= {k}, got {lo}:{hi}")
            lam[lo:hi] *= float(factor)
        for i, value in (set or {}).items():
            if not 0 <= i < k:
                raise InvalidOptionError(f"eigenvalue index should be in 0..{k - 1}, got {i}")
            lam[i] = float(value)
        bad = np.flatnonzero(np.diff(lam) < 0)
        if bad.size:
            i = int(bad[0])
            raise InvalidOptionError(
                f"the edited spectrum should still ascend, but eigenvalue {i} ({lam[i]:.4g}) now exceeds eigenvalue "
                f"{i + 1} ({lam[i + 1]:.4g}); edit them together or choose a value between their neighbours"
            )
        self.model.check_spectrum(lam)  # still positive and finite, or a clear error
        return lam

    def __call__(self, source, scale: dict | None = None, set: dict | None = None):  # noqa: A002
        evals = source if isinstance(source, np.ndarray) and source.ndim == 1 else model_spectrum(self.model, source)
        lam = self.edit(evals, scale, set)
        return template_mesh(self.model, self.model.recover(lam)[0]), lam

    @classmethod
    def add_arguments(cls, parser) -> None:
        add_model(parser)
        parser.add_argument("--mesh", type=Optional[str], default=None, help="the shape whose spectrum to edit")
        parser.add_argument("--spectrum", type=Optional[str], default=None, help="or a spectrum file (JSON or NPZ)")
        parser.add_argument("--scale", nargs="+", type=str, default=None, help="bands LO:HI*FACTOR, e.g. '0:10*1.1'")
        parser.add_argument("--set", nargs="+", type=str, default=None, help="single eigenvalues I=VALUE, e.g. '3=12.5'")
        add_out(parser, "the shape (.ply); its edited spectrum goes beside it (NAME.spectrum.npz)")

    @classmethod
    def run(cls, cfg) -> int:
        from pathlib import Path

        from hearshape.task import read_spectrum
        from hearshape.io import save

        if (cfg.mesh is None) == (cfg.spectrum is None):
            raise InvalidOptionError("give exactly one of --mesh FILE and --spectrum FILE")
        scale = {}
        for band, factor in parse_index_values(cfg.scale, "--scale", "*"):
            lo, colon, hi = band.partition(":")
            if not (colon and lo.strip().isdigit() and hi.strip().isdigit()):
                raise InvalidOptionError(f"--scale: expected 'LO:HI*FACTOR', got {band!r}")
            scale[(int(lo), int(hi))] = factor
        set_ = {}
        for i, value in parse_index_values(cfg.set, "--set", "="):
            if not i.isdigit():
                raise InvalidOptionError(f"--set: expected 'INDEX=VALUE', got {i!r}")
            set_[int(i)] = value
        if Path(cfg.out).suffix.lower() not in (".ply", ".obj", ".off", ".stl"):
            raise InvalidOptionError(f"--out should be a mesh file (.ply, .obj, .off, .stl), got {cfg.out!r}; the spectrum goes beside it")
        npz = Path(cfg.out).with_suffix(".spectrum.npz")
        check_free(cfg.out, str(npz), cfg.figure, overwrite=cfg.overwrite)
        task = cls(load_model(cfg.model))
        if cfg.spectrum:
            from hearshape.task import check_spectrum_info

            original, info = read_spectrum(cfg.spectrum)
            check_spectrum_info(info, task.model, cfg.spectrum)
        else:
            original = model_spectrum(task.model, cfg.mesh)
        shape, lam = task(np.asarray(original, dtype=np.float64), scale, set_)
        save(cfg.out, shape, overwrite=cfg.overwrite)
        write_npz(npz, overwrite=cfg.overwrite, eigenvalues=lam, original=original)
        if cfg.figure:
            from hearshape.figures import shape_grid

            before = template_mesh(task.model, task.model.recover(original)[0])
            shape_grid([before, shape], cfg.figure, titles=["before the edit", "after"])
        print(f"{cfg.out}: edited {len(scale)} bands and {len(set_)} eigenvalues; spectrum in {npz}")
        return 0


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
