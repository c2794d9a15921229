"""Training from the command line (LightningCLI) and loading trained models.

``hearshape fit|validate|test|predict --config FILE.yaml`` is LightningCLI over
:class:`~hearshape.model.SpectralAutoencoder` and any registered dataset. ``k`` is defined once, on the
data, and linked to the model (pi's input, rho's output); the template's vertex count is linked from
the data when it is instantiated. Runs log to CSV (and TensorBoard when installed) under ``runs/``,
checkpoint there, and save their full config beside the logs, never over the user's own file.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from hearshape.errors import HearshapeError, ShapeIOError, UnknownComponentError

__all__ = ["make_cli", "load_model", "register_model", "sha256"]

NETWORK_KINDS = ("encoder", "decoder", "mapper", "dataset")


def _loggers() -> list:
    from lightning.pytorch.loggers import CSVLogger

    loggers = [CSVLogger("runs")]
    try:
        import tensorboard  # noqa: F401
        from lightning.pytorch.loggers import TensorBoardLogger

        loggers.append(TensorBoardLogger("runs"))
    except ImportError:
        pass
    return loggers


def make_cli(args: list[str], run: bool = True):
    """The LightningCLI of hearshape, parsing ``args`` (``["fit", "--config", ...]``)."""
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.cli import LightningCLI

    from hearshape.data import ShapeDataModule
    from hearshape.model import SpectralAutoencoder
    from hearshape.registry import default_registry

    import warnings

    # main(args) passes the command line on purpose; Lightning warns when args equal sys.argv
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
    registry = default_registry()
    for kind in NETWORK_KINDS + ("discretization",):
        registry.names(kind)  # import every component, so class names resolve in configs

    class HearshapeCLI(LightningCLI):
        def add_arguments_to_parser(self, parser):
            parser.link_arguments("data.init_args.k", "model.k")
            parser.link_arguments("data.n_vertices", "model.n_vertices", apply_on="instantiate")

        def after_test(self):
            from hearshape.evaluate import evaluate, write_report

            model, data = self.model, self.datamodule
            metrics = evaluate(model, data, point_model=model if model.point_input else None)
            out = Path(self.trainer.log_dir or ".")
            out.mkdir(parents=True, exist_ok=True)
            report = write_report(metrics, out, title=f"hearshape test: {type(data).__name__}")
            c = data.collection
            if len(c.faces):
                from hearshape.figures import recovered_beside_truth

                shown = min(4, len(c.test))
                recovered_beside_truth(model.recover(data.evals["test"][:shown]), c.test[:shown], c.faces, out / "recovered.png")
            print(f"report: {report}")

    return HearshapeCLI(
        SpectralAutoencoder,
        ShapeDataModule,
        subclass_mode_data=True,
        args=args,
        run=run,
        trainer_defaults={
            "logger": _loggers(),
            "default_root_dir": "runs",
            # a checkpoint at every epoch's end (and last.ckpt), whether or not validation ran
            "callbacks": [ModelCheckpoint(save_last=True, save_on_train_epoch_end=True)],
        },
        parser_kwargs={"exit_on_error": False},
        save_config_kwargs={"overwrite": False},
    )



def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_model(name_or_path: str | os.PathLike, *, registry_path: str | os.PathLike | None = None):
    """A trained SpectralAutoencoder, in eval mode, from a checkpoint path or a name in registry.yaml.

    A registered model's file is checked against its sha256; a mismatch or an unreadable file is a
    clear error.
    """
    import yaml

    from hearshape.model import SpectralAutoencoder
    from hearshape.registry import registry_file

    path = Path(name_or_path)
    expected = None
    if path.suffix != ".ckpt" and not path.exists():
        reg_file = Path(registry_path) if registry_path else registry_file()
        models = (yaml.safe_load(reg_file.read_text()) or {}).get("models") or {} if reg_file.exists() else {}
        if str(name_or_path) not in models:
            known = ", ".join(sorted(models)) or "(none)"
            raise UnknownComponentError(
                f"no model named {str(name_or_path)!r} in {reg_file} and no such checkpoint file; registered models: {known}"
            )
        entry = models[str(name_or_path)]
        path = Path(entry["file"])
        if not path.is_absolute():
            path = reg_file.parent / path
        expected = entry.get("sha256")
        if expected is not None and not (isinstance(expected, str) and re.fullmatch(r"[0-9a-f]{64}", expected)):
            raise HearshapeError(
                f"{reg_file}: model {str(name_or_path)!r} has sha256 {expected!r}; expected 64 hex digits, quoted in YAML"
            )
    if not path.exists():
        raise ShapeIOError(f"{path}: no such checkpoint")
    if expected and sha256(path) != expected:
        raise HearshapeError(f"{path}: sha256 {sha256(path)} does not match the registry's {expected}; the file changed or is corrupt")
    try:
        model = SpectralAutoencoder.load_from_checkpoint(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise ShapeIOError(f"{path}: not a readable hearshape checkpoint ({type(exc).__name__}: {exc})") from None
    return model.eval()


def register_model(name: str, checkpoint: str | os.PathLike, *, registry_path: str | os.PathLike | None = None,
                   overwrite: bool = False) -> dict:
    """Add a trained model to registry.yaml's ``models``: its file, sha256, dataset, discretization and k.

    The file is stored relative to the registry when it lies under the registry's folder. An existing
    name is replaced only with ``overwrite``; the rest of the file, comments included, is kept.
    """
    import yaml

    from hearshape.io import atomic_path
    from hearshape.registry import registry_file

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise HearshapeError(f"a model name should be letters, digits, '_', '.' or '-', got {name!r}")
    model = load_model(checkpoint)  # a clear error for anything that is not a hearshape checkpoint
    if "discretization" not in model.info:
        raise HearshapeError(f"{checkpoint}: this checkpoint carries no dataset or discretization (not trained on a hearshape dataset)")
    reg_file = Path(registry_path) if registry_path else registry_file()
    text = reg_file.read_text() if reg_file.exists() else ""
    models = dict((yaml.safe_load(text) or {}).get("models") or {})
    if name in models and not overwrite:
        raise HearshapeError(f"{reg_file}: a model named {name!r} is registered already; pass --overwrite true to replace it")
    ckpt = Path(checkpoint).resolve()
    try:
        file = str(ckpt.relative_to(reg_file.resolve().parent))
    except ValueError:
        file = str(ckpt)
    entry = {
        "file": file,
        "sha256": sha256(ckpt),
        "dataset": model.info.get("dataset"),
        "discretization": model.info["discretization"],
        "normalize": model.info.get("normalize", "none"),
        "k": int(model.hparams.k),
        "n_vertices": int(model.hparams.n_vertices),
        "encoder": type(model.encoder).__name__,
    }
    models[name] = entry
    block = yaml.safe_dump({"models": models}, sort_keys=False)
    lines = text.splitlines(keepends=True)
    start = next((i for i, line in enumerate(lines) if re.match(r"models\s*:", line)), None)
    if start is None:
        new = text + ("" if not text or text.endswith("\n") else "\n") + block
    else:
        end = next((j for j in range(start + 1, len(lines)) if lines[j][:1] not in (" ", "\t", "\n", "")), len(lines))
        new = "".join(lines[:start]) + block + "".join(lines[end:])
    with atomic_path(reg_file, overwrite=True) as tmp:
        tmp.write_text(new)
    return entry
