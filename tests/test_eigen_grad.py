"""Differentiable FEM eigenvalues: forward equals hearshape.spectrum, backward equals finite differences."""

import numpy as np
import pytest

import hearshape
from hearshape.shapes import Mesh


@pytest.mark.parametrize("order,name", [(1, "LinearFEM"), (3, "CubicFEM")])
def test_eigenvalue_gradient_matches_finite_differences(order, name):
    import torch

    from hearshape.eigen_grad import fem_eigenvalues
    from hearshape.testing import icosphere

    m = icosphere(2)
    rng = np.random.default_rng(0)
    v = m.verts * (1 + 0.2 * rng.random((len(m.verts), 1)))  # no symmetry left: simple eigenvalues
    x = torch.tensor(v, requires_grad=True)
    lam = fem_eigenvalues(x, m.faces, order, 8)
    assert np.allclose(lam.detach().numpy(), hearshape.spectrum(Mesh(v, m.faces), name, k=8).eigenvalues, rtol=1e-10)
    w = rng.standard_normal(8)
    (lam * torch.tensor(w)).sum().backward()
    f = lambda vv: float(fem_eigenvalues(torch.tensor(vv), m.faces, order, 8).numpy() @ w)  # noqa: E731
    for _ in range(3):
        d = rng.standard_normal(v.shape)
        fd = (f(v + 1e-6 * d) - f(v - 1e-6 * d)) / 2e-6
        assert np.isclose(float((x.grad.numpy() * d).sum()), fd, rtol=1e-5), fd


def test_eigenvalues_of_a_disconnected_mesh_are_an_error():
    import torch

    from hearshape.eigen_grad import fem_eigenvalues
    from hearshape.errors import SpectrumError
    from hearshape.testing import icosphere

    s = icosphere(1)
    two = Mesh(np.vstack([s.verts, s.verts + 3]), np.vstack([s.faces, s.faces + len(s.verts)]))
    with pytest.raises(SpectrumError, match="2 zero eigenvalues"):
        fem_eigenvalues(torch.tensor(np.array(two.verts)), two.faces, 1, 4)


