"""The spectral autoencoder: encoder E, decoder D, and the latent-spectrum connections pi and rho.

Losses (the reference implementation's, PAPER.md), weights in config:

- reconstruction ``||D(E(X)) - X||^2`` summed over vertices, averaged over the 3 coordinates (Chamfer
  distance instead for point encoders, whose input has no vertex order);
- ``w_rho * mean_k (rho(E(X)) - lam)^2`` and ``w_pi * mean_d (pi(lam) - E(X))^2``, both 1e-4;
- optionally ``w_decode_pi * ||D(pi(lam)) - X||^2``, off by default.

The reference sums each term over the batch; hearshape averages over the batch instead, which Adam
does not see (a constant factor) and which keeps logged losses comparable across batch sizes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import lightning as L
import numpy as np
import torch

from hearshape.errors import InvalidOptionError
from hearshape.nn import Decoder, Encoder, Mapper

__all__ = ["SpectralAutoencoder", "chamfer", "SPECTRUM_TRANSFORMS"]

SPECTRUM_TRANSFORMS = ("raw", "log", "standardize")


def _default_encoder(n_vertices: int, latent_dim: int) -> Encoder:
    from hearshape.plugins.encoders.mlp import MLPEncoder

    return MLPEncoder(n_vertices, latent_dim)


def _default_decoder(n_vertices: int, latent_dim: int) -> Decoder:
    from hearshape.plugins.decoders.mlp import MLPDecoder

    return MLPDecoder(n_vertices, latent_dim)


def _default_mapper(in_features: int, out_features: int) -> Mapper:
    from hearshape.plugins.mappers.mlp import MLPMapper

    return MLPMapper(in_features, out_features)


def chamfer(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Symmetric Chamfer distance of point sets (B, N, 3) and (B, M, 3): mean squared nearest distances, (B,)."""
    d = torch.cdist(a, b).pow(2)  # (B, N, M); the matrix-product form, fast, accurate to about 1e-7
    return d.min(dim=2).values.mean(dim=1) + d.min(dim=1).values.mean(dim=1)


class SpectralAutoencoder(L.LightningModule):
    """Autoencoder over a shape collection with pi (spectrum -> latent) and rho (latent -> spectrum).

    Parameters
    ----------
    n_vertices : V of the template (the command line links it from the data)
    k : eigenvalues per spectrum; the input size of pi and the output size of rho
    latent_dim : d
    encoder, decoder : ``(n_vertices, latent_dim) -> module``: a class or a partial of one
    pi, rho : ``(in_features, out_features) -> Mapper``
    lr : Adam's learning rate
    w_recon, w_rho, w_pi, w_decode_pi : loss weights
    scale_shapes : the networks see shapes centred on the training mean and divided by the training
        set's RMS deviation from it (a scalar), so that the same learning rate suits shapes in metres
        and in unit sizes; losses stay in the data's own units. False: centred only
    spectrum_transform : what pi sees and rho predicts: ``"raw"`` eigenvalues (the paper: batch norm at
        pi's input is the only normalization), ``"log"`` eigenvalues (compresses the growth with
        the index), or ``"standardize"`` (z-scores with the training set's mean and deviation)
    """

    def __init__(
        self,
        n_vertices: int,
        k: int = 30,
        latent_dim: int = 30,
        encoder: Callable[[int, int], Encoder] = _default_encoder,
        decoder: Callable[[int, int], Decoder] = _default_decoder,
        pi: Callable[[int, int], Mapper] = _default_mapper,
        rho: Callable[[int, int], Mapper] = _default_mapper,
        lr: float = 1e-4,
        w_recon: float = 1.0,
        w_rho: float = 1e-4,
        w_pi: float = 1e-4,
        w_decode_pi: float = 0.0,
        spectrum_transform: Literal["raw", "log", "standardize"] = "raw",
        scale_shapes: bool = True,
    ):
        super().__init__()
        if spectrum_transform not in SPECTRUM_TRANSFORMS:
            raise InvalidOptionError(f"spectrum_transform should be one of {SPECTRUM_TRANSFORMS}, got {spectrum_transform!r}")
        for name, value in dict(n_vertices=n_vertices, k=k, latent_dim=latent_dim).items():
            if int(value) != value or value < 1:
                raise InvalidOptionError(f"{name} should be a positive integer, got {value!r}")
        self.save_hyperparameters()
        self.encoder = encoder(n_vertices, latent_dim)
        self.decoder = decoder(n_vertices, latent_dim)
        self.pi = pi(k, latent_dim)
        self.rho = rho(latent_dim, k)
        self.register_buffer("mean_shape", torch.zeros(n_vertices, 3))
        self.register_buffer("shape_scale", torch.ones(()))
        self.register_buffer("spectrum_mean", torch.zeros(k))
        self.register_buffer("spectrum_std", torch.ones(k))
        self.info: dict[str, Any] = {}  # faces, discretization, dataset: saved in the checkpoint

    @property
    def point_input(self) -> bool:
        return getattr(self.encoder, "input", "dense") == "points"

    # -- data statistics, from the datamodule ---------------------------------------------------------

    def setup(self, stage: str) -> None:
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        if dm is not None and hasattr(dm, "model_info") and stage == "fit":
            self.attach(**dm.model_info())

    def attach(self, *, mean_shape, spectra, faces, discretization: dict, normalize: str, dataset: str,
               train_shapes=None, examples: dict | None = None) -> None:
        """Record what the model needs to run without its data: template, centring and scale, spectrum statistics."""
        mean_shape = torch.as_tensor(np.asarray(mean_shape), dtype=torch.float32)
        if mean_shape.shape != (self.hparams.n_vertices, 3):
            raise InvalidOptionError(
                f"the data's template has {mean_shape.shape[0]} vertices, the model was built for {self.hparams.n_vertices}"
            )
        spectra = torch.as_tensor(np.asarray(spectra), dtype=torch.float32)
        if spectra.ndim != 2 or spectra.shape[1] != self.hparams.k:
            raise InvalidOptionError(f"the data's spectra have shape {tuple(spectra.shape)}, the model expects (n, {self.hparams.k})")
        self.mean_shape.copy_(mean_shape)
        if self.hparams.get("scale_shapes", True) and train_shapes is not None:
            x = torch.as_tensor(np.asarray(train_shapes), dtype=torch.float32)
            self.shape_scale.copy_(((x - mean_shape) ** 2).sum(-1).mean().sqrt().clamp_min(1e-12))
        t = self._raw_transform(spectra)
        self.spectrum_mean.copy_(t.mean(0))
        self.spectrum_std.copy_(t.std(0).clamp_min(1e-8))
        self.info = {
            "faces": np.asarray(faces, dtype=np.int64).tolist(),
            "discretization": discretization,
            "normalize": normalize,
            "dataset": dataset,
            "examples": dict(examples or {}),
        }

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["hearshape"] = self.info

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.info = checkpoint.get("hearshape", {})

    # -- spectrum transform ---------------------------------------------------------------------------

    def _raw_transform(self, evals: torch.Tensor) -> torch.Tensor:
        return torch.log(evals.clamp_min(1e-12)) if self.hparams.spectrum_transform == "log" else evals

    def transform(self, evals: torch.Tensor) -> torch.Tensor:
        """Eigenvalues (B, k) to what pi takes and rho gives."""
        t = self._raw_transform(evals)
        if self.hparams.spectrum_transform == "standardize":
            t = (t - self.spectrum_mean) / self.spectrum_std
        return t

    def untransform(self, t: torch.Tensor) -> torch.Tensor:
        if self.hparams.spectrum_transform == "standardize":
            t = t * self.spectrum_std + self.spectrum_mean
        return torch.exp(t) if self.hparams.spectrum_transform == "log" else t

    # -- the networks ---------------------------------------------------------------------------------

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Shapes (B, V, 3) or points (B, N, 3), in input coordinates, to latent codes (B, d)."""
        if self.point_input:
            return self.encoder((x - self.mean_shape.mean(0)) / self.shape_scale)
        return self.encoder((x - self.mean_shape) / self.shape_scale)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """Latent codes (B, d) to vertices (B, V, 3) in input coordinates."""
        return self.decoder(z) * self.shape_scale + self.mean_shape

    def forward(self, evals: torch.Tensor) -> torch.Tensor:
        """Shapes from spectra: ``D(pi(lam))``, (B, k) -> (B, V, 3)."""
        return self.decode(self.pi(self.transform(evals)))

    # -- training -------------------------------------------------------------------------------------

    def _recon(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return ((pred - target) ** 2).mean(dim=2).sum(dim=1)  # (B,): sum over vertices, mean over xyz

    def _shared_step(self, batch: dict, stage: str) -> torch.Tensor:
        x = batch["verts"]  # (B, V, 3)
        z = self.encode(batch["points"] if self.point_input else x)  # (B, d)
        x_hat = self.decode(z)
        recon = chamfer(x_hat, x) if self.point_input else self._recon(x_hat, x)
        lam_in = self.transform(batch["evals_in"])  # what pi reads (sometimes from a remeshed copy)
        lam = self.transform(batch["evals"])  # the shape's own spectrum, rho's target
        loss_rho = ((self.rho(z) - lam) ** 2).mean(dim=1)
        z_pi = self.pi(lam_in)
        loss_pi = ((z_pi - z) ** 2).mean(dim=1)
        hp = self.hparams
        loss = hp.w_recon * recon.mean() + hp.w_rho * loss_rho.mean() + hp.w_pi * loss_pi.mean()
        logs = {"loss_recon": recon.mean(), "loss_rho": loss_rho.mean(), "loss_pi": loss_pi.mean()}
        if hp.w_decode_pi:
            loss_dpi = self._recon(self.decode(z_pi), x)
            loss = loss + hp.w_decode_pi * loss_dpi.mean()
            logs["loss_decode_pi"] = loss_dpi.mean()
        if stage != "train":
            logs["shape_error"] = ((self.decode(z_pi) - x) ** 2).sum(dim=2).mean()
        logs["loss"] = loss
        B = x.shape[0]
        self.log_dict({f"{stage}/{k}": v for k, v in logs.items()}, prog_bar=False, batch_size=B, sync_dist=stage != "train")
        if stage == "train":
            self.log("loss", loss, prog_bar=True, logger=False, batch_size=B)
        return loss

    def training_step(self, batch, batch_idx):
        return self._shared_step(batch, "train")

    def validation_step(self, batch, batch_idx):
        return self._shared_step(batch, "val")

    def test_step(self, batch, batch_idx):
        return self._shared_step(batch, "test")

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.hparams.lr)

    # -- use ------------------------------------------------------------------------------------------

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) the template's faces, in which every recovered shape comes."""
        if "faces" not in self.info:
            raise InvalidOptionError("this model carries no template faces: it was not trained on a hearshape dataset")
        return np.asarray(self.info["faces"], dtype=np.int64)

    @property
    def discretization(self):
        """The discretization the model's spectra come from (recovery must use the same)."""
        from hearshape.spectrum import resolve_discretization

        if "discretization" not in self.info:
            raise InvalidOptionError("this model carries no discretization: it was not trained on a hearshape dataset")
        return resolve_discretization(self.info["discretization"])

    def check_spectrum(self, evals) -> np.ndarray:
        """(k,) or (B, k) eigenvalues as float32 (B, k); anything else is a clear error."""
        a = np.asarray(evals, dtype=np.float64)
        if a.ndim == 1:
            a = a[None]
        k = self.hparams.k
        if a.ndim != 2 or a.shape[1] != k:
            raise InvalidOptionError(f"this model takes spectra of k={k} eigenvalues, got shape {np.shape(evals)}")
        if not np.all(np.isfinite(a)):
            raise InvalidOptionError("the spectrum should be finite, got NaN or inf")
        if np.any(a <= 0):
            raise InvalidOptionError("eigenvalues should be positive (the zero eigenvalue dropped), got a value <= 0")
        if np.any(np.diff(a, axis=1) < 0):
            raise InvalidOptionError("eigenvalues should ascend, got an unsorted spectrum")
        return a.astype(np.float32)

    @torch.no_grad()
    def recover(self, evals) -> np.ndarray:
        """Shapes from spectra in one forward pass: (k,) or (B, k) eigenvalues to (B, V, 3) vertices."""
        a = torch.from_numpy(self.check_spectrum(evals)).to(self.device)
        was = self.training
        self.eval()
        try:
            return self(a).cpu().numpy().astype(np.float64)
        finally:
            self.train(was)

    @torch.no_grad()
    def estimate_spectrum(self, shape) -> np.ndarray:
        """``rho(E(X))``: the spectrum of a shape from the network, (k,).

        A dense model takes a Mesh in the template's connectivity; a point model takes a PointCloud
        (or a mesh's vertices).
        """
        from hearshape.shapes import Mesh, PointCloud

        if self.point_input:
            if not isinstance(shape, (PointCloud, Mesh)):
                raise InvalidOptionError(f"this point-cloud model takes a PointCloud, got {type(shape).__name__}")
            if shape.n_points < 16:
                raise InvalidOptionError(f"too few points for a spectrum estimate: {shape.n_points} (at least 16)")
        else:
            if not isinstance(shape, Mesh):
                raise InvalidOptionError(f"this dense model takes a Mesh in its template's connectivity, got {type(shape).__name__}")
            if len(shape.verts) != self.hparams.n_vertices:
                raise InvalidOptionError(
                    f"this dense model takes meshes of its template's {self.hparams.n_vertices} vertices, got "
                    f"{len(shape.verts)}; recover from its spectrum instead (hearshape recover --mesh)"
                )
        x = torch.tensor(np.array(shape.points), dtype=torch.float32, device=self.device)[None]
        was = self.training
        self.eval()
        try:
            return self.untransform(self.rho(self.encode(x)))[0].cpu().numpy().astype(np.float64)
        finally:
            self.train(was)
