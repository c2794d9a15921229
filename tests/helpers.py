"""Small files in the real datasets' layouts, written by the tests (the real data is the user's)."""

import pickle
import sys
import types

import numpy as np
from scipy import sparse
from scipy.spatial import ConvexHull, Delaunay

import hearshape
from hearshape.shapes import Mesh


def flame_like(rng) -> Mesh:
    """5023 vertices like FLAME: an open 3931-vertex face (one component) and two 546-vertex eyeballs."""
    from hearshape.plugins.datasets.synthetic import fibonacci_sphere

    xy = rng.uniform(-1, 1, (3931, 2))
    face = Delaunay(xy).simplices
    verts = [np.c_[xy, 0.2 * np.cos(xy[:, 0])]]
    faces = [face]
    for cx in (-0.4, 0.4):
        p = fibonacci_sphere(546)
        verts.append(0.1 * p + [cx, 0.3, 0.5])
        faces.append(ConvexHull(p).simplices + sum(len(v) for v in verts[:-1]))
    return Mesh(np.concatenate(verts), np.concatenate(faces))


def write_coma(root, subjects=("FaceTalk_A", "FaceTalk_B", "FaceTalk_C"), expressions=("bareteeth", "cheeks_in"), frames=12):
    """The official layout: root/<subject>/<expression>/<expression>.<frame>.ply."""
    rng = np.random.default_rng(0)
    base = flame_like(rng)
    for s, subject in enumerate(subjects):
        for e, expression in enumerate(expressions):
            folder = root / subject / expression
            folder.mkdir(parents=True)
            for f in range(frames):
                v = base.verts.copy()
                v[:, 2] += 0.05 * (s + 1) * np.sin((f + 3 * e) / 4 + v[:, 0])
                hearshape.save(folder / f"{expression}.{f:06d}.ply", Mesh(v, base.faces))
    return base


def smal_arrays(V_mesh: Mesh, n_joints: int = 4, n_betas: int = 5, seed: int = 0) -> dict:
    """A small model with the real file's keys and layouts: a chain of joints along x."""
    rng = np.random.default_rng(seed)
    V = len(V_mesh.verts)
    x = V_mesh.verts[:, 0]
    centres = np.linspace(x.min(), x.max(), n_joints)
    w = np.exp(-((x[:, None] - centres) ** 2) / 0.1)
    J_reg = np.exp(-((x[None] - centres[:, None]) ** 2) / 0.01)
    return {
        "v_template": V_mesh.verts,
        "f": V_mesh.faces.astype(np.uint32),
        "shapedirs": 0.05 * rng.standard_normal((V, 3, n_betas)),
        "posedirs": 0.001 * rng.standard_normal((V, 3, 9 * (n_joints - 1))),
        "J_regressor": sparse.csc_matrix(J_reg / J_reg.sum(axis=1, keepdims=True)),
        "kintree_table": np.array([[4294967295] + list(range(n_joints - 1)), list(range(n_joints))], dtype=np.uint32),
        "weights": w / w.sum(axis=1, keepdims=True),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }


def _write_chumpy_pickle(path, arrays):
    """Pickle like the published file: chumpy arrays (a stand-in class from module 'chumpy.ch')."""
    module = types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = np.asarray(x)

        def __getstate__(self):
            return {"x": self.x}

    Ch.__module__, Ch.__qualname__ = "chumpy.ch", "Ch"
    module.Ch = Ch
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = types.ModuleType("chumpy"), module
    try:
        wrapped = {k: Ch(v) if k in ("v_template", "shapedirs", "posedirs", "weights") else v for k, v in arrays.items()}
        path.write_bytes(pickle.dumps(wrapped, protocol=2))
    finally:
        del sys.modules["chumpy"], sys.modules["chumpy.ch"]


def write_shapenet(root):
    """Two categories of closed shapes, each mesh in its own connectivity."""
    from hearshape.plugins.datasets.synthetic import fibonacci_sphere, sphere_mesh

    for c, (category, stretch) in enumerate((("bottle", [0.5, 0.5, 1.5]), ("bowl", [1.2, 1.2, 0.5]))):
        (root / category).mkdir(parents=True)
        for i in range(4):
            m = sphere_mesh(fibonacci_sphere(150 + 20 * i + c))
            hearshape.save(root / category / f"model_{i}.off", Mesh(m.verts * stretch * (1 + 0.1 * i), m.faces))


def coo_assembly(points, cells, p):
    """The plain assembly, the reference for hearshape.fem's cached pattern: every element entry into
    a COO matrix, duplicates summed by scipy. Returns CSR stiffness and mass."""
    from hearshape import fem

    Ke, Me = fem.element_matrices(points, cells, p)
    dofs, D = fem.dof_map(cells, len(points), p)
    rows = np.repeat(dofs, dofs.shape[1], axis=1).ravel()
    cols = np.tile(dofs, (1, dofs.shape[1])).ravel()
    return tuple(sparse.coo_array((E.ravel(), (rows, cols)), shape=(D, D)).tocsr() for E in (Ke, Me))
