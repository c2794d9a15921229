"""Point-cloud spectrum estimation: rho(E(P)) beside the point-cloud Laplacian's spectrum of the same points."""

from __future__ import annotations

from typing import Optional

from hearshape.discretization import Discretization
from hearshape.errors import InvalidShapeError
from hearshape.task import Result, Task, as_shape, confidence_report, reads_spectra, resolve_optional_discretization


class EstimateSpectrum(Task):
    """A point cloud in, the spectrum of the surface it samples out: the point encoder, then rho.

    The result's arrays: ``model`` = rho(E(P)) and ``point_cloud_laplacian`` = the
    PointCloudLaplacian's own spectrum of the points, both (k,) with the model's k and
    normalization; with a ``truth`` mesh also its spectrum (``truth``) and each estimate's error
    (sum over k of relative errors) in ``info``.

    Parameters
    ----------
    n_neighbors : neighbours of the point-cloud Laplacian computed beside the model
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    """

    command = "estimate-spectrum"
    out_kind = "arrays"
    out_help = "the spectra (.npz: model, point_cloud_laplacian[, truth])"

    def __init__(self, n_neighbors: int = 30, discretization: Optional[Discretization] = None):
        self.n_neighbors = int(n_neighbors)
        self.discretization = resolve_optional_discretization(discretization)

    @reads_spectra
    def __call__(self, model, points, truth=None) -> Result:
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
        est = {"model": model.spectrum_of(shape)}
        disc = {"class_path": "PointCloudLaplacian", "init_args": {"n_neighbors": self.n_neighbors}}
        est["point_cloud_laplacian"] = spectrum(shape, disc, k=spec.k, normalize=spec.normalize).eigenvalues
        info = {}
        if truth is not None:
            truth = as_shape(truth)
            if not isinstance(truth, Mesh):
                raise InvalidShapeError(f"the true surface should be a mesh, got a {truth.noun}")
            est["truth"] = spec.compute(truth)
            info = {f"error_{name}": spectrum_error(est[name][None], est["truth"][None]) for name in ("model", "point_cloud_laplacian")}
        conf, line, warnings = confidence_report(model, [shape], ["points"])
        info.update(conf)
        lines = []
        for name in ("model", "point_cloud_laplacian"):
            score = f"  error {info[f'error_{name}']:.3f}" if "truth" in est else ""
            lines.append(f"{name:22s} " + " ".join(f"{x:.4g}" for x in est[name][:6]) + f" ...{score}")

        def draw(path):
            from hearshape.figures import spectra_plot

            spectra_plot(est, path)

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
