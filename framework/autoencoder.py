"""Training the spectral autoencoder: the LightningModule over :class:`hearshape.model.SpectralModel`.

Losses (the reference implementation's, PAPER.md), weights in config:

- reconstruction ``||D(E(X)) - X||^2`` summed over vertices, averaged over the 3 coordinates (Chamfer
  distance instead for point encoders, whose input has no vertex order);
- ``w_rho * mean_k (rho(E(X)) - lam)^2`` and ``w_pi * mean_d (pi(lam) - E(X))^2``, both 1e-4;
- optionally ``w_decode_pi * ||D(pi(lam)) - X||^2`` and the IJCV paper's cycle term
  ``w_cycle * mean_k (rho(pi(lam)) - lam)^2``, both off by default;
- with ``exact_pi``, ``w_pi * mean_d (pi_exact(lam) - E(X))^2`` on the shape's own spectrum, the
  code held fixed (the second mapper follows the encoder, it does not shape it).

Every checkpoint also records the training codes and the held-out (validation) spectra's cycle
residuals and latent distances, so a loaded model can say how far an input lies from what it knows
(:meth:`hearshape.model.SpectralModel.confidence`).

The reference sums each term over the batch; hearshape averages over the batch instead, which Adam
does not see (a constant factor) and which keeps logged losses comparable across batch sizes.

The learning rate is the paper's constant one unless ``lr_schedule="cosine"``: a cosine decay from
``lr`` to ``lr * lr_final`` over the training budget, whichever of the trainer's ``max_steps``,
``max_epochs`` and ``max_time`` ends it first, so a run of N minutes decays over those minutes.
A fixed-rate Adam ends wherever its last steps happened to land; the decay ends at a minimum
(docs/learning.md, "The learning-rate schedule").
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Callable
from typing import Literal

import lightning as L
import torch

from hearshape.errors import InvalidOptionError
from hearshape.model import SpectralModel, chamfer
from hearshape.nn import Decoder, Encoder, Mapper

__all__ = ["SpectralAutoencoder", "check_budget", "training_budget"]

log = logging.getLogger(__name__)


class SpectralAutoencoder(SpectralModel, L.LightningModule):
    """The spectral autoencoder with pi and rho, trained jointly (the paper's networks and losses).

    Parameters
    ----------
    {model_parameters}
    lr
        Adam's learning rate
    w_recon
        weight of the reconstruction loss ``||D(E(X)) - X||^2``
    w_rho
        weight of ``mean_k (rho(E(X)) - lam)^2``, the spectrum from the shape's code (the paper's 1e-4)
    w_pi
        weight of ``mean_d (pi(lam) - E(X))^2``, the code from the spectrum (the paper's 1e-4)
    w_decode_pi
        weight of ``||D(pi(lam)) - X||^2``, the shape decoded from pi's code (off by default)
    w_cycle
        weight of the IJCV paper's optional cycle term ``mean_k (rho(pi(lam)) - lam)^2`` (off by default)
    lr_schedule
        ``"constant"`` (the paper's) or ``"cosine"``: decay to ``lr * lr_final`` over the training budget
    lr_final
        the cosine schedule's last learning rate, as a fraction of ``lr`` (in [0, 1])
    """

    def __init__(
        self,
        n_vertices: int,
        k: int = 30,
        latent_dim: int = 30,
        encoder: Callable[[int, int], Encoder] | None = None,
        decoder: Callable[[int, int], Decoder] | None = None,
        pi: Callable[[int, int], Mapper] | None = None,
        rho: Callable[[int, int], Mapper] | None = None,
        lr: float = 1e-4,
        w_recon: float = 1.0,
        w_rho: float = 1e-4,
        w_pi: float = 1e-4,
        w_decode_pi: float = 0.0,
        w_cycle: float = 0.0,
        spectrum_transform: Literal["raw", "log", "standardize"] = "raw",
        scale_shapes: bool = True,
        resolution_input: bool = False,
        exact_pi: bool = False,
        lr_schedule: Literal["constant", "cosine"] = "constant",
        lr_final: float = 0.01,
    ):
        if lr_schedule not in ("constant", "cosine"):
            raise InvalidOptionError(f"lr_schedule should be 'constant' or 'cosine', got {lr_schedule!r}")
        if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not 0 < lr < float("inf"):
            raise InvalidOptionError(f"lr should be a positive number, got {lr!r}")
        if not 0.0 <= lr_final <= 1.0:
            raise InvalidOptionError(f"lr_final should be a fraction of lr in [0, 1], got {lr_final!r}")
        super().__init__(n_vertices, k, latent_dim, encoder, decoder, pi, rho,
                         spectrum_transform=spectrum_transform, scale_shapes=scale_shapes, resolution_input=resolution_input,
                         exact_pi=exact_pi)
        self.save_hyperparameters()

    # -- data statistics, from the datamodule, and the checkpoint -------------------------------------

    def setup(self, stage: str) -> None:
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        if dm is not None and hasattr(dm, "model_info") and stage == "fit":
            self.attach(**dm.model_info())
            if not self.point_input and getattr(dm, "rotate", "none") != "none":
                log.warning("hearshape: warning: rotate %r turns the point encoder's inputs, and this model has none (its "
                            "encoder reads the template's vertices, pi the spectra, which no rotation changes): it has no "
                            "effect here; --model.encoder PointNetEncoder trains a point-cloud model", dm.rotate)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        if dm is not None and hasattr(dm, "calibration_data") and self.spec is not None:
            self.calibrate(**dm.calibration_data(point_input=self.point_input))  # every checkpoint ranks inputs as it stands
        checkpoint["hearshape"] = self.metadata()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.load_metadata(checkpoint.get("hearshape") or {})

    # -- training -------------------------------------------------------------------------------------

    def _recon(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return ((pred - target) ** 2).mean(dim=2).sum(dim=1)  # (B,): sum over vertices, mean over xyz

    def _shared_step(self, batch: dict, stage: str) -> torch.Tensor:
        x = batch["verts"]  # (B, V, 3)
        z = self.encode(batch["points"] if self.point_input else x)  # (B, d)
        x_hat = self.decode(z)
        recon = chamfer(x_hat, x) if self.point_input else self._recon(x_hat, x)
        lam = self.transform(batch["evals"])  # the shape's own spectrum, rho's target
        loss_rho = ((self.rho(z) - lam) ** 2).mean(dim=1)
        # what pi reads: sometimes a remeshed copy's spectrum, with that copy's vertex count
        z_pi = self.pi_of(batch["evals_in"], batch.get("vertices_in"))
        loss_pi = ((z_pi - z) ** 2).mean(dim=1)
        hp = self.hparams
        loss = hp.w_recon * recon.mean() + hp.w_rho * loss_rho.mean() + hp.w_pi * loss_pi.mean()
        logs = {"loss_recon": recon.mean(), "loss_rho": loss_rho.mean(), "loss_pi": loss_pi.mean()}
        if self.exact_pi:  # the paper's pi beside the robust one: the shape's own exact spectrum, following the codes
            loss_exact = ((self.pi_exact(self.transform(batch["evals"])) - z.detach()) ** 2).mean(dim=1)
            loss = loss + hp.w_pi * loss_exact.mean()
            logs["loss_pi_exact"] = loss_exact.mean()
        if hp.get("w_cycle", 0.0):
            loss_cycle = ((self.rho(z_pi) - lam) ** 2).mean(dim=1)
            loss = loss + hp.w_cycle * loss_cycle.mean()
            logs["loss_cycle"] = loss_cycle.mean()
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

    def predict_step(self, batch, batch_idx):
        """What the model answers for a batch: ``recovered``, the shapes ``D(pi(lam))`` from the
        shapes' spectra (a point-cloud model: ``D(E(P))`` from their points, and ``spectrum``, its
        estimate ``rho(E(P))``)."""
        if self.point_input:
            z = self.encode(batch["points"])
            return {"recovered": self.decode(z), "spectrum": self.untransform(self.rho(z))}
        return {"recovered": self(batch["evals"])}

    def configure_optimizers(self):
        opt = torch.optim.Adam(self.parameters(), lr=self.hparams.lr)
        if self.hparams.get("lr_schedule", "constant") == "constant":
            return opt
        budget = training_budget(self.trainer)  # fails now, not after the first epoch, when nothing ends the run
        final = self.hparams.lr_final

        def factor(_):
            return final + (1.0 - final) * 0.5 * (1.0 + math.cos(math.pi * budget()))

        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}


def _inherited_parameters(base: type) -> str:
    """``base``'s ``Parameters`` entries, indented as a class docstring's: the options a subclass passes
    on, documented where they are defined (the command line's help reads each one)."""
    import inspect
    import textwrap

    entries = (inspect.getdoc(base) or "").partition("\nParameters\n----------\n")[2]
    entries = re.split(r"\n\S[^\n]*\n-{3,}\n", entries)[0].strip("\n")  # up to the next section (Notes, ...)
    return textwrap.indent(entries, "    ").lstrip()


if SpectralAutoencoder.__doc__:  # (python -OO strips docstrings)
    SpectralAutoencoder.__doc__ = SpectralAutoencoder.__doc__.replace("{model_parameters}", _inherited_parameters(SpectralModel))


def training_budget(trainer) -> Callable[[], float]:
    """A function that returns how much of ``trainer``'s budget is spent, in [0, 1]: the larger of
    the steps taken over the steps the run will take (``max_steps``, or ``max_epochs`` of batches)
    and the time spent over ``max_time``. Raises InvalidOptionError when none of them ends the run."""
    check_budget(trainer)
    total = float(trainer.estimated_stepping_batches)  # inf when neither max_steps nor max_epochs ends the run
    timer = _timer(trainer)

    def spent() -> float:
        done = trainer.global_step / total if math.isfinite(total) and total > 0 else 0.0
        if timer is not None:
            elapsed = timer.time_elapsed("train")
            done = max(done, elapsed / max(elapsed + timer.time_remaining("train"), 1e-9))  # over max_time
        return min(1.0, max(0.0, done))

    return spent


def _timer(trainer):
    from lightning.pytorch.callbacks import Timer

    return next((c for c in trainer.callbacks if isinstance(c, Timer) and c.time_remaining("train") is not None), None)


def check_budget(trainer) -> None:
    """Raise InvalidOptionError unless one of ``trainer``'s max_steps, max_epochs and max_time ends its
    run (what the cosine schedule decays over); the CLI asks before fit starts, so nothing is written."""
    steps, epochs = getattr(trainer, "max_steps", -1), getattr(trainer, "max_epochs", -1)
    if (steps is None or steps == -1) and (epochs is None or epochs == -1) and _timer(trainer) is None:
        raise InvalidOptionError("lr_schedule 'cosine' decays over the training budget, and this trainer has none: "
                                 "give it max_steps, max_epochs or max_time")
