"""Isospectralization (Cosmo et al., CVPR 2019): deform a shape until its spectrum matches a target."""

from __future__ import annotations

import time
from typing import Literal, Optional

import numpy as np

from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.task import Result, Task, as_input, as_shape, check_positive, template_shape

ORDERS = {"LinearFEM": 1, "CubicFEM": 3}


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

    Parameters
    ----------
    discretization : where the target's and the iterates' spectra come from, without a model
    stages : the k of each stage, ascending
    steps : Adam steps per stage
    lr : Adam's step, as a fraction of the shape's RMS radius
    w_smooth : weight of the smoothness term
    w_volume : weight of the volume term (closed meshes)
    w_displacement : weight of the displacement term
    """

    command = "isospectralize"
    needs_model = "optional"
    out_help = "the deformed mesh (.ply)"

    def __init__(self, discretization: Literal["CubicFEM", "LinearFEM"] = "CubicFEM", stages: list[int] = [10, 20, 30],  # noqa: B006
                 steps: int = 100, lr: float = 2e-3, w_smooth: float = 1.0, w_volume: float = 1.0, w_displacement: float = 0.1):
        if discretization not in ORDERS:
            raise InvalidOptionError(f"isospectralize differentiates {sorted(ORDERS)}, got {discretization!r}")
        self.discretization = discretization
        self.stages = tuple(check_positive("a stage's k", k) for k in stages)
        if not self.stages or list(self.stages) != sorted(self.stages):
            raise InvalidOptionError(f"stages should be ascending values of k, got {list(stages)}")
        self.steps = check_positive("steps", steps)
        self.lr = float(lr)
        self.w = {"smooth": float(w_smooth), "volume": float(w_volume), "displacement": float(w_displacement)}

    def __call__(self, model, target, init=None) -> Result:
        """``target``: a spectrum (k,) or a shape whose spectrum to match; ``init``: the Mesh to deform
        (its connectivity is kept), or None to start from ``model``'s recovery of the target."""
        target = as_input(target)
        disc = self.discretization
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
        out, info = self._deform(disc, target, as_shape(init))

        def draw(path):
            from hearshape.figures import shape_grid

            shape_grid([init, out], path, titles=["initial", "isospectralized"])

        return Result("Isospectralize", shapes={"deformed": out}, info=info, draw=draw,
                      message=f"spectral error {info['spectral_error_before']:.4g} -> {info['spectral_error_after']:.4g} "
                              f"in {info['steps']} steps, {info['seconds']:.1f} s")

    def _deform(self, disc: str, target, init):
        import torch

        from hearshape.eigen_grad import fem_eigenvalues
        from hearshape.evaluate import spectrum_error
        from hearshape.shapes import Mesh
        from hearshape.spectrum import spectrum

        if not isinstance(init, Mesh):
            raise InvalidShapeError(f"isospectralize deforms a mesh, got a {init.noun} as the initial shape")
        k_max = self.stages[-1]
        if isinstance(target, np.ndarray):
            lam_t = np.asarray(target, dtype=np.float64)
        else:
            lam_t = spectrum(target, disc, k=k_max).eigenvalues
        if len(lam_t) < k_max:
            raise InvalidOptionError(f"the target has {len(lam_t)} eigenvalues; the last stage needs {k_max}")
        if not np.all(np.isfinite(lam_t)) or np.any(lam_t <= 0):
            raise InvalidOptionError("the target spectrum should be finite and positive (the zero eigenvalue dropped)")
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
        for k in self.stages:
            weight = 1.0 / torch.arange(1, k + 1, dtype=torch.float64)
            weight = weight / weight.sum()
            for _ in range(self.steps):
                opt.zero_grad()
                x = x0 + d
                lam = fem_eigenvalues(x, faces, order, k)
                loss_spec = (weight * ((lam - lam_full[:k]) / lam_full[:k]) ** 2).sum()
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
