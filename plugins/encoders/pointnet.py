"""PointNet: an encoder for unordered points."""

from __future__ import annotations

import torch
from torch import nn

from hearshape.nn import Encoder, mlp


class PointNetEncoder(Encoder):
    """Shared per-point MLP ``3 -> 64 -> 128`` (batch norm, ReLU), max-pool, then ``128 -> 64 -> d`` with tanh.

    Takes (B, N, 3) points in any order and any N; ``n_vertices`` is unused (kept for the common signature).

    Parameters
    ----------
    point_features
        sizes of the shared per-point layers
    head
        hidden sizes after pooling
    """

    input = "points"

    def __init__(
        self,
        n_vertices: int,
        latent_dim: int,
        point_features: tuple[int, ...] = (64, 128),
        head: tuple[int, ...] = (64,),
    ):
        super().__init__(n_vertices, latent_dim)
        layers: list[nn.Module] = []
        width = 3
        for f in point_features:
            layers += [nn.Conv1d(width, f, 1), nn.BatchNorm1d(f), nn.ReLU()]
            width = f
        self.point_mlp = nn.Sequential(*layers)
        self.head = mlp([width, *head, latent_dim], "tanh", last_activation=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.point_mlp(x.transpose(1, 2))  # (B, 3, N) -> (B, C, N)
        return self.head(f.max(dim=2).values)  # (B, C) -> (B, d)
