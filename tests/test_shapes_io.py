"""Shapes and files: every reader, the array contracts, and every bad input answered clearly."""

import numpy as np
import pytest
import scipy.io

import hearshape
from hearshape import Contour, InvalidShapeError, Mesh, PointCloud, ShapeIOError
from hearshape.shapes import mesh_problems
from hearshape.testing import icosphere

from conftest import data_file

SPHERE = icosphere(1)


@pytest.mark.parametrize("ext", [".ply", ".obj", ".off", ".stl", ".npz"])
def test_mesh_round_trip(tmp_path, ext):
    path = hearshape.save(tmp_path / f"s{ext}", SPHERE)
    back = hearshape.load(path)
    assert isinstance(back, Mesh)
    if ext == ".stl":  # STL stores triangles, not shared vertices: corners merged back into the same mesh
        assert back.area == pytest.approx(SPHERE.area, rel=1e-6)
        assert back.verts.shape == SPHERE.verts.shape and back.faces.shape == SPHERE.faces.shape
        assert hearshape.shapes.mesh_problems(back) == []
        same = {tuple(np.round(v, 5)) for v in back.verts} == {tuple(np.round(v, 5)) for v in SPHERE.verts}
        assert same
        np.testing.assert_allclose(hearshape.spectrum(back, "LinearFEM", k=5).eigenvalues,
                                   hearshape.spectrum(SPHERE, "LinearFEM", k=5).eigenvalues, rtol=1e-5)
    else:
        np.testing.assert_allclose(back.verts, SPHERE.verts, atol=1e-6)
        np.testing.assert_array_equal(back.faces, SPHERE.faces)


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_gltf_scene_with_seams_reads_as_one_mesh(tmp_path, ext):
    """A glTF exporter splits a vertex wherever its normals or texture coordinates differ: half of the
    sphere's faces here use copies of its vertices (a seam everywhere), and its node moves it. The
    reader places the mesh by its node and merges the copies back into the sphere's own vertices."""
    import trimesh

    n = len(SPHERE.verts)
    faces = SPHERE.faces.copy()
    faces[::2] += n  # every other face on the copies: read as it is, the mesh falls apart
    split = trimesh.Trimesh(np.vstack([SPHERE.verts, SPHERE.verts]), faces, process=False)
    scene = trimesh.Scene()
    scene.add_geometry(split, transform=trimesh.transformations.translation_matrix([1.0, 2.0, 3.0]))
    scene.export(str(tmp_path / f"s{ext}"))
    back = hearshape.load(tmp_path / f"s{ext}")
    assert isinstance(back, Mesh) and back.verts.shape == SPHERE.verts.shape and back.faces.shape == SPHERE.faces.shape
    assert mesh_problems(back) == []  # one closed surface again, no unreferenced copies
    np.testing.assert_allclose(back.verts.mean(axis=0), SPHERE.verts.mean(axis=0) + [1.0, 2.0, 3.0], atol=1e-6)
    np.testing.assert_allclose(hearshape.spectrum(back, "LinearFEM", k=5).eigenvalues,
                               hearshape.spectrum(SPHERE, "LinearFEM", k=5).eigenvalues, rtol=1e-5)


def test_gltf_of_points_and_of_nothing(tmp_path):
    import trimesh

    pts = np.random.default_rng(0).random((40, 3))
    trimesh.Scene(trimesh.PointCloud(pts)).export(str(tmp_path / "p.glb"))
    back = hearshape.load(tmp_path / "p.glb")
    assert isinstance(back, PointCloud)
    np.testing.assert_allclose(np.sort(back.points, axis=0), np.sort(pts, axis=0), atol=1e-6)
    (tmp_path / "junk.glb").write_bytes(b"glTF not really" * 4)
    with pytest.raises(ShapeIOError, match="junk.glb: cannot read as GLB"):
        hearshape.load(tmp_path / "junk.glb")


def test_save_refuses_to_overwrite(tmp_path):
    path = hearshape.save(tmp_path / "s.ply", SPHERE)
    before = path.read_bytes()
    with pytest.raises(ShapeIOError, match="exists; pass overwrite=True"):
        hearshape.save(path, Mesh(SPHERE.verts * 2, SPHERE.faces))
    assert path.read_bytes() == before
    hearshape.save(path, Mesh(SPHERE.verts * 2, SPHERE.faces), overwrite=True)
    assert path.read_bytes() != before
    (tmp_path / "d.ply").mkdir()
    with pytest.raises(ShapeIOError, match="d.ply is a folder; name a file"):
        hearshape.save(tmp_path / "d.ply", SPHERE, overwrite=True)
    assert (tmp_path / "d.ply").is_dir() and not list((tmp_path / "d.ply").iterdir())


def test_written_files_take_the_umask_or_the_replaced_files_mode(tmp_path):
    """Writes go through a private temporary file (mkstemp's 0600); what lands has the mode a new file
    gets under the user's umask, or the mode of the file it replaces, so outputs and a shared cache stay
    readable by whom the user's umask says."""
    import os
    import stat

    old = os.umask(0o027)
    try:
        path = hearshape.save(tmp_path / "s.ply", SPHERE)
        assert stat.S_IMODE(path.stat().st_mode) == 0o640
        os.chmod(path, 0o604)
        hearshape.save(path, SPHERE, overwrite=True)
        assert stat.S_IMODE(path.stat().st_mode) == 0o604
        from hearshape.task import Result

        folder = tmp_path / "many"
        Result("Recover", shapes={"a": SPHERE, "b": SPHERE}).save(folder)  # a folder of results: mkdtemp's 0700 before
        assert stat.S_IMODE(folder.stat().st_mode) == 0o750
        assert stat.S_IMODE((folder / "a.ply").stat().st_mode) == 0o640
        hearshape.spectrum(SPHERE, "LinearFEM", k=3)  # the umask is the process's, set back after reading
        assert os.umask(0o027) == 0o027
    finally:
        os.umask(old)


def test_point_clouds_and_contours_from_files(tmp_path):
    pts = np.random.default_rng(0).standard_normal((50, 3))
    hearshape.save(tmp_path / "p.ply", PointCloud(pts))
    assert isinstance(hearshape.load(tmp_path / "p.ply"), PointCloud)
    np.savetxt(tmp_path / "p.xyz", np.hstack([pts, np.ones((50, 3))]))  # with normals: first 3 columns
    np.testing.assert_allclose(hearshape.load(tmp_path / "p.xyz").points, pts)
    np.save(tmp_path / "p.npy", pts)
    assert isinstance(hearshape.load(tmp_path / "p.npy"), PointCloud)
    np.save(tmp_path / "c.npy", pts[:, :2])
    assert isinstance(hearshape.load(tmp_path / "c.npy"), Contour)
    np.savez(tmp_path / "c.npz", contour=pts[:, :2])
    assert isinstance(hearshape.load(tmp_path / "c.npz"), Contour)


def test_force_turns_a_mesh_into_points_or_its_boundary(tmp_path):
    heart = data_file("spectral_tutorial/heart.ply")
    pts = hearshape.load(heart, force="points")
    assert isinstance(pts, PointCloud) and pts.n_points == 350
    c = hearshape.load(heart, force="contour")
    assert isinstance(c, Contour) and c.points.shape[1] == 2  # flat: z dropped
    with pytest.raises(InvalidShapeError, match="no boundary"):
        hearshape.load(data_file("smal/horse.off"), force="contour")
    np.save(tmp_path / "p.npy", np.zeros((5, 3)) + np.arange(5)[:, None])
    with pytest.raises(InvalidShapeError, match="holds a point cloud, which cannot be read as a mesh"):
        hearshape.load(tmp_path / "p.npy", force="mesh")


def test_boundary_contour_of_a_flat_mesh_is_its_outline():
    mesh = hearshape.load(data_file("spectral_tutorial/heart.ply"))
    c = hearshape.boundary_contour(mesh)
    # consecutive contour points are joined by boundary edges of the mesh
    index = {tuple(np.round(v, 12)): i for i, v in enumerate(mesh.verts[:, :2])}
    ids = [index[tuple(np.round(p, 12))] for p in c.points]
    edges = {tuple(e) for e in mesh.boundary_edges()} | {tuple(e[::-1]) for e in mesh.boundary_edges()}
    assert all((a, b) in edges for a, b in zip(ids, ids[1:] + ids[:1]))
    assert len(ids) == len(mesh.boundary_edges())
    # its spectrum is a contour spectrum: pairs are close for a roundish shape only, so check positivity
    assert np.all(hearshape.spectrum(c, "ContourLaplacian", k=6).eigenvalues > 0)


def test_matlab_struct_with_one_based_faces(tmp_path):
    mesh = hearshape.load(data_file("coma/pose.mat"))
    assert mesh.verts.shape == (3931, 3) and mesh.faces.shape == (7800, 3) and mesh.faces.min() == 0
    scipy.io.savemat(tmp_path / "m.mat", {"M": {"VERT": SPHERE.verts, "TRIV": SPHERE.faces + 1}})
    np.testing.assert_array_equal(hearshape.load(tmp_path / "m.mat").faces, SPHERE.faces)
    scipy.io.savemat(tmp_path / "zero.mat", {"M": {"VERT": SPHERE.verts, "TRIV": SPHERE.faces}})
    with pytest.raises(InvalidShapeError, match="TRIV should hold 1-based MATLAB indices, got a minimum index of 0"):
        hearshape.load(tmp_path / "zero.mat")
    scipy.io.savemat(tmp_path / "other.mat", {"X": np.eye(3)})
    with pytest.raises(InvalidShapeError, match=r"fields VERT and TRIV, got variables \['X'\]"):
        hearshape.load(tmp_path / "other.mat")


def test_real_meshes_load_with_their_vertex_counts():
    for rel, V in [("faust/tr_reg_000.off", 6890), ("smal/horse.off", 3889), ("coma/flame_template.obj", 5023),
                   ("coma/flame_sample.ply", 5023), ("animals/cat-00.off", 7207)]:
        assert hearshape.load(data_file(rel)).verts.shape == (V, 3)


# -- bad input ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "verts,faces,message",
    [
        (np.zeros((4, 4)), [[0, 1, 2]], r"verts should have shape \(N, 3\) or \(N, 2\), got \(4, 4\)"),
        (np.eye(3), [[0, 1, 2, 0]], r"faces should have shape \(F, 3\), got \(1, 4\)"),
        (np.eye(3), np.zeros((0, 3), int), "faces is empty"),
        (np.zeros((0, 3)), [[0, 1, 2]], "verts is empty"),
        (np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]]), [[0, 1, 2]], r"finite, got NaN or inf in 1 rows \(first: \[2\]\)"),
        (np.array([[0, 0, 0], [1, 0, np.inf], [0, 1, 0]]), [[0, 1, 2]], "finite, got NaN or inf"),
        (np.eye(3), [[0, 1, 3]], r"face indices should lie in \[0, 2\] for 3 vertices, got indices from 0 to 3"),
        (np.eye(3), [[0, -1, 2]], r"got indices from -1 to 2"),
        (np.eye(3), [[0, 1.5, 2]], "integer indices"),
        ("abc", [[0, 1, 2]], "numeric array"),
        (np.eye(3) + 1j, [[0, 1, 2]], "verts should hold real numbers, got an array of dtype complex128"),  # not cast away
        (np.eye(3).astype(str), [[0, 1, 2]], "verts should hold real numbers"),
        (np.eye(3), np.full((1, 3), 1e20), r"got indices up to 1e\+20"),  # not int64's wrapped-around values
    ],
)
def test_mesh_array_contracts(verts, faces, message):
    with pytest.raises(InvalidShapeError, match=message):
        Mesh(verts, faces)


def test_arrays_are_read_only_copies():
    v = SPHERE.verts.copy()
    m = Mesh(v, SPHERE.faces)
    v[0] = 100
    assert m.verts[0, 0] != 100
    with pytest.raises(ValueError):
        m.verts[0, 0] = 1


def test_mesh_problems_in_order():
    v, f = SPHERE.verts, SPHERE.faces
    assert mesh_problems(SPHERE) == []
    unref = Mesh(np.vstack([v, [[3.0, 3, 3]]]), f)
    assert "1 unreferenced vertex (first: [42])" in mesh_problems(unref)[0]
    degenerate = Mesh(v, np.vstack([f, [[0, 0, 1]]]))
    assert "1 zero-area face (" in mesh_problems(degenerate)[0]
    a, b = f[0, 0], f[0, 1]
    collinear = Mesh(np.vstack([v, [(v[a] + v[b]) / 2]]), np.vstack([f, [[a, b, len(v)]]]))
    assert "1 zero-area face (first: [80])" in mesh_problems(collinear)[0]
    dup = Mesh(np.vstack([v, v[:1]]), np.vstack([f[1:], [[len(v), f[0, 1], f[0, 2]]]]))
    assert "1 vertex at the same position" in mesh_problems(dup)[0]
    two = Mesh(np.vstack([v, v + 5]), np.vstack([f, f + len(v)]))
    assert "2 connected components" in mesh_problems(two)[0]
    fin = Mesh(np.vstack([v, [[2.0, 0, 0]]]), np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]]))
    assert "1 non-manifold edge shared" in mesh_problems(fin)[0] and "repair" not in mesh_problems(fin)[0]
    repeated = Mesh(v, np.vstack([f, f[:1, ::-1]]))  # a face twice: three edges of three faces each
    assert "1 faces are repeats of others, which hearshape.repair(mesh)" in mesh_problems(repeated)[0]


@pytest.mark.parametrize(
    "relative,message",
    [
        ("spectral_tutorial/estrellica.off", "168 vertices at the same position"),
        ("shapenet/bowl_modelS.obj", "313 non-manifold edges"),
        ("shapenet/tub_tub_modelS.obj", "5504 unreferenced vertices"),
        ("coma/flame_template.obj", "3 connected components"),
        ("shapenet/bowl_bowl_modelS.obj", "2 vertices at the same position"),  # and, repaired, parts that meet at 2 vertices
        ("animals/camel_gallop/camel-gallop-01.off", "5 non-manifold edges"),
    ],
)
def test_real_bad_meshes(relative, message):
    with pytest.raises(InvalidShapeError, match=message):
        hearshape.spectrum(data_file(relative), "CubicFEM")


def test_repair_merges_a_triangle_soup():
    soup = hearshape.load(data_file("spectral_tutorial/estrellica.off"))
    fixed = hearshape.repair(soup)
    # 60 separate triangles over 12 distinct positions: an icosahedron, each face three times
    assert fixed.verts.shape == (12, 3) and fixed.faces.shape == (20, 3) and mesh_problems(fixed) == []


def test_parts_that_meet_at_one_vertex_are_two_surfaces():
    a = icosphere(2)
    top = int(np.argmax(a.verts[:, 2]))
    mirrored = a.verts * [1, 1, -1] + [0, 0, 2 * a.verts[top, 2]]  # its own top vertex lands on a's top
    faces = np.vstack([a.faces, a.faces[:, ::-1] + len(a.verts)])
    faces[faces == len(a.verts) + top] = top
    keep = np.delete(np.arange(2 * len(a.verts)), len(a.verts) + top)
    remap = np.full(2 * len(a.verts), -1)
    remap[keep] = np.arange(len(keep))
    remap[len(a.verts) + top] = top
    bowtie = Mesh(np.vstack([a.verts, mirrored])[keep], remap[faces])
    assert bowtie.components().max() == 0 and np.bincount(bowtie.parts()).tolist() == [320, 320]
    assert mesh_problems(bowtie) == [mesh_problems(bowtie)[0]] and mesh_problems(bowtie)[0].startswith(
        f"mesh has 2 parts that meet only at single vertices (1 such vertex, first: [{top}])")
    with pytest.raises(InvalidShapeError, match="2 parts that meet only at single vertices.*components='largest'"):
        hearshape.spectrum(bowtie, "LinearFEM", k=4)
    one = hearshape.spectrum(bowtie, "LinearFEM", k=4, components="largest")  # one sphere, its own spectrum
    np.testing.assert_allclose(one.eigenvalues, hearshape.spectrum(a, "LinearFEM", k=4).eigenvalues, rtol=1e-10)
    assert one.n_vertices == 162 and top in one.vertices
    assert mesh_problems(a) == [] and a.parts().max() == 0
    loose = Mesh(np.vstack([a.verts, [[5.0, 5, 5]]]), a.faces)  # a vertex on no face, as OBJ exporters leave
    kept = hearshape.spectrum(loose, "LinearFEM", k=4, components="largest")
    np.testing.assert_allclose(kept.eigenvalues, one.eigenvalues, rtol=1e-10)
    np.testing.assert_array_equal(kept.vertices, np.arange(162))


def test_every_shapenet_pair_gives_a_clear_answer():
    for path in sorted(data_file("shapenet").glob("*.obj")):
        try:
            s = hearshape.spectrum(path, "CubicFEM", k=10)
        except InvalidShapeError as exc:
            assert str(exc).startswith("CubicFEM: mesh has"), str(exc)
        else:
            assert np.all(s.eigenvalues > 0)


@pytest.mark.parametrize(
    "content,name,message",
    [
        (b"", "empty.ply", "file is empty"),
        (b"", "empty.off", "file is empty"),
        (b"\x00\xff garbage \x13\x37" * 20, "junk.ply", "cannot read as PLY"),
        (b"OFF\n3 1 0\n0 0 0\n1 0 0\n", "short.off", "cannot read as OFF"),
        (b"not numbers at all\n", "p.xyz", "cannot read as XYZ"),
        # trimesh's IndexError ("index 6 is out of bounds for axis 0 with size 2"), in words
        (b"v 0 0 0\nv 1 0 0\nf 1 2 7\n", "cut.obj", r"cannot read as OBJ: a face refers to vertex 7 \(counted from 1\) and the file holds 2 vertices"),
        (b"solid x\n", "s.stl", "file holds no geometry"),
        (b"hello", "x.mat", "cannot read as MAT"),
        (b"hello", "x.npz", "cannot read as NPZ"),
        (b"hello", "x.dae", "unknown format .dae"),
    ],
)
def test_bad_files(tmp_path, content, name, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises((ShapeIOError, InvalidShapeError), match=message):
        hearshape.load(path)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(ShapeIOError, match="no such file"):
        hearshape.load(tmp_path / "nope.ply")
    with pytest.raises(ShapeIOError, match="is a folder"):
        hearshape.load(tmp_path)


def test_npz_with_wrong_keys(tmp_path):
    np.savez(tmp_path / "w.npz", vertices=np.eye(3))
    with pytest.raises(InvalidShapeError, match=r"got \['vertices'\]"):
        hearshape.load(tmp_path / "w.npz")


def test_ply_reader_and_writer_agree_with_trimesh(tmp_path):
    """hearshape reads and writes binary PLY with NumPy alone; trimesh reads what it writes, and every
    other PLY (ASCII, float vertices, polygons) reads as trimesh reads it."""
    import trimesh

    from hearshape.io import _trimesh
    from hearshape.shapes import icosphere

    m = icosphere(2)
    hearshape.save(tmp_path / "ours.ply", m)
    t = trimesh.load(str(tmp_path / "ours.ply"), process=False)
    assert np.array_equal(t.vertices, m.verts) and np.array_equal(t.faces, m.faces)  # float64, exactly
    back = hearshape.load(tmp_path / "ours.ply")
    assert np.array_equal(back.verts, m.verts) and np.array_equal(back.faces, m.faces)
    tm = trimesh.Trimesh(m.verts, m.faces, process=False)
    tm.export(str(tmp_path / "binary.ply"))
    tm.export(str(tmp_path / "ascii.ply"), encoding="ascii")
    for name in ("binary.ply", "ascii.ply"):
        ours, theirs = hearshape.load(tmp_path / name), _trimesh(tmp_path / name)
        assert np.array_equal(ours.verts, theirs.verts) and np.array_equal(ours.faces, theirs.faces), name
    hearshape.save(tmp_path / "cloud.ply", hearshape.PointCloud(m.verts))
    cloud = hearshape.load(tmp_path / "cloud.ply")
    assert isinstance(cloud, hearshape.PointCloud) and np.array_equal(cloud.points, m.verts)
    # a quad face: not ours to read, trimesh triangulates it
    quad = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n" \
           b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"
    (tmp_path / "quad.ply").write_bytes(quad)
    assert hearshape.load(tmp_path / "quad.ply").faces.shape == (2, 3)
    (tmp_path / "short.ply").write_bytes((tmp_path / "ours.ply").read_bytes()[:400])
    with pytest.raises(hearshape.ShapeIOError, match="ends inside its vertices"):
        hearshape.load(tmp_path / "short.ply")
