"""The training progress bar: steps against ``max_steps`` when a run is bounded by steps.

Lightning's bars count the batches of the current epoch, and Rich's labels them ``Epoch 9/-2`` when
``max_epochs`` is unbounded (``-1``). When a run is bounded by ``max_steps`` alone, these bars count
the optimizer steps against ``max_steps`` instead, continuing from the checkpoint's step on resume,
and the label reads ``Epoch 9, step``. A run bounded by epochs looks as Lightning draws it.
:func:`progress_bar` gives the Rich bar when ``rich`` is installed, else the tqdm one, as Lightning does.
"""

from __future__ import annotations

from typing import Any

from lightning.pytorch.callbacks import RichProgressBar, TQDMProgressBar
from lightning.pytorch.utilities.imports import _RICH_AVAILABLE

__all__ = ["StepRichProgressBar", "StepTQDMProgressBar", "progress_bar"]


def _by_steps(trainer) -> bool:
    """True when ``max_steps`` alone bounds the run (Lightning sets ``max_epochs = -1`` then)."""
    return trainer.max_epochs == -1 and trainer.max_steps is not None and trainer.max_steps > 0


class _StepCount:
    """What both bars share: the total and the count of the training bar."""

    @property
    def total_train_batches(self) -> int | float:
        if _by_steps(self.trainer):
            return self.trainer.max_steps
        return super().total_train_batches

    def get_metrics(self, trainer, pl_module) -> dict:
        # the logger's version number (v_num: 0.000 in the CSV logger's float form) says nothing of the run
        metrics = super().get_metrics(trainer, pl_module)
        metrics.pop("v_num", None)
        return metrics

    def on_train_batch_end(self, trainer, pl_module, outputs: Any, batch: Any, batch_idx: int) -> None:
        # the base bars show batch_idx + 1; under max_steps that is the global step
        n = trainer.global_step if _by_steps(trainer) else batch_idx + 1
        super().on_train_batch_end(trainer, pl_module, outputs, batch, n - 1)


class StepRichProgressBar(_StepCount, RichProgressBar):
    """Rich's bar, counting steps against ``max_steps`` when those bound the run."""

    def _get_train_description(self, current_epoch: int) -> str:
        if not _by_steps(self.trainer):
            return super()._get_train_description(current_epoch)
        return f"{f'Epoch {current_epoch}, step':{len(self.validation_description)}}"

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        super().on_train_epoch_start(trainer, pl_module)
        if _by_steps(trainer) and self.progress is not None and self.train_progress_bar_id is not None:
            self.progress.update(self.train_progress_bar_id, completed=trainer.global_step)
            self.refresh()


class StepTQDMProgressBar(_StepCount, TQDMProgressBar):
    """tqdm's bar, counting steps against ``max_steps`` when those bound the run."""

    def on_train_epoch_start(self, trainer, *args: Any) -> None:
        super().on_train_epoch_start(trainer, *args)
        if _by_steps(trainer):
            bar = self.train_progress_bar
            bar.initial = bar.n = bar.last_print_n = trainer.global_step  # the rate counts this run's steps
            bar.set_description(f"Epoch {trainer.current_epoch}, step")


def progress_bar():
    """A fresh step-aware progress bar: Rich's when ``rich`` is installed, else tqdm's."""
    return StepRichProgressBar() if _RICH_AVAILABLE else StepTQDMProgressBar()
