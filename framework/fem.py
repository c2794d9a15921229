"""Lagrange finite elements of any order on intervals and triangles, with exact reference integrals.

The reference integrals are computed once, in exact rational arithmetic, from the barycentric form
of the Lagrange basis (see docs/discretizations.md for the derivation):

- nodes are the multi-indices ``a`` with ``|a| = p``, at barycentric position ``a / p``;
- ``phi_a = prod_i prod_{m < a_i} (p * lam_i - m) / (m + 1)``, which is 1 at node ``a`` and 0 at the others;
- on the reference simplex of dimension ``n``, ``int lam^b = prod_i b_i! / (|b| + n)!``.

Nodes are ordered vertices first, then the interior nodes of each edge from its first vertex to its
second, then cell-interior nodes. Global numbering (:func:`dof_map`): the V vertices, then ``p - 1``
nodes per unique edge (ordered from the lower vertex index to the higher), then the interior nodes of
each cell. So ``D = V + (p - 1) E + F (p - 1)(p - 2) / 2`` on triangles: ``V + 2E + F`` for P3.
"""

from __future__ import annotations

import hashlib
import itertools
from fractions import Fraction
from functools import cache
from math import factorial

import numpy as np
from scipy import sparse

__all__ = ["Pattern", "assemble", "clear_patterns", "dof_map", "element_matrices", "lumped", "pattern", "reference_matrices"]

Poly = dict  # exponent tuple -> Fraction


def _mul(a: Poly, b: Poly) -> Poly:
    out: Poly = {}
    for ea, ca in a.items():
        for eb, cb in b.items():
            e = tuple(x + y for x, y in zip(ea, eb))
            out[e] = out.get(e, 0) + ca * cb
    return {e: c for e, c in out.items() if c}


def _diff(a: Poly, i: int) -> Poly:
    out: Poly = {}
    for e, c in a.items():
        if e[i]:
            d = list(e)
            d[i] -= 1
            out[tuple(d)] = out.get(tuple(d), 0) + c * e[i]
    return out


def _sub(a: Poly, b: Poly) -> Poly:
    out = dict(a)
    for e, c in b.items():
        out[e] = out.get(e, 0) - c
    return {e: c for e, c in out.items() if c}


def _integrate(a: Poly, n: int) -> Fraction:
    """Integral over the reference n-simplex of a polynomial in the n + 1 barycentric coordinates."""
    total = Fraction(0)
    for e, c in a.items():
        num = 1
        for x in e:
            num *= factorial(x)
        total += c * Fraction(num, factorial(sum(e) + n))
    return total


def _nodes(n: int, p: int) -> list[tuple[int, ...]]:
    """Multi-indices of the order-p Lagrange nodes on the n-simplex, in hearshape's local order."""
    verts = [tuple(p if i == j else 0 for i in range(n + 1)) for j in range(n + 1)]
    if n == 1:
        edges = [(0, 1)]
    elif n == 2:
        edges = [(0, 1), (1, 2), (2, 0)]
    else:
        raise ValueError(f"simplex dimension should be 1 or 2, got {n}")
    edge_nodes = []
    for a, b in edges:
        for j in range(1, p):
            e = [0] * (n + 1)
            e[a], e[b] = p - j, j
            edge_nodes.append(tuple(e))
    interior = []
    if n == 2:
        interior = [a for a in itertools.product(range(1, p), repeat=3) if sum(a) == p]
    return verts + edge_nodes + interior


def _basis(node: tuple[int, ...], p: int) -> Poly:
    n1 = len(node)
    poly: Poly = {(0,) * n1: Fraction(1)}
    for i, ai in enumerate(node):
        for m in range(ai):
            unit = tuple(1 if j == i else 0 for j in range(n1))
            factor = {unit: Fraction(p, m + 1), (0,) * n1: Fraction(-m, m + 1)}
            poly = _mul(poly, {e: c for e, c in factor.items() if c})
    return poly


@cache
def reference_matrices(n: int, p: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact reference-element integrals of the order-p Lagrange basis on the n-simplex.

    Returns
    -------
    mass : (nloc, nloc) float64, ``int phi_i phi_j``
    stiff : (n, n, nloc, nloc) float64, ``int d_a phi_i d_b phi_j`` over reference coordinates
        ``x_a = lam_a`` (a = 1..n), so ``d_a = d/dlam_a - d/dlam_0``
    """
    nodes = _nodes(n, p)
    basis = [_basis(a, p) for a in nodes]
    grads = [[_sub(_diff(phi, a), _diff(phi, 0)) for a in range(1, n + 1)] for phi in basis]
    nloc = len(nodes)
    mass = np.empty((nloc, nloc))
    stiff = np.empty((n, n, nloc, nloc))
    for i, j in itertools.product(range(nloc), repeat=2):
        mass[i, j] = float(_integrate(_mul(basis[i], basis[j]), n))
        for a, b in itertools.product(range(n), repeat=2):
            stiff[a, b, i, j] = float(_integrate(_mul(grads[i][a], grads[j][b]), n))
    mass.setflags(write=False)
    stiff.setflags(write=False)
    return mass, stiff


def dof_map(cells: np.ndarray, n_vertices: int, p: int) -> tuple[np.ndarray, int]:
    """Global degree of freedom of each local node.

    Parameters
    ----------
    cells : (C, n + 1) int64 vertex indices (segments or triangles)
    n_vertices : V
    p : element order

    Returns
    -------
    dofs : (C, nloc) int64
    D : number of degrees of freedom
    """
    n = cells.shape[1] - 1
    parts = [cells]
    D = n_vertices
    if p > 1 and n == 1:  # a segment's edge nodes are its own
        C = len(cells)
        parts.append(D + np.arange(C * (p - 1)).reshape(C, p - 1))
        D += C * (p - 1)
    elif p > 1 and n == 2:
        sides = np.stack([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]], axis=1)  # (C, 3, 2)
        lo, hi = sides.min(axis=2), sides.max(axis=2)
        edge_id = np.unique(lo * n_vertices + hi, return_inverse=True)[1].reshape(-1, 3)  # (C, 3)
        E = int(edge_id.max()) + 1
        j = np.arange(1, p)  # local steps along the side, from its first vertex
        forward = sides[:, :, 0] == lo  # side runs from the lower vertex index to the higher
        step = np.where(forward[:, :, None], j - 1, p - 1 - j)  # (C, 3, p - 1)
        parts.append((D + edge_id[:, :, None] * (p - 1) + step).reshape(len(cells), -1))
        D += E * (p - 1)
        n_int = (p - 1) * (p - 2) // 2
        if n_int:
            C = len(cells)
            parts.append(D + np.arange(C * n_int).reshape(C, n_int))
            D += C * n_int
    return np.concatenate(parts, axis=1), D


class Pattern:
    """What every shape of one connectivity shares in an order-p assembly: the degrees of freedom,
    the CSR sparsity of the matrices, and where each element entry lands in it.

    Built once per connectivity (:func:`pattern` keeps the last few), so that assembling another
    shape of that connectivity (a template dataset, a deformation family) is only its element
    matrices and one scatter-add.

    Attributes
    ----------
    dofs : (C, nloc) int64, global degree of freedom of each local node (:func:`dof_map`)
    D : number of degrees of freedom
    indptr, indices : the CSR structure, shared by the stiffness and mass matrices
    scatter : (C * nloc * nloc,) int32 (int64 past 2**31 entries), the CSR position of each element entry (row-major per cell)
    """

    def __init__(self, cells: np.ndarray, n_vertices: int, p: int):
        self.dofs, self.D = dof_map(cells, n_vertices, p)
        entry = (self.dofs[:, :, None] * self.D + self.dofs[:, None, :]).ravel()  # row * D + column
        order = np.argsort(entry, kind="stable")  # a radix sort on integers: much faster than np.unique
        entry = entry[order]
        first = np.empty(len(entry), dtype=bool)
        first[0] = True
        np.not_equal(entry[1:], entry[:-1], out=first[1:])
        keys = entry[first]
        del entry
        index = np.cumsum(first, dtype=np.int64)
        del first
        self.nnz = len(keys)
        index_type = np.int32 if self.nnz < 2**31 else np.int64
        self.scatter = np.empty(len(order), dtype=index_type)
        self.scatter[order] = index - 1
        del order, index
        self.indices = (keys % self.D).astype(index_type)
        self.indptr = np.searchsorted(keys // self.D, np.arange(self.D + 1)).astype(index_type)

    def matrix(self, values: np.ndarray) -> sparse.csr_array:
        """The (D, D) CSR matrix of the element matrices ``values`` (C, nloc, nloc), summed."""
        data = np.bincount(self.scatter, weights=values.ravel(), minlength=self.nnz)
        return sparse.csr_array((data, self.indices, self.indptr), shape=(self.D, self.D))


PATTERNS_KEPT = 8  # connectivities whose Pattern stays cached (one per dataset resolution is typical)
_patterns: dict[tuple, Pattern] = {}


def pattern(cells: np.ndarray, n_vertices: int, p: int) -> Pattern:
    """The :class:`Pattern` of this connectivity, built on first use and kept for the next shapes of
    the same one (keyed by the cells' content, so a copy of the array hits too)."""
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    key = (hashlib.blake2b(cells.data, digest_size=16).digest(), cells.shape, int(n_vertices), int(p))
    found = _patterns.pop(key, None)
    if found is None:
        found = Pattern(cells, n_vertices, p)
        while len(_patterns) >= PATTERNS_KEPT:
            _patterns.pop(next(iter(_patterns)))
    _patterns[key] = found  # most recently used last
    return found


def clear_patterns() -> None:
    """Forget every cached :class:`Pattern` (benchmarks time a cold assembly with it)."""
    _patterns.clear()


def element_matrices(points: np.ndarray, cells: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass matrices of each cell, (C, nloc, nloc) each."""
    n = cells.shape[1] - 1
    mass_ref, stiff_ref = reference_matrices(n, p)
    x = points[cells]  # (C, n + 1, 3)
    J = x[:, 1:] - x[:, :1]  # (C, n, 3): rows are the edge vectors of the reference directions
    G = np.einsum("cad,cbd->cab", J, J)  # (C, n, n) metric
    if n == 1:
        detG = G[:, 0, 0]
        Ginv = 1.0 / G
    else:
        detG = G[:, 0, 0] * G[:, 1, 1] - G[:, 0, 1] ** 2
        Ginv = np.empty_like(G)
        Ginv[:, 0, 0], Ginv[:, 1, 1] = G[:, 1, 1] / detG, G[:, 0, 0] / detG
        Ginv[:, 0, 1] = Ginv[:, 1, 0] = -G[:, 0, 1] / detG
    vol = np.sqrt(detG)  # (C,) = n! * cell measure
    Ke = np.einsum("cab,abij->cij", Ginv * vol[:, None, None], stiff_ref)  # (C, nloc, nloc)
    Me = vol[:, None, None] * mass_ref  # (C, nloc, nloc)
    return Ke, Me


def lumped(M: sparse.sparray) -> sparse.csr_array:
    """The lumped mass matrix: the row sums of ``M`` on the diagonal (for linear elements, a third of
    the adjacent triangles' area at each vertex)."""
    return sparse.diags_array(np.asarray(M.sum(axis=1)).ravel(), format="csr")


def assemble(points: np.ndarray, cells: np.ndarray, p: int) -> tuple[sparse.csr_array, sparse.csr_array, int]:
    """Stiffness and consistent mass matrices of order-p Lagrange elements.

    The connectivity's :class:`Pattern` is cached: the next shape of the same cells reuses it.

    Parameters
    ----------
    points : (V, 2) or (V, 3) float64 vertex positions
    cells : (C, 2) segments or (C, 3) triangles, int64
    p : element order (1, 2, 3, ...)

    Returns
    -------
    L : (D, D) sparse float64 stiffness, ``int grad u . grad v``
    M : (D, D) sparse float64 consistent mass, ``int u v``
    D : degrees of freedom
    """
    pat = pattern(cells, len(points), p)
    Ke, Me = element_matrices(points, cells, p)
    L = pat.matrix(Ke)
    del Ke
    return L, pat.matrix(Me), pat.D
