"""Training from the command line (LightningCLI); loading trained models is :mod:`hearshape.checkpoints`.

``hearshape fit|validate|test|predict --config FILE.yaml`` is LightningCLI over
:class:`~hearshape.autoencoder.SpectralAutoencoder` and any registered dataset. ``k`` is defined once, on the
data, and linked to the model (pi's input, rho's output); the template's vertex count is linked from
the data when it is instantiated. Runs log to CSV (and TensorBoard when installed) under ``runs/``,
checkpoint there, and save their full config beside the logs, never over the user's own file.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Optional

__all__ = ["make_cli", "load_model", "register_model", "sha256"]

NETWORK_KINDS = ("encoder", "decoder", "mapper", "dataset")


# the model's default networks, shown (and used) by the CLI as class_path/init_args: slot -> (kind, name)
DEFAULT_NETWORKS = {"encoder": ("encoder", "MLPEncoder"), "decoder": ("decoder", "MLPDecoder"),
                    "pi": ("mapper", "MLPMapper"), "rho": ("mapper", "MLPMapper")}


def _component(cls: type, **init_args) -> dict:
    """A default as jsonargparse writes it, so printed and saved configs are valid ``--config`` files
    (an instance as default prints as "Unable to serialize instance")."""
    return {"class_path": f"{cls.__module__}.{cls.__qualname__}", "init_args": init_args}


def _loggers() -> list[dict]:
    """CSV under ``runs/``, and TensorBoard there too when it is installed."""
    from lightning.pytorch.loggers import CSVLogger

    loggers = [_component(CSVLogger, save_dir="runs")]
    try:
        import tensorboard  # noqa: F401
        from lightning.pytorch.loggers import TensorBoardLogger

        loggers.append(_component(TensorBoardLogger, save_dir="runs"))
    except ImportError:
        pass
    return loggers


def _leaves(value, prefix: str = "") -> dict[str, Any]:
    """A config value (a jsonargparse Namespace, dict or plain value) as dotted key -> plain value."""
    if hasattr(value, "as_dict"):
        value = value.as_dict()
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            out.update(_leaves(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): value} if prefix else {}


def _say_where_last_is(trainer, subcommand: str = "fit") -> None:
    """``--ckpt_path last`` looks only in this run's checkpoint folder, a new ``version_N`` unless the
    logger's version is fixed: where it finds nothing, Lightning starts from scratch (its choice, so
    that a config can name ``last`` before the first run). Say so in one line, with the newest
    ``last.ckpt`` of earlier runs to give instead."""
    if _last_checkpoint(trainer) is not None:
        return
    root = Path(trainer.log_dir).parent if trainer.log_dir else Path(trainer.default_root_dir)
    earlier = sorted(root.glob("*/checkpoints/last*.ckpt"), key=lambda p: p.stat().st_mtime)
    fit = subcommand == "fit"
    then = "training starts from scratch" if fit else f"{subcommand} runs untrained weights"
    what = "to resume the newest earlier run" if fit else "for the newest earlier run's weights"
    hint = f"; {what}, give its file: --ckpt_path {earlier[-1]}" if earlier else f"; no earlier run under {root} has one either"
    print(f"hearshape: warning: --ckpt_path last: this run's checkpoint folder has no last.ckpt (each run writes a new "
          f"version_N folder unless the logger's version is fixed), so {then}{hint}", file=sys.stderr)


def _last_checkpoint(trainer) -> str | None:
    """The newest checkpoint ``--ckpt_path last`` resumes (Lightning's own search), or None."""
    import os

    from lightning.pytorch.callbacks import ModelCheckpoint

    found = set()
    for cb in trainer.checkpoint_callbacks:
        if isinstance(cb, ModelCheckpoint):
            found |= cb._find_last_checkpoints(trainer)
    return max(found, key=os.path.getmtime) if found else None


def _use_frame_of(datamodule, ckpt: dict) -> None:
    """Align ``datamodule`` to the frame of the model in ``ckpt`` (its mean shape: ShapeDataModule.use_frame),
    where the data module is one of hearshape's."""
    frame = (ckpt.get("state_dict") or {}).get("mean_shape")
    if frame is not None and hasattr(datamodule, "use_frame"):
        datamodule.use_frame(frame.numpy() if hasattr(frame, "numpy") else frame)


def _misconfigured(exc: BaseException) -> bool:
    from lightning.fabric.utilities.exceptions import MisconfigurationException

    return isinstance(exc, MisconfigurationException)


def _misconfiguration(exc: BaseException, config) -> str:
    """Lightning's refusal of a run's settings, with the way out where it is known."""
    import re

    text = " ".join(str(exc).split())
    found = re.search(r"restored a checkpoint with current_epoch=(\d+), but you have set Trainer\(max_epochs=(\d+)\)", text)
    if found:
        return _past_max_epochs(config.get("ckpt_path"), int(found.group(1)), int(found.group(2)))
    return f"Lightning refused the run: {text}"


def _past_max_epochs(path, epoch: int, most: int) -> str:
    return (f"--ckpt_path {path}: the checkpoint is at epoch {epoch}, past --trainer.max_epochs {most}; give a larger "
            "--trainer.max_epochs to train on, or leave out --ckpt_path to train anew")


def _new_version_hint(config) -> str:
    """The option a rerun of a run whose logger version the config fixed needs (its folder holds its
    config, which the rerun may not replace); nothing where the logger numbers its runs."""
    logger = config.get("trainer", {}).get("logger") if hasattr(config, "get") else None
    first = logger[0] if isinstance(logger, list) and logger else logger
    args = getattr(first, "init_args", None)
    version = args.get("version") if args is not None and hasattr(args, "get") else None
    return f" --trainer.logger.init_args.version {version}-resumed" if version not in (None, "") else ""


def _say_where_to_resume(trainer, subcommand: str, config=None) -> None:
    """After Ctrl-C in ``fit``: the newest checkpoint of this run and the command that resumes it."""
    if subcommand != "fit":
        return
    ckpt = getattr(trainer, "checkpoint_callback", None)
    last = getattr(ckpt, "last_model_path", "") or getattr(ckpt, "best_model_path", "")
    if last and Path(last).exists():
        saved = Path(trainer.log_dir or ".") / "config.yaml"
        again = f"hearshape fit --config {saved}" if saved.exists() else "hearshape fit (the same options)"
        print(f"hearshape: stopped at step {trainer.global_step}; the run's last checkpoint is {last}: resume with "
              f"{again} --ckpt_path {last}{_new_version_hint(config or {})}", file=sys.stderr)
    else:
        print("hearshape: stopped before this run saved a checkpoint (one is saved at each epoch's end); the spectra "
              "already computed stay in the cache, where it is on", file=sys.stderr)


def quiet_lightning() -> None:
    """Two lines of every Lightning run that ask nothing of a user, dropped: a deprecation inside
    Lightning's own use of torch's pytree, and an advertisement for a cloud logger."""
    import logging
    import warnings

    warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\)` is deprecated")
    rank_zero = logging.getLogger("lightning.pytorch.utilities.rank_zero")
    if not any(isinstance(f, _NoTip) for f in rank_zero.filters):
        rank_zero.addFilter(_NoTip())


class _NoTip:
    """Drops Lightning's "Tip:" lines (a cloud logger's advertisement) from its rank-zero log."""

    def filter(self, record) -> bool:
        return "Tip: For seamless cloud logging" not in record.getMessage()


def changed_options(cls: type, options: dict) -> dict:
    """The ``options`` that differ from ``cls``'s defaults, a subclass's default before its bases'
    (MeshFolder aligns rigidly by default where the base aligns nothing)."""
    import inspect

    defaults: dict = {}
    for base in reversed(cls.__mro__):  # the subclass last, so its defaults win
        if "__init__" in vars(base):
            defaults.update((n, p.default) for n, p in inspect.signature(base.__init__).parameters.items())
    return {k: v for k, v in options.items() if defaults.get(k, inspect.Parameter.empty) != v}


def _save_config_callback():
    """Lightning's SaveConfigCallback, except that ``fit``'s saved config is the run's recipe: the
    ``--ckpt_path`` it resumed from is left out (a comment at the top names it), so that ``hearshape
    fit --config .../config.yaml`` trains the same model from the start, anywhere, instead of resuming
    a checkpoint it was never asked to (or failing on a relative path that is no longer there)."""
    from lightning.pytorch.cli import SaveConfigCallback

    class SaveRecipe(SaveConfigCallback):
        def setup(self, trainer, pl_module, stage):
            resumed = self.config.get("ckpt_path") if stage == "fit" and not self.already_saved else None
            if resumed is None:
                return super().setup(trainer, pl_module, stage)
            self.config = self.config.clone()
            self.config.ckpt_path = None
            super().setup(trainer, pl_module, stage)
            path = Path(trainer.log_dir or ".") / self.config_filename
            if trainer.is_global_zero and path.is_file():
                again = _new_version_hint(self.config)
                path.write_text(f"# this run resumed from {resumed} (--ckpt_path), left out here so that this config trains "
                                f"from the start; add --ckpt_path FILE to resume{(' and' + again + ' (its version is fixed)') if again else ''}\n"
                                + path.read_text())

    return SaveRecipe


def make_cli(args: list[str], run: bool = True):
    """The LightningCLI of hearshape, parsing ``args`` (``["fit", "--config", ...]``)."""
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.cli import LightningCLI

    from hearshape.data import ShapeDataModule
    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.errors import HearshapeError
    from hearshape.registry import default_registry

    import warnings

    # main(args) passes the command line on purpose; Lightning warns when args equal sys.argv
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
    quiet_lightning()
    registry = default_registry()
    for kind in NETWORK_KINDS + ("discretization",):
        registry.names(kind)  # import every component, so class names resolve in configs

    class HearshapeCLI(LightningCLI):
        def add_arguments_to_parser(self, parser):
            # for --help only: hearshape.cli expands --preset NAME into --config <its YAML> before this parser runs
            parser.add_argument("--preset", type=Optional[str], default=None,
                                help="a named configuration of registry.yaml (hearshape list preset shows them), read as --config")
            parser.link_arguments("data.init_args.k", "model.k")
            parser.link_arguments("data.n_vertices", "model.n_vertices", apply_on="instantiate")
            # the registry's classes, not the model's Python defaults, so configs show them with their options
            parser.set_defaults({f"model.{slot}": _component(registry.get(kind, name))
                                 for slot, (kind, name) in DEFAULT_NETWORKS.items()})
            # a checkpoint at every epoch's end (and last.ckpt), whether or not validation ran; a default
            # of the parser (not a persistent trainer_defaults callback), so configs show it
            parser.set_defaults({"trainer.callbacks": [_component(ModelCheckpoint, save_last=True, save_on_train_epoch_end=True)]})

        def parse_arguments(self, parser, args):
            # a typo in a config file or an option, as one line that names the file and the close matches
            from argparse import ArgumentError

            from hearshape.cli import explain_unknown

            try:
                super().parse_arguments(parser, args)
            except ArgumentError as exc:
                sub = next((a for a in args or [] if a in self.subcommands()), None) if isinstance(args, list) else None
                better = explain_unknown(str(exc), self._parser(sub), args, training=True) if sub is not None else None
                if better is None:
                    raise
                raise HearshapeError(better) from None

        def before_instantiate_classes(self):
            top = self.config.get(str(self.subcommand), self.config)
            if top.get("preset") is not None:  # only a config file can bring it here: the CLI expanded its own
                raise HearshapeError(f"preset: {top.preset!r} in a config file is not read; give --preset {top.preset} on "
                                     "the command line, or copy that preset's YAML (hearshape list preset shows them; their files are in configs/)")
            # --trainer.enable_checkpointing false drops the default checkpoint callback, which Lightning would refuse
            cfg = top.trainer
            # --trainer.default_root_dir D moves the default loggers too (Lightning puts a logger's files, the
            # checkpoints and `test`'s report under its save_dir, which default_root_dir alone does not move)
            if cfg.get("default_root_dir") not in (None, "runs") and isinstance(cfg.get("logger"), list):
                for logger in cfg.logger:
                    given = getattr(logger, "init_args", None)
                    if given is not None and given.get("save_dir") == "runs":
                        given.save_dir = cfg.default_root_dir
            if cfg.enable_checkpointing is False and isinstance(cfg.callbacks, list):
                default = self._parser(self.subcommand).get_defaults().trainer.callbacks
                cfg.callbacks = [c for c in cfg.callbacks if c not in default] or None

        def before_fit(self):
            # a schedule that decays over the run needs the run to end: refused before anything is written
            if self.model.hparams.get("lr_schedule") == "cosine":
                from hearshape.autoencoder import check_budget

                check_budget(self.trainer)

        def _run_subcommand(self, subcommand):
            # a run that fails (on its data, say) leaves no empty version folder behind: Lightning's
            # logger makes it before hearshape reads the data; a folder with anything in it stays
            try:
                super()._run_subcommand(subcommand)
            except BaseException as exc:
                trainer = getattr(self, "trainer", None)
                folder = Path(trainer.log_dir) if trainer is not None and trainer.log_dir else None
                interrupted = isinstance(exc, (SystemExit, KeyboardInterrupt)) and trainer is not None and trainer.interrupted
                # the empty folders this run made (runs/lightning_logs/version_N), never one that was there before it;
                # a run that failed before its first step leaves only its config and hyperparameters there: those go too
                before = getattr(self, "_folders_before", None)
                if (not interrupted and before is not None and folder is not None and folder.is_dir() and trainer.global_step == 0
                        and folder.resolve() not in before and {p.name for p in folder.iterdir()} <= {"config.yaml", "hparams.yaml"}):
                    for name in ("config.yaml", "hparams.yaml"):
                        (folder / name).unlink(missing_ok=True)
                while (before is not None and folder is not None and folder.is_dir() and folder.resolve() not in before
                       and not any(folder.iterdir())):
                    folder.rmdir()
                    folder = folder.parent
                if _misconfigured(exc):  # Lightning's refusal of the run (a checkpoint past max_epochs, ...), in one line
                    raise HearshapeError(_misconfiguration(exc, self.config.get(str(subcommand), self.config))) from None
                if interrupted and getattr(trainer, "received_sigterm", False):
                    # SIGTERM (a scheduler's stop): Lightning stops at the next step; said as every command says it (exit 143)
                    from hearshape.cli import _Terminated

                    _say_where_to_resume(trainer, subcommand, self.config.get(str(subcommand), self.config))
                    raise _Terminated from None
                if interrupted and isinstance(exc, SystemExit):
                    # Ctrl-C: Lightning shuts down, then exits 1 with no word; hearshape says where to resume
                    # and exits 130 as its other commands do
                    import signal

                    signal.signal(signal.SIGINT, signal.default_int_handler)  # Lightning ignores a second one
                    _say_where_to_resume(trainer, subcommand, self.config.get(str(subcommand), self.config))
                    raise KeyboardInterrupt from None
                raise

        def _parse_ckpt_path(self):
            # Lightning reads the checkpoint's hyperparameters into the config with weights_only=True,
            # which fails with a traceback on a missing or foreign file and on hearshape's own
            # checkpoints (they carry their networks' classes): read here, refused in one line
            from hearshape.checkpoints import LIGHTNING_CKPT_NAMES, ckpt_hyperparameters, read_ckpt

            if not self.config.get("subcommand"):
                return
            path = self.config[self.config.subcommand].get("ckpt_path")
            if not path or str(path) in LIGHTNING_CKPT_NAMES:
                return
            self._ckpt = (str(path), read_ckpt(path))  # read once: the checks below use it again
            hparams = ckpt_hyperparameters(self._ckpt[1])
            if "_class_path" in hparams:
                hparams = {"class_path": hparams.pop("_class_path"), "dict_kwargs": hparams}
            if hparams:
                given = _leaves(self.config[self.config.subcommand].get("model"))
                try:
                    self.config = self.parser.parse_object({self.config.subcommand: {"model": hparams}}, self.config)
                except (SystemExit, Exception) as exc:
                    raise HearshapeError(f"--ckpt_path {path}: its model options do not parse here ({exc})") from None
                # Lightning's rule: the checkpoint's model options win; say so where they replace what was asked
                now = _leaves(self.config[self.config.subcommand].get("model"))
                changed = [f"model.{k} {given[k]!r} -> {now[k]!r}" for k in given if k in now and now[k] != given[k]]
                if changed:
                    print(f"hearshape: warning: --ckpt_path {path}: the checkpoint's model options replace the ones given: "
                          f"{', '.join(changed[:4])}{' (and %d more)' % (len(changed) - 4) if len(changed) > 4 else ''}",
                          file=sys.stderr)

        def _prepare_subcommand_kwargs(self, subcommand):
            # a --ckpt_path that Lightning would fail on late, with a traceback, is refused first in one
            # line; hearshape's checkpoints (which carry their networks' classes) load as read_checkpoint does
            from hearshape.checkpoints import LIGHTNING_CKPT_NAMES, check_ckpt_path, read_ckpt

            kwargs = super()._prepare_subcommand_kwargs(subcommand)
            path = kwargs.get("ckpt_path")
            if str(path) == "last":
                _say_where_last_is(self.trainer, subcommand)
                last = _last_checkpoint(self.trainer)
                if last is not None:  # the run it resumes has a frame too
                    _use_frame_of(self.datamodule, read_ckpt(last))
            if path is None and subcommand in ("validate", "test", "predict"):
                print(f"hearshape: warning: {subcommand} without --ckpt_path runs the model as the config builds it, with "
                      "untrained weights; give --ckpt_path FILE.ckpt to measure a trained model", file=sys.stderr)
            if path is not None and str(path) not in LIGHTNING_CKPT_NAMES:
                read, self._ckpt = getattr(self, "_ckpt", None), None  # not kept through the run: its weights are Lightning's to load
                ckpt = read[1] if read is not None and read[0] == str(path) else None
                ckpt = ckpt if ckpt is not None else read_ckpt(path)
                for line in check_ckpt_path(path, self.model, self.datamodule, ckpt=ckpt):
                    print(f"hearshape: warning: {line}", file=sys.stderr)
                _use_frame_of(self.datamodule, ckpt)  # the model's frame, not this folder's own
                epoch, most = ckpt.get("epoch"), self.trainer.max_epochs
                if subcommand == "fit" and isinstance(epoch, int) and most not in (None, -1) and epoch > most:
                    raise HearshapeError(_past_max_epochs(path, epoch, most))  # Lightning's own refusal comes after its summary
                if "weights_only" in self._subcommand_method_arguments[subcommand] and kwargs.get("weights_only") is None:
                    kwargs["weights_only"] = False
            return kwargs

        def instantiate_trainer(self, **kwargs):
            # the step-aware progress bar (hearshape.progress), unless the config names a bar or turns it off
            from lightning.pytorch.callbacks import ProgressBar

            from hearshape.progress import progress_bar

            cfg = self._get(self.config_init, "trainer", default={})
            callbacks = cfg.get("callbacks") or []
            callbacks = list(callbacks) if isinstance(callbacks, (list, tuple)) else [callbacks]
            extra = [self._get(self.config_init, c) for c in self._parser(self.subcommand).callback_keys]
            if cfg.get("enable_progress_bar") is not False and not any(isinstance(c, ProgressBar) for c in callbacks + extra):
                kwargs.setdefault("callbacks", [*callbacks, progress_bar()])
            trainer = super().instantiate_trainer(**kwargs)
            if self.save_config_callback is not None and trainer.log_dir and (Path(trainer.log_dir) / "config.yaml").exists():
                # refused here, before the loggers first write: Lightning's CSV logger deletes the folder's
                # metrics.csv when it starts, and its refusal to replace the config comes after that
                way = ("another --trainer.logger.init_args.version or --trainer.logger.init_args.save_dir" if trainer.logger is not None
                       else "another --trainer.default_root_dir (this run has no logger, so its config goes there)")
                raise HearshapeError(f"{Path(trainer.log_dir) / 'config.yaml'} exists: a run there already saved its config, "
                                     f"which this run would replace; give {way}")
            if trainer.log_dir:  # what exists before the run (the logger makes its folders later): a failed run removes only its own
                here = Path(trainer.log_dir).resolve()
                self._folders_before = {p for p in (here, *here.parents) if p.exists()}
            return trainer

        def predict(self, **kwargs):
            # the answers, kept: predictions.npz in the run's folder (Lightning alone returns and drops them)
            import numpy as np
            import torch

            from hearshape.io import atomic_path

            batches = self.trainer.predict(**kwargs) or []
            arrays = {key: torch.cat([b[key] for b in batches]).cpu().numpy() for key in (batches[0] if batches else {})}
            out = Path(self.trainer.log_dir or ".")
            out.mkdir(parents=True, exist_ok=True)
            with atomic_path(out / "predictions.npz") as tmp:
                np.savez(tmp, faces=np.asarray(self.model.template_faces), **arrays)
            shown = ", ".join(f"{k} {tuple(v.shape)}" for k, v in arrays.items())
            print(f"predictions: {out / 'predictions.npz'} ({shown}, on the data's test split)")

        def after_fit(self):
            # where the run went: Lightning says nothing of it
            ckpt = getattr(self.trainer, "checkpoint_callback", None)
            last = getattr(ckpt, "last_model_path", "") or getattr(ckpt, "best_model_path", "")
            folder = Path(self.trainer.log_dir or ".")  # a broadcast under DDP: every rank asks, or rank 0 waits for ever
            if self.trainer.is_global_zero and last:
                print(f"checkpoint: {last} (hearshape test --config {folder / 'config.yaml'} --ckpt_path {last})")

        def after_test(self):
            from hearshape.evaluate import evaluate, write_report

            model, data = self.model, self.datamodule
            metrics = evaluate(model, data, point_model=model if model.point_input else None)
            # what was evaluated: the checkpoint, and the data as the config gave it (its class, the options not at their defaults)
            given = self.config.get(str(self.subcommand), self.config)
            options = getattr(given.get("data") if hasattr(given, "get") else None, "init_args", None)
            changed = changed_options(type(data), vars(options) if options is not None else {})
            metrics["run"] = {"checkpoint": str(given.get("ckpt_path") or "") or None,
                              "data": f"{type(data).__name__}({', '.join(f'{k}={v!r}' for k, v in changed.items())})"}
            out = Path(self.trainer.log_dir or ".")
            out.mkdir(parents=True, exist_ok=True)
            report = write_report(metrics, out, title=f"hearshape test: {type(data).__name__}")
            c = data.collection
            shown = min(4, len(c.test))
            if c.template_kind == "contour":
                from hearshape.figures import contours_beside_truth

                contours_beside_truth(model.recover(data.evals["test"][:shown]), c.test[:shown], out / "recovered.png")
            elif len(c.faces):
                from hearshape.figures import recovered_beside_truth

                recovered_beside_truth(model.recover(data.evals["test"][:shown]), c.test[:shown], c.faces, out / "recovered.png")
            print(f"report: {report}")

    return HearshapeCLI(
        SpectralAutoencoder,
        ShapeDataModule,
        subclass_mode_data=True,
        args=args,
        run=run,
        trainer_defaults={"logger": _loggers(), "default_root_dir": "runs"},
        parser_kwargs={"exit_on_error": False},
        save_config_callback=_save_config_callback(),
        save_config_kwargs={"overwrite": False},
    )


# loading and registering trained models live in hearshape.checkpoints; kept importable from here
from hearshape.checkpoints import load_model, register_model, sha256  # noqa: E402
