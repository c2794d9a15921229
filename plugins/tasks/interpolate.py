"""Interpolation between shapes, in latent space or directly between spectra."""

from __future__ import annotations

from typing import Literal, Optional

import numpy as np

from hearshape.errors import InvalidOptionError
from hearshape.task import Task, check_positive, model_spectrum, add_model, check_free, template_mesh
from hearshape.training import load_model

SPACES = ("latent", "spectrum")


class Interpolate(Task):
    """Shapes between two inputs (a sequence) or among four (a bilinear grid), in latent space or between spectra.

    Inputs are meshes of any connectivity, point clouds (for a point-cloud model), or spectra (k,).
    ``space="latent"`` interpolates the codes ``pi(lam)``; ``space="spectrum"`` interpolates the
    eigenvalues and then applies pi. Either way D decodes, so the ends equal the inputs' recoveries.
    """

    command = "interpolate"

    def __init__(self, model, steps: int = 5, space: str = "latent"):
        if space not in SPACES:
            raise InvalidOptionError(f"space should be one of {SPACES}, got {space!r}")
        self.model = model
        self.steps = check_positive("steps", steps, 2)
        self.space = space

    def _spectrum(self, x) -> np.ndarray:
        if isinstance(x, np.ndarray) and x.ndim == 1:
            return self.model.check_spectrum(x)[0].astype(np.float64)
        return model_spectrum(self.model, x)

    def _decode(self, evals: np.ndarray, weights: np.ndarray) -> list:
        """Shapes for convex weights (n, m) of m input spectra (m, k)."""
        import torch

        m = self.model
        with torch.no_grad():
            if self.space == "spectrum":
                return [template_mesh(m, v) for v in m.recover(weights @ evals)]
            was = m.training
            m.eval()
            try:
                lam = torch.as_tensor(m.check_spectrum(evals))
                z = m.pi(m.transform(lam))
                out = m.decode(torch.as_tensor(weights, dtype=z.dtype) @ z).numpy().astype(np.float64)
            finally:
                m.train(was)
        return [template_mesh(m, v) for v in out]

    def __call__(self, a, b, c=None, d=None):
        """Two inputs: a list of ``steps`` shapes from a to b. Four: a ``steps x steps`` grid (a list of
        rows) with a, b, c, d at the corners (top-left, top-right, bottom-left, bottom-right)."""
        t = np.linspace(0, 1, self.steps)
        if c is None and d is None:
            evals = np.stack([self._spectrum(a), self._spectrum(b)])
            return self._decode(evals, np.stack([1 - t, t], axis=1))
        if c is None or d is None:
            raise InvalidOptionError("interpolate takes two inputs (a sequence) or four (a grid), got three")
        evals = np.stack([self._spectrum(x) for x in (a, b, c, d)])
        u, v = np.meshgrid(t, t)  # u across, v down
        w = np.stack([(1 - u) * (1 - v), u * (1 - v), (1 - u) * v, u * v], axis=-1).reshape(-1, 4)
        flat = self._decode(evals, w)
        return [flat[i * self.steps:(i + 1) * self.steps] for i in range(self.steps)]

    @classmethod
    def add_arguments(cls, parser) -> None:
        add_model(parser)
        parser.add_argument("shapes", nargs="+", help="2 shapes (a sequence) or 4 (a grid); meshes of any connectivity or point clouds")
        parser.add_argument("--steps", type=int, default=5, help="shapes along each side, ends included")
        parser.add_argument("--space", type=Literal["latent", "spectrum"], default="latent", help="interpolate codes or eigenvalues")
        parser.add_argument("--out", type=str, required=True, help="a new folder for the shapes (step_000.ply, ... or row_0_col_0.ply, ...)")
        parser.add_argument("--overwrite", type=bool, default=False, help="replace --out if it exists")
        parser.add_argument("--figure", type=Optional[str], default=None, help="also draw the sequence or grid to this PNG")

    @classmethod
    def run(cls, cfg) -> int:
        import re
        import shutil
        import tempfile
        from pathlib import Path

        from hearshape.errors import ShapeIOError

        from hearshape.io import save

        if len(cfg.shapes) not in (2, 4):
            raise InvalidOptionError(f"interpolate takes 2 shapes (a sequence) or 4 (a grid), got {len(cfg.shapes)}")
        out = Path(cfg.out)
        check_free(cfg.out, cfg.figure, overwrite=cfg.overwrite)
        if out.exists():  # replaced only when it is an earlier result of this command
            ours = re.compile(r"(step_\d+|row_\d+_col_\d+)\.ply")
            if not out.is_dir() or out.resolve() == Path.cwd().resolve() or any(not ours.fullmatch(f.name) for f in out.iterdir()):
                raise ShapeIOError(f"{out} holds other files than an earlier interpolation's; give a new folder as --out")
        task = cls(load_model(cfg.model), steps=cfg.steps, space=cfg.space)
        result = task(*cfg.shapes)
        grid = len(cfg.shapes) == 4
        # written into a new folder beside --out, which replaces --out only when every file is there
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
        try:
            names = []
            if grid:
                for i, row in enumerate(result):
                    for j, s in enumerate(row):
                        names.append(save(tmp / f"row_{i}_col_{j}.ply", s).name)
            else:
                for i, s in enumerate(result):
                    names.append(save(tmp / f"step_{i:03d}.ply", s).name)
            if out.exists():
                shutil.rmtree(out) if out.is_dir() else out.unlink()
            tmp.rename(out)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)
        if cfg.figure:
            from hearshape.figures import shape_grid

            shape_grid(result, cfg.figure)
        print(f"{out}: {len(names)} shapes ({'grid' if grid else 'sequence'}, {cfg.space} space)")
        return 0
