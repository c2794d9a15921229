"""A third-party hearshape plugin: the umbrella Laplacian (uniform edge weights, lumped area mass) and a task.

``pip install ./examples/hearshape-umbrella`` and both appear in ``hearshape list``: the discretization works as
``hearshape spectrum mesh.ply --discretization UmbrellaLaplacian``, the task as ``hearshape reflect --model M --mesh m.ply --out r.ply``.
"""

import numpy as np
from scipy import sparse

import hearshape
import hearshape.task


class UmbrellaLaplacian(hearshape.Discretization):
    """Graph Laplacian with edge weight ``w`` (uniform), lumped mass (a third of the adjacent area).

    Parameters
    ----------
    weight
        the weight of every edge (the text on its own indented line: ``--discretization.help`` shows it)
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


class Reflect(hearshape.task.Task):
    """Recover a shape from any input, then mirror it: a third-party task.

    Parameters
    ----------
    axis : the coordinate to flip (0, 1 or 2)
    """

    command = "reflect"

    def __init__(self, axis: int = 0):
        if axis not in (0, 1, 2):
            raise hearshape.InvalidOptionError(f"axis should be 0, 1 or 2, got {axis!r}")
        self.axis = axis

    def __call__(self, model, shape):
        verts = model.shape_of(shape)  # the one rule: a mesh through its spectrum, a cloud through E
        verts[:, self.axis] *= -1
        return hearshape.task.Result("Reflect", shapes={"reflected": hearshape.Mesh(verts, model.faces[:, ::-1])},
                                     message=f"mirrored along axis {self.axis}")

    @classmethod
    def add_inputs(cls, parser):
        parser.add_argument("--mesh", type=str, required=True, help="the shape (any connectivity) or a spectrum file")

    @classmethod
    def inputs(cls, cfg, model):
        return (hearshape.task.read_input(cfg.mesh, model),)


@hearshape.hookimpl
def hearshape_register_tasks():
    return [Reflect]
