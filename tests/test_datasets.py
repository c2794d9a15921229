"""The dataset plugins on small files the tests write: CoMA's layout, a SMAL model, ShapeNet folders, remeshing."""

import pickle
import re

import numpy as np
import pytest
from scipy import sparse

import hearshape
from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError
from hearshape.remesh import IN_HOUSE, PER_SHAPE, REMESHERS, UNSEEN, decimate, isotropic, quadric, remesh, remesh_family, surface_gap
from hearshape.shapes import Mesh, mesh_problems
from hearshape.testing import icosphere

from conftest import data_file
from helpers import smal_arrays, write_coma, write_shapenet, _write_chumpy_pickle

SMALL = dict(discretization="LinearFEM", k=6, spectra_workers=1, cache=False, batch_size=4)


# -- remeshing -------------------------------------------------------------------------------------


def test_decimate_gives_a_clean_coarse_mesh_on_the_template_surface():
    sphere = icosphere(4)  # 2562 vertices
    r = decimate(sphere, 500)
    assert abs(r.n_vertices - 500) <= 50
    coarse = r.apply(sphere.verts)
    assert not mesh_problems(coarse)
    assert np.allclose(np.linalg.norm(coarse.verts, axis=1), 1, atol=0.01)  # on the (unit) template surface
    # the same barycentric coordinates follow any shape in the template's connectivity
    stretched = r.apply(sphere.verts * [2, 1, 1])
    assert np.allclose(stretched.verts, coarse.verts * [2, 1, 1])
    with pytest.raises(InvalidOptionError, match="between 4 and 2561"):
        decimate(sphere, 3000)


def test_decimate_the_coma_face_to_the_papers_resolutions():
    face = hearshape.load(data_file("coma/pose.mat"))
    for n in (1000, 500, 200):
        coarse = decimate(face, n).apply(face.verts)
        assert abs(len(coarse.verts) - n) <= 0.1 * n and not mesh_problems(coarse)


def test_decimate_repairs_the_non_manifold_edges_that_quadric_collapse_leaves_on_real_meshes():
    # fast_simplification leaves 3 to 6 non-manifold edges on lion-00 at 500 vertices at every setting
    lion = hearshape.load(data_file("animals/lion-00.off"))
    coarse = decimate(lion, 500).apply(lion.verts)
    assert abs(len(coarse.verts) - 500) <= 50 and not mesh_problems(coarse) and len(coarse.boundary_edges()) == 0
    assert surface_gap(coarse, lion)["distance"] < 0.005


def test_manifold_repair_removes_fins_and_extra_sheets_and_closes_what_it_opens():
    from hearshape.remesh import _manifold

    sphere = icosphere(3)
    a, b, c = sphere.faces[0]
    # a small flap on the edge (a, b): a third face there; and a fin: face 5 again, back to back
    tip = (sphere.verts[a] + sphere.verts[b]) / 2 * 1.01
    verts = np.vstack([sphere.verts, tip])
    faces = np.vstack([sphere.faces, [[b, a, len(sphere.verts)]], sphere.faces[5][::-1]])
    assert mesh_problems(Mesh(verts, faces))
    v, f = _manifold(verts, faces)
    fixed = Mesh(v, f)
    assert not mesh_problems(fixed) and len(fixed.boundary_edges()) == 0 and len(v) == len(sphere.verts)
    assert abs(fixed.area - sphere.area) < 1e-9


def _edge_spread(mesh: Mesh) -> float:
    e = mesh.verts[mesh.edges()[0]]
    lengths = np.linalg.norm(e[:, 0] - e[:, 1], axis=1)
    return float(lengths.std() / lengths.mean())


def test_isotropic_evens_the_edges_on_the_template_surface_and_keeps_its_boundary():
    sphere = icosphere(4)  # 2562 vertices
    bumpy = Mesh(sphere.verts * (1 + 0.3 * np.maximum(sphere.verts[:, 2:], 0) ** 4), sphere.faces)
    r = isotropic(bumpy, 400)
    coarse = r.apply(bumpy.verts)
    assert abs(r.n_vertices - 400) <= 40 and not mesh_problems(coarse)
    # decimation keeps vertices where the bump bends; the isotropic remesh spreads them evenly
    assert _edge_spread(coarse) < 0.5 * _edge_spread(decimate(bumpy, 400).apply(bumpy.verts))
    gap = surface_gap(coarse, bumpy)
    assert gap["distance"] < 0.01 and gap["boundary_ratio"] == 1.0
    # a surface with a boundary keeps it: a curved square patch
    n = 40
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    patch = Mesh(np.stack([x.ravel(), y.ravel(), 0.15 * (np.sin(3 * x) * np.cos(2 * y)).ravel()], axis=1),
                 np.concatenate([np.stack([a, b, d], axis=1), np.stack([a, d, c], axis=1)]))
    cut = isotropic(patch, 300).apply(patch.verts)
    gap = surface_gap(cut, patch)
    assert not mesh_problems(cut) and abs(gap["boundary_ratio"] - 1) < 0.05 and abs(gap["area_ratio"] - 1) < 0.02
    assert _edge_spread(cut) < 0.25
    # the connectivity follows any shape of the collection, like decimate's
    assert np.allclose(r.apply(bumpy.verts * [2, 1, 1]).verts, coarse.verts * [2, 1, 1])
    with pytest.raises(InvalidOptionError, match="between 4 and 2561"):
        isotropic(bumpy, 3000)


def test_isotropic_starts_from_the_template_where_the_decimation_finds_no_clean_mesh(monkeypatch):
    # fast_simplification can leave non-manifold edges at some targets (lion-00.off at 500 vertices)
    sphere = icosphere(3)  # 642 vertices

    def refuse(template, n):
        raise InvalidShapeError("decimate: no clean mesh")

    monkeypatch.setattr(hearshape.remesh, "decimate", refuse)
    coarse = isotropic(sphere, 200).apply(sphere.verts)
    assert abs(len(coarse.verts) - 200) <= 20 and not mesh_problems(coarse) and _edge_spread(coarse) < 0.25
    assert surface_gap(coarse, sphere)["distance"] < 0.01


@pytest.mark.parametrize("method", [*UNSEEN, *PER_SHAPE])
def test_remeshers_of_each_mesh_give_clean_meshes_that_converge_to_the_surface(method):
    sphere = icosphere(4)  # 2562 vertices
    gaps = {}
    for n in (1000, 200):
        coarse = remesh(sphere, n, method)
        assert abs(len(coarse.verts) - n) <= 0.03 * n and not mesh_problems(coarse)
        gaps[n] = surface_gap(coarse, sphere)
    # the finer remesh lies closer to the surface, in area and in distance
    assert abs(1 - gaps[1000]["area_ratio"]) < abs(1 - gaps[200]["area_ratio"]) < 0.1
    assert gaps[1000]["distance"] < gaps[200]["distance"] < 0.02
    assert gaps[200]["boundary_ratio"] == 1.0  # a closed surface stays closed
    with pytest.raises(InvalidOptionError, match="between 4 and 2561"):
        remesh(sphere, 3000, method)


def test_the_clustering_repair_closes_every_hole_it_opens():
    # vertex clustering folds a body's thin parts (fingers, toes) into non-manifold sheets; removing
    # those faces pinches holes that must be closed again, or the unseen copies are another surface
    body = hearshape.load(data_file("faust/tr_reg_000.off"))
    for n in (1000, 500, 200):
        coarse = remesh(body, n, "open3d-clustering")
        assert not mesh_problems(coarse) and len(coarse.boundary_edges()) == 0, n
    # the face keeps about its own boundary (open3d's output has 1.01x of it at 1000 vertices)
    face = hearshape.load(data_file("coma/flame_template.obj"))
    assert abs(surface_gap(remesh(face, 1000, "open3d-clustering"), face)["boundary_ratio"] - 1) < 0.1


def test_closing_holes_that_meet_at_a_vertex():
    from hearshape.remesh import _close_opened_holes

    sphere = icosphere(3)
    f = sphere.faces
    # two faces that share only vertex 0, and the face beside one of them: two holes pinched at vertex 0
    at0 = np.flatnonzero((f == 0).any(axis=1))
    first = f[at0[0]]
    apart = next(i for i in at0[1:] if len(set(f[i]) & set(first)) == 1)
    beside = next(i for i in range(len(f)) if i not in at0 and len(set(f[i]) & set(f[apart])) == 2)
    keep = np.ones(len(f), dtype=bool)
    keep[[at0[0], apart, beside]] = False
    v, closed = _close_opened_holes(sphere.verts, f[keep], sphere)
    mesh = Mesh(v, closed)
    assert len(Mesh(sphere.verts, f[keep]).boundary_edges()) == 7
    assert not mesh_problems(mesh) and len(mesh.boundary_edges()) == 0
    assert len(v) == len(sphere.verts) + 1  # a triangle for the 3-edge hole, a fan for the 4-edge one
    # a hole that opens onto the surface's own boundary is closed back to that boundary
    cap = Mesh(sphere.verts, np.delete(f, at0, axis=0))  # the sphere with a hole around vertex 0
    rim = {tuple(e) for e in np.sort(cap.boundary_edges(), axis=1).tolist()}

    def rim_points(m: Mesh) -> set:
        return {frozenset(map(tuple, m.verts[e].round(9).tolist())) for e in m.boundary_edges()}

    on_rim = next(i for i, t in enumerate(cap.faces.tolist())
                  if any(tuple(sorted(e)) in rim for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))))
    v, closed = _close_opened_holes(cap.verts, np.delete(cap.faces, on_rim, axis=0), cap)
    again = hearshape.repair(Mesh(v, closed))  # vertex 0 has no face left
    assert not mesh_problems(again)
    assert len(rim) == 5 and rim_points(again) == rim_points(cap)


def test_remesh_refuses_an_unknown_method_and_names_the_known_ones():
    import typing

    from hearshape.plugins.tasks.pointclouds import Remesh

    with pytest.raises(InvalidOptionError, match="open3d-quadric"):
        remesh(icosphere(2), 50, "isotropic")
    # the command line offers every remesher there is
    assert set(typing.get_args(typing.get_type_hints(Remesh.__init__)["method"])) == set(REMESHERS)
    assert set(UNSEEN) < set(REMESHERS) and not (set(IN_HOUSE) | set(PER_SHAPE)) & set(UNSEEN)


def test_remesh_family_searches_once_and_fits_every_shape():
    sphere = icosphere(3)
    family = [Mesh(sphere.verts * [1 + 0.1 * i, 1, 1 - 0.05 * i], sphere.faces) for i in range(4)]
    for method in ("open3d-quadric", "open3d-clustering", "hearshape", "hearshape-isotropic", "hearshape-quadric"):
        out = remesh_family(family, 200, method)
        assert len(out) == 4 and all(abs(len(m.verts) - 200) <= 20 and not mesh_problems(m) for m in out)
        # each copy is the remesh of its own shape: it spans that shape's extent
        assert np.allclose([np.ptp(m.verts[:, 0]) for m in out], [np.ptp(f.verts[:, 0]) for f in family], rtol=0.05)


def test_quadric_decimates_each_shape_on_its_own_with_vertices_off_the_surface():
    sphere = icosphere(3)  # 642 vertices
    stretched = Mesh(sphere.verts * [1.6, 1, 0.7], sphere.faces)
    out = quadric(stretched, 200)
    assert abs(len(out.verts) - 200) <= 20 and not mesh_problems(out)
    assert np.array_equal(out.faces, quadric(stretched, 200).faces)  # deterministic
    # its own connectivity, not the sphere's decimation carried over
    assert not np.array_equal(out.faces, quadric(sphere, 200).faces)
    # the new vertices sit at the quadric optimum, off the input's surface: outside the ellipsoid that the
    # input's vertices lie on, where decimate puts them back on the input's faces, its chords
    def level(m):
        return ((m.verts / [1.6, 1, 0.7]) ** 2).sum(axis=1)

    assert (level(out) > 1 + 1e-4).mean() > 0.2
    assert level(decimate(stretched, 200).apply(stretched.verts)).max() < 1 + 1e-9
    with pytest.raises(InvalidOptionError, match="between 4 and 641"):
        quadric(sphere, 642)


def test_test_copies_from_unseen_remeshers_are_permuted_moved_and_isospectral_enough(tmp_path):
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    hearshape.save(tmp_path / "t.ply", icosphere(3))
    data = SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, n_train_remeshes=0, **SMALL)
    c = data.collection
    assert sorted(c.test_unseen) == sorted(UNSEEN)
    for name, copies in c.test_unseen.items():
        assert sorted(copies) == ["200", "500"] and all(len(m) == 2 for m in copies.values())
        m = copies["500"][0]
        full = Mesh(c.test[0], c.faces)
        # moved: the centroid is elsewhere (the spectrum, below, cannot see the move)
        assert np.linalg.norm(m.verts.mean(0) - full.verts.mean(0)) > 0.05
        lam, lam_full = (hearshape.spectrum(x, "LinearFEM", k=6).eigenvalues for x in (m, full))
        assert np.allclose(lam[1:], lam_full[1:], rtol=0.1)
    data.setup("test")
    assert {"test_open3d-quadric@500", "test_open3d-clustering@200"} <= set(data.evals)
    none = SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, test_remeshers=[], **SMALL)
    assert not none.collection.test_unseen
    with pytest.raises(InvalidOptionError, match="test_remeshers"):
        SyntheticShapes(test_remeshers=["hearshape"], **SMALL)


def test_the_remeshed_copies_show_their_progress(tmp_path, monkeypatch):
    """Making the copies takes half a minute on the CoMA face before the spectra's bar: it has a bar of
    its own (on a terminal), one step per training connectivity, test resolution and unseen remesher's
    resolution, and it ends full."""
    import sys

    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    bars = []

    class Bar:
        def __init__(self, total, enabled, desc="spectra", unit="shape"):
            self.total, self.desc, self.n = total, desc, 0
            bars.append(self)

        def update(self, n=1):
            self.n += n

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(sys.modules["hearshape.spectrum"], "_progress", Bar)
    hearshape.save(tmp_path / "t.ply", icosphere(3))
    SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, n_train_remeshes=3, **SMALL).collection
    copies = [b for b in bars if b.desc == "remeshed copies"]
    assert len(copies) == 1 and copies[0].total == 3 + 3 + 2 * 3 and copies[0].n == copies[0].total, [(b.desc, b.total, b.n) for b in bars]
    del bars[:]  # each shape decimated on its own: the bar still ends full
    SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, n_train_remeshes=2, train_remeshers=["hearshape-quadric"],
                    test_remeshers=[], **SMALL).collection
    assert [(b.total, b.n) for b in bars if b.desc == "remeshed copies"] == [(2 + 3, 2 + 3)]


def test_jittered_training_copies_stay_valid_and_move(tmp_path):
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    hearshape.save(tmp_path / "t.ply", icosphere(3))
    kw = dict(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, n_train_remeshes=2, test_remeshers=[], **SMALL)
    plain, jittered = SyntheticShapes(remesh_jitter=0.0, **kw).collection, SyntheticShapes(remesh_jitter=0.3, **kw).collection
    moved = [np.abs(a.verts - b.verts).max() for a, b in zip(plain.train_alt, jittered.train_alt)]
    assert all(not mesh_problems(m) for m in jittered.train_alt) and max(moved) > 0
    with pytest.raises(InvalidOptionError, match="remesh_jitter"):
        SyntheticShapes(remesh_jitter=-1, **kw)


def test_template_datasets_get_remeshed_copies_below_their_vertex_count(tmp_path):
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    hearshape.save(tmp_path / "t.ply", icosphere(3))  # 642 vertices: copies at 500 and 200, none at 1000
    data = SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, n_train_remeshes=2, **SMALL)
    c = data.collection
    assert sorted(c.test_remeshed) == ["200", "500"]
    assert all(len(m) == 2 for m in c.test_remeshed.values())
    assert len(c.train_alt) == 6 and all(200 <= len(m.verts) < 642 for m in c.train_alt)
    off = SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, remesh=False, **SMALL)
    assert not off.collection.test_remeshed and not off.collection.train_alt
    # the training copies' counts span remesh_min to remesh_max
    low = SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, n_train_remeshes=3, remesh_min=60,
                          remesh_max=150, test_remeshers=[], **SMALL).collection
    assert all(55 <= len(m.verts) <= 160 for m in low.train_alt), [len(m.verts) for m in low.train_alt]
    for bad, match in (({"remesh_min": 2}, "remesh_min should be an integer of at least 4, got 2"),
                       ({"remesh_min": 300, "remesh_max": 250}, "remesh_max should be at least remesh_min \\(300\\), got 250")):
        with pytest.raises(InvalidOptionError, match=match):
            SyntheticShapes(template=str(tmp_path / "t.ply"), n_train=6, n_test=2, **bad, **SMALL)


def test_training_copies_come_from_each_named_kind_of_remesher_in_turn(tmp_path, monkeypatch):
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    hearshape.save(tmp_path / "t.ply", icosphere(3))
    kw = dict(template=str(tmp_path / "t.ply"), n_train=12, n_test=2, n_train_remeshes=4, remesh_jitter=0.0,
              test_remeshers=[], **SMALL)
    one = SyntheticShapes(train_remeshers=["hearshape"], **kw).collection.train_alt
    two = SyntheticShapes(train_remeshers=["hearshape", "hearshape-isotropic"], **kw).collection.train_alt
    # the same targets; half of the connectivities are now even-edged
    spread_one = sorted({round(_edge_spread(m), 6) for m in one})
    spread_two = sorted({round(_edge_spread(m), 6) for m in two})
    assert len(spread_two) >= 2 and spread_two[0] < 0.6 * spread_one[0]
    assert all(not mesh_problems(m) for m in two)
    # val_fraction 0 holds no shape out (it held one out all the same)
    none_out = SyntheticShapes(train_remeshers=["hearshape"], val_fraction=0, **kw)
    none_out.setup("fit")
    assert len(none_out._val_idx) == 0 and len(none_out._train_idx) == 12
    # the test copies by hearshape's decimation are seen only where training's copies include it
    assert SyntheticShapes(train_remeshers=["hearshape"], **kw).collection.seen_remeshers == ["hearshape decimation"]
    alone = SyntheticShapes(train_remeshers=["hearshape-isotropic"], **kw).collection
    assert alone.test_remeshed and not alone.test_remeshed_seen and alone.seen_remeshers == []
    # where one of hearshape's remeshers cannot remesh a template, its connectivities come from the other, with a warning
    def refuse(template, n):
        raise InvalidShapeError("cannot")

    for refused, other in (("hearshape-isotropic", "hearshape"), ("hearshape", "hearshape-isotropic")):
        with monkeypatch.context() as m:
            m.setitem(hearshape.remesh.IN_HOUSE, refused, refuse)
            with pytest.warns(UserWarning, match=f"cannot; this connectivity comes from the '{other}' remesher instead"):
                fallback = SyntheticShapes(train_remeshers=["hearshape", "hearshape-isotropic"], **kw).collection.train_alt
        spread = sorted({round(_edge_spread(m), 6) for m in fallback})
        if other == "hearshape":  # the same decimations as the one-kind copies
            assert spread == spread_one
        else:  # every connectivity even-edged
            assert len(spread) >= 2 and spread[-1] < 0.6 * spread_one[0]
    monkeypatch.setitem(hearshape.remesh.IN_HOUSE, "hearshape", refuse)
    monkeypatch.setitem(hearshape.remesh.IN_HOUSE, "hearshape-isotropic", refuse)
    with pytest.raises(InvalidShapeError, match="cannot"):
        SyntheticShapes(train_remeshers=["hearshape"], **kw).collection
    with pytest.raises(InvalidOptionError, match="train_remeshers should name one or more of"):
        SyntheticShapes(train_remeshers=["open3d-quadric"], **kw)
    with pytest.raises(InvalidOptionError, match="remeshers of other libraries"):
        SyntheticShapes(**{**kw, "test_remeshers": ["hearshape-isotropic"]})


@pytest.mark.parametrize("relative, n", [("faust/tr_reg_000.off", 200), ("smal/horse.off", 200), ("animals/lion-00.off", 500)])
def test_quadric_reaches_targets_where_every_plain_setting_leaves_non_manifold_edges(relative, n, monkeypatch):
    # on these real meshes every aggressiveness and target shift of fast_simplification alone leaves
    # non-manifold edges or a sliver (the remeshers benchmark of 2026-12-24): the two stages and the repair reach them
    from hearshape.remesh import _collapse_search, _is_domain

    mesh = hearshape.load(data_file(relative))
    n_components = int(mesh.components().max()) + 1

    def clean(m):
        return _is_domain(m, n_components)

    def no_repair(v, f):
        raise InvalidShapeError("no repair")

    with monkeypatch.context() as m:  # the plain settings on the mesh itself: no second stage, no repair
        m.setattr(hearshape.remesh, "_manifold", no_repair)
        assert _collapse_search(mesh, n, lambda v, f: Mesh(v, f) if clean(Mesh(v, f)) else None) is None
    out = quadric(mesh, n)
    assert abs(len(out.verts) - n) <= 0.1 * n and clean(out)
    assert surface_gap(out, mesh)["area_ratio"] > 0.95


def test_training_copies_of_a_per_shape_remesher_each_have_their_own_connectivity(tmp_path, monkeypatch):
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    hearshape.save(tmp_path / "t.ply", icosphere(3))
    kw = dict(template=str(tmp_path / "t.ply"), n_train=12, n_test=2, n_train_remeshes=2, remesh_jitter=0.0,
              test_remeshers=[], **SMALL)
    carried = SyntheticShapes(train_remeshers=["hearshape"], **kw).collection.train_alt
    each = SyntheticShapes(train_remeshers=["hearshape-quadric"], **kw).collection
    # the same two targets, but a connectivity per shape instead of two for all
    assert len({m.faces.tobytes() for m in carried}) <= 2
    assert len({m.faces.tobytes() for m in each.train_alt}) > 2
    assert all(not mesh_problems(m) for m in each.train_alt)
    assert sorted({len(m.verts) // 40 for m in each.train_alt}) == sorted({len(m.verts) // 40 for m in carried})
    # a shape its remesher cannot decimate gets the template's decimation at that target, with one warning a target
    def refuse(mesh, n):
        raise InvalidShapeError("cannot")

    monkeypatch.setitem(hearshape.remesh.PER_SHAPE, "hearshape-quadric", refuse)
    with pytest.warns(UserWarning, match="cannot; this connectivity comes from the 'hearshape' remesher instead") as caught:
        fallback = SyntheticShapes(train_remeshers=["hearshape-quadric"], **kw).collection.train_alt
    assert len([w for w in caught if "cannot" in str(w.message)]) <= 2
    assert [m.faces.tobytes() for m in fallback] == [m.faces.tobytes() for m in carried]
    with pytest.raises(InvalidOptionError, match="remeshers of other libraries"):
        SyntheticShapes(**{**kw, "test_remeshers": ["hearshape-quadric"]})


def test_synthetic_template_units(tmp_path):
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    small = Mesh(icosphere(2).verts * 0.1 + [1, 2, 3], icosphere(2).faces)
    hearshape.save(tmp_path / "t.ply", small)
    kw = dict(template=str(tmp_path / "t.ply"), n_train=4, n_test=2, remesh=False, **SMALL)
    unit = SyntheticShapes(units="unit", **kw).collection.train
    metres = SyntheticShapes(units="template", **kw).collection.train
    assert np.allclose(metres, unit * 0.1 + [1, 2, 3])
    with pytest.raises(InvalidOptionError, match="units should be"):
        SyntheticShapes(units="cm", **kw)


# -- CoMA ------------------------------------------------------------------------------------------


def test_coma_reads_the_official_layout(tmp_path):
    from hearshape.plugins.datasets.coma import EYELESS_VERTICES, CoMA

    base = write_coma(tmp_path / "coma")
    data = CoMA(str(tmp_path / "coma"), remesh=False, **SMALL)
    assert data.n_vertices == EYELESS_VERTICES == 3931
    c = data.collection
    # every 10th of 12 frames: frames 0 and 10 of 2 expressions, per subject; the last subject held out
    assert c.train.shape == (8, 3931, 3) and c.test.shape == (4, 3931, 3)
    assert all("FaceTalk_C" in n for n in c.names["test"]) and not any("FaceTalk_C" in n for n in c.names["train"])
    assert np.array_equal(c.faces, base.faces[(base.faces < 3931).all(axis=1)])
    assert c.train_points.shape == (8, 786, 3)  # 20% of the vertices
    held = CoMA(str(tmp_path / "coma"), test_subject="FaceTalk_A", frame_step=5, remesh=False, **SMALL).collection
    assert held.test.shape[0] == 2 * 3 and held.train.shape[0] == 2 * 2 * 3
    data.setup("fit")
    assert data.evals["train"].shape == (8, 6)
    with pytest.raises(InvalidOptionError, match="test_subject 'nobody' is not among"):
        CoMA(str(tmp_path / "coma"), test_subject="nobody", **SMALL).collection


def test_coma_eye_removal_matches_the_papers_topology():
    from hearshape.plugins.datasets.coma import remove_eyes

    paper = hearshape.load(data_file("coma/pose.mat"))
    for name in ("coma/flame_template.obj", "coma/flame_sample.ply"):
        eyeless = remove_eyes(hearshape.load(data_file(name)))
        assert len(eyeless.verts) == 3931 and np.array_equal(eyeless.faces, paper.faces)
        assert eyeless.components().max() == 0 and len(eyeless.boundary_edges()) == 62


def test_coma_errors_name_the_file(tmp_path):
    from hearshape.plugins.datasets.coma import CoMA

    base = write_coma(tmp_path / "coma", frames=1)
    bad = tmp_path / "coma" / "FaceTalk_B" / "bareteeth" / "bareteeth.000000.ply"
    hearshape.save(bad, icosphere(2), overwrite=True)
    with pytest.raises(InvalidShapeError, match=r"bareteeth.000000.ply: a CoMA/FLAME mesh has 5023 vertices, got 162$"):
        CoMA(str(tmp_path / "coma"), **SMALL).collection
    from hearshape.plugins.datasets.coma import remove_eyes

    eyeless = hearshape.Mesh(np.zeros((3931, 3)), np.array([[0, 1, 2]]))  # frames already without the eyeballs: the way out
    with pytest.raises(InvalidShapeError, match=r"got 3931; with 3931 it looks eyeless already: pass remove_eyes=False "
                                                r"\(CLI: --data.remove_eyes false\)"):
        remove_eyes(eyeless, "f.ply")
    v = base.verts.copy()
    v[7] = np.nan
    lines = ["ply", "format ascii 1.0", f"element vertex {len(v)}", "property float x", "property float y",
             "property float z", f"element face {len(base.faces)}", "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(map(str, p)) for p in v] + ["3 " + " ".join(map(str, f)) for f in base.faces]
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(InvalidShapeError, match=r"bareteeth.000000.ply: .*(NaN|finite)"):
        CoMA(str(tmp_path / "coma"), **SMALL).collection
    with pytest.raises(ShapeIOError, match="expected at least 2"):
        CoMA(str(tmp_path / "coma" / "FaceTalk_A"), **SMALL).collection
    with pytest.raises(ShapeIOError, match="is not a folder"):
        CoMA(str(tmp_path / "nowhere"), **SMALL).collection


# -- SMAL ------------------------------------------------------------------------------------------


def test_smal_linear_blend_skinning():
    from hearshape.plugins.datasets.smal import SMALModel

    sphere = icosphere(2)
    a = smal_arrays(sphere)
    a["J_regressor"] = a["J_regressor"].toarray()
    model = SMALModel({k: np.asarray(v, dtype=float) for k, v in a.items() if k not in ("bs_style", "bs_type")})
    J = model.n_joints
    assert np.allclose(model(np.zeros(5), np.zeros((J, 3))), sphere.verts)  # rest shape
    betas = np.array([1.0, 0, 0, 0, 0])
    assert np.allclose(model(betas, np.zeros((J, 3))), sphere.verts + a["shapedirs"][:, :, 0])
    # a root rotation turns the whole animal rigidly about the root joint
    pose = np.zeros((J, 3))
    pose[0] = [0, 0, np.pi / 2]
    out = model(np.zeros(5), pose)
    root = a["J_regressor"][0] @ sphere.verts
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    assert np.allclose(out, (sphere.verts - root) @ R.T + root, atol=1e-9)


def test_smal_samples_families_from_published_style_files(tmp_path):
    from hearshape.plugins.datasets.smal import SMAL

    a = smal_arrays(icosphere(2))
    _write_chumpy_pickle(tmp_path / "smal_CVPR2017.pkl", a)
    rng = np.random.default_rng(1)
    means = rng.standard_normal((5, 5))
    cov = np.stack([0.01 * np.eye(5)] * 5)
    (tmp_path / "smal_CVPR2017_data.pkl").write_bytes(pickle.dumps({"cluster_means": means, "cluster_cov": cov, "toys_betas": means}, protocol=2))
    data = SMAL(str(tmp_path / "smal_CVPR2017.pkl"), data_path=str(tmp_path / "smal_CVPR2017_data.pkl"),
                n_shapes=20, test_fraction=0.25, remesh=False, **SMALL)
    assert data.n_vertices == 162
    c = data.collection
    assert c.train.shape == (15, 162, 3) and c.test.shape == (5, 162, 3)  # one test animal per family
    assert np.isfinite(c.train).all() and np.array_equal(c.faces, icosphere(2).faces)
    # the same model from an .npz with the same keys gives the same animals
    np.savez(tmp_path / "smal.npz", **{k: (v.toarray() if sparse.issparse(v) else v) for k, v in a.items() if k in
                                       ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "kintree_table", "weights")})
    same = SMAL(str(tmp_path / "smal.npz"), data_path=str(tmp_path / "smal_CVPR2017_data.pkl"), n_shapes=20,
                test_fraction=0.25, remesh=False, **SMALL).collection
    assert np.allclose(same.train, c.train)
    data.setup("fit")
    assert data.evals["train"].shape == (15, 6)


def test_smal_errors_name_the_file_and_key(tmp_path):
    from hearshape.plugins.datasets.smal import SMAL

    a = smal_arrays(icosphere(2))
    del a["posedirs"]
    (tmp_path / "m.pkl").write_bytes(pickle.dumps(a))
    with pytest.raises(ShapeIOError, match=r"m.pkl lacks \['posedirs'\]"):
        SMAL(str(tmp_path / "m.pkl"), **SMALL).n_vertices
    a = smal_arrays(icosphere(2))
    a["weights"] = a["weights"][:100]
    (tmp_path / "w.pkl").write_bytes(pickle.dumps(a))
    with pytest.raises(InvalidShapeError, match=r"w.pkl: 'weights' should have shape \(162, 4\)"):
        SMAL(str(tmp_path / "w.pkl"), **SMALL).n_vertices
    a = smal_arrays(icosphere(2))
    a["v_template"] = a["v_template"].copy()
    a["v_template"][3] = np.inf
    (tmp_path / "n.pkl").write_bytes(pickle.dumps(a))
    with pytest.raises(InvalidShapeError, match=r"n.pkl: 'v_template' holds NaN or inf"):
        SMAL(str(tmp_path / "n.pkl"), **SMALL).n_vertices
    with pytest.raises(ShapeIOError, match=r"missing.pkl is not a file \(the model_path option: point it at your copy, CLI --data.model_path PATH\)"):
        SMAL(str(tmp_path / "missing.pkl"), **SMALL).n_vertices
    (tmp_path / "ok.pkl").write_bytes(pickle.dumps(smal_arrays(icosphere(2))))
    with pytest.raises(InvalidOptionError, match="n_betas should be between 1 and the model's 5, got 9"):
        SMAL(str(tmp_path / "ok.pkl"), n_betas=9, **SMALL).collection
    (tmp_path / "junk.pkl").write_bytes(b"not a pickle")
    with pytest.raises(ShapeIOError, match=r"could not read .*junk.pkl \(expected a SMAL file, .pkl as published or .npz, holding v_template, f,"):
        SMAL(str(tmp_path / "junk.pkl"), **SMALL).n_vertices
    hearshape.save(tmp_path / "horse.off", icosphere(1))  # a mesh where the model goes
    with pytest.raises(ShapeIOError, match=r"horse.off: expected a SMAL file, .pkl as published or .npz, holding .*; got a .off file$"):
        SMAL(str(tmp_path / "horse.off"), **SMALL).n_vertices


# -- ShapeNet --------------------------------------------------------------------------------------


def test_shapenet_folder_gives_point_samples_and_per_mesh_spectra(tmp_path):
    from hearshape.plugins.datasets.shapenet import ShapeNet

    write_shapenet(tmp_path / "sn")
    data = ShapeNet(str(tmp_path / "sn"), n_points=64, n_target=128, test_fraction=0.25, **SMALL)
    assert data.n_vertices == 128
    c = data.collection
    assert c.train.shape == (6, 128, 3) and c.test.shape == (2, 128, 3) and c.test_points.shape == (2, 64, 3)
    assert len(c.faces) == 0 and len({len(m.verts) for m in c.train_meshes}) == 6  # every mesh its own connectivity
    data.setup("fit")
    own = hearshape.spectrum(c.test_meshes[0], "LinearFEM", k=6).eigenvalues
    assert np.allclose(data.evals["test"][0], own)
    only = ShapeNet(str(tmp_path / "sn"), categories=["bowl"], n_points=64, n_target=128, **SMALL).collection
    assert len(only.train) + len(only.test) == 4
    with pytest.raises(InvalidOptionError, match=r"categories \['chair'\] are not under"):
        ShapeNet(str(tmp_path / "sn"), categories=["chair"], **SMALL).collection


def test_shapenet_bad_mesh_is_named(tmp_path):
    from hearshape.plugins.datasets.shapenet import ShapeNet

    write_shapenet(tmp_path / "sn")
    s = icosphere(1)
    hearshape.save(tmp_path / "sn" / "bowl" / "broken.off", Mesh(np.r_[s.verts, [[5.0, 5, 5]]], s.faces))
    data = ShapeNet(str(tmp_path / "sn"), n_points=64, n_target=128, **SMALL)
    with pytest.raises(InvalidShapeError, match=r"broken.off: mesh has 1 unreferenced .* or --data.init_args.repair true"):
        data.setup("fit")
    # the option the message names: repaired as it is read, nothing else changes
    fixed = ShapeNet(str(tmp_path / "sn"), n_points=64, n_target=128, repair=True, **SMALL)
    fixed.setup("fit")
    names = fixed.collection.names["train"] + fixed.collection.names["test"]
    meshes = fixed.collection.train_meshes + fixed.collection.test_meshes
    broken = meshes[next(i for i, n in enumerate(names) if n.endswith("broken.off"))]
    assert len(broken.verts) == len(s.verts)
    # two pieces: refused by default, the largest kept when asked
    hearshape.save(tmp_path / "sn" / "bowl" / "broken.off", Mesh(np.r_[s.verts, s.verts * 0.1 + 5], np.r_[s.faces, s.faces + len(s.verts)]),
                   overwrite=True)
    with pytest.raises(InvalidShapeError, match=r"broken.off: mesh has 2 connected components.*--data.init_args.components largest"):
        ShapeNet(str(tmp_path / "sn"), n_points=64, n_target=128, **SMALL).collection
    two = ShapeNet(str(tmp_path / "sn"), n_points=64, n_target=128, components="largest", **SMALL).collection
    assert sum(len(m.verts) == len(s.verts) for m in two.train_meshes + two.test_meshes) >= 1
    with pytest.raises(InvalidOptionError, match="repair should be true or false"):
        ShapeNet(str(tmp_path / "sn"), repair="yes", **SMALL)


# spectra under DDP: tests/test_distributed.py runs two gloo processes


def test_procrustes_undoes_rigid_and_similarity_motions():
    from hearshape.align import align_collection, procrustes
    from hearshape.data import random_rotation

    rng = np.random.default_rng(0)
    s = icosphere(2).verts
    family = np.stack([s * (1 + 0.2 * rng.random(3)) for _ in range(8)])
    moved = np.stack([3.0 * x @ random_rotation(rng, "so3").T + rng.normal(size=3) for x in family])
    a, _, _ = align_collection(family, "rigid")
    b, _, _ = align_collection(moved / 3.0, "rigid")
    t = procrustes(b[0], a[0], "rigid")  # the two aligned collections differ by one rigid motion at most
    assert np.abs(np.stack([t(x) for x in b]) - a).max() < 1e-8
    a_sim, _, _ = align_collection(family, "similarity")
    c, _, _ = align_collection(moved, "similarity")  # the factor 3 too is undone, up to one similarity
    t = procrustes(c[0], a_sim[0], "similarity")
    assert np.abs(np.stack([t(x) for x in c]) - a_sim).max() < 1e-8
    mirrored = family[0] * [-1, 1, 1]
    assert np.abs(procrustes(mirrored, family[0], "rigid")(mirrored) - family[0]).max() > 0.1  # no reflections
    with pytest.raises(InvalidOptionError, match="align should be one of"):
        procrustes(s, s, "affine")


def _still_and_moved(root, s: Mesh, *, n: int, n_test: int, bump: float, seed: int) -> None:
    """Folders ``still`` and ``moved`` under ``root``: the same ``n`` deformations of ``s`` (the last
    ``n_test`` named ``*_test``), in one pose, and each under a random rigid motion."""
    from hearshape.data import random_rotation

    rng = np.random.default_rng(seed)
    for folder, move in (("still", False), ("moved", True)):
        (root / folder).mkdir()
        for i in range(n):
            v = s.verts * (1 + bump * np.sin(i + 2 * s.verts[:, :1]))
            if move:
                v = v @ random_rotation(rng, "so3").T + rng.normal(size=3)
            hearshape.save(root / folder / f"shape_{i}{'_test' if i >= n - n_test else ''}.ply", Mesh(v, s.faces))


def test_mesh_folder_aligns_a_collection_in_any_pose(tmp_path):
    """The same shapes under random rigid motions give, after align='rigid', the aligned collection of the
    unmoved folder (up to one rigid motion), and the same spectra; align='none' keeps the motions."""
    from hearshape.align import procrustes
    from hearshape.plugins.datasets.mesh_folder import MeshFolder

    s = icosphere(2)
    _still_and_moved(tmp_path, s, n=6, n_test=2, bump=0.15, seed=1)
    kw = dict(SMALL, remesh=False)
    still = MeshFolder(str(tmp_path / "still"), n_points=50, **kw).collection
    moved = MeshFolder(str(tmp_path / "moved"), n_points=50, **kw).collection
    t = procrustes(moved.train[0], still.train[0], "rigid")
    for part in ("train", "test"):
        a, b = getattr(still, part), getattr(moved, part)
        assert np.abs(np.stack([t(x) for x in b]) - a).max() < 1e-6, part
    assert np.allclose(moved.train.mean((0, 1)), 0, atol=1e-9)  # the aligned frame: centroid at the origin
    raw = MeshFolder(str(tmp_path / "moved"), n_points=50, align="none", **kw).collection
    assert np.abs(raw.train - moved.train).max() > 0.5
    data = MeshFolder(str(tmp_path / "moved"), n_points=50, **kw)
    data.setup("fit")
    own = hearshape.spectrum(hearshape.load(tmp_path / "moved" / "shape_0.ply"), "LinearFEM", k=6).eigenvalues
    assert np.allclose(data.evals["train"][0], own, rtol=1e-8)  # rigid alignment leaves spectra as they were


def test_a_folder_that_mixes_units_is_warned_of_by_name(tmp_path, caplog):
    """A template folder with a few shapes in millimetres among metres trained on without a word (a
    model 27x worse than the nearest neighbour); the shapes an order of magnitude off the median size
    are named, and a folder of one unit is not warned of."""
    from hearshape.plugins.datasets.mesh_folder import MeshFolder

    s = icosphere(2)
    for i in range(8):
        v = s.verts * (1 + 0.1 * np.sin(i + s.verts[:, :1])) * (1000 if i in (2, 5) else 1)
        hearshape.save(tmp_path / f"shape_{i}{'_test' if i >= 6 else ''}.ply", Mesh(v, s.faces))
    kw = dict(SMALL, remesh=False)
    with caplog.at_level("WARNING"):
        MeshFolder(str(tmp_path), n_points=50, **kw).collection
    said = [r.getMessage() for r in caplog.records if "order of magnitude" in r.getMessage()]
    assert len(said) == 1 and "2 of 8 shapes" in said[0] and re.search(r"shape_2.ply 10\d\dx", said[0]) and "shape_5.ply" in said[0], said
    for i in (2, 5):
        hearshape.save(tmp_path / f"shape_{i}.ply", Mesh(s.verts * 3, s.faces), overwrite=True)  # 3x: a bigger shape, one unit
    caplog.clear()
    with caplog.at_level("WARNING"):
        MeshFolder(str(tmp_path), n_points=50, **kw).collection
    assert not [r for r in caplog.records if "order of magnitude" in r.getMessage()]


def test_a_template_below_remesh_min_says_it_gets_no_copies_and_the_report_no_broken_table(tmp_path, caplog):
    """A 162-vertex template lost every remeshed copy without a word (alt_fraction had no effect), and
    the report drew a by-remesher table of empty columns."""
    from hearshape.evaluate import _unseen_table
    from hearshape.plugins.datasets.mesh_folder import MeshFolder

    s = icosphere(2)
    for i in range(6):
        hearshape.save(tmp_path / f"shape_{i}{'_test' if i >= 4 else ''}.ply", Mesh(s.verts * (1 + 0.1 * i), s.faces))
    with caplog.at_level("WARNING"):
        c = MeshFolder(str(tmp_path), n_points=50, **dict(SMALL, test_remeshers=[])).collection
    said = [r.getMessage() for r in caplog.records if "remesh_min" in r.getMessage()]
    assert len(said) == 1 and "the template has 162 vertices, no more than remesh_min 200" in said[0], said
    assert not c.train_alt and not c.test_remeshed
    lines = _unseen_table({"shape_error": {"model": {"full": 1.0}, "nearest_neighbour": {"full": 2.0}},
                           "unseen": {"open3d-quadric": {"model": {}, "nearest_neighbour": {}, "surface": {}}}})
    assert lines[-1].startswith("By remesher: no remeshed test copies") and not any(line.startswith("|") for line in lines)


def test_point_inputs_turn_at_random_when_asked(tmp_path, caplog):
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    data = SyntheticShapes(n_train=24, n_test=4, rotate="so3", **SMALL)
    data.setup("fit")
    item = data.train_dataloader().dataset[0]
    pts = data.collection.train_points[data._train_idx[0]]
    assert not np.allclose(item["points"].numpy(), pts, atol=1e-4)
    # turned about their centre: the distances between points are kept
    d0 = np.linalg.norm(pts[:10, None] - pts[None, :10], axis=-1)
    d1 = np.linalg.norm(item["points"].numpy()[:10, None] - item["points"].numpy()[None, :10], axis=-1)
    assert np.allclose(d0, d1, atol=1e-4)
    val = data.val_dataloader().dataset[0]
    assert np.allclose(val["points"].numpy(), data.collection.train_points[data._val_idx[0]], atol=1e-6)
    # the confidence's reference point clouds come in the poses training shows the encoder: turned too
    ref = data.calibration_data(point_input=True)["heldout_points"]
    own = data.collection.train_points[data._val_idx]
    assert ref.shape == own.shape and not np.allclose(ref, own, atol=1e-4)
    assert np.allclose(ref.mean(axis=1), own.mean(axis=1), atol=1e-6)
    assert np.allclose(np.linalg.norm(ref - ref.mean(axis=1, keepdims=True), axis=2),
                       np.linalg.norm(own - own.mean(axis=1, keepdims=True), axis=2), atol=1e-6)
    assert "heldout_points" not in data.calibration_data(point_input=False)  # a dense model has no use for them
    with pytest.raises(InvalidOptionError, match="rotate should be one of"):
        SyntheticShapes(rotate="x", **SMALL)
    # a dense model trained on such data: the rotation does nothing for it, and it is told so
    import lightning as L

    from hearshape.autoencoder import SpectralAutoencoder

    dense = SpectralAutoencoder(data.n_vertices, k=data.k)
    trainer = L.Trainer(max_steps=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, limit_val_batches=0)
    with caplog.at_level("WARNING"):
        trainer.fit(dense, datamodule=data)
    assert "rotate 'so3' turns the point encoder's inputs, and this model has none" in caplog.text


def test_point_inputs_from_surface_samples_or_scans():
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    kw = dict(SMALL, n_train=10, n_test=3, remesh=False)
    own = SyntheticShapes(**kw).collection
    for how in ("poisson_disk", "scan"):
        c = SyntheticShapes(point_sampling=how, scan_views=1, scan_noise=0.002, **kw).collection
        assert c.train_points.shape == own.train_points.shape and c.test_points.shape == own.test_points.shape
        assert not np.allclose(c.train_points, own.train_points)
        from scipy.spatial import cKDTree

        shape = own.train[0]
        near = cKDTree(c.train_points[0]).query(shape)[0] < 0.15 * np.ptp(shape, axis=0).max()
        if how == "scan":  # one view sees one side of the closed shape; samples cover all of it
            assert 0.2 < near.mean() < 0.7, near.mean()
        else:
            assert near.mean() > 0.95, near.mean()
    mixed = SyntheticShapes(point_sampling="mixed", scan_views=3, **kw).collection
    assert mixed.train_points.shape == own.train_points.shape and np.all(np.isfinite(mixed.train_points))
    with pytest.raises(InvalidOptionError, match="point_sampling should be one of"):
        SyntheticShapes(point_sampling="lidar", **kw)


def test_several_point_inputs_per_training_shape_a_fresh_pick_each_batch():
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    kw = dict(SMALL, n_train=10, n_test=3, remesh=False, point_sampling="mixed", scan_views=2)
    one = SyntheticShapes(**kw).collection
    assert one.train_point_pool is None
    data = SyntheticShapes(point_samples=4, **kw)
    data.setup("fit")
    c = data.collection
    n, N = one.train_points.shape[:2]
    assert c.train_point_pool.shape == (n, 4, N, 3)
    # the first draw is the one-draw dataset's input, so point_samples=1 configs repeat as before
    assert np.array_equal(c.train_point_pool[:, 0], one.train_points) and np.array_equal(c.train_points, one.train_points)
    assert np.array_equal(c.test_points, one.test_points)
    pool = c.train_point_pool[data._train_idx[0]]
    assert all(not np.allclose(pool[a], pool[b]) for a in range(4) for b in range(a))
    train = data.train_dataloader().dataset
    gaps = np.array([[np.abs(x - p).max() for p in pool] for x in (train[0]["points"].numpy() for _ in range(40))])
    assert gaps.min(axis=1).max() < 1e-6  # each pick is one of the shape's draws ...
    assert len(set(gaps.argmin(axis=1))) > 1  # ... and not always the same one
    val = data.val_dataloader().dataset
    assert np.array_equal(val[0]["points"].numpy(), val[0]["points"].numpy())
    assert np.allclose(val[0]["points"].numpy(), c.train_points[data._val_idx[0]], atol=1e-6)
    for bad in (0, 2.5, True):
        with pytest.raises(InvalidOptionError, match="point_samples should be a whole number of at least 1"):
            SyntheticShapes(point_samples=bad, **kw)


def test_synthetic_contours_are_one_sampling_of_a_family_with_resampled_copies(tmp_path):
    from hearshape.plugins.datasets.contours import SyntheticContours, resample

    data = SyntheticContours(n_train=20, n_test=4, n_points=64, resolutions=[32, 16], k=8, cache=str(tmp_path), spectra_workers=1)
    c = data.collection
    assert c.template_kind == "contour" and c.train.shape == (20, 64, 3) and np.all(c.train[..., 2] == 0)
    assert data.n_vertices == 64 and len(c.faces) == 0
    assert [len(m.points) for m in c.test_remeshed["16"]] == [16] * 4 and len(c.train_alt) == 20
    # a copy lies on its curve: every resampled point on the original polyline
    one = c.test_meshes[0].points
    dense = resample(one, 4000)
    assert np.abs(c.test_remeshed["32"][0].points[:, None] - dense[None]).sum(-1).min(1).max() < 5e-3
    data.setup("fit")
    assert data.evals["train"].shape == (20, 8) and np.all(np.diff(data.evals["train"], axis=1) >= 0)
    assert data.model_info()["template_kind"] == "contour"
    # no curve's mirror image is in the family: the spectra are mirror-blind, the family must not be
    train_t, _ = data.parameters()
    curves = data.generate(train_t)
    # a mirror through the x axis runs the curve the other way: its point j is the original's point -j
    mirrored = (curves * [1, -1])[:, (-np.arange(curves.shape[1])) % curves.shape[1]]
    assert np.min([np.abs(mirrored[i][None] - curves).max(axis=(1, 2)).min() for i in range(5)]) > 0.05
    with pytest.raises(InvalidOptionError, match="resolutions should be point counts"):
        SyntheticContours(n_points=32, resolutions=[40])
    with pytest.raises(InvalidOptionError, match="test_radius should be in"):
        SyntheticContours(test_radius=1.0)  # no training curve could lie twice that far from the held-out centre


def test_contour_folder_reads_polylines_and_flat_meshes_in_one_sampling(tmp_path):
    from hearshape.plugins.datasets.contours import ContourFolder
    from hearshape.plugins.discretizations.planar_domain import fill

    t = 2 * np.pi * np.arange(90) / 90
    rng = np.random.default_rng(0)
    for i in range(6):
        curve = np.stack([(1.2 + 0.1 * i) * np.cos(t), np.sin(t) * (1 + 0.1 * np.cos(3 * t))], axis=1)
        if i == 0:  # a flat triangulated shape: its boundary loop is the contour, clockwise here
            hearshape.save(tmp_path / "shape_0_test.ply", fill(hearshape.Contour(curve[::-1])))
        elif i % 2:
            np.save(tmp_path / f"shape_{i}.npy", curve + rng.normal(0, 1e-4, curve.shape))
        else:
            np.savetxt(tmp_path / f"shape_{i}.txt", curve)
    data = ContourFolder(str(tmp_path), n_points=48, resolutions=[24], k=6, cache=str(tmp_path / "cache"), spectra_workers=1)
    c = data.collection
    assert c.train.shape == (5, 48, 3) and c.test.shape == (1, 48, 3) and c.names["test"][0].endswith("shape_0_test.ply")
    for curve in np.concatenate([c.train, c.test])[..., :2]:  # counter-clockwise, evenly spaced
        area = 0.5 * np.sum(curve[:, 0] * np.roll(curve[:, 1], -1) - np.roll(curve[:, 0], -1) * curve[:, 1])
        seg = np.linalg.norm(np.roll(curve, -1, axis=0) - curve, axis=1)
        assert area > 0 and seg.std() < 0.05 * seg.mean()
    data.setup("fit")
    assert data.evals["test_24"].shape == (1, 6)
    (tmp_path / "broken.txt").write_text("1 2\n3 4\n")
    with pytest.raises(hearshape.InvalidShapeError, match="broken.txt"):
        ContourFolder(str(tmp_path), n_points=48, cache=False).collection
    (tmp_path / "broken.txt").unlink()
    with pytest.raises(InvalidOptionError, match="matches 0 of"):
        ContourFolder(str(tmp_path), test_pattern="*nothing*", n_points=48).collection
    with pytest.raises(hearshape.InvalidShapeError, match="expected n_points = 48"):
        ContourFolder(str(tmp_path), n_points=48, resample=False).collection


def test_a_folder_in_random_poses_left_unaligned_is_warned_of(tmp_path, caplog):
    """align: none on shapes in random poses trained without a word into a model that answers their
    average pose (rotated 80 degrees, 0.79x the size in a user's run); a registered family is not
    warned of."""
    from hearshape.plugins.datasets.mesh_folder import MeshFolder

    s = icosphere(2)
    s = Mesh(s.verts * [1.0, 0.6, 0.3], s.faces)  # no symmetry of the sphere's to hide a rotation
    _still_and_moved(tmp_path, s, n=8, n_test=2, bump=0.1, seed=2)
    for folder, warned in (("still", False), ("moved", True)):
        caplog.clear()
        with caplog.at_level("WARNING", logger="hearshape.data"):
            MeshFolder(str(tmp_path / folder), n_points=50, align="none", remesh=False, test_remeshers=[], **SMALL).collection
        said = [r.getMessage() for r in caplog.records if "different poses" in r.getMessage()]
        assert len(said) == int(warned), (folder, said)
    assert "and align is none" in said[0] and "align: rigid" in said[0], said
    with caplog.at_level("WARNING", logger="hearshape.data"):
        caplog.clear()
        MeshFolder(str(tmp_path / "moved"), n_points=50, remesh=False, test_remeshers=[], **SMALL).collection  # rigid, the default
    assert not [r for r in caplog.records if "different poses" in r.getMessage()]
