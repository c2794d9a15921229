"""The umbrella Laplacian: uniform edge weights, lumped area mass. A third-party hearshape plugin.

``pip install ./examples/hearshape-umbrella`` and it appears in ``hearshape list`` and works as
``hearshape spectrum mesh.ply --discretization UmbrellaLaplacian``.
"""

import numpy as np
from scipy import sparse

import hearshape


class UmbrellaLaplacian(hearshape.Discretization):
    """Graph Laplacian with edge weight ``w`` (uniform), lumped mass (a third of the adjacent area).

    Parameters
    ----------
    weight : the weight of every edge
    """

    def __init__(self, weight: float = 1.0):
        if not weight > 0:
            raise hearshape.InvalidOptionError(f"weight should be positive, got {weight!r}")
        self.weight = float(weight)

    def assemble(self, shape):
        self.check_type(shape)
        self.check_mesh(shape)
        edges, _ = shape.edges()
        V = len(shape.verts)
        W = sparse.coo_array((np.full(len(edges), self.weight), (edges[:, 0], edges[:, 1])), shape=(V, V))
        W = (W + W.T).tocsr()
        L = sparse.diags_array(np.asarray(W.sum(axis=1)).ravel()) - W
        vertex_area = np.zeros(V)
        np.add.at(vertex_area, shape.faces.ravel(), np.repeat(shape.face_areas() / 3, 3))
        return sparse.csr_array(L), sparse.diags_array(vertex_area, format="csr")


@hearshape.hookimpl
def hearshape_register_discretizations():
    return [UmbrellaLaplacian]
