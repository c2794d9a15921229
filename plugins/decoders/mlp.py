"""The paper's dense decoder."""

from __future__ import annotations

import torch

from hearshape.nn import Decoder, mlp


class MLPDecoder(Decoder):
    """MLP ``d -> 200 -> V*3``, tanh after the hidden layers, linear output (the paper's).

    Parameters
    ----------
    hidden
        hidden layer sizes
    activation
        after each hidden layer
    """

    def __init__(self, n_vertices: int, latent_dim: int, hidden: tuple[int, ...] = (200,), activation: str = "tanh"):
        super().__init__(n_vertices, latent_dim)
        self.net = mlp([latent_dim, *hidden, n_vertices * 3], activation)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z).reshape(z.shape[0], self.n_vertices, 3)  # (B, V*3) -> (B, V, 3)
