"""Edit a spectrum and get the shape back: the function behind the interactive explorer."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError
from hearshape.task import (
    Result, Task, as_input, confidence_report, mesh_spectra, read_input, reads_spectra, resolve_optional_discretization,
    sidecar_path, template_shape,
)


class EditSpectrum(Task):
    """Scale bands of eigenvalues or set single ones, then ``D(pi(lam))``: milliseconds per edit.

    The input's spectrum (a mesh's own, a point cloud's rho(E(P)), or a spectrum as given) is edited
    and recovered. The edited spectrum must stay positive and ascending. The result holds the shape
    (``edited``) and the arrays ``eigenvalues`` (edited) and ``original``, written beside the mesh as
    ``NAME.spectrum.npz``.

    Parameters
    ----------
    scale : bands ``LO:HI*FACTOR`` (0-based, HI excluded, the zero eigenvalue already dropped), e.g. ``0:10*1.1``
    set : single eigenvalues ``INDEX=VALUE``, e.g. ``3=12.5``
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    """

    command = "edit-spectrum"
    out_kind = "shape"
    sidecar = "spectrum"
    out_help = "the shape (.ply, .obj, .off, .stl); its edited spectrum goes beside it (NAME.spectrum.npz)"

    def __init__(self, scale: Optional[list[str]] = None, set: Optional[list[str]] = None,  # noqa: A002
                 discretization: Optional[Discretization] = None):
        self.discretization = resolve_optional_discretization(discretization)
        self.scale = []
        for band, factor in parse_index_values(scale, "scale", "*", "LO:HI*FACTOR"):
            lo, colon, hi = band.partition(":")
            if not (colon and lo.strip().isdigit() and hi.strip().isdigit()):
                raise InvalidOptionError(f"scale: expected 'LO:HI*FACTOR', got {band!r}")
            self.scale.append((int(lo), int(hi), factor))
        self.set = []
        for i, value in parse_index_values(set, "set", "="):
            if not i.isdigit():
                raise InvalidOptionError(f"set: expected 'INDEX=VALUE', got {i!r}")
            self.set.append((int(i), value))

    def edit(self, evals: np.ndarray) -> np.ndarray:
        """The edited copy of a (k,) spectrum; an edit that breaks the order names the two eigenvalues."""
        lam = np.array(evals, dtype=np.float64)
        k = len(lam)
        for lo, hi, factor in self.scale:
            if not 0 <= lo < hi <= k:
                raise InvalidOptionError(f"a band should be lo:hi with 0 <= lo < hi <= {k}, got {lo}:{hi}")
            lam[lo:hi] *= factor
        for i, value in self.set:
            if not 0 <= i < k:
                raise InvalidOptionError(f"eigenvalue index should be in 0..{k - 1}, got {i}")
            lam[i] = value
        if np.any(lam <= 0):
            i = int(np.flatnonzero(lam <= 0)[0])
            raise InvalidOptionError(f"the edited spectrum should stay positive (the zero eigenvalue is dropped), but eigenvalue {i} "
                                     f"is now {lam[i]:.4g}; scale by a positive factor, or set a positive value")
        bad = np.flatnonzero(np.diff(lam) < 0)
        if bad.size:
            i = int(bad[0])
            raise InvalidOptionError(
                f"the edited spectrum should still ascend, but eigenvalue {i} ({lam[i]:.4g}) now exceeds eigenvalue "
                f"{i + 1} ({lam[i + 1]:.4g}); edit them together or choose a value between their neighbours"
            )
        return lam

    @reads_spectra
    def __call__(self, model, source) -> Result:
        original = model.spectrum_of(mesh_spectra(model, [as_input(source)])[0][0])
        lam = self.edit(original)
        shape = template_shape(model, model.recover(lam)[0])

        def draw(path):
            from hearshape.figures import shape_grid

            before = template_shape(model, model.recover(original)[0])
            shape_grid([before, shape], path, titles=["before the edit", "after"])

        # how far the edited spectrum lies from what the model knows: an edit beyond it gets an answer the decoder saturates
        info, line, warnings = confidence_report(model, [lam], ["the edited spectrum"])
        bands, values = len(self.scale), len(self.set)
        edited = f"edited {bands} band{'s' * (bands != 1)} and {values} eigenvalue{'s' * (values != 1)}"
        return Result("EditSpectrum", shapes={"edited": shape}, arrays={"eigenvalues": lam, "original": original},
                      sidecar=self.sidecar, draw=draw, info=info, warnings=warnings, message=f"{edited}\n{line}")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--mesh", type=Optional[str], default=None, help="the shape whose spectrum to edit")
        parser.add_argument("--spectrum", type=Optional[str], default=None, help="or a spectrum file (.npy, .npz, .json, .txt)")

    @classmethod
    def outputs(cls, cfg) -> list:
        if Path(cfg.out).suffix.lower() not in (".ply", ".obj", ".off", ".stl"):
            raise InvalidOptionError(f"--out should be a mesh file (.ply, .obj, .off, .stl), got {cfg.out!r}; the spectrum goes beside it")
        return [cfg.out, sidecar_path(Path(cfg.out), cls.sidecar), cfg.figure]

    @classmethod
    def input_files(cls, cfg) -> list:
        return [cfg.mesh]

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        if (cfg.mesh is None) == (cfg.spectrum is None):
            raise InvalidOptionError("give exactly one of --mesh FILE and --spectrum FILE")
        return (read_input(cfg.spectrum, model, spectrum=True) if cfg.spectrum else read_input(cfg.mesh, model),)


def parse_index_values(items, what: str, sep: str, form: str = "") -> list[tuple[str, float]]:
    """``["3=12.5", "0:10*1.1"]``-style options to (left, value) pairs, with a clear error that shows
    ``form`` (default ``INDEX<sep>VALUE``)."""
    if isinstance(items, str):
        items = [items]
    out = []
    for item in items or []:
        left, s, right = str(item).partition(sep)
        try:
            if not s:
                raise ValueError
            out.append((left.strip(), float(right)))
        except ValueError:
            raise InvalidOptionError(f"{what}: expected '{form or 'INDEX' + sep + 'VALUE'}', got {item!r}") from None
    return out
