"""Point clouds through open3d: surface samples, depth scans, reconstruction, and PCD/PTS files."""

import numpy as np
import pytest

import hearshape
from hearshape.errors import InvalidOptionError, InvalidShapeError, ShapeIOError
from hearshape.shapes import Mesh, PointCloud, icosphere


@pytest.fixture(scope="module")
def sphere():
    return icosphere(4)  # the unit sphere, 2562 vertices


def test_sample_lies_on_the_surface_and_repeats(sphere):
    for method in ("poisson_disk", "uniform"):
        p = hearshape.sample(sphere, 400, method)
        assert isinstance(p, PointCloud) and p.points.shape == (400, 3)
        assert np.abs(np.linalg.norm(p.points, axis=1) - 1).max() < 2e-3  # on the (flat-faced) sphere
        assert np.array_equal(p.points, hearshape.sample(sphere, 400, method).points)  # seeded
    even = hearshape.sample(sphere, 400, "poisson_disk").points
    rand = hearshape.sample(sphere, 400, "uniform").points
    from scipy.spatial import cKDTree

    gap = lambda x: cKDTree(x).query(x, k=2)[0][:, 1].min()  # noqa: E731
    assert gap(even) > 2 * gap(rand)  # Poisson-disk samples keep their distance
    with pytest.raises(InvalidOptionError, match="method should be one of"):
        hearshape.sample(sphere, 10, "grid")
    with pytest.raises(InvalidShapeError, match="takes a mesh, got a point cloud"):
        hearshape.sample(PointCloud(sphere.verts), 10)


def test_one_view_sees_the_near_side_and_more_views_see_around(sphere):
    one = hearshape.scan(sphere, views=1, resolution=48)
    assert np.all(one.points[:, 2] > 0)  # the camera on +z sees only the near hemisphere
    assert np.abs(np.linalg.norm(one.points, axis=1) - 1).max() < 2e-3
    # a camera 6 radii away sees the cap z > 1/6: (1 - 1/6) / 2 of the sphere
    assert one.points[:, 2].min() == pytest.approx(1 / 6, abs=0.05)
    around = hearshape.scan(sphere, views=6, resolution=48)
    octants = {tuple(s) for s in np.sign(around.points).astype(int)}
    assert len(octants) == 8 and around.n_points > 4 * one.n_points
    noisy = hearshape.scan(sphere, views=1, resolution=48, noise=0.01, seed=3)
    radial = np.linalg.norm(noisy.points, axis=1) - 1
    assert 0.01 < radial.std() < 0.04  # 1% of the 2-wide bounding diagonal of a unit sphere's box is 0.035
    assert np.array_equal(noisy.points, hearshape.scan(sphere, views=1, resolution=48, noise=0.01, seed=3).points)


def test_an_empty_scan_is_a_clear_error():
    flat = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]))
    with pytest.raises(InvalidShapeError, match="the scan is empty"):
        hearshape.scan(flat, views=np.array([[1.0, 1.0, 0.0]]), resolution=16)  # edge-on: every ray misses
    with pytest.raises(InvalidOptionError, match="views should be"):
        hearshape.scan(flat, views=np.zeros((2, 2)))
    with pytest.raises(InvalidOptionError, match="distance should exceed 1"):
        hearshape.scan(flat, distance=0.5)


def test_reconstruction_takes_a_scan_the_mesh_route(sphere):
    rebuilt = hearshape.reconstruct(hearshape.sample(sphere, 3000))
    assert isinstance(rebuilt, Mesh) and rebuilt.components().max() == 0
    assert rebuilt.area == pytest.approx(4 * np.pi, rel=0.08)
    lam = hearshape.spectrum(rebuilt, "LinearFEM", k=3).eigenvalues
    np.testing.assert_allclose(lam, [2, 2, 2], rtol=0.1)  # the unit sphere's l = 1 eigenvalues
    with pytest.raises(InvalidShapeError, match="more than n_neighbors=30 points"):
        hearshape.reconstruct(PointCloud(sphere.verts[:20]))


def test_point_cloud_files(tmp_path, sphere):
    p = hearshape.sample(sphere, 200)
    hearshape.save(tmp_path / "p.pcd", p)
    assert np.allclose(hearshape.load(tmp_path / "p.pcd").points, p.points)
    with pytest.raises(ShapeIOError, match="a mesh is written as .ply, .obj, .off, .stl, .npz; got .pcd"):
        hearshape.save(tmp_path / "m.pcd", sphere)
    rows = np.c_[p.points, np.ones((200, 3))]  # x y z and normals or colours, dropped
    for name in ("p.xyzn", "p.xyzrgb"):
        np.savetxt(tmp_path / name, rows)
        assert np.allclose(hearshape.load(tmp_path / name).points, p.points), name
    with open(tmp_path / "p.pts", "w") as f:  # open3d's PTS: a count line, then x y z intensity
        f.write("200\n")
        np.savetxt(f, np.c_[p.points, np.zeros(200)])
    assert np.allclose(hearshape.load(tmp_path / "p.pts").points, p.points)
    (tmp_path / "bad.pcd").write_text("this is not a point cloud\n")
    with pytest.raises(ShapeIOError, match="bad.pcd: open3d read no points"):
        hearshape.load(tmp_path / "bad.pcd")


def test_a_scan_file_through_the_cli(tiny_points, tmp_path, capsys):
    from hearshape.cli import main

    data, model, ckpt = tiny_points
    c = data.collection
    scan = hearshape.scan(Mesh(c.test[0], c.faces), views=2, resolution=40)
    hearshape.save(tmp_path / "scan.pcd", scan)
    assert main(["recover", "--model", str(ckpt), "--points", str(tmp_path / "scan.pcd"), "--out", str(tmp_path / "r.ply")]) == 0
    assert hearshape.load(tmp_path / "r.ply").verts.shape == (642, 3)
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(tmp_path / "scan.pcd"), "--out", str(tmp_path / "s.npz")]) == 0
    with np.load(tmp_path / "s.npz") as z:
        assert z["model"].shape == (12,) and np.all(np.diff(z["model"]) >= 0)
    (tmp_path / "bad.pcd").write_text("nothing here\n")
    capsys.readouterr()
    assert main(["recover", "--model", str(ckpt), "--points", str(tmp_path / "bad.pcd"), "--out", str(tmp_path / "x.ply")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "open3d read no points" in err[0] and not (tmp_path / "x.ply").exists()
    few = hearshape.save(tmp_path / "few.pcd", PointCloud(scan.points[:5]))
    assert main(["recover", "--model", str(ckpt), "--points", str(few), "--out", str(tmp_path / "y.ply")]) == 2
    assert "too few points for this point-cloud model: 5" in capsys.readouterr().err and not (tmp_path / "y.ply").exists()


def test_sample_scan_reconstruct_subcommands(tmp_path, sphere, capsys):
    from hearshape.cli import main

    mesh = hearshape.save(tmp_path / "sphere.ply", sphere)
    assert main(["scan", str(mesh), "--views", "3", "--resolution", "32", "--noise", "0.002", "--out", str(tmp_path / "s.pcd"),
                 "--figure", str(tmp_path / "s.png")]) == 0
    assert "seen by 3 views" in capsys.readouterr().out and (tmp_path / "s.png").stat().st_size > 10_000
    assert hearshape.load(tmp_path / "s.pcd").n_points > 500
    assert main(["reconstruct", str(tmp_path / "s.pcd"), "--depth", "6", "--out", str(tmp_path / "r.ply")]) == 0
    rebuilt = hearshape.load(tmp_path / "r.ply")
    assert isinstance(rebuilt, Mesh) and rebuilt.area == pytest.approx(4 * np.pi, rel=0.15)
    assert main(["sample", str(mesh), "--n", "300", "--method", "uniform", "--out", str(tmp_path / "p.xyz")]) == 0
    assert hearshape.load(tmp_path / "p.xyz").n_points == 300
    assert main(["scan", str(mesh), "--out", str(tmp_path / "s.pcd")]) == 2  # an existing output is refused
    assert "exists" in capsys.readouterr().err
    with pytest.raises(SystemExit) as done:  # jsonargparse prints the config and exits
        main(["scan", str(mesh), "--print_config"])
    assert done.value.code in (0, None) and "views: 1" in capsys.readouterr().out


def test_remesh_subcommand_writes_the_other_librarys_remesh_and_refuses_bad_targets(tmp_path, capsys):
    from hearshape.cli import main
    from hearshape.testing import icosphere

    mesh = hearshape.save(tmp_path / "sphere.ply", icosphere(4))
    assert main(["remesh", str(mesh), "--vertices", "300", "--method", "open3d-clustering", "--out", str(tmp_path / "r.ply"),
                 "--figure", str(tmp_path / "r.png")]) == 0
    assert "open3d-clustering: " in capsys.readouterr().out and (tmp_path / "r.png").stat().st_size > 10_000
    out = hearshape.load(tmp_path / "r.ply")
    assert abs(out.n_points - 300) <= 9 and out.area == pytest.approx(4 * np.pi, rel=0.1)
    assert main(["remesh", str(mesh), "--vertices", "5000", "--out", str(tmp_path / "big.ply")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "between 4 and 2561" in err[0] and not (tmp_path / "big.ply").exists()
    # a point cloud is no input for a remesher: one line, as sample and scan say it
    pts = hearshape.save(tmp_path / "p.xyz", hearshape.PointCloud(icosphere(2).verts))
    assert main(["remesh", str(pts), "--vertices", "50", "--out", str(tmp_path / "rp.ply")]) == 2
    assert capsys.readouterr().err.strip() == "hearshape: error: remesh takes a mesh, got a point cloud (hearshape reconstruct makes a mesh of points)"


def test_reconstruct_refuses_an_octree_depth_that_would_abort_open3d(tmp_path, sphere, capsys):
    from hearshape.cli import main
    from hearshape.pointclouds import reconstruct

    pts = hearshape.save(tmp_path / "p.xyz", hearshape.PointCloud(sphere.verts))
    for depth in (0, 1, 17, 30, -1):  # 1 aborted the process, 30 crashed it, -1 was open3d's TypeError
        assert main(["reconstruct", str(pts), "--depth", str(depth), "--out", str(tmp_path / "r.ply")]) == 2
        assert capsys.readouterr().err.strip() == f"hearshape: error: depth should be an integer from 2 to 16 (8: about 256 cells across), got {depth}"
    assert not (tmp_path / "r.ply").exists()
    assert isinstance(reconstruct(hearshape.PointCloud(sphere.verts), depth=2), Mesh)  # the range's ends run
    with pytest.raises(InvalidOptionError, match="depth should be an integer"):
        reconstruct(hearshape.PointCloud(sphere.verts), depth=2.5)
