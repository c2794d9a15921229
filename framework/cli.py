"""The ``hearshape`` command: one entry point, every subcommand parsed by jsonargparse.

``main(args)`` is what the console script and the tests call. Every :class:`HearshapeError` and
every parse error ends as one line on stderr and exit code 2, with no traceback and no partial
output file.
"""

from __future__ import annotations

import difflib
import json
import os
import re
import sys
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from jsonargparse import ActionConfigFile, ArgumentParser

from hearshape.errors import HearshapeError
from hearshape.registry import KINDS, default_registry

__all__ = ["main", "run", "build_parser"]

PROG = "hearshape"


class CLIError(HearshapeError):
    """A command-line usage error."""


def _parser(**kwargs) -> ArgumentParser:
    return ArgumentParser(exit_on_error=False, **kwargs)


def _spectrum_parser() -> ArgumentParser:
    from hearshape.discretization import Discretization
    from hearshape.io import FORCE
    from hearshape.spectrum import DEFAULT_DISCRETIZATION

    p = _parser(description="Laplace-Beltrami spectra of meshes, point clouds and contours.")
    p.add_argument("--config", action=ActionConfigFile, help="a YAML file (or string) of these options")
    p.add_argument("--preset", type=Optional[str], default=None, help="a named config of registry.yaml (hearshape list preset shows them)")
    from hearshape.io import READERS

    formats = ", ".join(s[1:].upper() for s in READERS)  # every format hearshape.load reads, as it reads them
    p.add_argument("paths", nargs="+", help=f"shape files ({formats}), or folders of them (their own files, not their subfolders')")
    p.add_argument(
        "--discretization",
        type=Discretization,
        default={"class_path": DEFAULT_DISCRETIZATION},
        help="registered name (hearshape list discretization); options as --discretization.OPTION VALUE",
    )
    p.add_argument("-k", "--k", type=int, default=30, help="number of non-zero eigenvalues")
    p.add_argument("--normalize", type=Literal["none", "area"], default="none", help="'area' makes spectra scale-invariant")
    p.add_argument("--format", type=Literal["table", "json"], default="table", help="stdout format")
    p.add_argument("--out", type=Optional[str], default=None, help="also write every spectrum to this .npz file")
    p.add_argument("--overwrite", type=bool, nargs="?", const=True, default=False, help="replace --out if it exists")
    p.add_argument("--workers", type=int, default=1, help="parallel processes")
    p.add_argument("--threads", type=Optional[int], default=None,
                   help="BLAS threads of this process (default: the libraries' own; under torchrun, the machine's cores shared among its ranks)")
    p.add_argument("--components", type=Literal["error", "largest"], default="error", help="meshes of several components")
    p.add_argument("--repair", type=bool, nargs="?", const=True, default=False, help="merge duplicate vertices, drop degenerate faces first")
    p.add_argument("--force", type=Optional[Literal[FORCE]], default=None,
                   help=f"read every file as this shape type ({', '.join(FORCE)}): a mesh's vertices as points, a flat mesh's boundary as a contour")
    p.add_argument("--cache", type=bool, default=True,
                   help="reuse spectra cached in $HEARSHAPE_CACHE_DIR/spectra (default: ~/.cache/hearshape/spectra, or under $XDG_CACHE_HOME)")
    p.add_argument(
        "--factorization", type=Literal["auto", "cvxopt", "cholespy", "cholmod", "superlu"], default="auto",
        help="sparse factorization of the eigensolver",
    )
    return p


LISTED = (*KINDS, "preset", "model")  # what `hearshape list KIND` shows: components, and registry.yaml's tables


def _list_parser() -> ArgumentParser:
    p = _parser(description="Registered components (kind, name, module, summary); with KIND preset or model, "
                            "the presets or the registered models of registry.yaml.")
    p.add_argument("kind", nargs="?", type=Optional[Literal[LISTED]], default=None,
                   help="only this kind of component, or preset, or model")
    return p


def _demo_parser() -> ArgumentParser:
    p = _parser(description="The main job on built-in data: spectra, a dense and a point-cloud model, evaluation, figures.")
    p.add_argument("--out", type=str, default="runs/demo", help="results folder")
    p.add_argument("--n_train", type=int, default=600, help="training shapes")
    p.add_argument("--n_test", type=int, default=48, help="held-out shapes")
    p.add_argument("--steps", type=int, default=2000, help="training steps of each model")
    p.add_argument("--overwrite", type=bool, nargs="?", const=True, default=False, help="replace an earlier demo's results in --out")
    return p


def _register_parser() -> ArgumentParser:
    p = _parser(description="Add a trained model to registry.yaml: its file, sha256, dataset, discretization and k.")
    p.add_argument("name", type=str, help="the name hearshape recover --model NAME will use")
    p.add_argument("checkpoint", type=str, help="a checkpoint written by hearshape fit or hearshape demo")
    p.add_argument("--registry", type=Optional[str], default=None, help="the registry file (default: $HEARSHAPE_REGISTRY, else the project's)")
    p.add_argument("--overwrite", type=bool, nargs="?", const=True, default=False, help="replace a model registered under the same name")
    return p


def _explore_parser() -> ArgumentParser:
    p = _parser(description="A spectrum-driven shape explorer in the browser: one slider per eigenvalue, the shape follows.")
    p.add_argument("--model", type=str, required=True, help="a checkpoint (.ckpt) or a model named in registry.yaml")
    p.add_argument("--shape", type=Optional[str], default=None, help="a mesh (any connectivity) or spectrum file to start from")
    p.add_argument("--host", type=str, default="127.0.0.1", help="the address to bind (127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="the port")
    p.add_argument("--out", type=str, default="explored", help="the folder 'save as PLY' writes to")
    return p


SUBCOMMANDS = {
    "list": (_list_parser, "list registered components"),
    "spectrum": (_spectrum_parser, "compute Laplace-Beltrami spectra of shape files"),
    "demo": (_demo_parser, "the main job on built-in data"),
    "register": (_register_parser, "add a trained model to registry.yaml"),
    "explore": (_explore_parser, "explore shapes by editing their spectrum, in the browser"),
}

LIGHTNING = {
    "fit": "train a model (LightningCLI: --config FILE.yaml, --print_config, --model.encoder NAME, ...)",
    "validate": "validate a model",
    "test": "evaluate a model on its data's held-out split: Table-1 errors, report.md, a plot",
    "predict": "run a model's predictions",
}


def tasks() -> dict:
    """Subcommand name -> registered Task class."""
    from hearshape.registry import _WAY_OUT, BUILTIN_PLUGINS

    reg = default_registry()
    out = {}
    # hearshape's own tasks first: where a plugin's asks for a taken name, the plugin's is the newcomer
    for cls in sorted((reg.get("task", n) for n in reg.names("task")), key=lambda c: (reg.plugin_of(c) not in BUILTIN_PLUGINS, c.__name__)):
        if cls.command in SUBCOMMANDS or cls.command in LIGHTNING or cls.command in out:
            other = out.get(cls.command)
            by = ("hearshape's own command" if other is None else
                  f"hearshape's task {other.__module__}.{other.__qualname__}" if reg.plugin_of(other) in BUILTIN_PLUGINS else
                  f"the task {other.__module__}.{other.__qualname__} of plugin {reg.plugin_of(other)!r}")
            mine = reg.plugin_of(cls)
            raise HearshapeError(f"task {cls.__module__}.{cls.__qualname__} of plugin {mine!r} takes the subcommand name "
                                 f"{cls.command!r}, which {by} has; give it another command"
                                 + ("" if mine in BUILTIN_PLUGINS else f"; {_WAY_OUT}"))
        out[cls.command] = cls
    return out


def build_parser(only: str | None = None) -> ArgumentParser:
    """The whole ``hearshape`` parser, or with ``only`` just that subcommand's (a command builds no
    parser it does not run: generating every task's options from its signature costs time)."""
    if only is None or only == "spectrum" or only in tasks():
        default_registry().names("discretization")  # imports the discretizations, so their names resolve
    parser = _parser(prog=PROG, description="hearshape: shapes from spectra, spectra from shapes.")
    from hearshape import __version__

    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subcommands(dest="subcommand")
    for name, help_ in LIGHTNING.items():  # listed for --help; parsed by LightningCLI itself
        if only is None:
            sub.add_subcommand(name, _parser(description=help_, add_help=False), help=help_)
    for name, (make, help_) in SUBCOMMANDS.items():
        if only in (None, name):
            sub.add_subcommand(name, make(), help=help_)
    for name, task in tasks().items():
        if only in (None, name):
            sub.add_subcommand(name, task.parser(), help=task.summary())
    return parser


# -- commands -------------------------------------------------------------------------------------


def cmd_list(cfg) -> int:
    if cfg.kind in ("preset", "model"):
        from hearshape.registry import builtin_registry_file, preset_sources, read_registry, registry_file

        file = registry_file()
        table = read_registry(file)[f"{cfg.kind}s"]
        if cfg.kind == "preset":  # the built-in ones too, under a registry of the user's own: both files named
            sources = preset_sources(file)
            builtin = builtin_registry_file()
            if builtin.exists() and builtin.resolve() != file.resolve():
                print(f"# {file}{'' if file.exists() else ' (not written yet)'}, {builtin}")
                file = None
            header = ("preset", "command", "summary")
            rows = [(name, str(p["command"]), str(p.get("summary", ""))) for name, (p, _) in sources.items()]
        else:
            header = ("model", "dataset", "discretization", "k", "file")
            rows = [(name, str(m.get("dataset", "")), str((m.get("discretization") or {}).get("class_path", "")).rsplit(".", 1)[-1],
                     str(m.get("k", "")), str(m["file"])) for name, m in table.items()]
        if file is not None:
            print(f"# {file}" + ("" if rows else f": no {cfg.kind}s"))
    else:
        header = ("kind", "name", "module", "summary")
        rows = default_registry().rows(cfg.kind)
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(header[:-1])]
    for row in (header, *rows):
        print("  ".join(f"{cell:{w}}" for cell, w in zip(row, widths)) + f"  {row[-1]}")
    return 0


def cmd_spectrum(cfg, disc) -> int:
    from hearshape.io import load
    from hearshape.spectrum import progress_kind, spectra
    from hearshape.spectrum_files import write_spectra

    out = Path(cfg.out) if cfg.out else None
    if out is not None:
        if out.suffix.lower() != ".npz":
            raise CLIError(f"--out should name a .npz file, got {cfg.out}")
        if out.is_dir():
            raise CLIError(f"{out} is a folder; name a .npz file to write (in it, or beside it)")
        if out.exists() and not cfg.overwrite:
            raise CLIError(f"{out} exists; pass --overwrite true to replace it")
        if not out.parent.is_dir():  # said now, not after every spectrum is computed
            raise CLIError(f"{out.parent}: {'not a folder' if out.parent.exists() else 'no such folder'} (--out {cfg.out})")
        from hearshape.task import check_folder, check_not_an_input

        check_not_an_input(cfg, [out])
        check_folder(out)  # and that it can be written there (a read-only disk was found after every spectrum)
    cfg.paths = _expand_folders(cfg.paths)
    shapes = [load(p, force=cfg.force) for p in cfg.paths]
    share = _distributed_share(cfg)
    try:
        results = spectra(
            shapes, disc, k=cfg.k, normalize=cfg.normalize, components=cfg.components, repair=cfg.repair,
            workers=cfg.workers, cache=cfg.cache, progress=progress_kind(), factorization=cfg.factorization,
            names=cfg.paths, threads=cfg.threads, **share,
        )
    finally:
        if share:
            import torch.distributed as dist

            dist.destroy_process_group()
    if share and share["rank"] != 0:  # every rank holds every spectrum; rank 0 alone writes and prints them
        return 0
    # printed first: standard output that cannot be written (a full disk) leaves no --out behind; a
    # reader that stopped early (`| head`) had all it wanted, and --out is written all the same
    closed = None
    try:
        if cfg.format == "json":
            for path, r in zip(cfg.paths, results):
                print(json.dumps(r.to_json(path=path)))
        else:
            _print_table(cfg.paths, results, disc)
        sys.stdout.flush()
    except BrokenPipeError as exc:
        closed = exc
    except OSError as exc:
        raise CLIError(f"standard output: {exc.strerror or exc}{'; --out was not written' if out is not None else ''}") from None
    if out is not None:
        config = {"discretization": disc.name, "options": disc.options, "k": cfg.k, "normalize": cfg.normalize}
        write_spectra(out, results, cfg.paths, config, overwrite=cfg.overwrite)
    if closed is not None:
        raise closed
    return 0


#: what a folder given to ``hearshape spectrum`` is not read for, of the formats hearshape reads: NPY,
#: NPZ and TXT hold anything (spectra, an earlier --out), so a folder's are left alone
FOLDER_SKIPS = (".npy", ".npz", ".txt")


def _expand_folders(paths: list[str]) -> list[str]:
    """Each folder among ``paths`` as its shape files (not its subfolders), sorted by name; the other
    files in it are named in one warning. A folder with no shape file is an error."""
    from hearshape.io import READERS

    FOLDER_SUFFIXES = tuple(s for s in READERS if s not in FOLDER_SKIPS)
    out = []
    for path in paths:
        folder = Path(path)
        if not folder.is_dir():
            out.append(path)
            continue
        entries = sorted(f for f in folder.iterdir() if not f.name.startswith("."))
        files = [f for f in entries if f.is_file()]
        found = [f for f in files if f.suffix.lower() in FOLDER_SUFFIXES]
        others = [f.name for f in files if f.suffix.lower() not in FOLDER_SUFFIXES]
        # what a dataset stored as subject/*.ply holds below, and links that lead nowhere: skipped, but said
        below = {f.name: sum(1 for g in f.iterdir() if g.suffix.lower() in FOLDER_SUFFIXES and g.is_file())  # one level: subject/*.ply
                 for f in entries if f.is_dir()}
        below = {name: n for name, n in below.items() if n}
        broken = [f.name for f in entries if f.is_symlink() and not f.exists()]
        sub = ""
        if below:
            names = ", ".join(list(below)[:3]) + (f" and {len(below) - 3} more" if len(below) > 3 else "")
            sub = (f"{len(below)} subfolder{'s' * (len(below) > 1)} ({names}) with {sum(below.values())} shape file{'s' * (sum(below.values()) > 1)}, which a "
                   f"folder is not read into: name {'them' if len(below) > 1 else 'it'} too, or {folder}/*/*.ply")
        if not found:
            raise CLIError(f"{folder}: a folder with no shape file ({', '.join(s[1:].upper() for s in FOLDER_SUFFIXES)})"
                           f"{'; it holds ' + sub if sub else ''}; name NPY, NPZ or TXT files one by one")
        skipped = []
        if others:
            shown = ", ".join(others[:5]) + (f" and {len(others) - 5} more" if len(others) > 5 else "")
            skipped.append(f"{len(others)} file{'s' * (len(others) > 1)} that {'are' if len(others) > 1 else 'is'} not "
                           f"meshes or point clouds ({shown})")
        if broken:
            skipped.append(f"{len(broken)} link{'s' * (len(broken) > 1)} to nothing ({', '.join(broken[:5])})")
        if sub:
            skipped.append(sub)
        if skipped:
            print(f"{PROG}: warning: {folder}: skipping {'; '.join(skipped)}", file=sys.stderr)
        out += [str(f) for f in found]
    return out


def _distributed_share(cfg) -> dict:
    """Under torchrun (``WORLD_SIZE`` above 1 in the environment): this rank's part in
    :func:`hearshape.spectra` across processes, over a gloo process group; else nothing."""
    import logging
    import os

    world = int(os.environ.get("WORLD_SIZE", "1") or 1)
    if world <= 1:
        return {}
    if not cfg.cache:
        raise CLIError("spectra across torchrun's processes meet in the cache: drop --cache false (and point "
                       "$HEARSHAPE_CACHE_DIR at a folder every node sees)")
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group("gloo")  # torchrun's MASTER_ADDR, MASTER_PORT, RANK and WORLD_SIZE
    logger = logging.getLogger("hearshape.spectra")
    if not logger.handlers:  # each rank's line of what it computed, once however often main() runs
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(_Prefixed())
        logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    return {"rank": dist.get_rank(), "world_size": dist.get_world_size(), "barrier": dist.barrier}


class _Prefixed:
    """A log line as hearshape says it: ``hearshape: `` before it, once (a warning already begins so)."""

    def format(self, record) -> str:
        text = record.getMessage()
        return text if text.startswith(f"{PROG}: ") else f"{PROG}: {text}"


def _print_table(paths, results, disc) -> None:
    r0 = results[0]
    print(f"# {disc!r}, k={r0.k}, normalize={r0.normalize}")
    for i, (path, r) in enumerate(zip(paths, results)):
        print(f"# [{i}] {path}: V={r.n_vertices} D={r.n_dofs} area={r.area:.6g} seconds={r.seconds:.3f}{' (cached)' * r.cached}")
    header = "  ".join(f"{f'[{i}]':>14}" for i in range(len(results)))
    print(f"{'i':>3}  {header}")
    for j in range(r0.k):
        print(f"{j + 1:>3}  " + "  ".join(f"{r.eigenvalues[j]:14.8g}" for r in results))


def cmd_demo(cfg) -> int:
    from hearshape.demo import run_demo

    metrics = run_demo(cfg.out, n_train=cfg.n_train, n_test=cfg.n_test, steps=cfg.steps, overwrite=cfg.overwrite)
    print((Path(cfg.out) / "report.md").read_text())
    se = metrics["shape_error"]
    print(f"results in {cfg.out}/: model.ckpt, pointcloud.ckpt, report.md, metrics.json, test/, recovered/, *.png")
    print(f"model / nearest neighbour at full resolution: {se['model']['full'] / se['nearest_neighbour']['full']:.2f}; "
          f"model / the mean training shape: {se['model']['full'] / metrics['mean_shape']:.2f}")
    return 0


def cmd_explore(cfg) -> int:
    import time as _time

    from hearshape.checkpoints import load_model
    from hearshape.explorer import Explorer
    from hearshape.task import read_input

    model = load_model(cfg.model)
    seeds = {}
    if cfg.shape:
        seeds[Path(cfg.shape).name] = model.spectrum_of(read_input(cfg.shape, model))
    seeds.update({name: np.asarray(ev) for name, ev in model.examples.items()})
    explorer = Explorer(model, seeds, out_dir=cfg.out)
    try:
        server = explorer.serve(cfg.host, cfg.port)
    except OSError as exc:
        raise CLIError(f"cannot serve on {cfg.host}:{cfg.port}: {exc}") from None
    print(f"hearshape explorer: http://{cfg.host}:{server.get_port()}  (Ctrl-C to stop; first update {explorer.latency_ms:.1f} ms)",
          flush=True)
    try:
        while True:
            _time.sleep(3600)
    except KeyboardInterrupt:
        server.stop()
    return 0


def run_lightning(args: list[str]) -> int:
    import re

    from hearshape.training import _misconfigured, make_cli

    try:
        make_cli(args)
    except Exception as exc:
        if _misconfigured(exc):  # Lightning's refusal of the Trainer's own options (--trainer.accelerator gpu here), in one line
            raise CLIError(f"Lightning refused the run: {' '.join(str(exc).split())}") from None
        if not isinstance(exc, RuntimeError):
            raise
        # Lightning's refusal to save a run's config over an existing one, in words
        found = re.search(r"SaveConfigCallback expected (.+?) to NOT exist", str(exc))
        if found is None:
            raise
        raise CLIError(f"{found.group(1)} exists: a run there already saved its config, which this run would replace; "
                       "give another --trainer.logger.init_args.version or --trainer.logger.init_args.save_dir (without a "
                       "logger, another --trainer.default_root_dir)") from None
    return 0


# -- entry point ----------------------------------------------------------------------------------


def _one_line(exc: BaseException) -> str:
    text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return _expected(_required(_union_problem(text.replace('Parser key "', '"'))))


def _expected(text: str) -> str:
    """jsonargparse's "\"align\": Expected a typing.Literal['none', 'rigid']. Got value: bogus" as
    "align: expected one of 'none', 'rigid', got 'bogus'" (and "expected an int, got 'many'")."""
    text = re.sub(r"Expected a typing\.Literal\[(?P<choices>[^\]]*)\]\. Got value: (?P<value>.*)$",
                  lambda m: f"expected one of {m.group('choices')}, got {m.group('value')!r}", text)
    text = re.sub(r"Expected a <class '(?P<type>\w+)'>\. Got value: (?P<value>.*)$",
                  lambda m: f"expected {'an' if m.group('type')[0] in 'aeiou' else 'a'} {m.group('type')}, got {m.group('value')!r}", text)
    return re.sub(r'(^|: )"([\w.]+)": ', r"\1\2: ", text)


def _required(text: str) -> str:
    """jsonargparse's "the following arguments are required: style-transfer.style" as the command
    line spells them: ``--style`` for an option, ``MESH`` for a positional argument."""
    found = re.match(r"^the following arguments are required: (.+)$", text)
    if not found:
        return text
    names = []
    for item in found.group(1).split(", "):
        command, _, dest = item.strip().partition(".")
        spelled = item
        if dest:
            try:
                sub = build_parser(only=command)._subcommands_action._name_parser_map[command]
                action = next(a for a in sub._actions if a.dest == dest)
                spelled = max(action.option_strings, key=len) if action.option_strings else (action.metavar or dest)
            except Exception:  # not a subcommand's: as jsonargparse said it
                spelled = item
        names.append(spelled)
    return f"the following arguments are required: {', '.join(names)}"


#: jsonargparse's message for a class option (``data: {class_path: ..., init_args: ...}``) that one of
#: its Union's subtypes refuses: the subtypes tried, then each one's error, the class's and NoneType's
_UNION = re.compile(r"^(?P<key>\S+): (?:Does not validate against any of the Union subtypes .*?)?"
                    r"Problem with given class_path '(?P<cls>[^']+)': (?P<why>.*?)(?: - Expected a <class 'NoneType'>.*)?$")


#: the same for a class option typed as a callable (a model's encoder, decoder, pi and rho)
_CALLABLE = re.compile(r"^(?P<key>\S+): Does not validate against any of the Union subtypes .*?"
                       r"expects a function or a callable class: (?P<why>.*?)\. Got value: Namespace\(class_path='(?P<cls>[^']+)'.*$")


#: the same for an optional choice (``Optional[Literal[...]]``, such as ``hearshape list KIND``)
_CHOICE = re.compile(r"^(?P<key>\S+): Does not validate against any of the Union subtypes .*?Errors: - Expected a "
                     r"typing\.Literal\[(?P<choices>[^\]]*)\] - Expected a <class 'NoneType'>.*Given value: (?P<value>.*)$")


def _union_problem(text: str) -> str:
    """jsonargparse's long message for a class option's wrong init_args (a 1000-character line that
    repeats the whole value) as what a user needs: the option, the class, the problem, and for an
    unknown option the close matches among the class's own."""
    choice = _CHOICE.match(text)
    if choice:
        return f"{choice.group('key')}: expected one of {choice.group('choices')}, got {choice.group('value')!r}"
    found = _UNION.match(text) or _CALLABLE.match(text)
    if not found:
        return text
    key, cls = found.group("key").strip('"'), found.group("cls")
    why = re.sub(r"\s*Given value type: .*$", "", found.group("why")).strip()  # the value again, as jsonargparse holds it
    short = cls.rsplit(".", 1)[-1]
    inner = _union_problem(why) if re.match(r'^"?[\w.]+"?: ', why) else why
    if inner != why:  # a class option inside this one's init_args (data's discretization): its problem, under both keys
        return re.sub(r'^"?([\w.]+)"?', lambda m: f"{key}.{m.group(1)}", inner, count=1)
    unknown = re.match(r"Option '([^']+)' is not accepted", why)
    if unknown:
        try:
            import importlib
            import inspect

            module, _, name = cls.rpartition(".")
            params = []
            for klass in getattr(importlib.import_module(module), name).__mro__:  # **kwargs: the bases' options too
                sig = inspect.signature(klass.__init__).parameters
                params += [p for p, v in sig.items() if p != "self" and v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)
                           and p not in params]
                if not any(v.kind == v.VAR_KEYWORD for v in sig.values()):
                    break
        except Exception:  # the class is jsonargparse's to find; the message stays as it was
            params = None
        close = difflib.get_close_matches(unknown.group(1), params or [], n=3)
        hint = f" (did you mean {' or '.join(close)}?)" if close else ""
        if params is not None:
            why = (f"{short} takes no option {unknown.group(1)!r}{hint}; "
                   + (f"its options: {', '.join(params)}" if params else "it takes no options"))
    return f"{key} ({short}): {why}"


_NOT_ACCEPTED = re.compile(r"(?P<what>Group|Subcommand) '(?P<group>[^']+)' does not accept option '(?P<option>[^']+)'")
_REFUSED = re.compile(r"""^(?:Parser key )?"?(?P<group>[\w.]+)"?:\s.*Option '(?P<option>[^']+)' is not accepted""", re.S)
_UNRECOGNIZED = re.compile(r"^unrecognized arguments: (?P<rest>.*)$")
SHOWN_OPTIONS = 20  # an unknown option's message lists at most this many of its group's options


def explain_unknown(message: str, parser, args: list[str], *, training: bool = False) -> str | None:
    """jsonargparse's "Group 'model' does not accept option 'encodr'" (a config file's typo) and
    "unrecognized arguments: --model.encodr" as what a user needs: the config file that holds the
    key, the close matches among the group's options, and the options themselves; None where the
    message is neither."""
    dests = sorted({a.dest for a in parser._actions if not a.dest.endswith(".help")})
    bare = re.match(r"^Option '(?P<option>[\w.]+)' is not accepted$", message.strip()) if training else None
    if bare:  # a config's unknown top-level key as jsonargparse says it when the key holds a class's init_args
        command = next((a for a in args or [] if not str(a).startswith("-")), "the command")
        message = f"Subcommand '{command}' does not accept option '{bare.group('option')}'"
    found = _NOT_ACCEPTED.search(message)
    if found:
        group, option, what = found.group("group"), found.group("option"), found.group("what")
        if what == "Subcommand" and "." in option:  # a dotted key (trainer.max_stepz): the unknown part is past its known groups
            parts = option.split(".")
            known = max((i for i in range(1, len(parts)) if any(d.startswith(".".join(parts[:i]) + ".") for d in dests)), default=0)
            if known:
                group, option, what = ".".join(parts[:known]), parts[known], "Group"
            else:
                option = parts[0]
        # a group's keys are dotted below it (model.encoder); a subcommand's are its own (recover's figure)
        prefix, key = (f"{group}.", [*group.split("."), option]) if what == "Group" else ("", [option])
        options = list(dict.fromkeys(d[len(prefix):].split(".")[0] for d in dests
                                     if d.startswith(prefix) and d not in ("config", "print_config", "help")))
        files = [f for f in _config_files(args) if _holds(f, key)]
        said = f"{prefix}{option}{' in ' + ', '.join(files) if files else ''}: {group} takes no option {option!r}"
        close = difflib.get_close_matches(option, options, n=3)
        if close:
            return f"{said} (did you mean {' or '.join(close)}?)"
        shown = ", ".join(options[:SHOWN_OPTIONS]) + (f" and {len(options) - SHOWN_OPTIONS} more" if len(options) > SHOWN_OPTIONS else "")
        return f"{said}; its options: {shown or 'none'}"
    found = re.match(r"^the following arguments are required: (.+)$", message) if training else None
    if found:  # a training command's: its data (or another group) as the command line spells it, and how to give it
        names = [item.strip().partition(".")[2] or item.strip() for item in found.group(1).split(",")]
        hint = ("; give the data with --config FILE.yaml (the configs/ of the checkout, or the config.yaml a run saved), "
                "--preset NAME (hearshape list preset) or --data NAME (hearshape list dataset)") if "data" in names else ""
        return f"the following arguments are required: {', '.join('--' + n for n in names)}{hint}"
    found = _REFUSED.search(message)
    if found:
        files = [f for f in _config_files(args) if _holds(f, [*found.group("group").split("."), found.group("option")])]
        text = " ".join(line.strip() for line in message.splitlines() if line.strip())
        return re.sub(r"^(\S+ \([^)]*\))", rf"\1 in {', '.join(files)}", _one_line(text), count=1) if files else None
    flat = _one_line(message)
    found = (re.match(r"^(?P<outer>[\w.]+) \([\w.]+\): (?P<key>[\w.]+): (?P<why>expected .*)$", flat)
             or re.match(r"^(?P<key>[\w.]+): (?P<why>expected .*)$", flat))
    if found:  # a value of the wrong type or choice: the config file that gave it
        keys = [*(found.groupdict().get("outer") or "").split("."), *found.group("key").split(".")]
        keys = [k for k in keys if k]
        got = re.search(r", got '(.*)'$", found.group("why"))
        # the last file that gives this very value: a later file, or the command line, replaces an earlier one's
        files = [f for f in _config_files(args) if got and str(_value_at(f, keys)) == got.group(1)]
        return f"{'.'.join(keys)} in {files[-1]}: {found.group('why')}" if files else None
    found = _UNRECOGNIZED.search(message)
    if found:
        known = [s for a in parser._actions for s in a.option_strings if not s.endswith(".help")]
        hints = []
        for flag in found.group("rest").split():
            close = difflib.get_close_matches(flag.partition("=")[0], known, n=1) if flag.startswith("--") else []
            hints += [f"{close[0]} for {flag.partition('=')[0]}"] if close else []
        return f"{message} (did you mean {', '.join(hints)}?)" if hints else None
    return None


def _config_files(args: list[str]) -> list[str]:
    """The files given as ``--config FILE`` (or ``--config=FILE``), in order; YAML given inline is not a file."""
    given = [v for a, v in zip(args, args[1:]) if a in ("-c", "--config")]
    given += [a.partition("=")[2] for a in args if a.startswith("--config=")]
    return [f for f in given if Path(f).is_file()]


_ABSENT = object()


def _holds(path: str, keys: list[str]) -> bool:
    """Whether the YAML file at ``path`` has the nested key ``keys`` (a class's ``init_args`` level
    passed through, as configs write them)."""
    return _value_at(path, keys) is not _ABSENT


def _value_at(path: str, keys: list[str]):
    """The value of the nested key ``keys`` in the YAML file at ``path``, or ``_ABSENT``."""
    import yaml

    try:
        node = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return _ABSENT
    for key in keys:
        if isinstance(node, dict) and key not in node and isinstance(node.get("init_args"), dict):
            node = node["init_args"]
        if not isinstance(node, dict) or key not in node:
            return _ABSENT
        node = node[key]
    return node


COMPONENT_FLAGS = {
    "--discretization": "discretization",
    "--data": "dataset",
    "--data.discretization": "discretization",
    "--data.init_args.discretization": "discretization",
    "--model.encoder": "encoder",
    "--model.decoder": "decoder",
    "--model.pi": "mapper",
    "--model.rho": "mapper",
}


def _check_names(args: list[str]) -> None:
    """Answer an unknown component name (``--discretization NAME``, ``--model.encoder NAME``, ...) with
    the registry's own error: the close matches and every registered name."""
    for i, arg in enumerate(args):
        key, eq, value = arg.partition("=")
        value = value if eq else (args[i + 1] if i + 1 < len(args) else "")
        if key in COMPONENT_FLAGS:
            if value and "." not in value and not value.lstrip().startswith(("{", "[")):
                default_registry().get(COMPONENT_FLAGS[key], value)
        elif key in ("--config", "-c") and value:
            _check_config_names(value)


def _check_config_names(config: str) -> None:
    """:func:`_check_names` for the components a config file (or YAML string) names, as ``data:
    MeshFoldr`` or ``class_path: MeshFoldr`` (jsonargparse's answer was a Union dump), the file named."""
    import yaml

    from hearshape.errors import HearshapeError

    try:
        is_file = Path(config).is_file()
        tree = yaml.safe_load(Path(config).read_text() if is_file else config)
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return  # jsonargparse says what is wrong with the file
    for flag, kind in COMPONENT_FLAGS.items():
        node = tree
        for part in flag[2:].split("."):
            node = node.get(part) if isinstance(node, dict) else None
        name = node.get("class_path") if isinstance(node, dict) else node
        if isinstance(name, str) and name and "." not in name:
            try:
                default_registry().get(kind, name)
            except HearshapeError as exc:
                where = config if is_file else "the config"
                raise type(exc)(f"{flag[2:]} in {where}: {exc}") from None


def _expand_presets(args: list[str]) -> list[str]:
    """``--preset NAME`` becomes ``--config <its YAML>`` in place, so later options still override it."""
    import yaml

    from hearshape.registry import get_preset

    out, i = [], 0
    command = next((a for a in args if a in SUBCOMMANDS or a in LIGHTNING or a in tasks()), None)
    while i < len(args):
        key, eq, value = args[i].partition("=")
        if key == "--preset":
            if not eq:
                i += 1
                value = args[i] if i < len(args) else ""
            config = get_preset(value, command)  # a task has no presets: an error
            before = [a.partition("=")[0] for a in out if re.match(r"--?[A-Za-z]", a)]
            if before:  # jsonargparse reads in order: the preset's values replace these wherever it sets them
                print(f"{PROG}: warning: --preset {value} comes after {', '.join(before)}: where the preset sets "
                      "those, its values replace them; give options after --preset to override it", file=sys.stderr)
            out += ["--config", str(config) if not isinstance(config, dict) else yaml.safe_dump(config)]
        else:
            out.append(args[i])
        i += 1
    return out


class _Terminated(BaseException):
    """SIGTERM (``kill PID``, a scheduler's stop) as an exception, so that a command stops the way
    Ctrl-C stops it: worker processes ended, nothing half-written left (the default action ends
    this process alone, and its workers lived on)."""


def _on_sigterm(signum, frame):
    raise _Terminated


def main(args: list[str] | None = None) -> int:
    """Run the ``hearshape`` command with ``args`` (default: ``sys.argv[1:]``); return the exit code."""
    import signal
    import threading

    args = list(sys.argv[1:] if args is None else args)
    # not for training: Lightning handles SIGTERM itself (SLURM's requeue, DDP's ranks)
    ours = (not (args and args[0] in LIGHTNING) and threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL)
    if ours:
        signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _main(args)
    finally:
        if ours:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _main(args: list[str]) -> int:
    try:
        if args and args[0] in LIGHTNING:
            _check_names(args)
            return run_lightning(_expand_presets(args))
        parser = build_parser(only=args[0] if args and (args[0] in SUBCOMMANDS or args[0] in tasks()) else None)
        if not args:
            parser.print_help()
            return 0
        _check_names(args)
        args = _expand_presets(args)
        if args and args[0] in tasks():  # a list option takes one or more values, as it always did
            args = [args[0], *tasks()[args[0]].normalize_args(args[1:])]
        cfg = parser.parse_args(args)
        name = cfg.subcommand
        sub = cfg[name]
        if name == "list":
            return cmd_list(sub)
        if name == "spectrum":
            init = parser.instantiate(cfg)
            return cmd_spectrum(sub, init[name].discretization)
        if name in tasks():
            return tasks()[name].main(sub)
        if name == "explore":
            return cmd_explore(sub)
        if name == "register":
            from hearshape.training import register_model

            entry = register_model(sub.name, sub.checkpoint, registry_path=sub.registry, overwrite=sub.overwrite)
            print(f"registered {sub.name}: {entry['file']} (sha256 {entry['sha256'][:12]}..., {entry['dataset']}, "
                  f"{entry['discretization']['class_path']}, k={entry['k']})")
            return 0
        return cmd_demo(sub)
    except HearshapeError as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: outputs are written atomically, so nothing half-written is left
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print(f"{PROG}: terminated", file=sys.stderr)
        return 143
    except BrokenPipeError:  # `hearshape spectrum ... | head`: the reader has all it wanted
        return BROKEN_PIPE
    except OSError as exc:  # the system's refusal (no permission, a read-only or full disk), in one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{PROG}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from jsonargparse import ArgumentError

        cause = _hearshape_cause(exc)
        if isinstance(exc, ArgumentError) or cause is not None:
            print(f"{PROG}: error: {(cause is None and _explained(exc, args)) or _one_line(cause or exc)}", file=sys.stderr)
            return 2
        refused = _refused_by_class(exc)
        if refused is not None:
            print(f"{PROG}: error: {refused}", file=sys.stderr)
            return 2
        raise


def _explained(exc: BaseException, args: list[str]) -> str | None:
    """:func:`explain_unknown` for a subcommand of this parser (a task, ``spectrum``): None where it has nothing to add."""
    command = args[0] if args and (args[0] in SUBCOMMANDS or args[0] in tasks()) else None
    try:
        sub = build_parser(only=command)._subcommands_action._name_parser_map[command] if command else None
    except Exception:  # the parser is jsonargparse's; its own message stands
        return None
    return None if sub is None else explain_unknown(str(exc), sub, args)


def _refused_by_class(exc: BaseException) -> str | None:
    """A class's own refusal of its options while jsonargparse instantiates it inside a Union (the data
    module's discretization given ``n_neighbors 0``): the class and its message, from the tree of
    subtypes that jsonargparse's ValueError spells out (it keeps no chain to the class's own error)."""
    text = str(exc)
    if not isinstance(exc, ValueError) or not text.startswith("Does not validate against any of the Union subtypes"):
        return None
    lines = text.splitlines()
    for i, line in enumerate(lines):
        said = re.match(r"^\s*- (?P<why>.+)$", line)
        if said and not re.match(r"(Expected a |Does not validate against|Problem with given class_path)", said.group("why")):
            given = next((re.search(r"class_path='(?:[\w.]+\.)?(\w+)'", ln) for ln in lines[i + 1:] if "Given value:" in ln), None)
            return f"{given.group(1)}: {said.group('why')}" if given else said.group("why")
    return None


def _hearshape_cause(exc: BaseException) -> HearshapeError | None:
    """The HearshapeError that ``exc`` was raised from, if any: jsonargparse wraps the errors of the
    classes it instantiates (a data module refusing an option) in its own."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, HearshapeError):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


BROKEN_PIPE = 141  # what a shell reports for a writer stopped by SIGPIPE


def run() -> None:
    """Console-script entry point. Output cut short by its reader (``| head``) ends quietly, as it
    would for any Unix tool: exit 141, no traceback, no "Exception ignored" at shutdown."""
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:
        code = BROKEN_PIPE
    if code == BROKEN_PIPE:  # the interpreter's last flush would fail again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(code)
