"""Shape from spectrum: spectra, meshes of any resolution, or point clouds in; template-resolution shapes out."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional

import numpy as np

from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError
from hearshape.task import (
    Result, Task, as_input, check_positive, confidence_report, frame_warning, mesh_spectra, partial_fit_warning, read_input,
    reads_spectra, resolve_optional_discretization, template_shape,
)


class Recover(Task):
    """Recover shapes in one forward pass: from spectra, from meshes of any connectivity, or from point clouds.

    Every input reaches the model by the one rule of every task: a spectrum (k,) through pi, a mesh
    through its spectrum (the model's discretization, k and normalization) and pi, a point cloud
    through the point encoder; D then decodes them all in one batch. One input gives one shape
    (``recovered``); several give one each, named after their files (``names=``).

    Parameters
    ----------
    workers : processes computing the spectra of several meshes (cached, with a progress bar)
    discretization : where the spectra of meshes come from (default: the model's own, with which it was trained); a different one is warned of
    fit : ``"none"``: the one forward pass (the paper's); ``"surface"``: then fit each answer's code, and
        its input's pose, to the input mesh's or point cloud's own surface (as ``superres --fit surface``;
        a spectrum has no surface to fit)
    fit_curved : read a mesh input as curved PN triangles through its vertex normals (which follow a
        coarse mesh's curvature); false: its flat faces, for meshes with sharp creases
    fit_iterations : at most this many Gauss-Newton steps of each surface fit
    fit_prior : the weight of a prior that keeps each fitted code near its start where the input says
        nothing (a partial scan's unseen side; :func:`hearshape.surface_fit.fit_surface`); 0: none
    """

    command = "recover"
    out_help = "the recovered shape (a mesh: {mesh}; points, from a model without a template: {points}); with several inputs, a new folder of them"

    def __init__(self, workers: int = 1, discretization: Optional[Discretization] = None,
                 fit: Literal["none", "surface"] = "none", fit_iterations: int = 30, fit_curved: bool = True, fit_prior: float = 0.0):
        from hearshape.surface_fit import check_fit_options, check_fit_prior

        self.workers = check_positive("workers", workers)
        self.discretization = resolve_optional_discretization(discretization)
        self.fit, self.fit_iterations, self.fit_curved = check_fit_options(fit, fit_iterations, fit_curved)
        self.fit_prior = check_fit_prior(fit_prior, "fit_prior")

    @reads_spectra
    def __call__(self, model, *inputs, names: Optional[list[str]] = None, vertices: Optional[list] = None) -> Result:
        import torch

        from hearshape.spectrum import _named
        from hearshape.shapes import PointCloud, Shape

        if not inputs:
            raise InvalidOptionError("recover takes at least one spectrum, mesh or point cloud")
        # an (n, k) array is n spectra, as SpectralModel.recover and an (n, k) spectrum file take it; a name
        # (or vertex count) given for such an array is its rows' (name_000, ...)
        rows = [len(x) if isinstance(x, np.ndarray) and x.ndim == 2 else None for x in inputs]
        if any(n is not None for n in rows):
            if names is not None and len(names) == len(inputs):
                names = [m for name, n in zip(names, rows) for m in ([name] if n is None else [f"{name}_{j:03d}" for j in range(n)])]
            if vertices is not None and len(vertices) == len(inputs):
                vertices = [each for v, n in zip(vertices, rows) for each in ([v] if n is None else [v] * n)]
            inputs = tuple(row for x in inputs for row in (x if isinstance(x, np.ndarray) and x.ndim == 2 else [x]))
        if names is None:
            names = [Path(x).stem if isinstance(x, (str, Path)) else f"shape_{i:03d}" for i, x in enumerate(inputs)]
        if len(names) != len(inputs):
            raise InvalidOptionError(f"names should give one name per input: {len(names)} names for {len(inputs)} inputs")
        if len(set(names)) < len(names):
            names = [f"{i:03d}_{n}" for i, n in enumerate(names)]
        inputs = [as_input(x) for x in inputs]
        if self.fit == "surface" and not all(isinstance(x, Shape) for x in inputs):
            raise InvalidOptionError("fit='surface' fits each answer to its input's surface, and a spectrum has none; "
                                     "give meshes or point clouds, or fit='none'")
        originals = list(inputs)  # the shapes, before their spectra replace them
        # each input's resolution, for a model that reads it: a mesh's own vertex count, else as given
        given = list(vertices) if vertices is not None else [None] * len(inputs)
        shown = [x for x in inputs[:4] if isinstance(x, Shape)]  # drawn above the answers
        # the meshes' (and contours') spectra once, in parallel, cached, with a progress bar; the codes and the confidence share them
        inputs, own = mesh_spectra(model, inputs, names, workers=self.workers, progress=True)
        vertices = [v if o is None else o for o, v in zip(own, given)]
        codes = torch.cat([_named(n, model.code_of, x, v) for n, x, v in zip(names, inputs, vertices)])  # (B, d)
        verts = model._eval(lambda: model.decode(codes).cpu().numpy().astype(np.float64))  # (B, V, 3)
        info, line, warnings = confidence_report(model, inputs, names, vertices)
        framed = [frame_warning(model, x, n, fitted=self.fit == "surface") for x, n in zip(originals, names) if isinstance(x, PointCloud)]
        warnings = [w for w in framed if w] + warnings
        if self.fit == "surface":
            from hearshape.surface_fit import fit_surface

            fits = [fit_surface(model, x, codes[i:i + 1], iterations=self.fit_iterations, curved=self.fit_curved, prior=self.fit_prior)
                    for i, x in enumerate(originals)]
            shown = [f.registered(x) for f, x in zip(fits[:4], originals[:4])]  # drawn where they lie on the answers
            verts = np.stack([f.vertices for f in fits])
            warnings += [w for w in (partial_fit_warning(f, n) for f, n in zip(fits, names)) if w]
            info["surface_fit"] = {n: f.summary() for n, f in zip(names, fits)}
            line += "\nsurface fit: rms distance to the input " + ", ".join(f"{f.distance:.4g}" for f in fits[:4]) + (
                ", ..." if len(fits) > 4 else "") + f" (from {', '.join(f'{f.start_distance:.4g}' for f in fits[:4])})"
        shapes = {n: template_shape(model, v) for n, v in zip(["recovered"] if len(inputs) == 1 else names, verts)}
        first = next(iter(shapes.values()))

        def draw(path):
            from hearshape.figures import shape_grid

            out = list(shapes.values())[:4]
            rows = [shown, out] if len(shown) == len(out) else [out]
            # each column named by its input, and an input beyond the held-out 99th percentile marked
            found = [info["confidence"]] if len(names) == 1 else [info["confidence"][n] for n in names]
            named = [f"{n}{' (beyond the 99th)' if f['beyond_99th'] else ''}" for n, f in zip(names[:4], found)]
            if len(rows) == 2:  # the inputs above, named; their answers below
                titles = [[f"input: {named[0]}", *named[1:]], ["recovered"] + [""] * (len(out) - 1)]
            else:
                titles = [[f"recovered: {named[0]}", *named[1:]]]
            shape_grid(rows, path, titles=titles)

        plural = "s" if len(shapes) > 1 else ""
        return Result("Recover", shapes=shapes, draw=draw, info=info, warnings=warnings,
                      message=f"recovered {len(shapes)} shape{plural} (V={first.n_points}, F={len(model.faces)})\n{line}")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--spectrum", type=Optional[str], default=None,
                            help="a spectrum file (.npy, .npz, .json, .jsonl, .txt; see docs/tasks.md)")
        parser.add_argument("--index", type=Optional[int], default=None,
                            help="which spectrum of a file that holds several, from 0 (-1: the last; default: every one, into a folder)")
        parser.add_argument("--mesh", nargs="+", type=str, default=None, help="meshes of any connectivity, recovered from their spectra")
        parser.add_argument("--points", nargs="+", type=str, default=None,
                            help="point clouds (a mesh file gives its vertices), through the point encoder")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        from hearshape.io import load

        if sum([cfg.spectrum is not None, bool(cfg.mesh), bool(cfg.points)]) != 1:
            raise InvalidOptionError("give exactly one of --spectrum FILE, --mesh FILE... and --points FILE...")
        if cfg.index is not None and cfg.spectrum is None:
            raise InvalidOptionError("--index picks one spectrum of a --spectrum file; with --mesh or --points name the files to recover")
        if cfg.spectrum is not None:
            if cfg.index is not None:
                return (read_input(cfg.spectrum, model, spectrum=True, index=cfg.index),)
            from hearshape.spectrum_files import read_spectra

            evals, infos = read_spectra(cfg.spectrum)
            for info in infos:
                model.spectrum_spec.check(info, cfg.spectrum)
            return tuple(evals)
        if cfg.mesh:
            return tuple(load(p) for p in cfg.mesh)
        return tuple(load(p, force="points") for p in cfg.points)

    @classmethod
    def input_options(cls, cfg) -> dict:
        if cfg.spectrum is not None:
            from hearshape.spectrum_files import read_spectra

            evals, infos = read_spectra(cfg.spectrum)
            # hearshape spectrum's own files say how many vertices each mesh had (a model that reads the resolution uses it)
            counts = [info.get("n_vertices") for info in infos] if len(infos) == len(evals) else [None] * len(evals)
            paths = [info.get("path") for info in infos] if infos else []
            if cfg.index is not None or len(evals) == 1:
                i = cfg.index or 0  # the shape's own name where the file records it (hearshape spectrum's do)
                name = (Path(paths[i]).stem if len(paths) == len(evals) and paths[i]
                        else Path(cfg.spectrum).stem + (f"[{i}]" if len(evals) > 1 else ""))
                return {"names": [name], "vertices": [counts[i]]}
            if len(paths) == len(evals) and all(paths):
                return {"names": [Path(p).stem for p in paths], "vertices": counts}  # hearshape spectrum's own files name their shapes
            return {"names": [f"{Path(cfg.spectrum).stem}_{i:03d}" for i in range(len(evals))], "vertices": counts}
        return {"names": [Path(f).stem for f in cfg.mesh or cfg.points]}
