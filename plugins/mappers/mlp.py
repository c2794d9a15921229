"""The paper's pi and rho."""

from __future__ import annotations

import torch
from torch import nn

from hearshape.nn import Mapper, activation_layer


class MLPMapper(Mapper):
    """``in -> 80 -> 160 -> 320 -> 640 -> 320 -> 160 -> 80 -> out``: batch norm on the input, then
    Dense, SELU, BatchNorm blocks, then a linear layer (the reference code's pi and rho).

    Parameters
    ----------
    hidden
        hidden layer sizes
    activation
        after each hidden layer
    input_batch_norm
        normalize the input with batch norm (the only spectrum normalization the paper uses)
    batch_norm
        batch norm after each hidden activation
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: tuple[int, ...] = (80, 160, 320, 640, 320, 160, 80),
        activation: str = "selu",
        input_batch_norm: bool = True,
        batch_norm: bool = True,
    ):
        super().__init__(in_features, out_features)
        layers: list[nn.Module] = [nn.BatchNorm1d(in_features)] if input_batch_norm else []
        sizes = [in_features, *hidden]
        for a, b in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(a, b), activation_layer(activation)]
            if batch_norm:
                layers.append(nn.BatchNorm1d(b))
        layers.append(nn.Linear(sizes[-1], out_features))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)
