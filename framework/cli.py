"""The ``hearshape`` command: one entry point, every subcommand parsed by jsonargparse.

``main(args)`` is what the console script and the tests call. Every :class:`HearshapeError` and
every parse error ends as one line on stderr and exit code 2, with no traceback and no partial
output file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from jsonargparse import ActionConfigFile, ArgumentParser

from hearshape.discretization import Discretization
from hearshape.errors import HearshapeError
from hearshape.io import FORCE, atomic_path, load
from hearshape.registry import KINDS, default_registry
from hearshape.spectrum import DEFAULT_DISCRETIZATION, spectra

__all__ = ["main", "run", "build_parser"]

PROG = "hearshape"


class CLIError(HearshapeError):
    """A command-line usage error."""


def _parser(**kwargs) -> ArgumentParser:
    return ArgumentParser(exit_on_error=False, **kwargs)


def _spectrum_parser() -> ArgumentParser:
    p = _parser(description="Laplace-Beltrami spectra of meshes, point clouds and contours.")
    p.add_argument("--config", action=ActionConfigFile, help="a YAML file (or string) of these options")
    p.add_argument("--preset", type=Optional[str], default=None, help="a named config of registry.yaml (see --help)")
    p.add_argument("paths", nargs="+", help="shape files (PLY, OBJ, OFF, STL, XYZ, NPY, NPZ, MAT)")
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
    p.add_argument("--overwrite", type=bool, default=False, help="replace --out if it exists")
    p.add_argument("--workers", type=int, default=1, help="parallel processes")
    p.add_argument("--components", type=Literal["error", "largest"], default="error", help="meshes of several components")
    p.add_argument("--repair", type=bool, default=False, help="merge duplicate vertices, drop degenerate faces first")
    p.add_argument("--force", type=Optional[Literal[FORCE]], default=None, help="read every file as this shape type")
    p.add_argument("--cache", type=bool, default=True, help="reuse spectra cached in $HEARSHAPE_CACHE_DIR")
    p.add_argument(
        "--factorization", type=Literal["auto", "cholespy", "cholmod", "superlu"], default="auto",
        help="sparse factorization of the eigensolver",
    )
    return p


def _list_parser() -> ArgumentParser:
    p = _parser(description="Registered components: kind, name, module, summary.")
    p.add_argument("kind", nargs="?", type=Optional[Literal[tuple(KINDS)]], default=None, help="only this kind")
    return p


def _demo_parser() -> ArgumentParser:
    p = _parser(description="Compare linear and cubic FEM spectra on a unit icosphere against l(l+1).")
    p.add_argument("--subdivisions", type=int, default=4, help="icosphere subdivisions (4: 2562 vertices)")
    p.add_argument("-k", "--k", type=int, default=30)
    return p


SUBCOMMANDS = {
    "list": (_list_parser, "list registered components"),
    "spectrum": (_spectrum_parser, "compute Laplace-Beltrami spectra of shape files"),
    "demo": (_demo_parser, "the main job on built-in data"),
}


def build_parser() -> ArgumentParser:
    default_registry()  # imports every plugin, so class names resolve
    parser = _parser(prog=PROG, description="hearshape: shapes from spectra, spectra from shapes.")
    from hearshape import __version__

    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subcommands(dest="subcommand")
    for name, (make, help_) in SUBCOMMANDS.items():
        sub.add_subcommand(name, make(), help=help_)
    return parser


# -- commands -------------------------------------------------------------------------------------


def cmd_list(cfg) -> int:
    rows = default_registry().rows(cfg.kind)
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(("kind", "name", "module"))]
    print(f"{'kind':{widths[0]}}  {'name':{widths[1]}}  {'module':{widths[2]}}  summary")
    for kind, name, module, summary in rows:
        print(f"{kind:{widths[0]}}  {name:{widths[1]}}  {module:{widths[2]}}  {summary}")
    return 0


def cmd_spectrum(cfg, disc: Discretization) -> int:
    out = Path(cfg.out) if cfg.out else None
    if out is not None:
        if out.suffix.lower() != ".npz":
            raise CLIError(f"--out should name a .npz file, got {cfg.out}")
        if out.exists() and not cfg.overwrite:
            raise CLIError(f"{out} exists; pass --overwrite to replace it")
    shapes = [load(p, force=cfg.force) for p in cfg.paths]
    results = spectra(
        shapes, disc, k=cfg.k, normalize=cfg.normalize, components=cfg.components, repair=cfg.repair,
        workers=cfg.workers, cache=cfg.cache, progress=sys.stderr.isatty(), factorization=cfg.factorization, names=cfg.paths,
    )
    if out is not None:
        with atomic_path(out, overwrite=cfg.overwrite) as tmp:
            np.savez(
                tmp,
                paths=np.array(cfg.paths),
                eigenvalues=np.stack([r.eigenvalues for r in results]),
                n_vertices=np.array([r.n_vertices for r in results]),
                n_dofs=np.array([r.n_dofs for r in results]),
                area=np.array([r.area for r in results]),
                seconds=np.array([r.seconds for r in results]),
                config=json.dumps(
                    {"discretization": disc.name, "options": disc.options, "k": cfg.k, "normalize": cfg.normalize}
                ),
            )
    if cfg.format == "json":
        for path, r in zip(cfg.paths, results):
            print(json.dumps(r.to_json(path=path)))
    else:
        _print_table(cfg.paths, results, disc)
    return 0


def _print_table(paths, results, disc) -> None:
    r0 = results[0]
    print(f"# {disc!r}, k={r0.k}, normalize={r0.normalize}")
    for i, (path, r) in enumerate(zip(paths, results)):
        print(f"# [{i}] {path}: V={r.n_vertices} D={r.n_dofs} area={r.area:.6g} seconds={r.seconds:.3f}")
    header = "  ".join(f"{f'[{i}]':>14}" for i in range(len(results)))
    print(f"{'i':>3}  {header}")
    for j in range(r0.k):
        print(f"{j + 1:>3}  " + "  ".join(f"{r.eigenvalues[j]:14.8g}" for r in results))


def cmd_demo(cfg) -> int:
    import trimesh

    from hearshape.shapes import Mesh
    from hearshape.spectrum import spectrum

    ico = trimesh.creation.icosphere(subdivisions=cfg.subdivisions)
    sphere = Mesh(ico.vertices, ico.faces)
    k = cfg.k
    exact = np.concatenate([[l * (l + 1)] * (2 * l + 1) for l in range(1, 2 * int(np.sqrt(k)) + 3)])[:k]
    rows = {
        "LinearFEM": spectrum(sphere, "LinearFEM", k=k),
        "CubicFEM": spectrum(sphere, "CubicFEM", k=k),
        "CubicFEM, area": spectrum(sphere, "CubicFEM", k=k, normalize="area"),
    }
    target = {"LinearFEM": exact, "CubicFEM": exact, "CubicFEM, area": exact * 4 * np.pi}
    print(f"unit icosphere, V={len(sphere.verts)}, F={len(sphere.faces)}; exact eigenvalues l(l+1)")
    print(f"{'i':>3} {'exact':>8} " + " ".join(f"{name:>16} {'rel.err':>9}" for name in rows))
    for j in range(k):
        cells = " ".join(
            f"{r.eigenvalues[j]:16.8g} {abs(r.eigenvalues[j] - target[n][j]) / target[n][j]:9.2e}"
            for n, r in rows.items()
        )
        print(f"{j + 1:>3} {exact[j]:8.0f} {cells}")
    print("mean relative error and seconds:")
    for name, r in rows.items():
        err = np.mean(np.abs(r.eigenvalues - target[name]) / target[name])
        print(f"  {name:16s} {err:9.2e}  D={r.n_dofs:6d}  {r.seconds:.3f} s")
    return 0


# -- entry point ----------------------------------------------------------------------------------


def _one_line(exc: BaseException) -> str:
    text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return text.replace('Parser key "', '"')


def _check_names(args: list[str]) -> None:
    """Answer an unknown ``--discretization NAME`` with the registry's own error (close matches)."""
    flags = {f"--{kind}": kind for kind in KINDS}
    for i, arg in enumerate(args):
        key, _, value = arg.partition("=")
        if key in flags:
            value = value or (args[i + 1] if i + 1 < len(args) else "")
            if value and "." not in value and not value.lstrip().startswith(("{", "[")):
                default_registry().get(flags[key], value)


def _expand_presets(args: list[str]) -> list[str]:
    """``--preset NAME`` becomes ``--config <its YAML>`` in place, so later options still override it."""
    import yaml

    from hearshape.registry import get_preset

    out, i = [], 0
    command = next((a for a in args if a in SUBCOMMANDS), None)
    while i < len(args):
        key, eq, value = args[i].partition("=")
        if key == "--preset":
            if not eq:
                i += 1
                value = args[i] if i < len(args) else ""
            out += ["--config", yaml.safe_dump(get_preset(value, command))]
        else:
            out.append(args[i])
        i += 1
    return out


def main(args: list[str] | None = None) -> int:
    """Run the ``hearshape`` command with ``args`` (default: ``sys.argv[1:]``); return the exit code."""
    args = list(sys.argv[1:] if args is None else args)
    try:
        parser = build_parser()
        if not args:
            parser.print_help()
            return 0
        _check_names(args)
        args = _expand_presets(args)
        cfg = parser.parse_args(args)
        name = cfg.subcommand
        sub = cfg[name]
        if name == "list":
            return cmd_list(sub)
        if name == "spectrum":
            init = parser.instantiate(cfg)
            return cmd_spectrum(sub, init[name].discretization)
        return cmd_demo(sub)
    except HearshapeError as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        from jsonargparse import ArgumentError

        if isinstance(exc, ArgumentError):
            print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        raise


def run() -> None:
    """Console-script entry point."""
    sys.exit(main())
