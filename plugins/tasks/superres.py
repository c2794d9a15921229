"""Super-resolution: a low-resolution mesh of any connectivity to the template's resolution."""

from __future__ import annotations

from typing import Optional

from hearshape.discretization import Discretization
from hearshape.task import (
    Result, Task, as_shape, confidence_report, reads_spectra, resolve_optional_discretization,
    template_shape,
)


class SuperResolution(Task):
    """A mesh of any resolution or connectivity in, the template-resolution mesh out, in correspondence with the training set.

    Its spectrum (the model's discretization, k and normalization), then ``D(pi(lam))``; a point
    cloud goes through the point encoder, ``D(E(P))``, as in every task.

    Parameters
    ----------
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    """

    command = "superres"
    out_kind = "shape"
    out_help = "the template-resolution mesh (.ply)"

    def __init__(self, discretization: Optional[Discretization] = None):
        self.discretization = resolve_optional_discretization(discretization)

    @reads_spectra
    def __call__(self, model, shape) -> Result:
        from hearshape.shapes import Contour, Mesh

        low = as_shape(shape)
        spectral = isinstance(low, (Mesh, Contour))
        given = model.spectrum_of(low) if spectral else low  # one eigensolve, for the answer and its confidence
        vertices = low.n_points if spectral else None  # how coarse it is, for a model that reads it
        high = template_shape(model, model.shape_of(given, vertices))

        def draw(path):
            from hearshape.figures import shape_grid

            shape_grid([low, high], path, titles=[f"input, {low.n_points} vertices", f"output, {high.n_points} vertices"])

        info, line, warnings = confidence_report(model, [given], ["input"], [vertices])
        return Result("SuperResolution", shapes={"high": high}, draw=draw, info=info, warnings=warnings,
                      message=f"{high.n_points} vertices from {low.n_points}\n{line}")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--mesh", type=str, required=True, help="the low-resolution mesh (or a point cloud, for a point-cloud model)")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        return (as_shape(cfg.mesh),)
