"""Isospectralization (Cosmo et al., CVPR 2019): deform a shape until its spectrum matches a target."""

from __future__ import annotations

import time
from typing import Literal, Optional

import numpy as np

from hearshape.eigen import RITZ_RTOL, check_ritz_rtol
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.task import Result, Task, as_input, as_shape, check_positive, mesh_spectra, template_shape

ORDERS = {"LinearFEM": 1, "CubicFEM": 3}
DISCRETIZATIONS = {order: name for name, order in ORDERS.items()}
MODES = ("vertices", "latent")
RECIPES = ("hearshape", "cosmo")
SOLVERS = ("gauss-newton", "adam")
EARLY_STAGES = ("linear", "same")
# The reference recipe's constants (Cosmo et al., CVPR 2019, its public 3D code): absolute, in the
# units of its data, which have unit area.
COSMO = {"stages": (9, 19, 29), "steps": 2000, "lr": 2.5e-4, "clip": 1e-4, "tolerance": 0.05, "spectral": 1e2,
         "curvature": 2e3, "smoothness": 2e3, "volume": 1e1, "l2": 2e6, "decay_target": 0.01, "checkpoint": 100}


class Isospectralize(Task):
    """Deform an initial mesh until its spectrum matches a target: the optimization baseline, or a polish of a recovery.

    Two recipes:

    - ``hearshape`` (the default): the eigenvalue error weighted by 1/i (squared relative errors),
      plus smoothness (``|L d|^2`` with the graph Laplacian of the mesh) and displacement
      (``|d|^2``) terms, and optionally a volume term (the relative change of the enclosed volume;
      off by default, as a template's volume is not the target's), all relative to the shape's
      size; k in stages. Its default solver is Levenberg-Marquardt (``gauss-newton``): the whole
      objective is a sum of squares, and one step takes the k eigenvalues' Jacobian from one
      eigensolve (:func:`hearshape.eigen_grad.fem_eigenvalue_jacobian`) and solves the damped
      normal equations with a sparse factorization and a rank-(k+1) update; at most ``steps``
      trials per stage, each one eigensolve, and a stage ends once a step lowers the objective by
      less than 0.1%; the damping follows the gain ratio, and a vertex moves at most a trust radius
      (see ``_levenberg_marquardt``). ``solver="adam"`` follows the gradient of the same objective
      instead. With either solver on CubicFEM, the stages before the last run on linear FEM by
      default (``early_stages``): they only bring the shape near, and the last stage fits the cubic
      spectrum. (The ``cosmo`` recipe has its own discretization and ignores ``early_stages``.)
    - ``cosmo``: the reference recipe of Cosmo et al. (CVPR 2019) as its public code defines it:
      linear FEM with lumped mass, the absolute eigenvalue error weighted by 1/i (its count includes
      the zero eigenvalue, so its stages 10, 20, 30 are hearshape's k = 9, 19, 29), the curvature
      (uniform Laplacian of the displacement) and smoothness (cotangent Laplacian) terms and a
      volume *expansion* term, all three decaying by a cosine to 1% over each stage's first half, an
      area-weighted displacement term, Adam with step 2.5e-4 and gradients clipped to 1e-4, 2000
      steps per stage, and a stage ends early when its spectral term falls below ``tolerance``
      (0.05). Its constants are absolute, in the units of the reference's data, which have unit
      area: the shape is scaled to unit area (the target's eigenvalues with it) and back.

    ``task(None, target, init)`` deforms ``init``: a mesh (a template), or a list of meshes of one
    connectivity (training shapes), of which the one nearest the target in eigenvalues is deformed.
    ``task(model, target)`` starts from the model's recovery of the target and uses the model's own
    discretization (refinement). ``info``: spectral errors before and after, steps, seconds.

    ``mode="latent"`` (with a model) refines inside the learned shape space instead: it optimizes the
    latent code z, starting from pi(lam), so that the FEM spectrum of the decoded shape D(z) matches
    the target (the same weighted relative error, its gradient through ``eigen_grad`` and the
    decoder; Adam, ``latent_lr`` a fraction of the code's RMS), with ``w_code`` pulling z toward
    pi(lam); ``residual_steps`` then polishes the vertices of D(z) at the last stage's k, with the
    regularizers above. The shape stays one the decoder can make, so it cannot drift off the family
    as a free polish can. ``info`` adds ``code_change`` (|z - pi(lam)| / |pi(lam)|).

    Parameters
    ----------
    discretization : where the target's and the iterates' spectra come from, without a model (none: the recipe's, CubicFEM or the reference's LinearFEM)
    stages : the k of each stage, ascending (none: the recipe's, 10, 20, 30 or the reference's 9, 19, 29)
    steps : steps per stage (none: at most 10 for gauss-newton, 100 for adam, the reference's 2000)
    lr : Adam's step, as a fraction of the shape's RMS radius (cosmo: at unit area; none: 2e-3, the reference's 2.5e-4)
    w_smooth : weight of the smoothness term (hearshape recipe)
    w_volume : weight of the volume term, which holds the start's volume (closed meshes; hearshape recipe)
    w_displacement : weight of the displacement term (hearshape recipe)
    mode : ``vertices`` (per-vertex displacements) or ``latent`` (the model's latent code; needs a model)
    latent_lr : Adam's step in latent mode, as a fraction of the RMS of pi(lam)
    w_code : weight of |z - pi(lam)|^2 (relative to the code's mean square) in latent mode
    residual_steps : vertex-polish steps after the latent refinement (0: none)
    recipe : ``hearshape`` or ``cosmo`` (the reference's own recipe)
    solver : the hearshape recipe's solver, ``gauss-newton`` (Levenberg-Marquardt) or ``adam``
    mass : the FEM mass matrix, ``consistent`` or ``lumped`` (LinearFEM only; none: the recipe's)
    tolerance : a stage ends when its spectral term falls below this (none: the reference's 0.05 for cosmo, 0 otherwise)
    early_stages
        hearshape recipe on CubicFEM: ``linear`` runs every stage but the last on linear
        FEM (an eigensolve about 15x cheaper), toward the target scaled by the start's linear over
        cubic eigenvalues, and only the last stage on cubic FEM (a mesh with too few vertices for
        linear FEM's k stays cubic); ``same``: every stage on cubic FEM
    ritz_rtol
        hearshape recipe and latent mode: a trial's (gauss-newton) or a step's (adam, latent)
        eigenpairs come from a Rayleigh-Ritz step over the last accepted iterate's eigenvectors and
        a few beyond k (one block of solves, about half a Lanczos run) where that step's estimated
        relative eigenvalue error is at most this, else from a Lanczos run; each stage's first
        evaluation and the answer's eigenvalues are always a Lanczos run's. 0: a Lanczos run every
        time (none: 1e-2, ``hearshape.eigen.RITZ_RTOL``; the cosmo recipe always runs
        Lanczos, as its reference). ``info["eigensolves"]`` counts both kinds, and the Lanczos runs
        whose Ritz step was tried and declined
    """

    command = "isospectralize"
    out_kind = "shape"
    needs_model = "optional"
    out_help = "the deformed mesh ({mesh})"

    def __init__(self, discretization: Optional[Literal["CubicFEM", "LinearFEM"]] = None, stages: Optional[list[int]] = None,
                 steps: Optional[int] = None, lr: Optional[float] = None, w_smooth: float = 0.1, w_volume: float = 0.0,
                 w_displacement: float = 0.01, mode: Literal["vertices", "latent"] = "vertices", latent_lr: float = 0.05,
                 w_code: float = 0.0, residual_steps: int = 0, recipe: Literal["hearshape", "cosmo"] = "hearshape",
                 solver: Literal["gauss-newton", "adam"] = "gauss-newton", mass: Optional[Literal["consistent", "lumped"]] = None,
                 tolerance: Optional[float] = None, early_stages: Literal["linear", "same"] = "linear",
                 ritz_rtol: Optional[float] = None):
        if recipe not in RECIPES:
            raise InvalidOptionError(f"recipe should be one of {RECIPES}, got {recipe!r}")
        if solver not in SOLVERS:
            raise InvalidOptionError(f"solver should be one of {SOLVERS}, got {solver!r}")
        if early_stages not in EARLY_STAGES:
            raise InvalidOptionError(f"early_stages should be one of {EARLY_STAGES}, got {early_stages!r}")
        self.early_stages = early_stages
        self.ritz_rtol = check_ritz_rtol(RITZ_RTOL if ritz_rtol is None else ritz_rtol, "ritz_rtol")
        cosmo = recipe == "cosmo"
        self.recipe, self.solver = recipe, "adam" if cosmo else solver
        self.discretization, self.mass = _recipe_discretization(recipe, discretization, mass)
        stages = COSMO["stages"] if cosmo and stages is None else (10, 20, 30) if stages is None else stages
        self.stages = tuple(check_positive("a stage's k", k) for k in stages)
        if not self.stages or list(self.stages) != sorted(self.stages):
            raise InvalidOptionError(f"stages should be ascending values of k, got {list(stages)}")
        default_steps = COSMO["steps"] if cosmo else 10 if self.solver == "gauss-newton" else 100
        self.steps = check_positive("steps", default_steps if steps is None else steps)
        lr = (COSMO["lr"] if cosmo else 2e-3) if lr is None else lr
        tolerance = (COSMO["tolerance"] if cosmo else 0.0) if tolerance is None else tolerance
        for name, v in (("lr", lr), ("tolerance", tolerance)):
            if not np.isfinite(v) or v < 0 or (name == "lr" and v == 0):
                raise InvalidOptionError(f"{name} should be a {'positive number' if name == 'lr' else 'number of at least 0'}, got {v!r}")
        self.lr, self.tolerance = float(lr), float(tolerance)
        for name, v in (("w_smooth", w_smooth), ("w_volume", w_volume), ("w_displacement", w_displacement), ("w_code", w_code)):
            if not np.isfinite(v) or v < 0:  # a negative weight rewards roughness: the solver's matrix stops being definite
                raise InvalidOptionError(f"{name} should be a number of at least 0, got {v!r}")
        self.w = {"smooth": float(w_smooth), "volume": float(w_volume), "displacement": float(w_displacement)}
        if mode not in MODES:
            raise InvalidOptionError(f"mode should be one of {MODES}, got {mode!r}")
        for name, v in (("latent_lr", latent_lr), ("w_code", w_code)):
            if not np.isfinite(v) or v < 0 or (name == "latent_lr" and v == 0):
                raise InvalidOptionError(f"{name} should be a {'positive number' if name == 'latent_lr' else 'number of at least 0'}, got {v!r}")
        self.mode, self.latent_lr, self.w_code = mode, float(latent_lr), float(w_code)
        self.residual_steps = check_positive("residual_steps", residual_steps, 0)

    def __call__(self, model, target, init=None) -> Result:
        """``target``: a spectrum (k,) or a shape whose spectrum to match; ``init``: the Mesh to deform
        (its connectivity is kept), a list of meshes (the one nearest the target in eigenvalues is
        deformed), or None to start from ``model``'s recovery of the target."""
        target = as_input(target)
        disc, mass = self.discretization, self.mass
        if self.mode == "latent" and (model is None or init is not None):
            raise InvalidOptionError("mode 'latent' optimizes the model's latent code: give a model and no init "
                                     "(CLI: --model NAME_OR_CKPT and no --init)")
        if init is None:
            if model is None:
                raise InvalidOptionError("give an init mesh (classic) or a model (refine its recovery) (CLI: --init MESH or "
                                         "--model NAME_OR_CKPT)")
            spec = model.spectrum_spec
            opts = dict(spec.options)
            if spec.discretization not in ORDERS or opts.get("mass", "consistent") != "consistent" or opts.get("nonmanifold", "error") != "error":
                raise InvalidOptionError(
                    f"refinement differentiates CubicFEM and LinearFEM with consistent mass; this model reads {spec.describe()} spectra"
                )
            if spec.normalize != "none":
                raise InvalidOptionError("refinement matches raw eigenvalues; this model reads area-normalized spectra")
            disc, mass = spec.discretization, "consistent"
            target = model.spectrum_of(mesh_spectra(model, [target])[0][0])  # a mesh through the cache, as every task reads it
            init = template_shape(model, model.recover(target)[0])
        elif not isinstance(target, np.ndarray):  # a shape: its spectrum once, for the start's choice and the run
            target = self._target(disc, target, mass)
        chosen = None
        if isinstance(init, (list, tuple)):
            candidates = [as_shape(m) for m in init]
            chosen = self._nearest(disc, mass, target, candidates)
            init = candidates[chosen]
        if self.mode == "latent":
            out, info = self._latent(model, disc, target)
            if self.residual_steps:
                out, polish = self._deform(disc, "consistent", target, out, stages=self.stages[-1:], steps=self.residual_steps)
                info.update(spectral_error_after=polish["spectral_error_after"], steps=info["steps"] + polish["steps"],
                            seconds=info["seconds"] + polish["seconds"])
        else:
            out, info = self._deform(disc, mass, target, as_shape(init))
        if chosen is not None:
            info["init_index"] = chosen
        title = "latent refinement" if self.mode == "latent" else "isospectralized"

        def draw(path):
            from hearshape.figures import shape_grid

            shape_grid([init, out], path, titles=["initial", title])

        return Result("Isospectralize", shapes={"deformed": out}, info=info, draw=draw,
                      message=f"spectral error {info['spectral_error_before']:.4g} -> {info['spectral_error_after']:.4g} "
                              f"in {info['steps']} steps, {info['seconds']:.1f} s")

    def _target(self, disc: str, target, mass: str = "consistent", k_max: int | None = None) -> np.ndarray:
        """The target eigenvalues, checked: at least the last stage's k of them, finite and positive."""
        from hearshape.spectrum import spectrum

        k_max = k_max or self.stages[-1]
        if isinstance(target, np.ndarray):
            lam_t = np.asarray(target, dtype=np.float64)
        else:
            from hearshape.shapes import Mesh

            if not isinstance(target, Mesh):  # the FEM spectrum the deformation differentiates needs a surface
                raise InvalidShapeError(f"the target should be a mesh or a spectrum without a model, got a {target.noun} "
                                        "(hearshape reconstruct makes a mesh of points)")
            lam_t = spectrum(target, _discretization(disc, mass), k=k_max).eigenvalues
        if len(lam_t) < k_max:
            raise InvalidOptionError(f"the target has {len(lam_t)} eigenvalues; the last stage needs {k_max}")
        if not np.all(np.isfinite(lam_t)) or np.any(lam_t <= 0):
            raise InvalidOptionError("the target spectrum should be finite and positive (the zero eigenvalue dropped)")
        return lam_t

    def _latent(self, model, disc: str, target):
        """Adam on the latent code z from pi(target), against the spectral error of D(z)."""
        import torch

        from hearshape.eigen_grad import WarmStart, fem_eigenvalues
        from hearshape.evaluate import spectrum_error

        lam_t = self._target(disc, target)
        if len(lam_t) != model.k:
            raise InvalidOptionError(f"this model reads k={model.k} eigenvalues; the target has {len(lam_t)}")
        t0 = time.perf_counter()
        order, faces, k_max = ORDERS[disc], model.faces, self.stages[-1]
        lam_full = torch.tensor(np.array(lam_t))
        params = [p for p in model.parameters() if p.requires_grad]
        was_training = model.training
        model.eval()
        for p in params:  # only z moves; the network's weights get no gradients
            p.requires_grad_(False)
        try:
            with torch.no_grad():
                z0 = model.pi_of(torch.tensor(lam_t[None], dtype=torch.float32, device=model.mean_shape.device))
                x0 = model.decode(z0)[0].double()
            scale = float(z0.pow(2).mean().sqrt()) or 1.0
            before = fem_eigenvalues(x0, faces, order, k_max).numpy()
            z = z0.clone().requires_grad_(True)
            opt = torch.optim.Adam([z], lr=self.latent_lr * scale)
            steps, warm = 0, WarmStart(self.ritz_rtol)  # each step's eigenpairs from the last step's basis
            for k in self.stages:
                for _ in range(self.steps):
                    opt.zero_grad()
                    loss = _spectral_loss(fem_eigenvalues(model.decode(z)[0].double(), faces, order, k, warm=warm), lam_full[:k])
                    if self.w_code:
                        loss = loss + self.w_code * ((z - z0) ** 2).mean().double() / scale**2
                    loss.backward()
                    opt.step()
                    steps += 1
            with torch.no_grad():
                verts = model.decode(z)[0].double().cpu()
                change = float((z - z0).norm() / z0.norm().clamp_min(1e-30))
        finally:
            for p in params:
                p.requires_grad_(True)
            model.train(was_training)
        after = fem_eigenvalues(verts, faces, order, k_max).numpy()
        info = {
            "spectral_error_before": spectrum_error(before[None], lam_t[None, :k_max]),
            "spectral_error_after": spectrum_error(after[None], lam_t[None, :k_max]),
            "steps": steps,
            "seconds": time.perf_counter() - t0,
            "code_change": change,
            "eigensolves": warm.counts,
        }
        return template_shape(model, verts.numpy()), info

    def _nearest(self, disc: str, mass: str, target, candidates: list):
        """The index of the candidate (a training shape) nearest the target in eigenvalues, weighted by 1/i."""
        import sys

        from hearshape.shapes import Mesh
        from hearshape.spectrum import spectra

        if not candidates or not all(isinstance(m, Mesh) for m in candidates):
            raise InvalidShapeError("isospectralize starts from meshes: give a mesh or a non-empty list of meshes as the initial shapes")
        k = self.stages[-1]
        lam_t = self._target(disc, target, mass)[:k]
        found = spectra(candidates, _discretization(disc, mass), k=k, cache=False, progress=sys.stderr.isatty())
        lams = np.stack([s.eigenvalues for s in found])
        return int((_weights(k) * ((lams - lam_t) / lam_t) ** 2).sum(1).argmin())

    def _deform(self, disc: str, mass: str, target, init, stages=None, steps=None):
        """Deform ``init`` by the recipe and its solver; the output mesh and ``info``."""
        from hearshape.evaluate import spectrum_error
        from hearshape.shapes import Mesh

        if not isinstance(init, Mesh):
            raise InvalidShapeError(f"isospectralize deforms a mesh, got a {init.noun} as the initial shape")
        stages, steps = stages or self.stages, steps or self.steps
        k_max = stages[-1]
        lam_t = self._target(disc, target, mass, k_max)[:k_max]
        order = ORDERS[disc]
        t0 = time.perf_counter()
        x0 = np.array(init.verts, dtype=np.float64)
        # one Levenberg-Marquardt stage starts from the start's own eigenvalues: "before" is its first evaluation's
        one_stage = self.recipe == "hearshape" and self.solver == "gauss-newton" and len(stages) == 1
        before = None if one_stage else _eigenvalues(x0, init.faces, disc, mass, k_max)
        closed = len(init.boundary_edges()) == 0  # the enclosed volume means something only then
        plan = [(k, order, lam_t[:k]) for k in stages]
        linear_first = (self.recipe == "hearshape" and self.early_stages == "linear" and order == 3 and len(stages) > 1
                        and stages[-2] < len(x0))  # linear FEM has a dof per vertex (k + 1 of them needed): a small mesh stays cubic
        if linear_first:
            # every stage but the last on linear FEM, toward the target times the start's linear over
            # cubic eigenvalues (the linear discretization's own bias, which moves little as the shape
            # does); the last stage, on cubic FEM, fits the target itself
            ratio = _eigenvalues(x0, init.faces, "LinearFEM", mass, stages[-2]) / before[: stages[-2]]
            plan = [(k, 1, lam_t[:k] * ratio[:k]) for k in stages[:-1]] + plan[-1:]
        after = None  # the output's eigenvalues: Levenberg-Marquardt's last stage may have them already
        eigensolves = None
        if self.recipe == "cosmo":
            x, n = _cosmo(x0, init.faces, closed, order, mass, lam_t, stages, steps, self.lr, self.tolerance)
        elif self.solver == "gauss-newton":
            x, n, after, eigensolves, first = _levenberg_marquardt(x0, init.faces, closed, mass, plan, steps, self.w, self.tolerance,
                                                                   self.ritz_rtol)
            before = first if before is None else before
        else:
            x, n, eigensolves = _adam(x0, init.faces, closed, mass, plan, steps, self.w, self.lr, self.tolerance, self.ritz_rtol)
        out = Mesh(x, init.faces)
        if after is None:
            after = _eigenvalues(x, init.faces, disc, mass, k_max)
        info = {
            "spectral_error_before": spectrum_error(before[None], lam_t[None]),
            "spectral_error_after": spectrum_error(after[None], lam_t[None]),
            "steps": n,
            "seconds": time.perf_counter() - t0,
            "recipe": self.recipe,
            "solver": self.solver,
            "stages": [f"k={k} {DISCRETIZATIONS[o]}" for k, o, _ in plan],
        }
        if eigensolves is not None:
            info["eigensolves"] = eigensolves
        return out, info

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--target", type=str, required=True, help="a shape (any connectivity) or a spectrum file to match")
        parser.add_argument("--init", type=Optional[str], default=None,
                            help="the mesh to deform (the classic setting: a template), or a folder of meshes of one "
                                 "connectivity (training shapes): the one nearest the target in eigenvalues is deformed")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        from hearshape.spectrum_files import is_spectrum_file, read_spectrum

        if (cfg.init is None) == (model is None):
            raise InvalidOptionError("give exactly one of --init MESH (classic) and --model NAME_OR_CKPT (refine its recovery)")
        if is_spectrum_file(cfg.target):
            target, info = read_spectrum(cfg.target)
            if info.get("normalize", "none") != "none":
                raise InvalidOptionError(f"{cfg.target}: isospectralization matches raw eigenvalues; this spectrum is {info['normalize']}-normalized")
            if model is not None:
                model.spectrum_spec.check(info, cfg.target)
            else:
                _check_spectrum_source(info, cfg)
        else:
            target = as_shape(cfg.target)
        return (target, _read_init(cfg.init) if cfg.init else None)


def _recipe_discretization(recipe: str, discretization: str | None, mass: str | None) -> tuple[str, str]:
    """The discretization and mass a run optimizes, checked: the options given, else the recipe's
    (hearshape: CubicFEM; cosmo: the reference's LinearFEM with lumped mass)."""
    cosmo = recipe == "cosmo"
    discretization = discretization or ("LinearFEM" if cosmo else "CubicFEM")
    if discretization not in ORDERS:
        raise InvalidOptionError(f"isospectralize differentiates {sorted(ORDERS)}, got {discretization!r}")
    mass = mass or ("lumped" if cosmo and discretization == "LinearFEM" else "consistent")
    if mass not in ("consistent", "lumped") or (mass == "lumped" and discretization != "LinearFEM"):
        raise InvalidOptionError(f"mass should be 'consistent', or 'lumped' with LinearFEM; got {mass!r} with {discretization}")
    return discretization, mass


def _check_spectrum_source(info: dict, cfg) -> None:
    """A target spectrum made with another discretization than the one optimized is an error."""
    disc, mass = _recipe_discretization(cfg.recipe, cfg.discretization, cfg.mass)
    theirs = info.get("discretization")
    their_mass = (info.get("options") or {}).get("mass", "consistent")
    if theirs is not None and (theirs, their_mass if theirs == "LinearFEM" else "consistent") != (disc, mass):
        raise InvalidOptionError(
            f"{cfg.target}: the spectrum is {theirs} (mass {their_mass}); this run matches {disc} (mass {mass}) "
            f"eigenvalues: pass --discretization {theirs}" + (f" --mass {their_mass}" if theirs == "LinearFEM" else "")
        )


def _read_init(path: str):
    """``--init``: a mesh, or a folder of meshes (the nearest in eigenvalues is deformed)."""
    from pathlib import Path

    folder = Path(path)
    if not folder.is_dir():
        return as_shape(path)
    files = sorted(f for f in folder.iterdir() if f.suffix.lower() in (".ply", ".obj", ".off", ".stl"))
    if not files:
        raise InvalidShapeError(f"{path}: expected a mesh or a folder of meshes (.ply, .obj, .off, .stl), found no mesh in the folder")
    return [as_shape(str(f)) for f in files]


def _discretization(name: str, mass: str):
    return name if mass == "consistent" else {"class_path": name, "init_args": {"mass": mass}}


def _eigenvalues(x: np.ndarray, faces: np.ndarray, disc: str, mass: str, k: int) -> np.ndarray:
    """The k smallest non-zero eigenvalues of the mesh ``(x, faces)`` in ``disc`` with ``mass``:
    :func:`hearshape.spectrum`'s, no eigenvectors (the start's and the answer's, and the start's ratio)."""
    from hearshape.shapes import Mesh
    from hearshape.spectrum import spectrum

    return spectrum(Mesh(x, faces), _discretization(disc, mass), k=k).eigenvalues


def _size(x: np.ndarray) -> float:
    return float(np.sqrt(((x - x.mean(0)) ** 2).sum(1).mean()))


def _adam(x0, faces, closed, mass, plan, steps, w, lr, tolerance, ritz_rtol=0.0):
    """hearshape's objective, by Adam on the per-vertex displacements; each step's eigenpairs from a
    Ritz step over the last step's basis where accurate to ``ritz_rtol`` (:class:`WarmStart`).
    Returns the deformed vertices, the number of steps and the eigensolves' counts."""
    import torch

    from hearshape.eigen_grad import WarmStart, fem_eigenvalues

    warm = WarmStart(ritz_rtol)

    x0 = torch.tensor(x0)
    size = _size(x0.numpy())
    lap = _graph_laplacian(faces, len(x0))
    vol0 = _volume(x0, faces) if closed else torch.tensor(0.0, dtype=torch.float64)
    d = torch.zeros_like(x0, requires_grad=True)
    opt = torch.optim.Adam([d], lr=lr * size)
    n = 0
    for k, order, lam_k in plan:
        lam_k = torch.tensor(lam_k)
        for _ in range(steps):
            opt.zero_grad()
            x = x0 + d
            loss_spec = _spectral_loss(fem_eigenvalues(x, faces, order, k, mass=mass, warm=warm), lam_k)
            if float(loss_spec.detach()) < tolerance and (
                    warm.basis is None or warm.basis.lanczos  # a stop on a Ritz step's eigenvalues is confirmed by a Lanczos run's
                    or float(_spectral_loss(fem_eigenvalues(x.detach(), faces, order, k, mass=mass), lam_k)) < tolerance):
                break
            loss = loss_spec + w["smooth"] * (torch.sparse.mm(lap, d) ** 2).sum(1).mean() / size**2
            loss = loss + w["displacement"] * (d**2).sum(1).mean() / size**2
            if abs(float(vol0)) > 1e-12 * size**3:
                loss = loss + w["volume"] * ((_volume(x, faces) - vol0) / vol0) ** 2
            loss.backward()
            opt.step()
            n += 1
    return (x0 + d).detach().numpy(), n, warm.counts


def _levenberg_marquardt(x0, faces, closed, mass, plan, steps, w, tolerance, ritz_rtol=0.0):
    """hearshape's objective by Levenberg-Marquardt: every term is a square, so one step solves
    ``(Q + mu D + B^T B) delta = -(B^T r + Q d)``, with Q the (sparse) smoothness and displacement
    terms, B the k eigenvalues' and the volume's Jacobian rows; ``plan``: the stages, each
    ``(k, order, target eigenvalues)``; ``steps`` trials per stage, one eigensolve each.

    The damping follows the gain ratio rho (the objective's actual decrease over the decrease the
    linearization predicted), as Nielsen's rule does: after an accepted step mu is multiplied by
    ``max(1/3, 1 - (2 rho - 1)^3)`` (down by up to 3x where the prediction was good, up by up to 2x
    where it was poor), after a rejected one by 2, 4, 8... And no vertex moves more than a radius,
    at most 5% of the shape's size (beyond it the linearization cannot be trusted: eigenvalues
    cross); a rejected step that the radius cut halves it, and so does a degenerate trial (a flipped
    triangle); a step that the radius cut and that the linearization predicted well (rho > 3/4)
    doubles it again. So a rejected long step is retried shorter at once, not only more damped.
    Each stage starts at the full radius; a stage ends after ``steps`` trials, or once a step the
    radius did not cut lowers the objective by less than 0.1%.

    Each stage's first evaluation is a Lanczos run; a trial's eigenpairs come from a Rayleigh-Ritz
    step over the last accepted iterate's eigenvectors where its estimated relative error is at
    most ``ritz_rtol`` (0: a Lanczos run every trial). Returns the deformed vertices, the number of
    trials, the answer's eigenvalues where a Lanczos run gave them (else None), how many
    evaluations each kind of eigensolve made (``{"lanczos": ..., "ritz": ...}``, and
    ``"ritz_declined"``: the Lanczos evaluations whose Ritz step was tried first and whose estimate
    exceeded ``ritz_rtol``) and the start's eigenvalues in the first stage (its first evaluation)."""
    import torch
    from scipy import sparse
    from hearshape.eigen import factorize
    from hearshape.eigen_grad import EigensolveCounts, fem_eigenvalue_jacobian

    V = len(x0)
    size = _size(x0)
    lap = _graph_laplacian(faces, V, torch_sparse=False)
    Q = (w["smooth"] * (lap.T @ lap) + w["displacement"] * sparse.eye_array(V)) / (V * size**2)
    damping_unit = sparse.eye_array(V) / (V * size**2)
    vol0 = float(_volume(torch.tensor(x0), faces)) if closed else 0.0
    use_volume = w["volume"] > 0 and abs(vol0) > 1e-12 * size**3

    def evaluate(d, k, order, lam_k, basis=None, rtol=0.0):
        """The residuals r (k [+1]), their Jacobian B (k [+1], V, 3), the objective, the spectral
        term, the eigenvalues and the eigenbasis at x0 + d (by a Ritz step from ``basis``, an
        accepted iterate's, where that is accurate to ``rtol``)."""
        tried = basis is not None and rtol > 0
        lam, J, basis = fem_eigenvalue_jacobian(x0 + d, faces, order, k, mass=mass, basis=basis, rtol=rtol, return_basis=True)
        counts.add(tried, basis)
        sw = np.sqrt(_weights(k))
        r, B = sw * (lam - lam_k) / lam_k, (sw / lam_k)[:, None, None] * J
        spectral = float(r @ r)
        if use_volume:
            xv = torch.tensor(x0 + d, requires_grad=True)
            vol = _volume(xv, faces)
            (gv,) = torch.autograd.grad(vol, xv)
            c = np.sqrt(w["volume"]) / vol0
            r = np.append(r, c * (float(vol.detach()) - vol0))
            B = np.concatenate([B, c * gv.numpy()[None]])
        return r, B, objective(r, d), spectral, lam, basis

    def objective(r, d):
        return float(r @ r) + float((d * (Q @ d)).sum())

    d = np.zeros_like(x0)
    n, mu = 0, 1e-3
    cap = 0.05 * size
    counts, first = EigensolveCounts(), None
    for k, order, lam_k in plan:
        r, B, f, spectral, lam, basis = evaluate(d, k, order, lam_k)  # a Lanczos run: each stage starts from exact eigenpairs
        first = lam if first is None else first
        grow, radius = 2.0, cap  # a new stage is a new objective: its trust is earned afresh (mu carries over)
        for _ in range(steps):
            if spectral < tolerance:
                break
            A = factorize(Q + mu * damping_unit)  # SPD: the eigensolver's sparse Cholesky
            g = np.einsum("kvc,k->vc", B, r) + Q @ d
            # Woodbury: (A + B^T B)^-1 g = A^-1 g - A^-1 B^T (I + B A^-1 B^T)^-1 B A^-1 g
            Ai_g = A(g)
            Ai_Bt = A(B.transpose(1, 0, 2).reshape(V, -1)).reshape(V, len(B), 3).transpose(1, 0, 2)  # one solve, every row
            S = np.eye(len(B)) + np.einsum("kvc,lvc->kl", B, Ai_Bt)
            delta = -(Ai_g - np.einsum("kvc,k->vc", Ai_Bt, np.linalg.solve(S, np.einsum("kvc,vc->k", B, Ai_g))))
            step = np.abs(delta).max()
            cut = step > radius
            if cut:
                delta *= radius / step
                step = radius
            predicted = f - objective(r + np.einsum("kvc,vc->k", B, delta), d + delta)
            n += 1
            try:
                trial = evaluate(d + delta, k, order, lam_k, basis, ritz_rtol)
            except InvalidOptionError:  # a wrong argument, not a degenerate iterate
                raise
            except Exception:  # a degenerate iterate (a flipped triangle): a shorter, more damped step
                mu, grow, radius = mu * grow, 2 * grow, step / 2
                continue
            if trial[2] < f:
                rho = (f - trial[2]) / predicted if predicted > 0 else 0.0
                # less than 0.1% lower from a step the radius did not cut: the stage has converged
                converged = not cut and trial[2] > (1 - 1e-3) * f
                d = d + delta
                r, B, f, spectral, lam, basis = trial
                mu, grow = max(mu * max(1 / 3, 1 - (2 * rho - 1) ** 3), 1e-9), 2.0
                if cut and rho > 0.75:
                    radius = min(2 * radius, cap)
                if converged:
                    break
            else:
                mu, grow = mu * grow, 2 * grow
                if cut:
                    radius = step / 2
    # the answer's eigenvalues from a Lanczos run only (a Ritz step checks no eigenvalue count): None for the caller to compute
    return x0 + d, n, (lam if basis.lanczos else None), counts, first


def _cosmo(x0, faces, closed, order, mass, lam_t, stages, steps, lr, tolerance):
    """The reference recipe of Cosmo et al. (its public 3D code, with its default 'displacement' smoothing)."""
    import torch

    from hearshape.eigen_grad import fem_eigenvalues
    from hearshape.errors import SpectrumError

    c = COSMO
    # the reference's data have unit area, and its constants are absolute: the problem is solved at unit area
    unit = 1.0 / np.sqrt(float(_vertex_areas(torch.tensor(x0), faces).sum()))
    x0, lam_t = torch.tensor(x0 * unit), np.asarray(lam_t) / unit**2
    V = len(x0)
    bary = _graph_laplacian(faces, V)
    orientation = float(torch.sign(_volume(x0, faces))) if closed else 0.0  # the reference assumes outward faces
    rng = np.random.default_rng(0)
    lam_full = torch.tensor(lam_t)
    x_last, n = x0.clone(), 0
    for k in stages:
        weight = 1.0 / torch.arange(2, k + 2, dtype=torch.float64)  # the reference's 1/i, i counting the zero eigenvalue
        d = (x_last - x0).clone().requires_grad_(True)
        opt = torch.optim.Adam([d], lr=lr)
        step = 0
        while step < steps:
            x = x0 + d
            try:
                lam = fem_eigenvalues(x, faces, order, k, mass=mass)
            except SpectrumError:  # as the reference does when its eigendecomposition fails: perturb and go on
                d = (x_last - x0 + torch.as_tensor(rng.random((V, 3)) - 0.5) * 1e-3).requires_grad_(True)
                opt = torch.optim.Adam([d], lr=lr)
                continue
            spectral = c["spectral"] * 0.5 * (((lam - lam_full[:k]) * weight) ** 2).sum() / (k + 1)
            if step % c["checkpoint"] == 0 and float(spectral.detach()) < tolerance:
                break
            half = steps / 2
            decay = (1 - c["decay_target"]) * 0.5 * (1 + np.cos(3.14 * min(half, step + 1) / half)) + c["decay_target"]
            loss = spectral + c["curvature"] * decay * 0.5 * (torch.sparse.mm(bary, d) ** 2).sum()
            loss = loss + c["smoothness"] * decay * 0.5 * (_p1_stiffness(x, faces, d) ** 2).sum()
            loss = loss + c["l2"] * 0.5 * ((_vertex_areas(x, faces)[:, None] * d) ** 2).sum()
            if closed:
                loss = loss - c["volume"] * decay * orientation * _volume(x, faces)
            opt.zero_grad()
            loss.backward()
            d.grad.clamp_(-c["clip"], c["clip"])
            opt.step()
            x_last = x.detach()
            step += 1
            n += 1
        x_last = (x0 + d).detach()
    return x_last.numpy() / unit, n


def _p1_stiffness(x, faces, d):
    """``L d`` with the cotangent (P1 stiffness) matrix of the current shape ``x``, differentiable in both."""
    import torch

    from hearshape import fem
    from hearshape.eigen_grad import _cell_geometry

    cells = torch.as_tensor(np.array(faces), dtype=torch.long)
    vol_Ginv, _ = _cell_geometry(x, cells)
    Ke = torch.einsum("cab,abij->cij", vol_Ginv, torch.tensor(np.array(fem.reference_matrices(2, 1)[1])))  # (C, 3, 3)
    local = torch.einsum("cij,cjd->cid", Ke, d[cells])
    return torch.zeros_like(d).index_add_(0, cells.reshape(-1), local.reshape(-1, d.shape[1]))


def _vertex_areas(x, faces):
    """A third of the adjacent triangles' area at each vertex (the lumped mass)."""
    import torch

    cells = torch.as_tensor(np.array(faces), dtype=torch.long)
    p = x[cells]
    area = torch.linalg.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], dim=1).norm(dim=1) / 2
    return torch.zeros(len(x), dtype=x.dtype).index_add_(0, cells.reshape(-1), (area / 3).repeat_interleave(3))


def _weights(k: int) -> np.ndarray:
    """hearshape's weight of the i-th eigenvalue's squared relative error: 1/i, summing to 1, (k,)."""
    w = 1.0 / np.arange(1, k + 1)
    return w / w.sum()


def _spectral_loss(lam, target):
    """The squared relative errors of the first k eigenvalues, weighted by :func:`_weights`."""
    import torch

    return (torch.as_tensor(_weights(len(target))) * ((lam - target) / target) ** 2).sum()


def _graph_laplacian(faces: np.ndarray, n: int, torch_sparse: bool = True):
    """The uniform graph Laplacian I - D^-1 A of a mesh, as a sparse torch tensor (or scipy's)."""
    import torch
    from scipy import sparse

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    A = sparse.coo_array((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    A = ((A + A.T) > 0).astype(np.float64)
    deg = np.asarray(A.sum(axis=1)).ravel()
    L = (sparse.eye_array(n) - sparse.diags_array(1 / np.maximum(deg, 1)) @ A).tocoo()
    if not torch_sparse:
        return L.tocsr()
    idx = torch.as_tensor(np.vstack([L.row, L.col]), dtype=torch.long)
    return torch.sparse_coo_tensor(idx, torch.as_tensor(L.data), (n, n), check_invariants=False).coalesce()


def _volume(x, faces):
    """Signed enclosed volume (the divergence theorem); meaningful for closed meshes."""
    import torch

    f = torch.as_tensor(np.array(faces), dtype=torch.long)
    a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
    return (a * torch.cross(b, c, dim=1)).sum() / 6.0
