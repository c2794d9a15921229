"""The Discretization interface: a discrete Laplace-Beltrami operator as ``L u = lam M u``."""

from __future__ import annotations

import abc
import inspect
from typing import Any, ClassVar

from scipy import sparse

from hearshape.errors import HearshapeError, InvalidShapeError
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
        names = [p for p, spec in params.items() if p != "self" and spec.kind not in (spec.VAR_POSITIONAL, spec.VAR_KEYWORD)]
        missing = [p for p in names if not hasattr(self, p)]
        if missing:
            raise HearshapeError(f"{self.name} keeps no attribute {missing[0]!r}: a discretization keeps each __init__ option "
                                 f"under an attribute of its name (self.{missing[0]} = {missing[0]}), so that its options "
                                 "can be reported, saved with a spectrum and read back")
        return {p: getattr(self, p) for p in names}

    def check(self, shape: Shape) -> None:
        """Raise :class:`InvalidShapeError` where ``shape`` is none this discretization can assemble, by the
        cheap checks (its type, a mesh's validity) that :meth:`assemble` makes first.
        :func:`hearshape.spectra` runs them over every shape before the first spectrum, so that a dataset's
        bad files are all named at once, not one a run after minutes of eigensolves. The default checks
        nothing (``assemble`` alone decides what it takes, as it always did); LinearFEM and CubicFEM
        check the type and the mesh, and a plugin may say here what its ``assemble`` refuses."""

    def check_type(self, shape: Shape) -> None:
        """Raise :class:`InvalidShapeError` unless ``shape`` is one of :attr:`accepts`."""
        if not isinstance(shape, self.accepts):
            from hearshape.shapes import PointCloud

            want = " or ".join(t.__name__ for t in self.accepts)
            hint = ""
            if isinstance(shape, PointCloud) and Mesh in self.accepts:  # a PLY of vertices alone, a scan
                hint = ("; points without faces are read by a point-cloud Laplacian (PointCloudLaplacian; CLI: "
                        "--discretization PointCloudLaplacian), or made a mesh by hearshape.reconstruct (hearshape reconstruct)")
            raise InvalidShapeError(f"{self.name} takes a {want}, got {type(shape).__name__}{hint}")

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


def assembled(disc: Discretization, shape: Shape) -> tuple[sparse.csr_array, sparse.csr_array]:
    """``disc.assemble(shape)``, with what a plugin could get wrong said in one line.

    An error of the discretization's own that is not hearshape's (a bug in a plugin) comes back as a
    :class:`HearshapeError` that names the class and its module, chained to the original. The result
    must be two sparse square matrices of one size, at least the shape's point count; a
    discretization from outside hearshape is also checked for symmetric matrices with a
    non-negative diagonal of ``L`` and a positive one of ``M`` (O(non-zeros); hearshape's own pass
    :func:`hearshape.testing.check_discretization` in its tests instead).
    """
    import numpy as np

    who = f"{disc.name} ({type(disc).__module__})"
    try:
        out = disc.assemble(shape)
    except HearshapeError:
        raise
    except Exception as exc:
        raise HearshapeError(f"{who} raised {type(exc).__name__} in assemble: {exc}") from exc
    if not (isinstance(out, tuple) and len(out) == 2):
        got = f"a tuple of {len(out)}" if isinstance(out, tuple) else f"a {type(out).__name__}"
        raise HearshapeError(f"{who}: assemble should return (L, M), two sparse matrices, got {got}")
    L, M = out
    for name, A in (("L", L), ("M", M)):
        if not sparse.issparse(A):
            raise HearshapeError(f"{who}: assemble's {name} should be a scipy sparse matrix, got a {type(A).__name__} "
                                 "(scipy.sparse.csr_array(A) makes one)")
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise HearshapeError(f"{who}: assemble's {name} should be square (D, D), got shape {A.shape}")
    if L.shape != M.shape or L.shape[0] < shape.n_points:
        raise HearshapeError(f"{who}: assemble's L {L.shape} and M {M.shape} should be (D, D) of one size D, at least "
                             f"the shape's {shape.n_points} points")
    if type(disc).__module__.split(".")[0] != "hearshape":
        for name, A in (("L", L), ("M", M)):
            scale = abs(A).max()
            if not np.isfinite(scale):
                raise HearshapeError(f"{who}: assemble's {name} holds NaN or infinite entries")
            tol = max(1e-10, 100 * float(np.finfo(A.dtype).eps)) if A.dtype.kind == "f" else 1e-10  # float32 matrices too
            if abs(A - A.T).max() > tol * scale:
                raise HearshapeError(f"{who}: assemble's {name} should be symmetric, off by {abs(A - A.T).max():.3g} "
                                     f"(its largest entry {scale:.3g})")
        if L.diagonal().min() < 0:
            raise HearshapeError(f"{who}: assemble's L should be positive semi-definite (the stiffness: L u = lam M u with "
                                 f"lam >= 0), and its diagonal holds {L.diagonal().min():.3g}; is its sign flipped?")
        if M.diagonal().min() <= 0:
            raise HearshapeError(f"{who}: assemble's M should be positive definite (the mass), and its diagonal holds "
                                 f"{M.diagonal().min():.3g}")
    return L, M
