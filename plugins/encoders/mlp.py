"""The paper's dense mesh encoder."""

from __future__ import annotations

import torch

from hearshape.nn import Encoder, mlp


class MLPEncoder(Encoder):
    """MLP on the flattened vertices: ``V*3 -> 300 -> 200 -> d``, tanh after every layer (the paper's).

    Parameters
    ----------
    n_vertices, latent_dim : sizes, given by the model
    hidden
        hidden layer sizes
    activation
        after each hidden layer
    latent_activation
        also on the latent layer (the reference code's tanh)
    """

    input = "dense"

    def __init__(
        self,
        n_vertices: int,
        latent_dim: int,
        hidden: tuple[int, ...] = (300, 200),
        activation: str = "tanh",
        latent_activation: bool = True,
    ):
        super().__init__(n_vertices, latent_dim)
        self.net = mlp([n_vertices * 3, *hidden, latent_dim], activation, last_activation=latent_activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x.reshape(x.shape[0], -1))  # (B, V*3) -> (B, d)
