"""Super-resolution: a low-resolution mesh of any connectivity to the template's resolution."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional

from hearshape.discretization import Discretization
from hearshape.shapes import PointCloud
from hearshape.task import (
    Result, Task, as_shape, confidence_report, frame_warning, mesh_spectra, partial_fit_warning, reads_spectra,
    resolve_optional_discretization, template_shape,
)


class SuperResolution(Task):
    """A mesh of any resolution or connectivity in, the template-resolution mesh out, in correspondence with the training set.

    Its spectrum (the model's discretization, k and normalization), then ``D(pi(lam))``; a point
    cloud goes through the point encoder, ``D(E(P))``, as in every task. With ``fit="surface"`` that
    answer is the start of a fit of the decoder's code to the input's own surface
    (:func:`hearshape.surface_fit.fit_surface`): the input may come from any remesher, in any pose,
    and the answer stays in the template's frame and connectivity.

    Parameters
    ----------
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    fit : ``"none"``: the one forward pass, ``D(pi(lam))`` (the paper's); ``"surface"``: then fit the
        decoder's code and the input's pose to the input's surface (a mesh, or a scan's points), which
        undoes what a remesher did to the spectrum (docs/tasks.md)
    fit_curved : read a mesh input as curved PN triangles through its vertex normals (which follow a
        coarse mesh's curvature); false: its flat faces, for meshes with sharp creases
    fit_iterations : at most this many Gauss-Newton steps of the surface fit
    fit_prior : the weight of a prior that keeps each fitted code near its start where the input says
        nothing (a partial scan's unseen side; :func:`hearshape.surface_fit.fit_surface`); 0: none
    """

    command = "superres"
    out_kind = "shape"
    out_help = "the template-resolution mesh ({mesh})"

    def __init__(self, discretization: Optional[Discretization] = None, fit: Literal["none", "surface"] = "none",
                 fit_iterations: int = 30, fit_curved: bool = True, fit_prior: float = 0.0):
        from hearshape.surface_fit import check_fit_options, check_fit_prior

        self.discretization = resolve_optional_discretization(discretization)
        self.fit, self.fit_iterations, self.fit_curved = check_fit_options(fit, fit_iterations, fit_curved)
        self.fit_prior = check_fit_prior(fit_prior, "fit_prior")

    @reads_spectra
    def __call__(self, model, shape, *, name: Optional[str] = None) -> Result:
        low = as_shape(shape)
        # one eigensolve, for the answer and its confidence; a mesh's vertex count says how coarse it is, for a model that reads it
        (given,), (vertices,) = mesh_spectra(model, [low], None if name is None else [name])
        code = model.code_of(given, vertices)
        fitted = None
        if self.fit == "surface":
            from hearshape.surface_fit import fit_surface

            fitted = fit_surface(model, low, code, iterations=self.fit_iterations, curved=self.fit_curved, prior=self.fit_prior)
            verts = fitted.vertices
        else:
            verts = model.vertices_of(code)
        high = template_shape(model, verts)

        def draw(path):
            from hearshape.figures import shape_grid

            shown, where = (fitted.registered(low), ", registered") if fitted is not None else (low, "")
            unit = "points" if isinstance(low, PointCloud) else "vertices"
            shape_grid([shown, high], path, titles=[f"input{where}, {low.n_points} {unit}", f"output, {high.n_points} vertices"])

        info, line, warnings = confidence_report(model, [given], [name or "input"], [vertices])
        if isinstance(low, PointCloud):  # as recover --points says it
            framed = frame_warning(model, low, name or "input", fitted=fitted is not None)
            warnings = ([framed] if framed else []) + warnings
        if fitted is not None:
            partial = partial_fit_warning(fitted, name or "input")
            warnings += [partial] if partial else []
            info["surface_fit"] = {**fitted.summary(), "rotation": fitted.transform.rotation.tolist(),
                                   "translation": fitted.transform.translation.tolist()}
            line += (f"\nsurface fit: rms distance to the input {fitted.distance:.4g} (from {fitted.start_distance:.4g} "
                     f"after registration), {fitted.iterations} steps")
        return Result("SuperResolution", shapes={"high": high}, draw=draw, info=info, warnings=warnings,
                      message=f"{high.n_points} vertices from {low.n_points}\n{line}")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--mesh", type=str, required=True, help="the low-resolution mesh (or a point cloud, for a point-cloud model)")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        return (as_shape(cfg.mesh),)

    @classmethod
    def input_options(cls, cfg) -> dict:
        return {"name": Path(cfg.mesh).stem}  # what a warning calls the input, as recover does

    @classmethod
    def input_files(cls, cfg) -> list:
        return [cfg.mesh]
