"""The Discretization interface: a discrete Laplace-Beltrami operator as ``L u = lam M u``."""

from __future__ import annotations

import abc
import inspect
from typing import Any, ClassVar

from scipy import sparse

from hearshape.errors import InvalidShapeError
from hearshape.shapes import Mesh, Shape, mesh_problems

__all__ = ["Discretization"]


class Discretization(abc.ABC):
    """Discrete Laplace-Beltrami operator as the generalized problem ``L u = lam M u``.

    Subclasses take hyperparameters only in ``__init__`` and keep each one under an attribute of the
    same name, so :attr:`options` can report them and every discretization can be built from YAML or
    the command line. Natural (Neumann) conditions hold on open boundaries.

    Class attributes
    ----------------
    accepts : the shape types :meth:`assemble` takes
    dim : intrinsic dimension of the shapes, 2 for surfaces, 1 for curves; ``normalize="area"``
        multiplies eigenvalues by ``measure ** (2 / dim)``
    """

    accepts: ClassVar[tuple[type[Shape], ...]] = (Mesh,)
    dim: ClassVar[int] = 2

    @abc.abstractmethod
    def assemble(self, shape: Shape) -> tuple[sparse.csr_array, sparse.csr_array]:
        """Stiffness and mass matrices.

        Returns
        -------
        L : (D, D) sparse float64, symmetric positive semi-definite, ``L @ 1 = 0``
        M : (D, D) sparse float64, symmetric positive definite, ``1 @ M @ 1`` = the shape's measure
            ``D`` is the number of degrees of freedom: ``V`` for linear FEM, ``V + 2E + F`` for
            cubic FEM. The first ``n_points`` degrees of freedom sit at the shape's points, in order.

        Raises
        ------
        InvalidShapeError
            when the shape is not of an accepted type or not a valid domain for this operator.
        """

    # -- shared behaviour ---------------------------------------------------------------------------

    @property
    def name(self) -> str:
        return type(self).__name__

    @property
    def options(self) -> dict[str, Any]:
        """The ``__init__`` parameters and their current values."""
        params = inspect.signature(type(self).__init__).parameters
        return {
            p: getattr(self, p)
            for p, spec in params.items()
            if p != "self" and spec.kind not in (spec.VAR_POSITIONAL, spec.VAR_KEYWORD)
        }

    def check_type(self, shape: Shape) -> None:
        """Raise :class:`InvalidShapeError` unless ``shape`` is one of :attr:`accepts`."""
        if not isinstance(shape, self.accepts):
            want = " or ".join(t.__name__ for t in self.accepts)
            raise InvalidShapeError(f"{self.name} takes a {want}, got {type(shape).__name__}")

    def check_mesh(self, mesh: Mesh, *, manifold: bool = True, nonmanifold_hint: str = "") -> None:
        """Raise :class:`InvalidShapeError` with the first problem that makes ``mesh`` no FEM domain.

        ``nonmanifold_hint`` ends the message about non-manifold edges: what to use instead.
        """
        problems = mesh_problems(mesh, manifold=manifold)
        if problems:
            hint = f"; {nonmanifold_hint}" if nonmanifold_hint and "non-manifold" in problems[0] else ""
            raise InvalidShapeError(f"{self.name}: {problems[0]}{hint}")

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"{self.name}({args})"
