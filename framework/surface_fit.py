"""A recovery fitted to the surface it came from: the decoder's code and the input's pose, by Levenberg-Marquardt.

``D(pi(lam))`` reads the input mesh's spectrum only, so it inherits whatever the mesh's remesher did
to that spectrum (a coarse mesh's eigenvalues lie a few per cent off the surface's, and in a
direction each remesher chooses). Where the mesh itself is at hand (super-resolution, recovery from
a mesh or a scan), :func:`fit_surface` takes ``pi``'s code as the start and moves it, with a rigid
motion of the input, until the decoded surface and the input's surface lie on each other:

- a mesh input's surface is read as PN triangles through its vertex normals (:func:`curved_samples`):
  a coarse mesh's flat faces are chords of the surface it was cut from, and the curved patches
  follow it closer (on the CoMA-like face at 200 vertices, 3x to 10x closer fits);
- the input is registered onto the start's surface first (:func:`hearshape.align.register`: ICP
  from its principal axes on 4000 samples of it, no correspondence), so the answer stays in the template's frame and
  the input may come in any pose and vertex order; for a model of area-normalized spectra (which
  do not hear size) the motion has a scale too, and a mesh starts at the start's area;
- two point-to-plane terms: samples of the decoded surface to the input's surface (a mesh only: a
  scan covers part of the shape), and samples of the input to the decoded surface; each sample's
  nearest partner is found again at every iteration (ICP's rule), and partners farther than
  ``trim`` times the median distance are left out (holes, parts a scan does not see);
- optionally (``prior``), a prior on the code: a scan says nothing of what its cameras did not
  see, and a fit free to move the code decodes the seen part onto the points and the unseen part
  anywhere. The code's distance from the start, in the training codes' own metric (Mahalanobis,
  their covariance from the checkpoint's calibration), is then a third term, its squares weighted
  ``prior`` times the start's cost over d (the start's cost: each term's mean squared distance,
  summed; so the weight has no units and no point count in it). A fit for the spectrum, rho at the
  fitted code (``estimate-spectrum --fit surface``), takes ``SPECTRUM_PRIOR`` by default: rho has
  learned the codes near the training codes, and on the demo family and the CoMA-like face rho
  read every kind of input better with the prior than without it, on the mean of each family's
  runs (the free fit read full samples and noiseless one-view scans better at one demo seed of
  four). A fit for the shape takes none by default: on the demo family's noisy scans the prior
  brought the fitted shape closer than the fit without it at each of four trainings, and on the
  CoMA-like face it took back what the free fit gains (docs/benchmarks.md, "Spectra from scans");
- Gauss-Newton steps on the code (d) and the motion (6, or 7 with a scale) together, damped (Levenberg-Marquardt,
  Marquardt's scaling); the decoder's Jacobian comes from forward-mode differentiation, d passes.

The spectrum settles what the surface cannot: which shape of the family, with its vertices in
correspondence; the fit settles what the spectrum of a coarse mesh cannot (how that remesher biased
it). The code never leaves the decoder, so the answer keeps the template's connectivity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hearshape.align import Similarity, _rotation, register, surface_samples
from hearshape.errors import InvalidOptionError, InvalidShapeError

__all__ = ["SurfaceFit", "fit_surface", "curved_samples", "check_fit_options", "check_fit_prior", "FIT", "SPECTRUM_PRIOR"]

FIT = ("none", "surface")  # what the tasks' ``fit`` option takes
INPUT_SAMPLES, DECODED_SAMPLES = 20_000, 4_000  # the input's surface as partners; the decoded surface's samples
FIT_POINTS = 3_000  # the input's points whose distance to the decoded surface the fit reads
CODE_RIDGE = 1e-6  # added to the training codes' covariance, relative to its mean variance
# the prior of a fit whose answer is rho at the fitted code (estimate-spectrum): rho has learned the
# codes near the training codes, so the prior keeps the code there; a shape's fit (recover, superres)
# answers the decoded surface itself, and takes none unless asked (docs/benchmarks.md, "Spectra from scans")
SPECTRUM_PRIOR = 0.3


@dataclass(frozen=True)
class SurfaceFit:
    """What :func:`fit_surface` found.

    Attributes
    ----------
    vertices : (V, 3) float64, the fitted shape in the template's frame and connectivity
    code : (1, d) float32 tensor, its latent code
    transform : the rigid motion that brings the input into the template's frame (a similarity, for
        a model of area-normalized spectra)
    distance : root mean square point-to-plane distance between the surfaces at the end, in the
        data's units (over the partners kept)
    start_distance : the same at the start, after registration and before the fit
    iterations : Gauss-Newton steps taken
    prior : the code prior's weight the fit used (0: none; see :func:`fit_surface`)
    code_distance : the fitted code's Mahalanobis distance from the start over the training codes
        (None for a model without them)
    coverage : the fraction of the fitted surface (area-weighted samples) that the input lies near:
        within three of its point spacings plus three final distances. About 1 for a whole surface;
        about half for a one-view scan of a closed shape, whose unseen side no fit reads
    """

    vertices: np.ndarray
    code: torch.Tensor
    transform: Similarity
    distance: float
    start_distance: float
    iterations: int
    prior: float = 0.0
    code_distance: float | None = None
    coverage: float = 1.0

    def registered(self, shape):
        """``shape`` (the fit's input, a Mesh or PointCloud) moved into the template's frame by
        :attr:`transform`: where it lies on the answer (what the tasks' figures draw)."""
        from hearshape.shapes import Mesh, PointCloud

        if isinstance(shape, Mesh):
            return Mesh(self.transform(shape.verts.astype(np.float64)), shape.faces)
        return PointCloud(self.transform(shape.points.astype(np.float64)))

    def summary(self) -> dict:
        """The distances and steps, JSON-ready (what the tasks write into a result's info)."""
        return {"distance": self.distance, "start_distance": self.start_distance, "iterations": self.iterations,
                "prior": self.prior, "code_distance": self.code_distance, "coverage": self.coverage}


def check_fit_options(fit: str, iterations, curved) -> tuple[str, int, bool]:
    """The tasks' ``fit``, ``fit_iterations`` and ``fit_curved`` options, checked."""
    from hearshape.task import check_positive

    if fit not in FIT:
        raise InvalidOptionError(f"fit should be one of {FIT}, got {fit!r}")
    if not isinstance(curved, bool):
        raise InvalidOptionError(f"fit_curved should be true or false, got {curved!r}")
    return fit, check_positive("fit_iterations", iterations), curved


def check_fit_prior(prior, name: str = "prior") -> float:
    """The code prior's weight (:func:`fit_surface`), checked: a finite number >= 0."""
    import numbers

    if isinstance(prior, bool) or not isinstance(prior, numbers.Real) or not 0 <= prior < float("inf"):
        raise InvalidOptionError(f"{name} should be a non-negative number (the code prior's weight; 0: none), got {prior!r}")
    return float(prior)


def _barycentric(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(n, 3) barycentric coordinates of ``points`` (n, 3) in the triangles ``corners`` (n, 3, 3) they lie on."""
    e1, e2, q = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], points - corners[:, 0]
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    q1, q2 = (q * e1).sum(1), (q * e2).sum(1)
    det = (d11 * d22 - d12**2).clip(1e-300)
    u, v = (d22 * q1 - d12 * q2) / det, (d11 * q2 - d12 * q1) / det
    return np.stack([1 - u - v, u, v], 1)


def _template_samples(model, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` fixed points on the template's faces, spread by the mean shape's area: their faces (n,)
    and barycentric weights (n, 3), so that a decoded shape's samples are linear in its vertices."""
    from hearshape.shapes import Mesh, area_samples

    mean = Mesh(model.mean_shape.detach().cpu().numpy().astype(np.float64), model.faces)
    points, face = area_samples(mean, n, np.random.default_rng(seed))
    return face, _barycentric(points, mean.verts[mean.faces[face]])


def curved_samples(mesh, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points spread by area on the curved surface a mesh's vertices and normals define, and its
    unit normals there: each triangle read as a PN triangle (Vlachos et al. 2001, the cubic Bezier
    patch through its corners that meets the corners' area-weighted normals), so that a coarse
    mesh's samples follow the surface it was cut from instead of its chords."""
    from hearshape.shapes import area_samples

    v, f = mesh.verts.astype(np.float64), mesh.faces
    area_normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    vn = np.zeros_like(v)
    np.add.at(vn, f.ravel(), np.repeat(area_normals, 3, axis=0))
    vn /= np.linalg.norm(vn, axis=1, keepdims=True).clip(1e-300)
    points, face = area_samples(mesh, n, np.random.default_rng(seed))
    P = [v[f[face, i]] for i in range(3)]  # (n, 3) each: the corners
    N = [vn[f[face, i]] for i in range(3)]
    w = _barycentric(points, np.stack(P, 1))  # where each flat sample lies in its triangle

    def edge(i, j):  # the control point on edge ij next to corner i: a third of the way, projected on i's tangent plane
        return (2 * P[i] + P[j] - ((P[j] - P[i]) * N[i]).sum(1, keepdims=True) * N[i]) / 3

    ctrl = {(i, j): edge(i, j) for i in range(3) for j in range(3) if i != j}
    middle = sum(ctrl.values()) / 6
    centre = middle + (middle - (P[0] + P[1] + P[2]) / 3) / 2
    W = [w[:, i:i + 1] for i in range(3)]
    out = sum(P[i] * W[i] ** 3 for i in range(3)) + 6 * centre * W[0] * W[1] * W[2]
    out = out + sum(3 * ctrl[i, j] * W[i] ** 2 * W[j] for (i, j) in ctrl)
    normal = sum(N[i] * W[i] for i in range(3))  # the linear normal field (PN's quadratic one differs little)
    return out, normal / np.linalg.norm(normal, axis=1, keepdims=True).clip(1e-300)


def _flat(z: torch.Tensor) -> np.ndarray:
    """A code (1, d) as a float64 vector (d,)."""
    return z.detach().cpu().numpy().astype(np.float64).ravel()


def _decode(model, z: torch.Tensor) -> np.ndarray:
    """The decoded vertices (V, 3) at code ``z`` (1, d), float64."""
    with torch.no_grad():
        return model.decode(z)[0].cpu().numpy().astype(np.float64)


def _decoder_jacobian(model, z: torch.Tensor) -> np.ndarray:
    """The Jacobian (V, 3, d) of the decoded vertices at code ``z`` (1, d), float64."""
    def decode(c):
        return model.decode(c[None])[0]

    try:
        jac = torch.func.jacfwd(decode)(z[0])  # (V, 3, d): d forward passes, batched
    except (RuntimeError, NotImplementedError):  # a decoder forward-mode cannot trace
        jac = torch.autograd.functional.jacobian(decode, z[0])
    return jac.detach().cpu().numpy().astype(np.float64)


def _trimmed(d: np.ndarray, trim: float) -> np.ndarray:
    """Weights (n,) of 1 for distances within ``trim`` times their median, else 0."""
    return (d <= trim * max(float(np.median(d)), 1e-300)).astype(np.float64)


def _code_whitening(model) -> np.ndarray | None:
    """``W`` (d, d) with ``|W (z - z0)|`` the Mahalanobis distance over the model's training codes
    (their covariance, from the checkpoint's calibration; a ridge of 1e-6 of its mean variance keeps
    it positive definite); None for a model without them, or with codes that are not finite."""
    codes = (getattr(model, "calibration", None) or {}).get("train_codes")
    if codes is None or len(codes) < 2:
        return None
    codes = np.asarray(codes, dtype=np.float64)
    if not np.isfinite(codes).all():
        return None
    cov = np.atleast_2d(np.cov(codes.T))
    cov += CODE_RIDGE * max(float(np.trace(cov)) / len(cov), 1e-300) * np.eye(len(cov))
    try:
        return np.linalg.inv(np.linalg.cholesky(cov))
    except np.linalg.LinAlgError:
        return None


def fit_surface(model, shape, code: torch.Tensor | None = None, *, iterations: int = 30, trim: float = 3.0,
                curved: bool = True, seed: int = 0, prior: float = 0.0) -> SurfaceFit:
    """The code of ``model``'s decoder, and a rigid motion of ``shape``, that bring the decoded surface
    onto ``shape``'s (see the module docstring).

    Parameters
    ----------
    model : a trained SpectralModel with a mesh template
    shape : a Mesh of any connectivity and pose, or a PointCloud (a scan: only its points' distance to
        the decoded surface is read, so a partial view is fine)
    code : (1, d) the start; None: ``model.code_of(shape)`` (pi of its spectrum, or the point encoder)
    iterations : at most this many Gauss-Newton steps; it stops earlier once a step gains less than
        1e-4 of the distance
    trim : partners farther than this many times the median distance are left out
    curved : read a mesh input's surface as PN triangles through its vertex normals
        (:func:`curved_samples`), which follow a coarse mesh's curvature; False: its flat faces (a
        mesh with sharp creases, whose averaged normals would round them)
    seed : the samples' seed
    prior : the weight of the code's distance from the start (module docstring; 0: none). It needs the
        training codes of the model's calibration (every checkpoint that training wrote has them)
    """
    from hearshape.shapes import Mesh, PointCloud

    if model.template_kind != "mesh" or not len(model.faces):
        raise InvalidOptionError(f"a surface fit needs a model with a mesh template; this one's template is a {model.template_kind}")
    if not isinstance(shape, (Mesh, PointCloud)) or shape.points.shape[1] != 3:
        raise InvalidShapeError(f"a surface fit takes a 3D mesh or point cloud, got a {getattr(shape, 'noun', type(shape).__name__)}")
    if isinstance(iterations, bool) or int(iterations) != iterations or iterations < 0:
        raise InvalidOptionError(f"iterations should be a non-negative integer, got {iterations!r}")
    if not trim > 1:
        raise InvalidOptionError(f"trim should be above 1 (a multiple of the median distance), got {trim!r}")
    prior = check_fit_prior(prior)
    from scipy.spatial import cKDTree

    z = (model.code_of(shape) if code is None else code).detach().to(model._tensor_device()).float().reshape(1, -1)
    faces = model.faces
    x, jac = _decode(model, z), _decoder_jacobian(model, z)
    # the input, registered onto the start's surface: the fit then moves it only a little
    mesh_input = isinstance(shape, Mesh)
    whiten = _code_whitening(model)
    if prior > 0 and whiten is None:
        raise InvalidOptionError("a code prior needs the model's training codes (its calibration, which training writes "
                                 "into every checkpoint), and this model has none; fit with prior 0")
    z0 = _flat(z)
    prior_weight = 0.0  # set from the start's distance below
    # spectra normalized by area do not hear size: the motion then has a scale too, started at the start's area
    free_scale = mesh_input and model.spectrum_spec.normalize == "area"
    target, target_normals = surface_samples(Mesh(x, faces), 50_000, seed=seed)  # the start's surface, to register onto
    if mesh_input:
        scale = float(np.sqrt(Mesh(x, faces).face_areas().sum() / max(float(shape.face_areas().sum()), 1e-300))) if free_scale else 1.0
        sample = curved_samples if curved else surface_samples
        found = register(sample(shape, 4000, seed=seed + 1)[0] * scale, target, target_normals, seed=seed).transform
        move = Similarity(found.rotation, scale, found.translation)
        points, normals = sample(shape, INPUT_SAMPLES, seed=seed)
    else:
        points, normals = shape.points.astype(np.float64), None
        move = register(points, target, target_normals, seed=seed).transform
    tree = cKDTree(points)  # in the input's own frame: a move rotates the queries, not the tree
    rng = np.random.default_rng(seed + 1)
    fit_points = points[rng.choice(len(points), min(FIT_POINTS, len(points)), replace=False)]
    face_of, bary = _template_samples(model, DECODED_SAMPLES, seed)
    corners = faces[face_of]  # (S, 3)

    def prior_rows(code: torch.Tensor, n_cols: int | None) -> tuple[np.ndarray, np.ndarray | None]:
        """The prior's d residuals at ``code`` and, with ``n_cols``, their Jacobian (d, n_cols): the
        code's columns, none of the motion's."""
        rows = prior_weight * (whiten @ (_flat(code) - z0))
        if n_cols is None:
            return rows, None
        return rows, np.hstack([prior_weight * whiten, np.zeros((len(z0), n_cols - len(z0)))])

    def residuals(x: np.ndarray, move: Similarity, jac: np.ndarray | None, code: torch.Tensor):
        """The stacked weighted residuals (n,) and, with ``jac``, their Jacobian (n, d + 6, + 1 with a
        free scale) in (code, rotation about the moved points' centroid, translation, log scale); the
        code prior's rows (d) come last, and only where it has a weight."""
        tri = x[corners]  # (S, 3, 3) each sample's triangle
        y = np.einsum("sc,scj->sj", bary, tri)  # (S, 3) decoded samples
        m = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        m /= np.linalg.norm(m, axis=1, keepdims=True).clip(1e-300)  # (S, 3) decoded normals
        p = move(fit_points)  # (P, 3) the input in the template's frame
        centre = p.mean(0)
        rows, jrows, kept = [], [], []
        jy = np.einsum("sc,scjd->sjd", bary, jac[corners]) if jac is not None else None  # (S, 3, d) the samples' Jacobian
        # the input's points to the decoded surface: r = m . (p - y)
        d, j = cKDTree(y).query(p)
        w = _trimmed(d, trim)
        kept.append(w.mean())
        w = w / np.sqrt(len(p))
        rows.append(w * ((p - y[j]) * m[j]).sum(1))
        if jac is not None:
            cols = [-np.einsum("pj,pjd->pd", m[j], jy[j]), np.cross(p - centre, m[j]), m[j]]
            cols += [((p - centre) * m[j]).sum(1, keepdims=True)] if free_scale else []
            jrows.append(w[:, None] * np.hstack(cols))
        if mesh_input:  # the decoded surface to the input's: r = n . (y - q), q and n moved into the template's frame
            d, i = tree.query((y - move.translation) @ move.rotation / move.scale)  # the inverse motion
            d = d * move.scale  # in the template's frame
            q, n = move(points[i]), normals[i] @ move.rotation.T
            w = _trimmed(d, trim)
            kept.append(w.mean())
            w = w / np.sqrt(len(y))
            rows.append(w * ((y - q) * n).sum(1))
            if jac is not None:
                cols = [np.einsum("sj,sjd->sd", n, jy), -np.cross(q - centre, n), -n]
                cols += [-((q - centre) * n).sum(1, keepdims=True)] if free_scale else []
                jrows.append(w[:, None] * np.hstack(cols))
        if prior_weight > 0:  # the code's distance from the start, in the training codes' metric
            pr, pj = prior_rows(code, jrows[0].shape[1] if jac is not None else None)
            rows.append(pr)
            jrows += [pj] if pj is not None else []
        r = np.concatenate(rows)
        return r, (np.vstack(jrows) if jac is not None else None), centre, kept

    def data_rms(r: np.ndarray, kept: list[float]) -> float:
        return _rms(r[: len(r) - (len(z0) if prior_weight > 0 else 0)], kept)

    def moved(move: Similarity, step: np.ndarray, centre: np.ndarray) -> Similarity:
        """``move`` followed by the small rotation ``step[:3]`` and scaling ``exp(step[6])`` (with a free
        scale) about ``centre``, and the translation ``step[3:6]``."""
        R, grow = _rotation(step[:3]), float(np.exp(step[6])) if free_scale else 1.0
        return Similarity(R @ move.rotation, grow * move.scale, grow * (move.translation - centre) @ R.T + centre + step[3:6])

    r, J, centre, kept = residuals(x, move, jac, z)
    start_rms = _rms(r, kept)
    if prior > 0:  # weighted by the start's cost, over d: no units, no point count
        prior_weight = float(np.sqrt(prior * float(r @ r) / len(z0)))
        pr, pj = prior_rows(z, J.shape[1])  # zero at the start
        r, J = np.concatenate([r, pr]), np.vstack([J, pj])
    cost = float(r @ r)
    damping, taken = 1e-3, 0
    for _ in range(int(iterations)):
        A, g = J.T @ J, J.T @ r
        marquardt = np.diag(np.diag(A).clip(1e-30))
        for _ in range(8):  # Levenberg-Marquardt: damp until a step lowers the cost
            step = np.linalg.solve(A + damping * marquardt, -g)
            z_new = z + torch.as_tensor(step[: z.shape[1]], dtype=z.dtype, device=z.device)[None]
            move_new = moved(move, step[z.shape[1]:], centre)
            x_new = _decode(model, z_new)
            r_new, _, _, kept_new = residuals(x_new, move_new, None, z_new)
            cost_new = float(r_new @ r_new)
            if cost_new < cost:
                break
            damping *= 4
        else:
            break  # no step lowers the cost: converged
        gain = (cost - cost_new) / max(cost, 1e-300)
        z, move, x, r, cost, kept, taken = z_new, move_new, x_new, r_new, cost_new, kept_new, taken + 1
        damping = max(damping / 3, 1e-9)
        if gain < 1e-4:
            break
        # the Jacobian at the step taken; its residuals are the trial's (partners are found in every call)
        r, J, centre, _ = residuals(x, move, _decoder_jacobian(model, z), z)
    # x, r and kept always belong to (z, move): the answer and its distance need no further pass
    distance = data_rms(r, kept)
    return SurfaceFit(vertices=x, code=z.detach(), transform=move, distance=distance,
                      start_distance=start_rms, iterations=taken, prior=prior,
                      code_distance=None if whiten is None else float(np.linalg.norm(whiten @ (_flat(z) - z0))),
                      coverage=_coverage(np.einsum("sc,scj->sj", bary, x[corners]), move(fit_points), distance))


def _coverage(decoded: np.ndarray, seen: np.ndarray, distance: float) -> float:
    """The fraction of ``decoded`` (area-weighted samples of the fitted surface) within three point
    spacings of ``seen`` (the input's points in the template's frame; its spacing, their median
    distance to the nearest other) plus three times the fit's final distance."""
    from scipy.spatial import cKDTree

    tree = cKDTree(seen)
    spacing = float(np.median(tree.query(seen, k=2)[0][:, 1])) if len(seen) > 1 else 0.0
    near = tree.query(decoded)[0] <= 3 * spacing + 3 * distance
    return float(near.mean())


def _rms(r: np.ndarray, kept: list[float]) -> float:
    """The root mean square distance over the partners kept: each term's residuals were scaled by
    one over the root of its sample count, and ``kept`` holds each term's kept fraction."""
    return float(np.sqrt(r @ r / max(sum(kept), 1e-300)))
