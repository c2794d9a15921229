"""Point-cloud spectrum estimation: rho(E(P)) beside the point-cloud Laplacian's spectrum of the same points."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional

import numpy as np

from hearshape.discretization import Discretization
from hearshape.errors import InvalidShapeError, SpectrumError
from hearshape.task import Result, Task, as_shape, confidence_report, frame_warning, reads_spectra, resolve_optional_discretization


class EstimateSpectrum(Task):
    """A point cloud in, the spectrum of the surface it samples out: the point encoder, then rho.

    The result's arrays: ``model`` = rho(E(P)) and ``point_cloud_laplacian`` = the
    PointCloudLaplacian's own spectrum of the points, both (k,) with the model's k and
    normalization; with a ``truth`` mesh also its spectrum (``truth``) and each estimate's error
    (sum over k of relative errors) in ``info``.

    With ``fit="surface"`` the code E(P) is then fitted to the points (the decoded surface onto
    them, and their pose; a prior, ``fit_prior``, keeps the code near E(P), where rho has learned:
    :func:`hearshape.surface_fit.fit_surface`), and ``model`` is rho at the fitted code;
    ``unfitted`` keeps rho(E(P)), and ``info["surface_fit"]`` the fit's distances (the confidence
    stays that of E(P), the code the model reads the points as). How much it
    gains depends on the model's decoder and the input (docs/benchmarks.md, "Spectra from scans").

    Parameters
    ----------
    n_neighbors : neighbours of the point-cloud Laplacian computed beside the model
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    fit : ``"none"``: rho(E(P)), one forward pass; ``"surface"``: rho at the code fitted to the points
    fit_iterations : at most this many Gauss-Newton steps of the fit
    fit_prior : the weight of a prior that keeps the fitted code near E(P), where rho has learned to
        read codes, and where the points say nothing (a scan's unseen side;
        :func:`hearshape.surface_fit.fit_surface`); 0: none
    """

    command = "estimate-spectrum"
    out_kind = "arrays"
    out_help = "the spectra (.npz: model, point_cloud_laplacian[, unfitted][, truth])"

    def __init__(self, n_neighbors: int = 30, discretization: Optional[Discretization] = None,
                 fit: Literal["none", "surface"] = "none", fit_iterations: int = 30, fit_prior: float = 0.3):
        from hearshape.surface_fit import check_fit_options, check_fit_prior

        self.n_neighbors = int(n_neighbors)
        self.discretization = resolve_optional_discretization(discretization)
        self.fit, self.fit_iterations, _ = check_fit_options(fit, fit_iterations, True)
        self.fit_prior = check_fit_prior(fit_prior, "fit_prior")  # default: hearshape.surface_fit.SPECTRUM_PRIOR

    @reads_spectra
    def __call__(self, model, points, truth=None, *, name: Optional[str] = None, truth_name: Optional[str] = None) -> Result:
        from hearshape.evaluate import spectrum_error
        from hearshape.shapes import Mesh, PointCloud
        from hearshape.spectrum import spectrum

        if not model.point_input:
            raise InvalidShapeError("estimate-spectrum needs a point-cloud model (trained with PointNetEncoder); this one is dense")
        shape = as_shape(points)
        if isinstance(shape, Mesh):
            shape = PointCloud(shape.verts)
        if not isinstance(shape, PointCloud):
            raise InvalidShapeError(f"estimate-spectrum takes a point cloud, got a {shape.noun}")
        spec = model.spectrum_spec
        code = model.code_of(shape)  # E(P), once: the one pass's answer and the fit's start
        est = {"model": model.spectrum_of_code(code)}
        info, fitted = {}, None
        if self.fit == "surface":
            from hearshape.surface_fit import fit_surface

            fitted = fit_surface(model, shape, code, iterations=self.fit_iterations, prior=self.fit_prior)
            est["unfitted"] = est["model"]
            est["model"] = model.spectrum_of_code(fitted.code)
            info["surface_fit"] = fitted.summary()
        disc = {"class_path": "PointCloudLaplacian", "init_args": {"n_neighbors": self.n_neighbors}}
        try:  # the baseline beside the answer: where it cannot take these points, the answer stands alone
            est["point_cloud_laplacian"] = spectrum(shape, disc, k=spec.k, normalize=spec.normalize).eigenvalues
            skipped = None
        except (InvalidShapeError, SpectrumError) as exc:  # these points; a bad option stays an error
            skipped = (f"the point-cloud Laplacian beside the model's answer was left out: {exc}"
                       + (" (its --n_neighbors)" if "n_neighbors" in str(exc) else ""))
        names = [n for n in ("model", "unfitted", "point_cloud_laplacian") if n in est]
        if truth is not None:
            truth = as_shape(truth)
            if not isinstance(truth, Mesh):
                raise InvalidShapeError(f"the true surface should be a mesh, got a {truth.noun}")
            try:
                est["truth"] = spec.compute(truth)
            except (InvalidShapeError, SpectrumError) as exc:  # the second input: say which
                raise type(exc)(f"{truth_name or 'the true surface'}: {exc}") from None
            info.update({f"error_{name}": spectrum_error(est[name][None], est["truth"][None]) for name in names})
        if not np.all(np.isfinite(est["model"])):  # never a file of NaN with exit code 0
            raise SpectrumError(f"{name or 'the points'}: the model's answer is not finite; the points are far outside what it reads")
        conf, line, warnings = confidence_report(model, [shape], [name or "points"])
        frame = frame_warning(model, shape, name or "points", fitted=self.fit == "surface")
        warnings = ([frame] if frame else []) + warnings + ([skipped] if skipped else [])
        info.update(conf)
        lines = []
        for name in names:
            score = f"  error {info[f'error_{name}']:.3f}" if "truth" in est else ""
            lines.append(f"{name:22s} " + " ".join(f"{x:.4g}" for x in est[name][:6]) + f" ...{score}")

        def draw(path):
            from hearshape.figures import spectra_plot

            spectra_plot(est, path)

        if fitted is not None:
            moved = "" if fitted.code_distance is None else f", the code {fitted.code_distance:.3g} (Mahalanobis) from E(P)"
            lines.append(f"surface fit: rms distance to the points {fitted.distance:.4g} (from {fitted.start_distance:.4g}), "
                         f"{fitted.iterations} steps{moved}")
        return Result("EstimateSpectrum", arrays=est, info=info, message="\n".join(lines + [line]), draw=draw, warnings=warnings)

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--points", type=str, required=True, help="a point cloud (XYZ, PLY, NPY, ...) or a mesh's vertices")
        parser.add_argument("--truth", type=Optional[str], default=None,
                            help="the surface's mesh: its spectrum is computed too, and each estimate scored against it")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        from hearshape.io import load

        return (load(cfg.points, force="points"), as_shape(cfg.truth) if cfg.truth else None)

    @classmethod
    def input_options(cls, cfg) -> dict:
        # what a warning calls the input, as recover does, and an error the true surface's file
        return {"name": Path(cfg.points).stem, "truth_name": cfg.truth}

    @classmethod
    def input_files(cls, cfg) -> list:
        return [cfg.points, cfg.truth]  # one per input: their errors are named by them
