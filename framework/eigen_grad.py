"""Laplace-Beltrami eigenvalues as differentiable functions of the vertex positions (PyTorch).

The forward pass is hearshape's sparse eigensolver on the Lagrange FEM matrices (linear or cubic);
the backward pass is the eigenvalue derivative ``d lam_i = u_i^T (dL - lam_i dM) u_i`` for
M-orthonormal eigenvectors ``u_i``, contracted per triangle, so no step ever forms a dense matrix or
a dense eigendecomposition. Simple eigenvalues are assumed (the derivative of a repeated eigenvalue
is not defined; the formula gives that of the basis the solver returns).
"""

from __future__ import annotations

import numpy as np
import torch

from hearshape import eigen, fem

__all__ = ["FEMEigenvalues", "fem_eigenvalues"]


def _cell_geometry(x: torch.Tensor, cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per triangle, ``vol * G^{-1}`` (C, 2, 2) and ``vol`` (C,) with ``G = J J^T``, ``vol = sqrt(det G)``."""
    p = x[cells]  # (C, 3, 3)
    J = p[:, 1:] - p[:, :1]  # (C, 2, 3)
    G = J @ J.transpose(1, 2)  # (C, 2, 2)
    det = G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] ** 2
    vol = det.clamp_min(1e-300).sqrt()
    adj = torch.stack([torch.stack([G[:, 1, 1], -G[:, 0, 1]], -1), torch.stack([-G[:, 0, 1], G[:, 0, 0]], -1)], -2)
    return adj / vol[:, None, None], vol  # vol * G^{-1} = adj(G) / sqrt(det G)


class FEMEigenvalues(torch.autograd.Function):
    """``lam = FEMEigenvalues.apply(verts, faces, order, k)``: the k smallest non-zero eigenvalues."""

    @staticmethod
    def forward(ctx, verts: torch.Tensor, faces: np.ndarray, order: int, k: int) -> torch.Tensor:
        x = verts.detach().cpu().double().numpy()
        L, M, _ = fem.assemble(x, faces, order)
        pairs = eigen.laplace_eigenpairs(
            L, M, k, vectors=True, what=f"the order-{order} FEM Laplacian", where=f"on this mesh of {len(x)} vertices"
        )
        dofs = fem.pattern(faces, len(x), order).dofs  # the assembly's own numbering, cached with it
        ctx.save_for_backward(verts)
        ctx.faces, ctx.order, ctx.dofs = faces, order, dofs
        ctx.w, ctx.U = pairs.eigenvalues, pairs.eigenvectors
        return torch.tensor(pairs.eigenvalues, dtype=verts.dtype, device=verts.device)  # a copy: ours is read-only

    @staticmethod
    def backward(ctx, grad_w: torch.Tensor):
        (verts,) = ctx.saved_tensors
        mass_ref, stiff_ref = fem.reference_matrices(2, ctx.order)
        g = grad_w.detach().cpu().double().numpy()  # (k,)
        u = ctx.U[ctx.dofs]  # (C, nloc, k)
        # per cell: S_ab = sum_i g_i u_i^T stiff_ref[a, b] u_i and m = sum_i g_i lam_i u_i^T mass_ref u_i
        S = np.einsum("cik,abij,cjk,k->cab", u, stiff_ref, u, g, optimize=True)
        m = np.einsum("cik,ij,cjk,k->c", u, mass_ref, u, g * ctx.w, optimize=True)
        with torch.enable_grad():
            x = verts.detach().double().requires_grad_(True)
            dev = x.device
            cells = torch.as_tensor(np.array(ctx.faces), dtype=torch.long, device=dev)
            vol_Ginv, vol = _cell_geometry(x, cells)
            energy = (vol_Ginv * torch.as_tensor(S, device=dev)).sum() - (vol * torch.as_tensor(m, device=dev)).sum()
            (grad,) = torch.autograd.grad(energy, x)
        return grad.to(verts.dtype), None, None, None


def fem_eigenvalues(verts: torch.Tensor, faces, order: int = 3, k: int = 30) -> torch.Tensor:
    """The k smallest non-zero eigenvalues of the order-``order`` Lagrange FEM Laplacian of a triangle
    mesh, (k,), differentiable with respect to ``verts`` (V, 3)."""
    return FEMEigenvalues.apply(verts, np.asarray(faces, dtype=np.int64), int(order), int(k))
