"""Closed curves as cycle graphs with 1D finite elements."""

from __future__ import annotations

from typing import Literal

from scipy import sparse

from hearshape import fem
from hearshape.discretization import Discretization
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.shapes import Contour


class ContourLaplacian(Discretization):
    """1D Lagrange elements of order 1 or 3 on a closed polyline (a cycle graph), consistent mass.

    ``D = N`` for order 1 and ``3 N`` for order 3. Eigenvalues of a circle of length ``l`` are
    ``(2 pi j / l)^2``, each twice; ``normalize="area"`` multiplies by ``l^2``.

    Parameters
    ----------
    order
        1 (linear) or 3 (cubic) elements on each segment
    """

    accepts = (Contour,)
    dim = 1

    def __init__(self, order: Literal[1, 3] = 1):
        if order not in (1, 3):
            raise InvalidOptionError(f"ContourLaplacian order should be 1 or 3, got {order!r}")
        self.order = int(order)

    def assemble(self, shape: Contour) -> tuple[sparse.csr_array, sparse.csr_array]:
        self.check_type(shape)
        lengths = shape.segment_lengths()
        short = lengths <= 1e-14 * max(float(lengths.max()), 1e-300)
        if short.any():
            raise InvalidShapeError(
                f"{self.name}: contour has {int(short.sum())} zero-length segments (repeated consecutive "
                f"points, first at index {int(short.argmax())}); remove the repeated points"
            )
        L, M, _ = fem.assemble(shape.points, shape.segments(), self.order)
        return L, M
