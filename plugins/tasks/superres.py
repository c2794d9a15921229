"""Super-resolution: a low-resolution mesh of any connectivity to the template's resolution."""

from __future__ import annotations

from hearshape.task import Task, as_shape, model_spectrum, add_model, add_out, check_free, template_mesh
from hearshape.training import load_model


class SuperResolution(Task):
    """A mesh of any resolution or connectivity in, the template-resolution mesh out, in correspondence with the training set.

    Its spectrum (the model's discretization, k and normalization), then ``D(pi(lam))``.
    """

    command = "superres"

    def __init__(self, model):
        self.model = model

    def __call__(self, shape):
        return template_mesh(self.model, self.model.recover(model_spectrum(self.model, as_shape(shape)))[0])

    @classmethod
    def add_arguments(cls, parser) -> None:
        add_model(parser)
        parser.add_argument("--mesh", type=str, required=True, help="the low-resolution mesh")
        add_out(parser, "the template-resolution mesh (.ply)")

    @classmethod
    def run(cls, cfg) -> int:
        from hearshape.io import save

        check_free(cfg.out, cfg.figure, overwrite=cfg.overwrite)
        low = as_shape(cfg.mesh)
        high = cls(load_model(cfg.model))(low)
        save(cfg.out, high, overwrite=cfg.overwrite)
        if cfg.figure:
            from hearshape.figures import shape_grid

            shape_grid([low, high], cfg.figure, titles=[f"input, {low.n_points} vertices", f"output, {high.n_points} vertices"])
        print(f"{cfg.out}: {high.n_points} vertices from {low.n_points}")
        return 0
