"""Correspondence-free style transfer: the pose donor's code, moved until rho matches the style donor's spectrum."""

from __future__ import annotations

import numpy as np

from hearshape.errors import InvalidOptionError
from hearshape.task import Task, as_shape, check_positive, model_spectrum, add_model, add_out, check_free, template_mesh
from hearshape.training import load_model


class StyleTransfer(Task):
    """A pose donor and a style donor in, the pose donor with the style donor's intrinsic shape out.

    Starts from the pose donor's latent code ``z0 = pi(lam_pose)`` (its spectrum on any connectivity;
    ``E(P)`` for a point cloud and a point-cloud model) and moves it by Adam, ``steps`` steps at
    ``lr``, to minimize ``|rho(z) - lam_style|^2`` in the model's spectrum units, then decodes.
    Neither donor needs the template's connectivity. Returns ``(shape, info)`` with the spectral
    distance to the style donor before and after.
    """

    command = "style-transfer"

    def __init__(self, model, steps: int = 300, lr: float = 1e-2):
        self.model = model
        self.steps = check_positive("steps", steps)
        if not lr > 0:
            raise InvalidOptionError(f"lr should be positive, got {lr}")
        self.lr = float(lr)

    def _code(self, donor):
        import torch

        from hearshape.shapes import PointCloud

        m = self.model
        shape = as_shape(donor) if not isinstance(donor, np.ndarray) else donor
        if isinstance(shape, PointCloud) and m.point_input:
            x = torch.tensor(np.array(shape.points), dtype=torch.float32)[None]
            return m.encode(x)
        lam = shape if isinstance(shape, np.ndarray) else model_spectrum(m, shape)
        return m.pi(m.transform(torch.as_tensor(m.check_spectrum(lam))))

    def __call__(self, pose, style):
        import torch

        m = self.model
        was = m.training
        m.eval()
        try:
            with torch.no_grad():
                z0 = self._code(pose)
                target_evals = style if isinstance(style, np.ndarray) else model_spectrum(m, style)
                target = m.transform(torch.as_tensor(m.check_spectrum(target_evals)))
            z = z0.clone().requires_grad_(True)
            opt = torch.optim.Adam([z], lr=self.lr)
            for p in m.parameters():
                p.requires_grad_(False)
            try:
                for _ in range(self.steps):
                    opt.zero_grad()
                    loss = ((m.rho(z) - target) ** 2).mean()
                    loss.backward()
                    opt.step()
            finally:
                for p in m.parameters():
                    p.requires_grad_(True)
            with torch.no_grad():
                before = float(((m.rho(z0) - target) ** 2).mean())
                after = float(((m.rho(z) - target) ** 2).mean())
                verts = m.decode(z)[0].numpy().astype(np.float64)
        finally:
            m.train(was)
        return template_mesh(m, verts), {"spectral_distance_before": before, "spectral_distance_after": after}

    @classmethod
    def add_arguments(cls, parser) -> None:
        add_model(parser)
        parser.add_argument("--pose", type=str, required=True, help="the pose donor: a mesh of any connectivity, or a point cloud")
        parser.add_argument("--style", type=str, required=True, help="the style donor: a mesh of any connectivity")
        parser.add_argument("--steps", type=int, default=300, help="Adam steps on the latent code")
        parser.add_argument("--lr", type=float, default=1e-2, help="Adam's learning rate")
        add_out(parser, "the result (.ply)")

    @classmethod
    def run(cls, cfg) -> int:
        from hearshape.io import save

        check_free(cfg.out, cfg.figure, overwrite=cfg.overwrite)
        task = cls(load_model(cfg.model), steps=cfg.steps, lr=cfg.lr)
        pose, style = as_shape(cfg.pose), as_shape(cfg.style)
        shape, info = task(pose, style)
        save(cfg.out, shape, overwrite=cfg.overwrite)
        if cfg.figure:
            from hearshape.figures import shape_grid

            shape_grid([pose, style, shape], cfg.figure, titles=["pose donor", "style donor", "result"])
        print(f"{cfg.out}: spectral distance to the style donor {info['spectral_distance_before']:.4g} -> "
              f"{info['spectral_distance_after']:.4g}")
        return 0
