"""The embedded default dataset: a template and a family of smooth, non-isometric deformations."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from hearshape.data import RESOLUTIONS, Collection, ShapeDataModule
from hearshape.errors import InvalidOptionError
from hearshape.shapes import Mesh

N_PARAMS = 10  # 3 anisotropic scales and 5 bumps (the "identity"), a twist and a bend (the "expression")
N_IDENTITY = 8


def held_out_region(rng: np.random.Generator, dim: int, n_train: int, n_test: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(n_train, dim) and (n_test, dim) parameters in [0, 1]: the test ones uniform in the ball of
    ``radius`` about a centre drawn in [0.35, 0.65]^dim (a held-out subject or region), the training
    ones uniform in the cube outside twice that radius."""
    centre = rng.uniform(0.35, 0.65, dim)
    test = []
    while len(test) < n_test:
        d = rng.standard_normal(dim)
        d *= radius * rng.random() ** (1 / dim) / np.linalg.norm(d)
        test.append(centre + d)
    train = []
    while len(train) < n_train:
        cand = rng.uniform(0, 1, dim)
        if np.linalg.norm(cand - centre) > 2 * radius:
            train.append(cand)
    return np.array(train), np.array(test)


def fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) nearly uniform points on the unit sphere (a Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    phi = np.pi * (1 + 5**0.5) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def sphere_mesh(points: np.ndarray) -> Mesh:
    """The Delaunay triangulation of points on the unit sphere (their convex hull), faces oriented outward."""
    faces = ConvexHull(points).simplices
    a, b, c = (points[faces[:, i]] for i in range(3))
    inward = (np.cross(b - a, c - a) * (a + b + c)).sum(axis=1) < 0
    faces[inward] = faces[inward][:, ::-1]
    return Mesh(points, faces)


def deform(x: np.ndarray, theta: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """The family's map: points (n, 3) of the normalized template and parameters (10,) in [0, 1] to (n, 3).

    Anisotropic scales with disjoint ranges (so no two parameter sets differ by an axis permutation),
    positive radial bumps at fixed generic directions (so no shape's mirror image is in the family),
    then a twist about z and a bend in x, both one-sided. Smooth, and far from isometric.
    """
    t = np.asarray(theta, dtype=np.float64)
    scale = np.array([1.15 + 0.3 * t[0], 0.9 + 0.2 * t[1], 0.6 + 0.2 * t[2]])
    direction = x / np.linalg.norm(x, axis=1, keepdims=True).clip(1e-12)
    bumps = np.exp(-((direction[:, None, :] - centers[None]) ** 2).sum(-1) / 0.35)  # (n, 5)
    y = x * (1 + bumps @ (0.3 * t[3:8]))[:, None] * scale
    angle = 0.8 * t[8] * y[:, 2]
    c, s = np.cos(angle), np.sin(angle)
    y = np.stack([c * y[:, 0] - s * y[:, 1], s * y[:, 0] + c * y[:, 1], y[:, 2]], axis=1)
    y[:, 0] += 0.4 * t[9] * y[:, 2] ** 2
    return y


def random_delaunay(rng: np.random.Generator, n: int, theta: np.ndarray, centers: np.ndarray) -> Mesh:
    """The deformed sphere ``theta`` meshed on ``n`` random points (the convex hull of points drawn from
    ``rng`` on the unit sphere): the remesher of the training copies."""
    p = rng.standard_normal((n, 3))
    m = sphere_mesh(p / np.linalg.norm(p, axis=1, keepdims=True))
    return Mesh(deform(m.verts, theta, centers), m.faces)


class SyntheticShapes(ShapeDataModule):
    """Deformed spheres (or a template of yours), generated in code: the embedded default dataset.

    Ten continuous parameters, deterministic by seed, one connectivity. The test split is a held-out
    "subject": identities (the first 8 parameters) within ``test_radius`` of a fixed centre, where no
    training identity comes within ``2 * test_radius``. For the sphere template, test shapes also come
    remeshed to 1000, 500 and 200 vertices on Fibonacci lattices (even points: a remesher training
    never sees; the training copies that pi reads part of the time are random Delaunay meshes of
    200-1000 vertices, the convex hull of random points on the sphere) and, reported apart as seen,
    by that random Delaunay remesher itself; every shape comes with ``n_points`` points sampled on
    its surface.

    Parameters
    ----------
    template
        None for the unit icosphere, or a mesh file (deformed after centring and scaling to
        unit RMS radius; its remeshed copies come from the data module's ``remesh``, and points are
        random vertex subsets)
    units
        ``"unit"`` (shapes at the normalized template's scale) or ``"template"`` (moved back to the
        template file's own position and units, metres for CoMA, so that errors compare with the
        paper's)
    subdivisions
        icosphere subdivisions (3: 642 vertices)
    n_train
        training shapes (the validation split is taken from them)
    n_test
        held-out shapes, another subject
    n_points
        points per point-cloud sample
    test_radius
        size of the held-out subject's region in identity space
    """

    def __init__(
        self,
        template: str | None = None,
        subdivisions: int = 3,
        n_train: int = 800,
        n_test: int = 64,
        n_points: int = 500,
        test_radius: float = 0.12,
        units: str = "unit",
        **kwargs,
    ):
        super().__init__(**kwargs)
        if n_train < 2 or n_test < 1:
            raise InvalidOptionError(f"n_train should be at least 2 and n_test at least 1, got {n_train} and {n_test}")
        self.template = template
        self.subdivisions = int(subdivisions)
        self.n_train, self.n_test, self.n_points = int(n_train), int(n_test), int(n_points)
        self.test_radius = float(test_radius)
        if units not in ("unit", "template"):
            raise InvalidOptionError(f"units should be 'unit' or 'template', got {units!r}")
        self.units = units
        self._offset, self._scale = np.zeros(3), 1.0
        self._template: Mesh | None = None

    def template_mesh(self) -> Mesh:
        if self._template is None:
            if self.template is None:
                from hearshape.shapes import icosphere

                self._template = icosphere(self.subdivisions)
            else:
                from hearshape.io import load

                mesh = load(self.template)
                if not isinstance(mesh, Mesh):
                    raise InvalidOptionError(f"{self.template}: the template should be a mesh, got a {mesh.noun}")
                v = mesh.verts - mesh.verts.mean(axis=0)
                rms = np.sqrt((v**2).sum(axis=1).mean())
                if self.units == "template":
                    self._offset, self._scale = mesh.verts.mean(axis=0), rms
                self._template = Mesh(v / rms, mesh.faces)
        return self._template

    @property
    def n_vertices(self) -> int:
        return len(self.template_mesh().verts)

    def parameters(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_train, 10) and (n_test, 10) parameters in [0, 1]; the test identities form the held-out subject."""
        rng = np.random.default_rng(self.seed)
        train_id, test_id = held_out_region(rng, N_IDENTITY, self.n_train, self.n_test, self.test_radius)
        expr = rng.uniform(0, 1, (self.n_train + self.n_test, N_PARAMS - N_IDENTITY))
        train = np.hstack([train_id, expr[: self.n_train]])
        test = np.hstack([test_id, expr[self.n_train :]])
        return train, test

    def _centers(self, rng: np.random.Generator) -> np.ndarray:
        centers = rng.standard_normal((5, 3))
        return centers / np.linalg.norm(centers, axis=1, keepdims=True)

    def generate(self, thetas) -> np.ndarray:
        """(n, V, 3) shapes of the family in the template's connectivity for parameters (n, 10) in [0, 1]
        (identity first, expression last, as :meth:`parameters`), in the dataset's units."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        if thetas.shape[1] != N_PARAMS:
            raise InvalidOptionError(f"parameters should have shape (n, {N_PARAMS}), got {thetas.shape}")
        template = self.template_mesh()
        centers = self._centers(np.random.default_rng(self.seed + 1))
        out = np.stack([deform(template.verts, t, centers) for t in thetas])
        return out * self._scale + self._offset if self.units == "template" else out

    def build(self) -> Collection:
        template = self.template_mesh()
        rng = np.random.default_rng(self.seed + 1)
        centers = self._centers(rng)
        train_t, test_t = self.parameters()
        make = lambda pts, thetas: np.stack([deform(pts, t, centers) for t in thetas])  # noqa: E731
        c = Collection(faces=template.faces, train=make(template.verts, train_t), test=make(template.verts, test_t))
        sphere = self.template is None
        if sphere:
            alt = []
            for t in train_t:
                alt.append(random_delaunay(rng, int(rng.integers(200, 1001)), t, centers))
            c.train_alt = alt
            c.test_remeshed_by, c.test_remeshed_seen = "Fibonacci lattices", False  # even points: training never sees them
            seen, draw = {}, np.random.default_rng(self.seed + 7)  # its own stream: the points below stay as they were
            for res in RESOLUTIONS:
                m = sphere_mesh(fibonacci_sphere(int(res)))
                c.test_remeshed[res] = [Mesh(deform(m.verts, t, centers), m.faces) for t in test_t]
                seen[res] = [random_delaunay(draw, int(res), t, centers) for t in test_t]  # the training copies' remesher
            c.test_unseen["random Delaunay"], c.seen_copies = seen, {"random Delaunay"}
            from hearshape.remesh import mean_surface_gap

            coarsest = RESOLUTIONS[-1]  # how far they lie from the surface where the report shows it, the coarsest
            c.unseen_surface["random Delaunay"] = {coarsest: mean_surface_gap(seen[coarsest][:8], [Mesh(v, template.faces) for v in c.test[:8]])}

        def points(thetas):
            out = []
            for t in thetas:
                if sphere:
                    p = rng.standard_normal((self.n_points, 3))
                    out.append(deform(p / np.linalg.norm(p, axis=1, keepdims=True), t, centers))
                else:
                    idx = rng.choice(len(template.verts), min(self.n_points, len(template.verts)), replace=False)
                    out.append(deform(template.verts[idx], t, centers))
            return np.stack(out)

        c.train_points, c.test_points = points(train_t), points(test_t)
        if self.units == "template":
            back = lambda a: a * self._scale + self._offset  # noqa: E731
            c.train, c.test = back(c.train), back(c.test)
            c.train_points, c.test_points = back(c.train_points), back(c.test_points)
        return c
