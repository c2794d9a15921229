"""The network interfaces: Encoder, Decoder, Mapper (pi: spectrum -> latent, rho: latent -> spectrum).

Each is a ``torch.nn.Module`` whose first two constructor arguments are its sizes, so the
SpectralAutoencoder can build it from a partial (``Callable[[int, int], Encoder]``): the class name and
its other hyperparameters come from the config or the command line, the sizes from the data.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import torch
from torch import nn

__all__ = ["Encoder", "Decoder", "Mapper", "mlp", "activation_layer"]


class _ShapeNetwork(nn.Module, abc.ABC):
    """What encoders and decoders share: the template's vertex count and the latent size."""

    def __init__(self, n_vertices: int, latent_dim: int):
        super().__init__()
        self.n_vertices = int(n_vertices)
        self.latent_dim = int(latent_dim)


class Encoder(_ShapeNetwork):
    """Shapes to latent codes.

    ``input = "dense"``: ``forward(x)`` takes (B, V, 3) vertices in the template's order.
    ``input = "points"``: ``forward(x)`` takes (B, N, 3) unordered points, any N.
    Returns (B, d).
    """

    input: ClassVar[str] = "dense"

    @abc.abstractmethod
    def forward(self, x: torch.Tensor) -> torch.Tensor: ...


class Decoder(_ShapeNetwork):
    """Latent codes (B, d) to vertices (B, V, 3) in the template's connectivity."""

    @abc.abstractmethod
    def forward(self, z: torch.Tensor) -> torch.Tensor: ...


class Mapper(nn.Module, abc.ABC):
    """Vectors (B, in_features) to vectors (B, out_features): pi maps k -> d, rho maps d -> k."""

    def __init__(self, in_features: int, out_features: int):
        super().__init__()
        self.in_features = int(in_features)
        self.out_features = int(out_features)

    @abc.abstractmethod
    def forward(self, x: torch.Tensor) -> torch.Tensor: ...


ACTIVATIONS = {"tanh": nn.Tanh, "selu": nn.SELU, "relu": nn.ReLU, "gelu": nn.GELU, "identity": nn.Identity}


def activation_layer(name: str) -> nn.Module:
    """A fresh activation module by name; an unknown name says which exist."""
    if name not in ACTIVATIONS:
        from hearshape.errors import InvalidOptionError

        raise InvalidOptionError(f"activation should be one of {sorted(ACTIVATIONS)}, got {name!r}")
    return ACTIVATIONS[name]()


def mlp(sizes: list[int], activation: str, *, last_activation: bool = False, batch_norm: bool = False) -> nn.Sequential:
    """Linear layers ``sizes[0] -> ... -> sizes[-1]``, each but the last followed by (batch norm and) the activation."""
    activation_layer(activation)  # fails early on an unknown name
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        last = i == len(sizes) - 2
        if not last or last_activation:
            if batch_norm and not last:
                layers.append(nn.BatchNorm1d(b))
            layers.append(activation_layer(activation))
    return nn.Sequential(*layers)
