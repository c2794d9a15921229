"""Interpolation between shapes, in latent space or directly between spectra."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional

import numpy as np

from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError
from hearshape.task import (
    Result, Task, as_input, check_positive, confidence_report, mesh_spectra, read_input, reads_spectra,
    resolve_optional_discretization, template_shape,
)

SPACES = ("latent", "spectrum")


class Interpolate(Task):
    """Shapes between two inputs (a sequence) or among four (a bilinear grid), in latent space or between spectra.

    Inputs are meshes of any connectivity, point clouds (for a point-cloud model), or spectra (k,).
    ``space="latent"`` interpolates the inputs' codes (the one rule: pi of a spectrum, E of a point
    cloud); ``space="spectrum"`` interpolates their spectra (rho(E(P)) for a point cloud) and then
    applies pi. D decodes either way, so the ends are the inputs' recoveries. Two inputs give
    ``step_000 ... step_{steps-1}``; four give ``row_I_col_J`` with a, b, c, d at the corners
    (top-left, top-right, bottom-left, bottom-right).

    Parameters
    ----------
    steps : shapes along each side, ends included
    space : interpolate latent codes or eigenvalues
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    """

    command = "interpolate"
    out_help = "a new folder for the shapes (step_000.ply, ... or row_0_col_0.ply, ...)"

    def __init__(self, steps: int = 5, space: Literal["latent", "spectrum"] = "latent",
                 discretization: Optional[Discretization] = None):
        self.discretization = resolve_optional_discretization(discretization)
        if space not in SPACES:
            raise InvalidOptionError(f"space should be one of {SPACES}, got {space!r}")
        self.steps = check_positive("steps", steps, 2)
        self.space = space

    def _decode(self, model, inputs: list, vertices: list, weights: np.ndarray) -> list:
        """Shapes for convex weights (n, m) of m inputs (meshes already their spectra, ``vertices`` their counts)."""
        import torch

        if self.space == "spectrum":
            evals = np.stack([model.spectrum_of(x) for x in inputs])  # (m, k)
            return [template_shape(model, v) for v in model.recover(weights @ evals)]
        z = torch.cat([model.code_of(x, v) for x, v in zip(inputs, vertices)])  # (m, d)
        out = model._eval(lambda: model.decode(torch.as_tensor(weights, dtype=z.dtype) @ z).cpu().numpy())
        return [template_shape(model, v.astype(np.float64)) for v in out]

    @reads_spectra
    def __call__(self, model, a, b, c=None, d=None, *, names: Optional[list[str]] = None) -> Result:
        inputs = [as_input(x) for x in (a, b, c, d) if x is not None]
        names = list(names) if names is not None else [f"input {i + 1}" for i in range(len(inputs))]
        inputs, vertices = mesh_spectra(model, inputs, names)  # one eigensolve a mesh, for the codes and the confidence
        t = np.linspace(0, 1, self.steps)
        if len(inputs) == 2:
            shapes = self._decode(model, inputs, vertices, np.stack([1 - t, t], axis=1))
            named = {f"step_{i:03d}": s for i, s in enumerate(shapes)}
            rows = [shapes]
        elif len(inputs) == 4 and c is not None and d is not None:
            u, v = np.meshgrid(t, t)  # u across, v down
            w = np.stack([(1 - u) * (1 - v), u * (1 - v), (1 - u) * v, u * v], axis=-1).reshape(-1, 4)
            flat = self._decode(model, inputs, vertices, w)
            rows = [flat[i * self.steps:(i + 1) * self.steps] for i in range(self.steps)]
            named = {f"row_{i}_col_{j}": s for i, row in enumerate(rows) for j, s in enumerate(row)}
        else:
            raise InvalidOptionError(f"interpolate takes two inputs (a sequence) or four (a grid), got {len(inputs)}")

        def draw(path):
            from hearshape.figures import shape_grid

            shape_grid(rows if len(rows) > 1 else rows[0], path)

        kind = "grid" if len(inputs) == 4 else "sequence"
        info, line, warnings = confidence_report(model, inputs, names[:len(inputs)], vertices)  # the ends' own, as recover gives them
        return Result("Interpolate", shapes=named, draw=draw, info=info, warnings=warnings,
                      message=f"{len(named)} shapes ({kind}, {self.space} space)\n{line}")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("shapes", nargs="+", help="2 shapes (a sequence) or 4 (a grid); meshes of any connectivity, point clouds or spectrum files")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        if len(cfg.shapes) not in (2, 4):
            raise InvalidOptionError(f"interpolate takes 2 shapes (a sequence) or 4 (a grid), got {len(cfg.shapes)}")
        return tuple(read_input(p, model) for p in cfg.shapes)

    @classmethod
    def input_options(cls, cfg) -> dict:
        names = [Path(p).stem for p in cfg.shapes]  # what a warning calls each input, as recover does
        return {"names": names if len(set(names)) == len(names) else [f"{i + 1}_{n}" for i, n in enumerate(names)]}

