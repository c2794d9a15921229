"""Dense correspondence between two shapes of different connectivity: functional maps (pyfmaps) on
hearshape's eigenpairs, or through the model's template."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from hearshape.discretization import Discretization
from hearshape.errors import HearshapeError, InvalidOptionError, InvalidShapeError, ShapeIOError
from hearshape.task import Result, Task, as_shape, check_positive, resolve_optional_discretization

METHODS = ("auto", "fmap", "hearshape", "descriptors")
SELECT_POINTS = 1000  # the candidate maps are refined on this many farthest-point samples of each mesh, then compared
DESCRIPTORS = ("WKS", "HKS")


@dataclass
class Basis:
    """A mesh's first eigenpairs at its vertices, on the mesh moved to its centroid and scaled to unit area.

    Attributes
    ----------
    mesh : that unit-area mesh (the geometry pyfmaps' orientation term reads)
    evals : (k,) eigenvalues, the zero one first
    evecs : (V, k) eigenfunctions at the vertices (the first V degrees of freedom of the discretization)
    mass
        (V, V) sparse vertex mass: the discretization's own when its degrees of freedom are the
        vertices, else LinearFEM's lumped mass
    """

    mesh: object
    evals: np.ndarray
    evecs: np.ndarray
    mass: object

    def trimesh(self):
        """The pyfmaps TriMesh holding these eigenpairs (pyfmaps computes none of its own)."""
        from pyFM.mesh import TriMesh

        t = TriMesh(np.asarray(self.mesh.verts, dtype=np.float64), np.asarray(self.mesh.faces))
        t.mass, t.eigenvalues, t.eigenvectors = self.mass, self.evals, self.evecs
        return t


def default_discretization() -> Discretization:
    """Matching's default: cotangent stiffness with lumped mass (the usual functional-map basis)."""
    from hearshape.plugins.discretizations.linear_fem import LinearFEM

    return LinearFEM(mass="lumped")


def spectral_basis(mesh, k: int, discretization: Discretization | None = None, name: str = "the mesh") -> Basis:
    """The first ``k`` eigenpairs (the constant included) of ``discretization`` (default
    :func:`default_discretization`) on ``mesh`` scaled to unit area. Errors name the mesh (``name``)."""
    from scipy import sparse

    from hearshape import eigen
    from hearshape.shapes import Mesh

    disc = discretization or default_discretization()
    try:
        disc.check_type(mesh)
        if not mesh.area > 0:
            raise InvalidShapeError("the mesh has no area")
        verts = (mesh.verts - mesh.verts.mean(axis=0)) / np.sqrt(mesh.area)
        unit = Mesh(verts, mesh.faces)
        L, M = disc.assemble(unit)
        pairs = eigen.laplace_eigenpairs(L, M, min(k, L.shape[0] - 1), vectors=True, include_zero=True,
                                         what=disc.name, where=f"on this mesh of {len(verts)} points")
    except HearshapeError as exc:
        raise type(exc)(f"{name}: {exc}") from None  # the way out without --repair: Task.main says it
    V = len(verts)
    mass = sparse.csr_array(pairs.M) if L.shape[0] == V else default_discretization().assemble(unit)[1]
    return Basis(unit, pairs.eigenvalues, np.ascontiguousarray(pairs.eigenvectors[:V]), mass)


def spectral_descriptors(evals: np.ndarray, evecs: np.ndarray, n: int = 16) -> np.ndarray:
    """Heat and wave kernel signatures (pyfmaps) on hearshape's eigenpairs, (V, 2n), each column of unit RMS."""
    from pyFM.signatures import auto_HKS, auto_WKS

    d = np.hstack([auto_HKS(evals, evecs, n, scaled=True), auto_WKS(evals, evecs, n, scaled=True)])
    return d / np.sqrt((d**2).mean(axis=0, keepdims=True)).clip(1e-12)


def farthest_vertices(mesh, n: int, *, distances: bool = False):
    """``n`` vertices by geodesic farthest-point sampling (potpourri3d's heat method), from vertex 0:
    the same mesh gives the same sample every run (pyfmaps' sampler starts at a random vertex).
    With ``distances``, also the (n, V) geodesic distances from each of them."""
    import potpourri3d as pp3d

    solver = pp3d.MeshHeatMethodDistanceSolver(np.asarray(mesh.verts), np.asarray(mesh.faces))
    idx = [0]
    fields = [solver.compute_distance(0)]
    nearest = fields[0]
    for _ in range(min(n, len(mesh.verts)) - 1):
        idx.append(int(nearest.argmax()))
        fields.append(solver.compute_distance(idx[-1]))
        nearest = np.minimum(nearest, fields[-1])
    return (np.asarray(idx), np.stack(fields)) if distances else np.asarray(idx)


def orientation_operators(fm, k: int = 20, n_descriptors: int | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each descriptor's orientation operator ``<n x grad d_i, grad .>`` in the first ``k`` eigenfunctions
    of each mesh of the pyfmaps ``FunctionalMapping`` ``fm``: one (k, k) pair per descriptor, over the
    first ``n_descriptors`` (default all). They depend on the meshes and descriptors only, not on a map."""
    k = min(k, fm.mesh1.eigenvectors.shape[1], fm.mesh2.eigenvectors.shape[1])
    out = []
    for i in range(min(fm.descr1.shape[1], n_descriptors or fm.descr1.shape[1])):
        pair = []
        for m, d in ((fm.mesh1, fm.descr1[:, i]), (fm.mesh2, fm.descr2[:, i])):
            U = m.eigenvectors[:, :k]
            pair.append(U.T @ (m.mass @ (m.orientation_op(m.gradient(d)) @ U)))
        out.append(tuple(pair))
    return out


def orientation_residual(fm, p2p: np.ndarray, operators: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """How far the point map ``p2p`` (pyfmaps' p2p_21) is from preserving orientation: with ``C`` its
    (k, k) functional map and ``(O1_i, O2_i)`` the :func:`orientation_operators`,
    ``sum_i |C O1_i - O2_i C|^2 / sum_i (|C O1_i|^2 + |O2_i C|^2)``; 0 for a map that carries every
    operator over, higher for an orientation-reversing (mirrored) one."""
    from pyFM.spectral import p2p_to_FM

    k = operators[0][0].shape[0]
    C = p2p_to_FM(p2p, fm.mesh1.eigenvectors[:, :k], fm.mesh2.eigenvectors[:, :k], A2=fm.mesh2.mass)
    num = sum(np.square(C @ o1 - o2 @ C).sum() for o1, o2 in operators)
    den = sum(np.square(C @ o1).sum() + np.square(o2 @ C).sum() for o1, o2 in operators)
    return float(num / max(den, 1e-300))


def read_landmarks(path: str | Path, n_first: int | None = None, n_second: int | None = None) -> np.ndarray:
    """A landmarks file: one pair of vertex indices per line (first mesh, then second), whitespace or
    commas between; ``#`` starts a comment. Returns (p, 2) int64, checked with :func:`check_landmarks`."""
    p = Path(path)
    if not p.is_file():
        raise ShapeIOError(f"{p}: no such landmarks file")
    rows = []
    for i, line in enumerate(p.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").split()
        if not line:
            continue
        if len(line) != 2:
            raise ShapeIOError(f"{p}, line {i}: expected two vertex indices (first mesh, second mesh), got {len(line)} values")
        try:
            rows.append([int(v) for v in line])
        except ValueError:
            raise ShapeIOError(f"{p}, line {i}: expected two integer vertex indices, got {' '.join(line)!r}") from None
    if not rows:
        raise ShapeIOError(f"{p}: no landmark pairs in the file")
    return check_landmarks(np.asarray(rows), n_first, n_second, where=str(p))


def check_landmarks(landmarks, n_first: int | None = None, n_second: int | None = None, where: str = "landmarks") -> np.ndarray:
    """(p, 2) vertex indices, first mesh then second, each within its mesh's vertex count."""
    lm = np.asarray(landmarks)
    if lm.ndim != 2 or lm.shape[1] != 2 or len(lm) == 0:
        raise InvalidOptionError(f"{where}: expected pairs of vertex indices, shape (p, 2) (first mesh, second mesh), "
                                 f"got shape {lm.shape}")
    if not np.issubdtype(lm.dtype, np.integer):
        if not np.all(np.isfinite(lm)) or not np.all(lm == np.round(lm)):
            raise InvalidOptionError(f"{where}: vertex indices should be integers")
        lm = lm.astype(np.int64)
    for col, n, which in ((0, n_first, "first"), (1, n_second, "second")):
        if n is None:
            continue
        bad = np.flatnonzero((lm[:, col] < 0) | (lm[:, col] >= n))
        if len(bad):
            raise InvalidOptionError(f"{where}: landmark {bad[0] + 1} names vertex {lm[bad[0], col]} of the {which} mesh, "
                                     f"which has {n} vertices (indices 0 to {n - 1})")
    return lm.astype(np.int64)


class Match(Task):
    """A dense map between two meshes of any connectivity and resolution: each vertex of the first to a vertex of the second.

    ``method="fmap"``: a functional map (pyfmaps' pipeline, Ovsjanikov et al. 2012, on hearshape's
    eigenpairs of both meshes scaled to unit area): wave or heat kernel signatures (and, with
    landmarks, the signatures of each landmark), solved for the ``k_init``-sized map that preserves
    them, commutes with both Laplacians and with the descriptors, and preserves orientation (Ren et
    al. 2018); then ZoomOut (Melzi et al. 2019) to ``k_final``. One map size is a gamble on
    near-symmetric shapes (a left-right flip preserves every intrinsic descriptor), so a map is solved
    at each size of ``k_init``, each is refined, and the one whose point map best commutes with the
    descriptors' orientation operators is kept (each refined by ZoomOut to ``k_select`` on 1000
    farthest-point samples of each mesh and compared at 20 eigenfunctions; the chosen one is then
    refined on every vertex to ``k_final``). ``"hearshape"``: each shape is recovered in the
    template's connectivity from its spectrum (``model.shape_of``), which puts the two in
    correspondence through the template; each mesh is registered rigidly onto its own recovery
    (``align="rigid"``: a spectrum says nothing of a mesh's pose, as ``segment`` does), each vertex
    goes to the nearest recovered vertex; then ZoomOut. ``"descriptors"``: nearest neighbours in heat and wave kernel signatures (a baseline).
    ``"auto"``: ``hearshape`` when a model is given, else ``fmap``. Landmarks (``--landmarks FILE``:
    pairs of vertex indices, first mesh then second) guide ``fmap`` and are kept exactly in the map.
    The result's array ``p2p`` (V_a,) holds, for each vertex of the first mesh, its match on the second.

    Parameters
    ----------
    method : ``fmap``, ``hearshape`` (through the model's template), ``descriptors`` or ``auto``
    discretization : the Laplacian of both meshes, default LinearFEM with lumped mass (CubicFEM: its eigenfunctions at the vertices)
    refine : ZoomOut refinement of the map
    k_init : sizes of the initial functional maps tried (``fmap``; each refined by ZoomOut, the one that best commutes with the orientation operators is kept); ``hearshape`` starts ZoomOut at the smallest
    k_final : eigenfunctions where ZoomOut ends (as pyfmaps' documented ZoomOut; shapes far from isometric share less past it, near-isometric ones gain up to 100)
    k_select : eigenfunctions each candidate map is refined to before the orientation test (a flip shows more clearly in a map refined further)
    descriptor : ``WKS`` (wave kernel signature) or ``HKS`` (heat kernel signature), for ``fmap``
    n_descriptors : energies (or times) of the signature, of which every ``subsample_step``-th is kept
    subsample_step : keep every this-many-th descriptor
    w_descr : weight of descriptor preservation
    w_lap : weight of Laplacian commutativity
    w_dcomm : weight of descriptor commutativity
    w_orient : weight of the orientation-preserving term (0 turns it off)
    align : ``hearshape``: register each mesh onto its recovery (``rigid``, from its own pose and its principal axes) or not (``none``)
    """

    command = "match"
    prepares_inputs = False  # its answer indexes the input's own vertices
    out_kind = "arrays"
    needs_model = "optional"
    discretization_default = {"class_path": "hearshape.plugins.discretizations.linear_fem.LinearFEM", "init_args": {"mass": "lumped"}}
    out_help = "the map (.npz: p2p, for each vertex of the first, its match on the second)"

    def __init__(self, method: Literal["auto", "fmap", "hearshape", "descriptors"] = "auto",
                 discretization: Optional[Discretization] = None, refine: bool = True,
                 k_init: list[int] = [10, 15, 20, 25, 35], k_final: int = 50, k_select: int = 100,  # noqa: B006
                 descriptor: Literal["WKS", "HKS"] = "WKS", n_descriptors: int = 100, subsample_step: int = 5,
                 w_descr: float = 1.0, w_lap: float = 1e-2, w_dcomm: float = 1e-1, w_orient: float = 1.0,
                 align: Literal["rigid", "none"] = "rigid"):
        if align not in ("rigid", "none"):
            raise InvalidOptionError(f"align should be 'rigid' or 'none', got {align!r}")
        self.align = align
        if method not in METHODS:
            raise InvalidOptionError(f"method should be one of {METHODS}, got {method!r}")
        if descriptor not in DESCRIPTORS:
            raise InvalidOptionError(f"descriptor should be one of {DESCRIPTORS}, got {descriptor!r}")
        discretization = resolve_optional_discretization(discretization)
        self.method, self.discretization, self.refine, self.descriptor = method, discretization, bool(refine), descriptor
        k_init = [k_init] if isinstance(k_init, int) else list(k_init)
        if not k_init:
            raise InvalidOptionError("k_init should name at least one size of the initial map, got []")
        self.k_init = [check_positive("k_init", k, 2) for k in k_init]
        self.k_final = check_positive("k_final", k_final, max(self.k_init))
        self.k_select = check_positive("k_select", k_select, max(self.k_init))
        self.n_descriptors = check_positive("n_descriptors", n_descriptors)
        self.subsample_step = check_positive("subsample_step", subsample_step)
        for name, w in (("w_descr", w_descr), ("w_lap", w_lap), ("w_dcomm", w_dcomm), ("w_orient", w_orient)):
            if not np.isfinite(w) or w < 0:
                raise InvalidOptionError(f"{name} should be a number of at least 0, got {w!r}")
        if w_descr + w_lap + w_dcomm + w_orient <= 0:
            raise InvalidOptionError("at least one of w_descr, w_lap, w_dcomm and w_orient should be positive")
        self.w_descr, self.w_lap, self.w_dcomm, self.w_orient = float(w_descr), float(w_lap), float(w_dcomm), float(w_orient)

    def _refine(self, fm, C, k_final: int, subsample=None):
        """ZoomOut of the (k, k) map ``C`` to ``k_final``, one eigenfunction a step, when ``refine`` is on;
        on the vertices ``subsample`` of each mesh, when given."""
        from pyFM.refine import mesh_zoomout_refine

        k = C.shape[1]
        if not (self.refine and k_final > k):
            return C
        return mesh_zoomout_refine(C, fm.mesh1, fm.mesh2, k_final - k, step=1, subsample=subsample)

    def basis_discretization(self) -> Discretization:
        """The discretization of both meshes' eigenpairs: the option, or :func:`default_discretization`."""
        return self.discretization or default_discretization()

    def __call__(self, model, a, b, landmarks=None, names: tuple[str, str] = ("the first mesh", "the second mesh")) -> Result:
        """``model``: a SpectralModel (its ``shape_of(mesh) -> (V, 3)``), a checkpoint path or a registered name, or None;
        ``landmarks``: (p, 2) vertex indices, first mesh then second, or None."""
        from hearshape.shapes import Mesh

        method = self.method if self.method != "auto" else ("hearshape" if model is not None else "fmap")
        if method == "hearshape" and model is None:
            raise InvalidOptionError("method 'hearshape' needs a model (a SpectralModel, checkpoint or registered name; CLI: --model NAME_OR_CKPT); "
                                     "'fmap' and 'descriptors' need none")
        a, b = as_shape(a), as_shape(b)
        for which, s in (("first", a), ("second", b)):
            if not isinstance(s, Mesh):
                raise InvalidShapeError(f"match takes two meshes; the {which} is a {s.noun}")
        for which, s in (("first", a), ("second", b)):
            if self.k_final > len(s.verts) - 1:  # refused before the eigensolves, not by ZoomOut after them
                raise InvalidOptionError(f"k_final={self.k_final} needs as many eigenfunctions, but the {which} mesh has "
                                         f"{len(s.verts)} vertices; ask for k_final <= {len(s.verts) - 1}")
        if landmarks is not None:
            landmarks = check_landmarks(landmarks, len(a.verts), len(b.verts))
            if method != "fmap":
                raise InvalidOptionError(f"landmarks guide method 'fmap'; method {method!r} does not read them")
        # fmap also selects among its candidates at k_select, and pyfmaps' signatures read up to 128 eigenpairs
        k = max(self.k_final, self.k_select, 128) if method == "fmap" else self.k_final
        basis_a = spectral_basis(a, k, self.basis_discretization(), names[0])
        basis_b = spectral_basis(b, k, self.basis_discretization(), names[1])
        k_final = min(self.k_final, basis_a.evecs.shape[1], basis_b.evecs.shape[1])
        k_select = min(self.k_select, basis_a.evecs.shape[1], basis_b.evecs.shape[1])
        if method == "descriptors":
            from scipy.spatial import cKDTree

            da = spectral_descriptors(basis_a.evals, basis_a.evecs)
            db = spectral_descriptors(basis_b.evals, basis_b.evecs)
            p2p = cKDTree(db).query(da)[1]
            chosen = selected_at = None
        else:
            from pyFM.functional import FunctionalMapping
            from pyFM.spectral import p2p_to_FM

            fm = FunctionalMapping(basis_b.trimesh(), basis_a.trimesh())  # pyfmaps' p2p_21: each vertex of a to b
            if method == "fmap":
                k_descr = min(128, basis_a.evecs.shape[1], basis_b.evecs.shape[1])
                fm.preprocess(n_descr=self.n_descriptors, descr_type=self.descriptor, subsample_step=self.subsample_step,
                              landmarks=None if landmarks is None else landmarks[:, ::-1], k_process=k_descr, k_descr=k_descr)
                candidates = []
                for size in sorted({min(size, k_final) for size in self.k_init}):
                    fm.fit(K=(size, size), w_descr=self.w_descr, w_lap=self.w_lap, w_dcomm=self.w_dcomm, w_orient=self.w_orient)
                    candidates.append((size, fm.FM_12))
            else:
                from scipy.spatial import cKDTree

                ra, rb = model.shape_of(a), model.shape_of(b)
                pa, pb = a.verts, b.verts
                if self.align == "rigid" and len(getattr(model, "faces", ())):
                    from hearshape.align import register_to_mesh

                    # each mesh in its recovery's frame: the recovery comes in the model's, the mesh in its own pose
                    pa = register_to_mesh(a, Mesh(ra, model.faces)).transform(a.verts)
                    pb = register_to_mesh(b, Mesh(rb, model.faces)).transform(b.verts)
                to_template = cKDTree(ra).query(pa)[1]  # a's vertex -> template vertex
                p2p = cKDTree(pb).query(rb[to_template])[1]  # -> the same template vertex on b's recovery -> b
                size = min(min(self.k_init), k_final)
                candidates = [(size, p2p_to_FM(p2p, basis_b.evecs[:, :size], basis_a.evecs[:, :size], A2=basis_a.mass))]
            chosen, C = candidates[0]
            selected_at = None  # one candidate: no selection
            if len(candidates) > 1:  # a symmetric flip commutes with the Laplacians, not with the orientation
                n_own = -(-self.n_descriptors // self.subsample_step)  # the shapes' own signatures, not the landmarks'
                sub = None
                if max(len(a.verts), len(b.verts)) > SELECT_POINTS:  # candidates refined on farthest-point samples
                    sub = (farthest_vertices(basis_b.mesh, SELECT_POINTS), farthest_vertices(basis_a.mesh, SELECT_POINTS))
                operators = orientation_operators(fm, n_descriptors=n_own)
                residuals = [orientation_residual(fm, fm.get_p2p(FM=self._refine(fm, C, k_select, sub)), operators)
                             for _, C in candidates]
                chosen, C = candidates[int(np.argmin(residuals))]
                selected_at = k_select
            p2p = fm.get_p2p(FM=self._refine(fm, C, k_final))
        p2p = np.asarray(p2p, dtype=np.int64)
        if landmarks is not None:
            p2p[landmarks[:, 0]] = landmarks[:, 1]

        def draw(path):
            from hearshape.figures import correspondence_figure

            correspondence_figure(a, b, p2p, path)

        extra = "" if landmarks is None else f", {len(landmarks)} landmarks"
        return Result("Match", arrays={"p2p": p2p}, draw=draw, info={"method": method, "k_init": chosen, "k_final": k_final,
                                                                 "k_select": selected_at,
                                                                 "align": self.align if method == "hearshape" else None},
                      message=f"{len(p2p)} vertices matched to {len(b.verts)} ({method}{extra})")

    @classmethod
    def add_inputs(cls, parser) -> None:
        parser.add_argument("first", help="the mesh whose vertices are matched")
        parser.add_argument("second", help="the mesh they are matched to")
        parser.add_argument("--landmarks", type=Optional[str], default=None,
                            help="a text file of vertex index pairs, one per line: first mesh, then second")

    @classmethod
    def inputs(cls, cfg, model) -> tuple:
        out = []
        for which, path in (("first", cfg.first), ("second", cfg.second)):
            try:
                out.append(as_shape(path))
            except HearshapeError as exc:
                said = str(exc)  # the reader names the file already: said once
                said = said[len(f"{path}: "):] if said.startswith(f"{path}: ") else said
                raise type(exc)(f"the {which} mesh, {path}: {said}") from None
        return tuple(out)

    @classmethod
    def input_options(cls, cfg) -> dict:
        return {"names": (f"the first mesh, {cfg.first}", f"the second mesh, {cfg.second}"),
                "landmarks": None if cfg.landmarks is None else read_landmarks(cfg.landmarks)}


def geodesic_errors(p2p: np.ndarray, truth: np.ndarray, mesh) -> np.ndarray:
    """Princeton protocol: geodesic distance on ``mesh`` between matched and true vertices, over sqrt(area)."""
    import potpourri3d as pp3d

    solver = pp3d.MeshHeatMethodDistanceSolver(np.asarray(mesh.verts), np.asarray(mesh.faces))
    out = np.empty(len(p2p))
    for t in np.unique(truth):
        rows = np.flatnonzero(truth == t)
        out[rows] = solver.compute_distance(int(t))[p2p[rows]]
    return out / np.sqrt(mesh.area)


def cumulative_curve(errors: np.ndarray, upto: float = 0.25, n: int = 26) -> tuple[np.ndarray, np.ndarray]:
    """The fraction of matches within each geodesic error threshold from 0 to ``upto``."""
    t = np.linspace(0, upto, n)
    return t, (errors[None] <= t[:, None]).mean(axis=1)
