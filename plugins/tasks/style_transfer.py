"""Correspondence-free style transfer: the pose donor's code, moved until rho matches the style donor's spectrum."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError
from hearshape.task import (
    Result, Task, as_input, check_positive, confidence_report, mesh_spectra, reads_spectra, resolve_optional_discretization,
    template_shape,
)


class StyleTransfer(Task):
    """A pose donor and a style donor in, the pose donor with the style donor's intrinsic shape out.

    Starts from the pose donor's latent code ``z0`` (the one rule: pi of its spectrum on any
    connectivity, E(P) for a point cloud and a point-cloud model) and moves it by Adam to minimize
    ``|rho(z) - lam_style|^2`` in the model's spectrum units, then decodes. Neither donor needs the
    template's connectivity. ``info`` holds the spectral distance to the style donor before and after.

    Parameters
    ----------
    steps : Adam steps on the latent code
    lr : Adam's learning rate
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    """

    command = "style-transfer"
    out_kind = "shape"

    def __init__(self, steps: int = 300, lr: float = 1e-2, discretization: Optional[Discretization] = None):
        self.discretization = resolve_optional_discretization(discretization)
        self.steps = check_positive("steps", steps)
        if not lr > 0:
            raise InvalidOptionError(f"lr should be positive, got {lr}")
        self.lr = float(lr)

    @reads_spectra
    def __call__(self, model, pose, style, *, names: Optional[list[str]] = None) -> Result:
        import torch

        pose, style = as_input(pose), as_input(style)
        names = list(names) if names is not None else ["the pose donor", "the style donor"]
        read, vertices = mesh_spectra(model, [pose, style], names)  # one eigensolve a mesh, for the code, the target and the confidence
        z0 = model.code_of(read[0], vertices[0])  # (1, d)
        target = model.transform(torch.as_tensor(model.check_spectrum(model.spectrum_of(read[1]))))
        was = model.training
        model.eval()
        frozen = [p for p in model.parameters() if p.requires_grad]
        for p in frozen:
            p.requires_grad_(False)
        try:
            z = z0.clone().requires_grad_(True)
            opt = torch.optim.Adam([z], lr=self.lr)
            for _ in range(self.steps):
                opt.zero_grad()
                loss = ((model.rho(z) - target) ** 2).mean()
                loss.backward()
                opt.step()
            with torch.no_grad():
                before = float(((model.rho(z0) - target) ** 2).mean())
                after = float(((model.rho(z) - target) ** 2).mean())
                verts = model.decode(z)[0].cpu().numpy().astype(float)
        finally:
            for p in frozen:
                p.requires_grad_(True)
            model.train(was)
        shape = template_shape(model, verts)

        def draw(path):
            from hearshape.figures import shape_grid
            from hearshape.shapes import Shape

            shown = [(s, t) for s, t in ((pose, "pose donor"), (style, "style donor")) if isinstance(s, Shape)]
            shape_grid([s for s, _ in shown] + [shape], path, titles=[t for _, t in shown] + ["result"])

        # both donors' own: a code read far from the training codes, or a spectrum rho cannot reach, tells why a transfer fails
        info, line, warnings = confidence_report(model, read, names, vertices)
        return Result("StyleTransfer", shapes={"styled": shape}, draw=draw, warnings=warnings,
                      info={"spectral_distance_before": before, "spectral_distance_after": after, **info},
                      message=f"spectral distance to the style donor {before:.4g} -> {after:.4g}\n{line}")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--pose", type=str, required=True, help="the pose donor: a mesh of any connectivity, or a point cloud")
        parser.add_argument("--style", type=str, required=True, help="the style donor: a mesh of any connectivity (or a spectrum file)")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        from hearshape.task import read_input

        return (read_input(cfg.pose, model), read_input(cfg.style, model))

    @classmethod
    def input_options(cls, cfg) -> dict:
        return {"names": [f"{Path(cfg.pose).stem} (pose)", f"{Path(cfg.style).stem} (style)"]}  # what a warning calls each donor
