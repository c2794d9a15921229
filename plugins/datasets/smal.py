"""Animals sampled from a SMAL model file (Zuffi et al., CVPR 2017) that the user supplies.

The model file is not distributed with hearshape (its licence is research-only); pass the path of
``smal_CVPR2017.pkl`` (read without chumpy) or of an ``.npz`` holding the same arrays, and for
per-family sampling the path of ``smal_CVPR2017_data.pkl`` (``cluster_means``, ``cluster_cov``).
"""

from __future__ import annotations

from typing import Literal

import pickle
from pathlib import Path

import numpy as np

from hearshape.data import Collection, ShapeDataModule
from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError

__all__ = ["SMAL", "SMALModel", "read_smal", "MODEL_KEYS", "FAMILY_KEYS"]

MODEL_KEYS = ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "kintree_table", "weights")
FAMILY_KEYS = ("cluster_means", "cluster_cov")


class _Stub:
    """Stands in for chumpy (and other foreign) objects while unpickling; keeps their state."""

    def __init__(self, *args, **kwargs):
        self.args = args

    def __setstate__(self, state):
        self.state = state


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.startswith("chumpy"):
            return _Stub
        return super().find_class(module, name)


def _array(value) -> np.ndarray | object:
    """numpy arrays from chumpy stubs (their ``x``) and scipy sparse matrices; anything else unchanged."""
    if isinstance(value, _Stub):
        # chumpy's Ch pickles its __dict__, whose "x" holds the array (itself a Ch, at times)
        state = getattr(value, "state", None)
        if isinstance(state, dict) and "x" in state:
            return _array(state["x"])
        return value
    if hasattr(value, "toarray"):
        return value.toarray()
    return value


def read_smal(path: str | Path, keys: tuple[str, ...], option: str | None = None) -> dict[str, np.ndarray]:
    """The named arrays of a SMAL model or data file (.pkl as published, or .npz); clear errors name the
    file, and ``option`` (the dataset's option that gave it) where it is missing."""
    p = Path(path)
    if not p.is_file():
        told = f" (the {option} option: point it at your copy, CLI --data.{option} PATH)" if option else ""
        raise ShapeIOError(f"SMAL: {p} is not a file{told}")
    expected = f"expected a SMAL file, .pkl as published or .npz, holding {', '.join(keys)}"
    if p.suffix.lower() not in (".pkl", ".npz", ".pickle"):  # a mesh, say: its own format, not a model's
        raise ShapeIOError(f"SMAL: {p}: {expected}; got a {p.suffix or 'suffix-less'} file")
    try:
        if p.suffix.lower() == ".npz":
            with np.load(p, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
        else:
            with open(p, "rb") as fh:
                raw = _Unpickler(fh, encoding="latin1").load()
    except (OSError, ValueError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as exc:
        raise ShapeIOError(f"SMAL: could not read {p} ({expected}): {exc}") from None
    if not isinstance(raw, dict):
        raise ShapeIOError(f"SMAL: {p} should hold a dict of arrays, got {type(raw).__name__}")
    missing = [k for k in keys if k not in raw]
    if missing:
        raise ShapeIOError(f"SMAL: {p} lacks {missing}; a SMAL file has {list(keys)} (found {sorted(raw)})")
    out = {}
    for k in keys:
        a = _array(raw[k])
        try:
            a = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError):
            raise ShapeIOError(f"SMAL: {p}: {k!r} is not an array (got {type(raw[k]).__name__})") from None
        if not np.all(np.isfinite(a)):
            raise InvalidShapeError(f"SMAL: {p}: {k!r} holds NaN or inf")
        out[k] = a
    return out


def _rodrigues(r: np.ndarray) -> np.ndarray:
    """(J, 3) axis-angle vectors to (J, 3, 3) rotation matrices."""
    theta = np.linalg.norm(r, axis=1, keepdims=True)
    axis = r / np.maximum(theta, 1e-12)
    x, y, z = axis.T
    zero = np.zeros_like(x)
    K = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=1).reshape(-1, 3, 3)
    s, c = np.sin(theta)[:, :, None], np.cos(theta)[:, :, None]
    return np.eye(3) + s * K + (1 - c) * K @ K


class SMALModel:
    """Linear blend skinning with shape and pose blend shapes (SMPL's formulation, as SMAL uses it)."""

    def __init__(self, arrays: dict[str, np.ndarray], source: str = "SMAL model"):
        self.v_template = arrays["v_template"]
        V = len(self.v_template)
        self.faces = arrays["f"].astype(np.int64)
        self.shapedirs = arrays["shapedirs"].reshape(V, 3, -1)
        self.J_regressor = arrays["J_regressor"]
        self.parents = arrays["kintree_table"][0].astype(np.int64)
        self.weights = arrays["weights"]
        J = len(self.parents)
        self.posedirs = arrays["posedirs"].reshape(V, 3, -1)
        checks = {
            "v_template": (self.v_template.shape, (V, 3)),
            "J_regressor": (self.J_regressor.shape, (J, V)),
            "weights": (self.weights.shape, (V, J)),
            "posedirs": (self.posedirs.shape, (V, 3, 9 * (J - 1))),
        }
        for key, (got, want) in checks.items():
            if got != want:
                raise InvalidShapeError(f"{source}: {key!r} should have shape {want} for {V} vertices and {J} joints, got {got}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or self.faces.min() < 0 or self.faces.max() >= V:
            raise InvalidShapeError(f"{source}: 'f' should be (F, 3) vertex indices below {V}")

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    @property
    def n_betas(self) -> int:
        return self.shapedirs.shape[2]

    def __call__(self, betas: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Vertices (V, 3) for shape coefficients (<= n_betas,) and axis-angle joint rotations (J, 3)."""
        b = np.asarray(betas, dtype=np.float64)
        v = self.v_template + self.shapedirs[:, :, : len(b)] @ b
        joints = self.J_regressor @ v
        R = _rodrigues(np.asarray(pose, dtype=np.float64).reshape(self.n_joints, 3))
        v = v + self.posedirs @ (R[1:] - np.eye(3)).ravel()
        G = np.zeros((self.n_joints, 4, 4))
        for j in range(self.n_joints):
            local = np.eye(4)
            local[:3, :3] = R[j]
            p = self.parents[j]
            local[:3, 3] = joints[j] - (joints[p] if j > 0 else 0)
            G[j] = local if j == 0 else G[p] @ local
        # transforms relative to the rest pose: remove each joint's rest position
        G[:, :3, 3] -= np.einsum("jab,jb->ja", G[:, :3, :3], joints)
        T = np.einsum("vj,jab->vab", self.weights, G)
        return np.einsum("vab,vb->va", T[:, :3, :3], v) + T[:, :3, 3]


class SMAL(ShapeDataModule):
    """Animals from a SMAL model: per-family shape coefficients, random poses, one connectivity.

    Shapes are drawn family by family (``cluster_means`` / ``cluster_cov`` of the data file: the
    paper's 5 families, 4430 animals in all), each with a random pose: joint rotations with
    ``pose_std`` radians per axis, the root unrotated. ``test_fraction`` of each family is the
    test split.

    Parameters
    ----------
    model_path
        smal_CVPR2017.pkl, or an .npz with the arrays v_template, f, shapedirs, posedirs,
        J_regressor, kintree_table and weights
    data_path
        smal_CVPR2017_data.pkl (or an .npz with cluster_means and cluster_cov); None draws the
        coefficients
        from a standard normal instead (no families)
    n_shapes
        animals in all, spread evenly over the families
    n_betas
        shape coefficients used (None: as many as the family statistics or the model have)
    pose_std
        standard deviation of each joint rotation (radians)
    test_fraction
        share of each family in the test split
    point_fraction
        share of the vertices in each point sample
    align
        Procrustes of the collection to its mean before anything else (default rigid); every shape,
        and so every recovery, comes in that aligned frame, centroid at the origin
    """

    def __init__(self, model_path: str, data_path: str | None = None, n_shapes: int = 4430, n_betas: int | None = None,
                 pose_std: float = 0.2, test_fraction: float = 0.1, point_fraction: float = 0.2,
                 align: Literal["none", "translation", "rigid", "similarity"] = "rigid", **kwargs):
        super().__init__(align=align, **kwargs)
        if n_shapes < 2:
            raise InvalidOptionError(f"n_shapes should be at least 2, got {n_shapes}")
        if not 0 < test_fraction < 1:
            raise InvalidOptionError(f"test_fraction should be in (0, 1), got {test_fraction}")
        self.model_path, self.data_path = str(model_path), data_path
        self.n_shapes, self.n_betas = int(n_shapes), n_betas
        self.pose_std, self.test_fraction = float(pose_std), float(test_fraction)
        self.point_fraction = float(point_fraction)
        self._model: SMALModel | None = None

    @property
    def model(self) -> SMALModel:
        if self._model is None:
            self._model = SMALModel(read_smal(self.model_path, MODEL_KEYS, "model_path"), self.model_path)
        return self._model

    @property
    def n_vertices(self) -> int:
        return len(self.model.v_template)

    def families(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_families, n_betas) means and (n_families, n_betas, n_betas) covariances of the coefficients."""
        model = self.model
        if self.n_betas is not None and not 1 <= self.n_betas <= model.n_betas:
            raise InvalidOptionError(f"SMAL: n_betas should be between 1 and the model's {model.n_betas}, got {self.n_betas}")
        if self.data_path is None:
            n = self.n_betas or model.n_betas
            return np.zeros((1, n)), np.eye(n)[None]
        d = read_smal(self.data_path, FAMILY_KEYS, "data_path")
        means, cov = d["cluster_means"], d["cluster_cov"]
        if means.ndim != 2 or cov.shape != (len(means), means.shape[1], means.shape[1]):
            raise InvalidShapeError(
                f"SMAL: {self.data_path}: cluster_means should be (families, n) and cluster_cov (families, n, n), "
                f"got {means.shape} and {cov.shape}"
            )
        n = min(self.n_betas or means.shape[1], means.shape[1], model.n_betas)
        return means[:, :n], cov[:, :n, :n]

    def build(self) -> Collection:
        model = self.model
        means, cov = self.families()
        rng = np.random.default_rng(self.seed)
        family = np.arange(self.n_shapes) % len(means)
        verts = np.empty((self.n_shapes, len(model.v_template), 3))
        for i, f in enumerate(family):
            betas = rng.multivariate_normal(means[f], cov[f])
            pose = rng.normal(0, self.pose_std, (model.n_joints, 3))
            pose[0] = 0
            verts[i] = model(betas, pose)
        test = np.zeros(self.n_shapes, dtype=bool)
        for f in range(len(means)):
            members = np.flatnonzero(family == f)
            n_test = max(1, int(round(self.test_fraction * len(members))))
            test[rng.choice(members, min(n_test, len(members) - 1), replace=False)] = True
        if not test.any():
            raise InvalidOptionError(f"SMAL: {self.n_shapes} shapes leave no test split; ask for more")
        n = max(1, int(round(self.point_fraction * verts.shape[1])))
        points = np.stack([v[rng.choice(len(v), n, replace=False)] for v in verts])
        return Collection(faces=model.faces, train=verts[~test], test=verts[test],
                          train_points=points[~test], test_points=points[test])
