"""Point-cloud spectrum estimation: rho(E(P)) beside the point-cloud Laplacian's spectrum of the same points."""

from __future__ import annotations

from typing import Optional

import numpy as np

from hearshape.errors import InvalidShapeError
from hearshape.task import Task, as_shape, add_model, add_out, check_free, write_npz
from hearshape.training import load_model


class EstimateSpectrum(Task):
    """A point cloud in, the spectrum of the surface it samples out: the point encoder, then rho.

    Returns ``{"model": rho(E(P)), "point_cloud_laplacian": the PointCloudLaplacian's own spectrum of
    the points}``, both (k,), with the model's k and normalization.
    """

    command = "estimate-spectrum"

    def __init__(self, model, n_neighbors: int = 30):
        if not model.point_input:
            raise InvalidShapeError("EstimateSpectrum needs a point-cloud model (trained with PointNetEncoder); this one is dense")
        self.model = model
        self.n_neighbors = int(n_neighbors)

    def __call__(self, points) -> dict[str, np.ndarray]:
        from hearshape.shapes import Mesh, PointCloud
        from hearshape.spectrum import spectrum

        shape = as_shape(points)
        if isinstance(shape, Mesh):
            shape = PointCloud(shape.verts)
        if not isinstance(shape, PointCloud):
            raise InvalidShapeError(f"EstimateSpectrum takes a point cloud, got a {shape.noun}")
        if shape.n_points < 16:
            raise InvalidShapeError(f"too few points for a spectrum estimate: {shape.n_points} (at least 16)")
        k = self.model.hparams.k
        disc = {"class_path": "PointCloudLaplacian", "init_args": {"n_neighbors": self.n_neighbors}}
        pcl = spectrum(shape, disc, k=k, normalize=self.model.info.get("normalize", "none")).eigenvalues
        return {"model": self.model.estimate_spectrum(shape), "point_cloud_laplacian": pcl}

    @classmethod
    def add_arguments(cls, parser) -> None:
        add_model(parser)
        parser.add_argument("--points", type=str, required=True, help="a point cloud (XYZ, PLY, NPY, ...) or a mesh's vertices")
        parser.add_argument("--truth", type=Optional[str], default=None,
                            help="the surface's mesh: its spectrum is computed too, and each estimate scored against it")
        add_out(parser, "the spectra (.npz: model, point_cloud_laplacian[, truth])")

    @classmethod
    def run(cls, cfg) -> int:
        from hearshape.evaluate import spectrum_error

        check_free(cfg.out, cfg.figure, overwrite=cfg.overwrite)
        model = load_model(cfg.model)
        est = cls(model)(cfg.points)
        if cfg.truth:
            from hearshape.shapes import Mesh

            truth_mesh = as_shape(cfg.truth)
            if not isinstance(truth_mesh, Mesh):
                raise InvalidShapeError(f"{cfg.truth}: the true surface should be a mesh, got a {truth_mesh.noun}")
            from hearshape.spectrum import spectrum

            est["truth"] = spectrum(truth_mesh, model.discretization, k=model.hparams.k,
                                    normalize=model.info.get("normalize", "none")).eigenvalues
        write_npz(cfg.out, overwrite=cfg.overwrite, **est)
        for name in ("model", "point_cloud_laplacian"):
            score = f"  error {spectrum_error(est[name][None], est['truth'][None]):.3f}" if "truth" in est else ""
            print(f"{name:22s} " + " ".join(f"{x:.4g}" for x in est[name][:6]) + f" ...{score}")
        if cfg.figure:
            from hearshape.figures import spectra_plot

            spectra_plot(est, cfg.figure)
        return 0
