"""Isospectralization (Cosmo et al., CVPR 2019): deform a shape until its spectrum matches a target."""

from __future__ import annotations

import time
from typing import Literal, Optional

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.task import Result, Task, as_input, as_shape, check_positive, template_shape

ORDERS = {"LinearFEM": 1, "CubicFEM": 3}
MODES = ("vertices", "latent")


class Isospectralize(Task):
    """Deform an initial mesh until its spectrum matches a target: the optimization baseline, or a polish of a recovery.

    Per-vertex displacements optimized with Adam against the eigenvalue error weighted by 1/i
    (relative errors), plus smoothness (``|L d|^2`` with the graph Laplacian of the mesh), volume
    (relative change of the enclosed volume) and displacement (``|d|^2``) regularizers, all
    measured relative to the shape's size; k in stages, ``steps`` each. Eigenvalues and their
    gradients come from :mod:`hearshape.eigen_grad` (sparse, never dense). ``task(None, target,
    init)`` deforms ``init``; ``task(model, target)`` starts from the model's recovery of the target
    and uses the model's own discretization (refinement). ``info``: spectral errors before and
    after, steps, seconds.

    ``mode="latent"`` (with a model) refines inside the learned shape space instead: it optimizes the
    latent code z, starting from pi(lam), so that the FEM spectrum of the decoded shape D(z) matches
    the target (the same weighted relative error, its gradient through ``eigen_grad`` and the
    decoder; Adam, ``latent_lr`` a fraction of the code's RMS), with ``w_code`` pulling z toward
    pi(lam); ``residual_steps`` then polishes the vertices of D(z) at the last stage's k, with the
    regularizers above. The shape stays one the decoder can make, so it cannot drift off the family
    as a free polish can. ``info`` adds ``code_change`` (|z - pi(lam)| / |pi(lam)|).

    Parameters
    ----------
    discretization : where the target's and the iterates' spectra come from, without a model
    stages : the k of each stage, ascending
    steps : Adam steps per stage
    lr : Adam's step, as a fraction of the shape's RMS radius
    w_smooth : weight of the smoothness term
    w_volume : weight of the volume term (closed meshes)
    w_displacement : weight of the displacement term
    mode : ``vertices`` (per-vertex displacements) or ``latent`` (the model's latent code; needs a model)
    latent_lr : Adam's step in latent mode, as a fraction of the RMS of pi(lam)
    w_code : weight of |z - pi(lam)|^2 (relative to the code's mean square) in latent mode
    residual_steps : vertex-polish steps after the latent refinement (0: none)
    """

    command = "isospectralize"
    needs_model = "optional"
    out_help = "the deformed mesh (.ply)"

    def __init__(self, discretization: Literal["CubicFEM", "LinearFEM"] = "CubicFEM", stages: list[int] = [10, 20, 30],  # noqa: B006
                 steps: int = 100, lr: float = 2e-3, w_smooth: float = 1.0, w_volume: float = 1.0, w_displacement: float = 0.1,
                 mode: Literal["vertices", "latent"] = "vertices", latent_lr: float = 0.05, w_code: float = 0.0,
                 residual_steps: int = 0):
        if discretization not in ORDERS:
            raise InvalidOptionError(f"isospectralize differentiates {sorted(ORDERS)}, got {discretization!r}")
        self.discretization = discretization
        self.stages = tuple(check_positive("a stage's k", k) for k in stages)
        if not self.stages or list(self.stages) != sorted(self.stages):
            raise InvalidOptionError(f"stages should be ascending values of k, got {list(stages)}")
        self.steps = check_positive("steps", steps)
        self.lr = float(lr)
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
        (its connectivity is kept), or None to start from ``model``'s recovery of the target."""
        target = as_input(target)
        disc = self.discretization
        if self.mode == "latent" and (model is None or init is not None):
            raise InvalidOptionError("mode 'latent' optimizes the model's latent code: give --model NAME_OR_CKPT and no --init")
        if init is None:
            if model is None:
                raise InvalidOptionError("give exactly one of --init MESH (classic) and --model NAME_OR_CKPT (refine its recovery)")
            spec = model.spectrum_spec
            opts = dict(spec.options)
            if spec.discretization not in ORDERS or opts.get("mass", "consistent") != "consistent" or opts.get("nonmanifold", "error") != "error":
                raise InvalidOptionError(
                    f"refinement differentiates CubicFEM and LinearFEM with consistent mass; this model reads {spec.describe()} spectra"
                )
            if spec.normalize != "none":
                raise InvalidOptionError("refinement matches raw eigenvalues; this model reads area-normalized spectra")
            disc = spec.discretization
            target = model.spectrum_of(target)
            init = template_shape(model, model.recover(target)[0])
        if self.mode == "latent":
            out, info = self._latent(model, disc, target)
            if self.residual_steps:
                out, polish = self._deform(disc, target, out, stages=self.stages[-1:], steps=self.residual_steps)
                info.update(spectral_error_after=polish["spectral_error_after"], steps=info["steps"] + polish["steps"],
                            seconds=info["seconds"] + polish["seconds"])
        else:
            out, info = self._deform(disc, target, as_shape(init))
        title = "latent refinement" if self.mode == "latent" else "isospectralized"

        def draw(path):
            from hearshape.figures import shape_grid

            shape_grid([init, out], path, titles=["initial", title])

        return Result("Isospectralize", shapes={"deformed": out}, info=info, draw=draw,
                      message=f"spectral error {info['spectral_error_before']:.4g} -> {info['spectral_error_after']:.4g} "
                              f"in {info['steps']} steps, {info['seconds']:.1f} s")

    def _target(self, disc: str, target) -> np.ndarray:
        """The target eigenvalues, checked: at least the last stage's k of them, finite and positive."""
        from hearshape.spectrum import spectrum

        k_max = self.stages[-1]
        if isinstance(target, np.ndarray):
            lam_t = np.asarray(target, dtype=np.float64)
        else:
            lam_t = spectrum(target, disc, k=k_max).eigenvalues
        if len(lam_t) < k_max:
            raise InvalidOptionError(f"the target has {len(lam_t)} eigenvalues; the last stage needs {k_max}")
        if not np.all(np.isfinite(lam_t)) or np.any(lam_t <= 0):
            raise InvalidOptionError("the target spectrum should be finite and positive (the zero eigenvalue dropped)")
        return lam_t

    def _latent(self, model, disc: str, target):
        """Adam on the latent code z from pi(target), against the spectral error of D(z)."""
        import torch

        from hearshape.eigen_grad import fem_eigenvalues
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
            steps = 0
            for k in self.stages:
                for _ in range(self.steps):
                    opt.zero_grad()
                    loss = _spectral_loss(fem_eigenvalues(model.decode(z)[0].double(), faces, order, k), lam_full[:k])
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
        }
        return template_shape(model, verts.numpy()), info

    def _deform(self, disc: str, target, init, stages=None, steps=None):
        import torch

        from hearshape.eigen_grad import fem_eigenvalues
        from hearshape.evaluate import spectrum_error
        from hearshape.shapes import Mesh

        if not isinstance(init, Mesh):
            raise InvalidShapeError(f"isospectralize deforms a mesh, got a {init.noun} as the initial shape")
        stages, steps = stages or self.stages, steps or self.steps
        k_max = stages[-1]
        lam_t = self._target(disc, target)
        t0 = time.perf_counter()
        order = ORDERS[disc]
        faces = init.faces
        x0 = torch.tensor(np.array(init.verts))
        size = float(((x0 - x0.mean(0)) ** 2).sum(1).mean().sqrt())
        lap = _graph_laplacian(faces, len(x0))
        # the enclosed volume means something only for a closed mesh
        vol0 = _volume(x0, faces) if len(init.boundary_edges()) == 0 else torch.tensor(0.0, dtype=torch.float64)
        lam_full = torch.tensor(np.array(lam_t[:k_max]))
        before = fem_eigenvalues(x0, faces, order, k_max).numpy()
        d = torch.zeros_like(x0, requires_grad=True)
        opt = torch.optim.Adam([d], lr=self.lr * size)
        history = []
        for k in stages:
            for _ in range(steps):
                opt.zero_grad()
                x = x0 + d
                loss_spec = _spectral_loss(fem_eigenvalues(x, faces, order, k), lam_full[:k])
                loss = loss_spec + self.w["smooth"] * (torch.sparse.mm(lap, d) ** 2).sum(1).mean() / size**2
                loss = loss + self.w["displacement"] * (d**2).sum(1).mean() / size**2
                if abs(float(vol0)) > 1e-12 * size**3:
                    loss = loss + self.w["volume"] * ((_volume(x, faces) - vol0) / vol0) ** 2
                loss.backward()
                opt.step()
                history.append(float(loss_spec.detach()))
        out = Mesh((x0 + d).detach().numpy(), faces)
        after = fem_eigenvalues(torch.tensor(np.array(out.verts)), faces, order, k_max).numpy()
        info = {
            "spectral_error_before": spectrum_error(before[None], lam_t[None, :k_max]),
            "spectral_error_after": spectrum_error(after[None], lam_t[None, :k_max]),
            "steps": len(history),
            "seconds": time.perf_counter() - t0,
        }
        return out, info

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("--target", type=str, required=True, help="a shape (any connectivity) or a spectrum file to match")
        parser.add_argument("--init", type=Optional[str], default=None, help="the mesh to deform (the classic setting: a template)")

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
            target = as_shape(cfg.target)
        return (target, as_shape(cfg.init) if cfg.init else None)


def _spectral_loss(lam, target):
    """The squared relative errors of the first k eigenvalues, weighted by 1/i (summing to 1)."""
    import torch

    weight = 1.0 / torch.arange(1, len(target) + 1, dtype=torch.float64)
    return (weight / weight.sum() * ((lam - target) / target) ** 2).sum()


def _graph_laplacian(faces: np.ndarray, n: int):
    """The uniform graph Laplacian I - D^-1 A of a mesh, as a sparse torch tensor."""
    import torch
    from scipy import sparse

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    A = sparse.coo_array((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    A = ((A + A.T) > 0).astype(np.float64)
    deg = np.asarray(A.sum(axis=1)).ravel()
    L = (sparse.eye_array(n) - sparse.diags_array(1 / np.maximum(deg, 1)) @ A).tocoo()
    idx = torch.as_tensor(np.vstack([L.row, L.col]), dtype=torch.long)
    return torch.sparse_coo_tensor(idx, torch.as_tensor(L.data), (n, n), check_invariants=False).coalesce()


def _volume(x, faces):
    """Signed enclosed volume (the divergence theorem); meaningful for closed meshes."""
    import torch

    f = torch.as_tensor(np.array(faces), dtype=torch.long)
    a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
    return (a * torch.cross(b, c, dim=1)).sum() / 6.0
