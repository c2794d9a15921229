"""Every registered discretization: the contract, analytic oracles, convergence, agreement with LaPy."""

import numpy as np
import pytest
from scipy import sparse

import hearshape
from hearshape import Contour, InvalidShapeError, PointCloud
from hearshape.discretization import Discretization
from hearshape.plugins.discretizations.linear_fem import LinearFEM
from hearshape.testing import check_discretization, check_invariances, check_matrices, check_spectrum, icosphere

from conftest import data_file, grid_square, sphere_eigenvalues, square_eigenvalues

REGISTRY = hearshape.default_registry()
VARIANTS = [(name, {}) for name in REGISTRY.names("discretization")] + [
    ("LinearFEM", {"mass": "lumped"}),
    ("LinearFEM", {"nonmanifold": "tufted"}),
    ("ContourLaplacian", {"order": 3}),
]


@pytest.mark.parametrize("name,options", VARIANTS, ids=lambda v: str(v))
def test_contract(name, options):
    check_discretization(REGISTRY.create("discretization", name, **options))


class NegatedFEM(LinearFEM):
    """Symmetric, L @ 1 = 0, but negative semi-definite."""

    def assemble(self, shape):
        L, M = super().assemble(shape)
        return -L, M


class ChiralFEM(LinearFEM):
    """Stiffer when the faces wind clockwise seen from outside: not invariant under a mirror."""

    def assemble(self, shape):
        L, M = super().assemble(shape)
        v = shape.verts[shape.faces]
        volume = np.einsum("fi,fi->f", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum()
        return (L * 2.0 if volume < 0 else L), M


def _drop_one(solve):
    def wrapped(L, M, n, **kw):  # the solver "misses" the third eigenpair
        w, U = solve(L, M, n + 1, **kw)
        keep = np.r_[0:3, 4 : n + 1]
        return w[keep], (None if U is None else U[:, keep])

    return wrapped


def _swap_vectors(solve):
    def wrapped(L, M, n, **kw):  # right eigenvalues, eigenvectors of the wrong ones
        w, U = solve(L, M, n, **kw)
        return w, (None if U is None else U[:, ::-1])

    return wrapped


@pytest.mark.parametrize("broken,patch,check,message", [
    (NegatedFEM, None, check_matrices, "L should be positive semi-definite"),
    (LinearFEM, _drop_one, check_spectrum, "differs from a dense solve"),
    (LinearFEM, _swap_vectors, check_spectrum, "are not in their eigenspace"),
    (ChiralFEM, None, check_invariances, "a reflection changed the spectrum"),
], ids=["not-PSD", "missed-eigenvalue", "wrong-eigenvectors", "chiral"])
def test_the_contract_checks_catch_what_they_promise_to(broken, patch, check, message, monkeypatch):
    from hearshape import eigen

    if patch is not None:
        monkeypatch.setattr(eigen, "smallest_eigenpairs", patch(eigen.smallest_eigenpairs))
    with pytest.raises(AssertionError, match=message):
        check(broken())


def mean_rel(got, want):
    return float(np.mean(np.abs(got - want) / want))


def test_unit_sphere_accuracy(sphere2562):
    exact = sphere_eigenvalues(30)
    linear = hearshape.spectrum(sphere2562, "LinearFEM", k=30).eigenvalues
    cubic = hearshape.spectrum(sphere2562, "CubicFEM", k=30).eigenvalues
    cubic_area = hearshape.spectrum(sphere2562, "CubicFEM", k=30, normalize="area").eigenvalues
    assert mean_rel(linear, exact) <= 7e-3
    assert mean_rel(cubic, exact) <= 1.3e-3
    assert mean_rel(cubic_area, exact * 4 * np.pi) <= 3e-5


def test_sphere_multiplicities(sphere2562):
    w = hearshape.spectrum(sphere2562, "CubicFEM", k=24, normalize="area").eigenvalues / (4 * np.pi)
    # l = 1, 2, 3, 4 with 3, 5, 7, 9 copies each, all within 1e-4 of l(l+1)
    start = 0
    for l in (1, 2, 3, 4):
        group = w[start : start + 2 * l + 1]
        np.testing.assert_allclose(group, l * (l + 1), rtol=1e-4)
        start += 2 * l + 1


@pytest.mark.parametrize("name,tol", [("LinearFEM", 5e-2), ("CubicFEM", 1e-5)])
def test_neumann_unit_square(name, tol):
    w = hearshape.spectrum(grid_square(24), name, k=15).eigenvalues
    np.testing.assert_allclose(w, square_eigenvalues(15), rtol=tol)


@pytest.mark.parametrize("order,tol", [(1, 5e-3), (3, 1e-9)])
def test_circle_pairs(order, tol):
    n, radius = 200, 1.7
    t = 2 * np.pi * np.arange(n) / n
    circle = Contour(radius * np.stack([np.cos(t), np.sin(t)], axis=1))
    disc = REGISTRY.create("discretization", "ContourLaplacian", order=order)
    spec = hearshape.spectrum(circle, disc, k=10)
    length = spec.area  # the polygon's perimeter: the exact answer for the polygon's own cycle graph
    j = np.repeat(np.arange(1, 6), 2)
    np.testing.assert_allclose(spec.eigenvalues, (2 * np.pi * j / length) ** 2, rtol=tol)
    # eigenvalues come in equal pairs
    np.testing.assert_allclose(spec.eigenvalues[::2], spec.eigenvalues[1::2], rtol=1e-9)


@pytest.mark.parametrize("name,order", [("LinearFEM", 2), ("CubicFEM", 6)])
def test_convergence_order_on_the_square(name, order):
    """Eigenvalue error falls as h^(2p): halving h divides it by about 2^(2p)."""
    exact = square_eigenvalues(6)
    errs = []
    for n in (8, 16):
        w = hearshape.spectrum(grid_square(n, jitter=0.3), name, k=6).eigenvalues
        errs.append(np.max(np.abs(w - exact) / exact))
    rate = np.log2(errs[0] / errs[1])
    assert rate == pytest.approx(order, abs=0.6), f"observed order {rate:.2f}"


def test_cubic_beats_linear_on_every_eigenvalue_of_the_square():
    exact = square_eigenvalues(20)
    mesh = grid_square(10, jitter=0.3)
    lin = np.abs(hearshape.spectrum(mesh, "LinearFEM", k=20).eigenvalues - exact)
    cub = np.abs(hearshape.spectrum(mesh, "CubicFEM", k=20).eigenvalues - exact)
    assert np.all(cub < lin / 100)


def test_point_cloud_laplacian_approximates_the_sphere():
    sphere = icosphere(4)
    w = hearshape.spectrum(PointCloud(sphere.verts), "PointCloudLaplacian", k=8).eigenvalues
    np.testing.assert_allclose(w, sphere_eigenvalues(8), rtol=0.03)


def test_point_cloud_laplacian_reads_a_mesh_by_its_vertices(sphere162):
    a = hearshape.spectrum(sphere162, "PointCloudLaplacian", k=5).eigenvalues
    b = hearshape.spectrum(PointCloud(sphere162.verts), "PointCloudLaplacian", k=5).eigenvalues
    np.testing.assert_array_equal(a, b)


# -- LaPy, the peer: the same linear FEM to round-off -------------------------------------------------

REAL = ["coma/pose.mat", "faust/tr_reg_000.off", "smal/horse.off", "animals/cat-00.off", "spectral_tutorial/heart.ply"]


@pytest.mark.parametrize("relative", REAL)
@pytest.mark.parametrize("lump", [False, True])
def test_linear_fem_agrees_with_lapy(relative, lump):
    lapy = pytest.importorskip("lapy")
    mesh = hearshape.load(data_file(relative))
    tria = lapy.TriaMesh(mesh.verts, mesh.faces)
    w_lapy, _ = lapy.Solver(tria, lump=lump).eigs(k=31)
    ours = hearshape.spectrum(mesh, REGISTRY.create("discretization", "LinearFEM", mass="lumped" if lump else "consistent"), k=30)
    np.testing.assert_allclose(ours.eigenvalues, np.sort(w_lapy)[1:], rtol=1e-8)


# -- refusals ---------------------------------------------------------------------------------------


def test_cubic_fem_names_non_manifold_edges_and_the_way_out():
    mesh = hearshape.load(data_file("animals/camel_gallop/camel-gallop-01.off"))
    with pytest.raises(InvalidShapeError, match=r"CubicFEM: mesh has 5 non-manifold edges .*\(4914, 4926\)"):
        hearshape.spectrum(mesh, "CubicFEM")
    with pytest.raises(InvalidShapeError, match="tufted"):
        hearshape.spectrum(mesh, "CubicFEM")


def test_tufted_linear_fem_accepts_non_manifold_meshes():
    mesh = hearshape.load(data_file("animals/camel_gallop/camel-gallop-01.off"))
    with pytest.raises(InvalidShapeError, match="non-manifold"):
        hearshape.spectrum(mesh, "LinearFEM")
    tufted = REGISTRY.create("discretization", "LinearFEM", nonmanifold="tufted")
    w = hearshape.spectrum(mesh, tufted, k=10).eigenvalues
    clean = hearshape.spectrum(hearshape.load(data_file("animals/camel_gallop/camel-gallop-03.off")), "LinearFEM", k=10)
    np.testing.assert_allclose(w, clean.eigenvalues, rtol=0.15)  # another frame of the same camel


def test_tufted_stiffness_equals_cotangent_on_a_delaunay_manifold_mesh(sphere162):
    tufted = REGISTRY.create("discretization", "LinearFEM", nonmanifold="tufted")
    a = hearshape.spectrum(sphere162, tufted, k=10).eigenvalues
    b = hearshape.spectrum(sphere162, "LinearFEM", k=10).eigenvalues
    np.testing.assert_allclose(a, b, rtol=1e-4)


def test_wrong_shape_type_is_refused(sphere162):
    with pytest.raises(InvalidShapeError, match="LinearFEM takes a Mesh, got PointCloud; points without faces are read by a point-cloud Laplacian"):
        hearshape.spectrum(PointCloud(sphere162.verts), "LinearFEM")  # and the way out: a PLY of vertices alone said only the first half
    with pytest.raises(InvalidShapeError, match="ContourLaplacian takes a Contour, got Mesh"):
        hearshape.spectrum(sphere162, "ContourLaplacian")


def test_point_cloud_too_few_points_and_duplicates():
    rng = np.random.default_rng(0)
    with pytest.raises(InvalidShapeError, match="needs more than 30 points, got 20"):
        hearshape.spectrum(PointCloud(rng.standard_normal((20, 3))), "PointCloudLaplacian")
    pts = rng.standard_normal((100, 3))
    with pytest.raises(InvalidShapeError, match="1 points repeat"):
        hearshape.spectrum(PointCloud(np.vstack([pts, pts[:1]])), "PointCloudLaplacian")


def test_contour_with_repeated_points_is_refused():
    t = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    pts = np.stack([np.cos(t), np.sin(t)], 1)
    with pytest.raises(InvalidShapeError, match="zero-length segments"):
        hearshape.spectrum(Contour(np.vstack([pts[:5], pts[4:]])), "ContourLaplacian", k=3)


def test_bad_options_are_refused():
    reg = hearshape.default_registry()
    with pytest.raises(hearshape.InvalidOptionError, match="LinearFEM: mass should be one of 'consistent', 'lumped', got 'lumpy'"):
        reg.create("discretization", "LinearFEM", mass="lumpy")  # the registry reads the type hint
    with pytest.raises(hearshape.InvalidOptionError, match="mass should be 'consistent' or 'lumped', got 'lumpy'"):
        LinearFEM(mass="lumpy")  # and the class itself refuses it too
    with pytest.raises(hearshape.InvalidOptionError, match="ContourLaplacian: order should be one of 1, 3, got 2"):
        reg.create("discretization", "ContourLaplacian", order=2)
    with pytest.raises(hearshape.UnknownComponentError, match="does not take"):
        reg.create("discretization", "CubicFEM", mass="lumped")


def _disk(n: int, radius: float = 1.0) -> Contour:
    t = 2 * np.pi * np.arange(n) / n
    return Contour(radius * np.stack([np.cos(t), np.sin(t)], axis=1))


def test_planar_domain_hears_the_neumann_disk_and_converges_with_the_boundary():
    from scipy.special import jnp_zeros

    exact = np.sort([z**2 for m in range(8) for z in jnp_zeros(m, 4) for _ in range(1 if m == 0 else 2)])[:10]
    errors = []
    for n in (64, 128):
        spec = hearshape.spectrum(_disk(n), "PlanarDomain", k=10)
        errors.append(np.abs(spec.eigenvalues / exact - 1).max())
        assert abs(spec.area - np.pi) < 1e-2  # the measure is the enclosed area (of the inscribed polygon)
    assert errors[1] < 1e-3, errors
    # what remains is the inscribed polygon's area deficit, (2 pi / n)^2 / 6: halving h quarters it
    assert 3 < errors[0] / errors[1] < 5, errors


def test_planar_domain_tells_apart_curves_that_the_curve_laplacian_cannot():
    t = 2 * np.pi * np.arange(160) / 160
    circle = Contour(np.stack([np.cos(t), np.sin(t)], axis=1))
    ellipse = Contour(np.stack([2 * np.cos(t), 0.5 * np.sin(t)], axis=1))
    ellipse = Contour(ellipse.points * (circle.length / ellipse.length))  # the same length
    curve = [hearshape.spectrum(c, "ContourLaplacian", k=8).eigenvalues for c in (circle, ellipse)]
    np.testing.assert_allclose(curve[0], curve[1], rtol=2e-3)  # a closed curve is intrinsically a circle
    region = [hearshape.spectrum(c, "PlanarDomain", k=8).eigenvalues for c in (circle, ellipse)]
    assert np.abs(region[0] / region[1] - 1).max() > 0.5


def test_planar_domain_fill_keeps_the_contour_as_its_first_points_and_refuses_what_encloses_nothing():
    from hearshape.plugins.discretizations.planar_domain import fill

    t = 2 * np.pi * np.arange(60) / 60
    star = Contour(np.stack([np.cos(t), np.sin(t)], axis=1) * (1 + 0.4 * np.cos(5 * t))[:, None])  # concave
    m = fill(star)
    np.testing.assert_array_equal(m.verts[:60, :2], star.points)
    assert abs(m.area - _polygon_area(star.points)) < 1e-9 and not hearshape.shapes.mesh_problems(m)
    assert len(m.boundary_edges()) >= 60
    eight = Contour(np.stack([np.sin(2 * (t + 0.05)), np.sin(t + 0.05)], axis=1))  # crosses itself between its points
    with pytest.raises(InvalidShapeError, match="crosses itself"):
        hearshape.spectrum(eight, "PlanarDomain")
    bent = Contour(np.c_[np.cos(t), np.sin(t), 0.3 * np.cos(2 * t)])
    with pytest.raises(InvalidShapeError, match="planar contour"):
        hearshape.spectrum(bent, "PlanarDomain")
    tilted = Contour(np.c_[np.cos(t), np.sin(t), np.zeros(60)] @ hearshape.testing.random_rotation(np.random.default_rng(0)).T)
    np.testing.assert_allclose(hearshape.spectrum(tilted, "PlanarDomain", k=6).eigenvalues,
                               hearshape.spectrum(Contour(np.c_[np.cos(t), np.sin(t)]), "PlanarDomain", k=6).eigenvalues, rtol=1e-6)
    with pytest.raises(hearshape.InvalidOptionError, match="density"):
        REGISTRY.create("discretization", "PlanarDomain", density=0)
    with pytest.raises(InvalidShapeError, match="encloses no area"):
        hearshape.spectrum(Contour(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])), "PlanarDomain", k=1)
    with pytest.raises(InvalidShapeError, match="drop the repeated closing point"):
        hearshape.spectrum(Contour(np.vstack([star.points, star.points[:1]])), "PlanarDomain", k=3)
    touching = np.array([[0, 0], [1, 1], [2, 0], [1, -1], [0, 0.0001], [-1, 1], [-2, 0], [-1, -1]], dtype=float)
    touching[4] = [0.0, 0.0]  # a figure eight through one point twice
    with pytest.raises(InvalidShapeError, match="passes through point 0 twice"):
        hearshape.spectrum(Contour(touching), "PlanarDomain", k=3)


def _polygon_area(p):
    return 0.5 * abs(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


@pytest.mark.parametrize("name", ["heart.ply", "mickey.ply", "bell.obj"])
def test_planar_domain_of_a_flat_shapes_boundary_agrees_with_cubic_fem_on_the_shape(name):
    """Two discretizations of one drum: the region the boundary loop encloses, triangulated by hearshape
    from the loop's points alone, and the file's own triangulation of it."""
    mesh = hearshape.load(data_file(f"spectral_tutorial/{name}"))
    loop = hearshape.load(data_file(f"spectral_tutorial/{name}"), force="contour")
    assert isinstance(loop, Contour) and loop.n_points < len(mesh.verts)
    region = hearshape.spectrum(loop, "PlanarDomain", k=10).eigenvalues
    own = hearshape.spectrum(mesh, "CubicFEM", k=10).eigenvalues
    np.testing.assert_allclose(region, own, rtol=5e-3)


class _Plugin(Discretization):
    """A third party's discretization (this module is not hearshape's), wrong in the way ``how`` says."""

    def __init__(self, how: str = "right"):
        self.how = how

    def assemble(self, shape):
        L, M = LinearFEM().assemble(shape)
        if self.how == "raises":
            raise RuntimeError("my bug")
        return {"dense": lambda: (L.toarray(), M), "one": lambda: L, "three": lambda: (L, M, None),
                "small M": lambda: (L, M[:-1, :-1]), "asymmetric": lambda: (L + sparse.triu(L, 1) * 0.5, M),
                "negated": lambda: (-L, M), "nan": lambda: (L * np.nan, M), "right": lambda: (L, M)}[self.how]()


class _Hidden(Discretization):
    def __init__(self, factor: float = 1.0):
        self._factor = factor

    def assemble(self, shape):
        return LinearFEM().assemble(shape)


def test_a_plugins_mistakes_in_assemble_are_one_line_that_names_it():
    """What a discretization of another package returns is checked before the eigensolve: an error of
    its own, dense or missing matrices, other sizes, asymmetry, a flipped sign, NaN, each one line
    that names the class and its module (a flipped L was diagnosed as a disconnected operator)."""
    import hearshape
    from hearshape.errors import HearshapeError

    mesh = icosphere(1)
    who = f"_Plugin ({__name__})"
    said = {"raises": f"{who} raised RuntimeError in assemble: my bug",
            "dense": f"{who}: assemble's L should be a scipy sparse matrix, got a ndarray",
            "one": f"{who}: assemble should return (L, M), two sparse matrices, got a csr_array",
            "three": f"{who}: assemble should return (L, M), two sparse matrices, got a tuple of 3",
            "small M": f"{who}: assemble's L (42, 42) and M (41, 41) should be (D, D) of one size D",
            "asymmetric": f"{who}: assemble's L should be symmetric",
            "negated": f"{who}: assemble's L should be positive semi-definite",
            "nan": f"{who}: assemble's L holds NaN or infinite entries"}
    for how, text in said.items():
        with pytest.raises(HearshapeError) as err:
            hearshape.spectrum(mesh, _Plugin(how), k=5)
        assert str(err.value).startswith(text), (how, str(err.value))
    assert isinstance(err.value, HearshapeError)
    with pytest.raises(HearshapeError) as err:
        hearshape.spectrum(mesh, _Plugin("raises"), k=5)
    assert isinstance(err.value.__cause__, RuntimeError)  # the plugin's own traceback, for its author
    np.testing.assert_array_equal(hearshape.spectrum(mesh, _Plugin(), k=5).eigenvalues, hearshape.spectrum(mesh, "LinearFEM", k=5).eigenvalues)
    with pytest.raises(HearshapeError, match=r"_Hidden keeps no attribute 'factor': a discretization keeps each __init__ option "
                                             r"under an attribute of its name \(self.factor = factor\)"):
        hearshape.spectrum(mesh, _Hidden(2.0), k=5)


def test_a_class_path_is_the_class_at_that_path():
    """A dotted class_path names a module's class, as jsonargparse reads it: a wrong module is refused,
    not replaced by the registered class of that name; an unregistered class there is built."""
    import hearshape
    from hearshape.errors import InvalidOptionError

    mesh = icosphere(1)
    with pytest.raises(InvalidOptionError, match=r"class_path 'wrong.module.LinearFEM': no class LinearFEM in a module "
                                                 r"wrong.module; the registered LinearFEM is hearshape.plugins.discretizations.linear_fem.LinearFEM"):
        hearshape.spectrum(mesh, {"class_path": "wrong.module.LinearFEM"}, k=5)
    full = {"class_path": "hearshape.plugins.discretizations.linear_fem.LinearFEM", "init_args": {"mass": "lumped"}}
    np.testing.assert_array_equal(hearshape.spectrum(mesh, full, k=5).eigenvalues,
                                  hearshape.spectrum(mesh, LinearFEM(mass="lumped"), k=5).eigenvalues)
    spec = hearshape.spectrum(mesh, {"class_path": f"{__name__}._Plugin"}, k=5)
    assert spec.discretization == "_Plugin"
    with pytest.raises(InvalidOptionError, match="is a function, not a Discretization"):
        hearshape.spectrum(mesh, {"class_path": f"{__name__}.test_a_class_path_is_the_class_at_that_path"}, k=5)


def test_check_documented_finds_options_without_help_as_the_command_line_reads_them():
    from hearshape.testing import check_documented

    class OneLine(Discretization):
        """A one-line entry: jsonargparse reads its text as the type, and shows no help.

        Parameters
        ----------
        weight : the weight of every edge
        """

        def __init__(self, weight: float = 1.0):
            self.weight = weight

        def assemble(self, shape):
            return LinearFEM().assemble(shape)

    with pytest.raises(AssertionError, match=r"OneLine: no help for \['weight'\]"):
        check_documented(OneLine)
    OneLine.__doc__ = "Two-line entries.\n\nParameters\n----------\nweight\n    the weight of every edge\n"
    check_documented(OneLine)
    for name in hearshape.default_registry().names("discretization"):  # hearshape's own
        check_documented(hearshape.default_registry().get("discretization", name))
