"""Point clouds through open3d: surface samples, depth scans, reconstruction, and PCD/PTS files."""

import warnings
from pathlib import Path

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
    with pytest.raises(InvalidOptionError, match="distance should be a finite number of bounding radii above 1"):
        hearshape.scan(flat, distance=0.5)
    for bad in (np.inf, np.nan):
        with pytest.raises(InvalidOptionError, match="noise should be a finite, non-negative"):
            hearshape.scan(flat, noise=bad)
        with pytest.raises(InvalidOptionError, match="distance should be a finite"):
            hearshape.scan(flat, distance=bad)


def test_reconstruction_takes_a_scan_the_mesh_route(sphere):
    rebuilt = hearshape.reconstruct(hearshape.sample(sphere, 3000))
    assert isinstance(rebuilt, Mesh) and rebuilt.components().max() == 0
    assert rebuilt.area == pytest.approx(4 * np.pi, rel=0.08)
    lam = hearshape.spectrum(rebuilt, "LinearFEM", k=3).eigenvalues
    np.testing.assert_allclose(lam, [2, 2, 2], rtol=0.1)  # the unit sphere's l = 1 eigenvalues
    with pytest.raises(InvalidShapeError, match="more than n_neighbors=30 points"):
        hearshape.reconstruct(PointCloud(sphere.verts[:20]))


def test_reconstruction_refuses_clouds_that_span_no_volume_and_neighbourhoods_that_give_no_normal(sphere):
    """Repeated, collinear and coplanar points made open3d's qhull raise a RuntimeError, and
    n_neighbors=0 crashed the process (exit 139): each is one clear error now."""
    rng = np.random.default_rng(0)
    flat = {"one point": np.zeros((200, 3)), "a line": np.c_[rng.random(200), np.zeros((200, 2))],
            "a plane": np.c_[rng.random((200, 2)), np.zeros(200)]}
    for kind, pts in flat.items():
        with pytest.raises(InvalidShapeError, match=f"the points lie on {kind}; reconstruct needs points that span three"):
            hearshape.reconstruct(PointCloud(pts))
    cloud = hearshape.sample(sphere, 300)
    for bad in (0, 2, -1, 2.5, True):
        with pytest.raises(InvalidOptionError, match="n_neighbors should be an integer of at least 3"):
            hearshape.reconstruct(cloud, n_neighbors=bad)


def test_sampling_more_points_than_memory_holds_is_refused_in_words(sphere, monkeypatch):
    from hearshape import pointclouds

    monkeypatch.setattr(pointclouds, "_free_memory", lambda: 2**30)  # 1 GiB free
    with pytest.raises(InvalidOptionError, match=r"n=100000000 points by poisson_disk need about 65\.2 GiB, more than the 1\.0 GiB free here; ask fewer points or method='uniform' \(CLI: --method uniform\)"):
        hearshape.sample(sphere, 100_000_000)
    with pytest.raises(InvalidOptionError, match="by uniform need about 6.0 GiB"):
        hearshape.sample(sphere, 100_000_000, method="uniform")
    assert hearshape.sample(sphere, 1000).n_points == 1000  # what fits is sampled
    assert pointclouds._free_memory() is not None or not Path("/proc/meminfo").exists()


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
    np.savetxt(tmp_path / "flat.xyz", p.points[:, :2])
    with pytest.raises(InvalidShapeError, match="flat.xyz: holds 2 columns, a planar contour; expected points of 3 columns"):
        hearshape.load(tmp_path / "flat.xyz", force="points")
    (tmp_path / "comments.xyz").write_text("# x y z\n# nothing measured\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's own "input contained no data" is not shown beside ours
        with pytest.raises(ShapeIOError, match="comments.xyz: file holds no points"):
            hearshape.load(tmp_path / "comments.xyz")


def test_a_sensors_pcd_with_missing_returns_loses_them_with_a_warning(tmp_path, sphere, caplog):
    """Organized depth clouds (PCL's convention) mark pixels without a return as NaN: those points are
    left out, with one warning that counts them; a cloud of nothing else is an error."""
    p = hearshape.sample(sphere, 60).points.copy()
    p[[3, 10]] = np.nan
    p[20, 1] = np.inf
    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n")
    (tmp_path / "depth.pcd").write_text(header.format(n=60) + "\n".join(" ".join(map(str, r)) for r in p) + "\n")
    with caplog.at_level("WARNING", logger="hearshape.io"):
        got = hearshape.load(tmp_path / "depth.pcd")
    assert got.n_points == 57 and np.isfinite(got.points).all()
    np.testing.assert_allclose(got.points, p[np.isfinite(p).all(axis=1)], rtol=1e-6)
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 1 and "depth.pcd: left out 3 of 60 points with NaN or infinite coordinates" in said[0], said
    (tmp_path / "none.pcd").write_text(header.format(n=2) + "nan nan nan\nnan 0 0\n")
    with pytest.raises(ShapeIOError, match="none.pcd: every one of its 2 points has a NaN"):
        hearshape.load(tmp_path / "none.pcd")
    # a truncated file: open3d fills the rows it lacks with whatever memory held, and says nothing
    (tmp_path / "cut.pcd").write_text(header.format(n=60) + "\n".join(" ".join(map(str, r)) for r in p[:2]) + "\n")
    with pytest.raises(ShapeIOError, match="cut.pcd: its header says 60 points and the file holds 2 rows: truncated"):
        hearshape.load(tmp_path / "cut.pcd")
    # a row of words, or of two numbers: open3d made it the point (0, 0, 0) and said nothing
    rows = [" ".join(map(str, r)) for r in p[np.isfinite(p).all(axis=1)][:30]]
    for bad, said in (("foo bar baz", "'foo bar baz'"), ("0.5 0.25", "'0.5 0.25'")):
        text = header.format(n=30) + "\n".join(rows[:5] + [bad] + rows[6:]) + "\n"
        (tmp_path / "words.pcd").write_text(text)
        line = text.splitlines().index(bad) + 1
        with pytest.raises(ShapeIOError, match=f"words.pcd: line {line} should hold 3 numbers \\(x, y, z\\), got {said}$"):
            hearshape.load(tmp_path / "words.pcd")
    # a field of several numbers (COUNT 3) is as many numbers on each row: read, not refused
    wide = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z h\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 3\nWIDTH 30\nHEIGHT 1\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 30\nDATA ascii\n" + "\n".join(f"{r} 1 2 3" for r in rows) + "\n")
    (tmp_path / "wide.pcd").write_text(wide)
    assert hearshape.load(tmp_path / "wide.pcd").n_points == 30


def test_missing_returns_are_left_out_in_every_point_format_and_refused_in_a_mesh_or_contour(tmp_path, sphere, caplog):
    """A sensor's export marks its pixels without a return as NaN in any format, not only in PCD:
    every file of points leaves them out with the same warning; a mesh's or a contour's NaN vertex
    is refused, since their vertices are joined."""
    p = hearshape.sample(sphere, 40).points.copy()
    p[[1, 7]] = np.nan
    p[9, 2] = -np.inf
    kept = p[np.isfinite(p).all(axis=1)]
    rows = "\n".join(" ".join(map(repr, r.tolist())) for r in p) + "\n"
    files = {"scan.xyz": rows, "scan.txt": rows, "scan.xyzn": rows.replace("\n", " 0 0 1\n"),
             "scan.xyzrgb": rows.replace("\n", " 0.5 0.5 0.5\n"), "scan.pts": "40\n" + rows,
             "scan.ply": "ply\nformat ascii 1.0\nelement vertex 40\nproperty float x\nproperty float y\nproperty float z\nend_header\n" + rows}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    np.save(tmp_path / "scan.npy", p)
    np.savez(tmp_path / "scan.npz", points=p)
    hearshape.save(tmp_path / "binary.ply", hearshape.PointCloud(kept))
    raw = (tmp_path / "binary.ply").read_bytes()
    head = raw[:raw.index(b"end_header\n") + len(b"end_header\n")]
    (tmp_path / "binary.ply").write_bytes(head.replace(b"vertex 37", b"vertex 40") + p.astype("<f8").tobytes())
    for name in [*files, "scan.npy", "scan.npz", "binary.ply"]:
        caplog.clear()
        with caplog.at_level("WARNING", logger="hearshape.io"):
            got = hearshape.load(tmp_path / name)
        np.testing.assert_allclose(got.points, kept, rtol=1e-6, err_msg=name)
        said = [r.getMessage() for r in caplog.records]
        assert len(said) == 1 and f"{name}: left out 3 of 40 points with NaN or infinite coordinates" in said[0], (name, said)
    (tmp_path / "none.xyz").write_text("nan nan nan\n0 nan 0\n")
    with pytest.raises(ShapeIOError, match="none.xyz: every one of its 2 points has a NaN"):
        hearshape.load(tmp_path / "none.xyz")
    (tmp_path / "contour.xyz").write_text("0 0\n1 0\nnan 1\n0 1\n")
    with pytest.raises(InvalidShapeError, match="contour.xyz: .*finite"):
        hearshape.load(tmp_path / "contour.xyz")
    (tmp_path / "mesh.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    with pytest.raises(InvalidShapeError, match="mesh.obj: .*finite"):
        hearshape.load(tmp_path / "mesh.obj")


def test_the_frame_warning_asks_for_a_rescale_where_no_fit_can_help(tiny_points, tiny):
    """A cloud of another size was told to pass --fit surface, which moves it rigidly and made the
    answer worse; and the advice came again after the fit was given. A mesh or spectrum in another
    unit now says so too (its eigenvalues a million times off), with the factor that rescales it."""
    from hearshape.task import confidence_report, frame_warning, units_hint

    data, model, _ = tiny_points
    c = data.collection
    points = PointCloud(c.test_points[0])
    centre = c.test_points[0].mean(axis=0)
    assert frame_warning(model, points, "p") is None
    bigger = frame_warning(model, PointCloud(centre + (c.test_points[0] - centre) * 1000), "mm")
    assert "another unit? Rescale them by about 0.001" in bigger and "--fit surface" not in bigger, bigger
    moved = PointCloud(c.test_points[0] + 50 * np.abs(c.test_points[0]).max())
    assert "pass --fit surface, which fits their pose" in frame_warning(model, moved, "moved")
    assert frame_warning(model, moved, "moved", fitted=True) is None  # the fit took the pose: no advice again
    both = frame_warning(model, PointCloud(moved.points * 1000), "both")
    assert "Rescale them by about" in both and both.endswith("and --fit surface fits their pose"), both
    assert "--fit surface" not in frame_warning(model, PointCloud(moved.points * 1000), "both", fitted=True)

    data, model, _ = tiny
    lam = data.evals["test"][0]
    assert units_hint(model, lam) is None and units_hint(model, lam * 3) is None
    ratio = float(np.exp(np.mean(np.log(lam / model.spectrum_mean.numpy()))))  # of the training mean: about 1
    hint = units_hint(model, lam * 1e-6)  # the shape in millimetres
    assert f"about {ratio * 1e-6:.3g}x the training spectra's" in hint and f"{1e3 / np.sqrt(ratio):.3g}x the training shapes' size" in hint
    assert f"Rescale the shape it comes from by about {1e-3 * np.sqrt(ratio):.3g}" in hint, hint
    _, _, warnings = confidence_report(model, [lam, lam * 1e-6], ["m", "mm"])
    assert len(warnings) == 1 and warnings[0].startswith("mm: ") and "another unit?" in warnings[0], warnings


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
    assert "stand away from the training shapes' frame" not in capsys.readouterr().err
    far = hearshape.save(tmp_path / "mm.pcd", PointCloud(scan.points * 1000))  # the same scan in millimetres
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(far), "--out", str(tmp_path / "mm.npz")]) == 0
    assert "hearshape: warning: mm: the points stand away from the training shapes' frame" in capsys.readouterr().err
    (tmp_path / "bad.pcd").write_text("nothing here\n")
    capsys.readouterr()
    assert main(["recover", "--model", str(ckpt), "--points", str(tmp_path / "bad.pcd"), "--out", str(tmp_path / "x.ply")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "open3d read no points" in err[0] and not (tmp_path / "x.ply").exists()
    few = hearshape.save(tmp_path / "few.pcd", PointCloud(scan.points[:5]))
    assert main(["recover", "--model", str(ckpt), "--points", str(few), "--out", str(tmp_path / "y.ply")]) == 2
    assert "too few points for this point-cloud model: 5" in capsys.readouterr().err and not (tmp_path / "y.ply").exists()
    # of several inputs, the error names the one that is short
    assert main(["recover", "--model", str(ckpt), "--points", str(tmp_path / "scan.pcd"), str(few), "--out", str(tmp_path / "y")]) == 2
    assert "hearshape: error: few: too few points for this point-cloud model: 5" in capsys.readouterr().err
    # enough for the model, too few for the point-cloud Laplacian beside it: the answer comes, the baseline is left out
    twenty = hearshape.save(tmp_path / "twenty.pcd", PointCloud(scan.points[:20]))
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(twenty), "--out", str(tmp_path / "t.npz")]) == 0
    err = capsys.readouterr().err
    assert "hearshape: warning: the point-cloud Laplacian beside the model's answer was left out:" in err and "--n_neighbors" in err
    with np.load(tmp_path / "t.npz") as z:
        assert "model" in z.files and "point_cloud_laplacian" not in z.files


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
    said = capsys.readouterr().out
    assert "open3d-clustering: " in said and "closed, as the input" in said and (tmp_path / "r.png").stat().st_size > 10_000
    out = hearshape.load(tmp_path / "r.ply")
    assert abs(out.n_points - 300) <= 9 and out.area == pytest.approx(4 * np.pi, rel=0.1)
    assert main(["remesh", str(mesh), "--vertices", "5000", "--out", str(tmp_path / "big.ply")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "between 4 and 2561" in err[0] and not (tmp_path / "big.ply").exists()
    # a point cloud is no input for a remesher: one line, as sample and scan say it
    pts = hearshape.save(tmp_path / "p.xyz", hearshape.PointCloud(icosphere(2).verts))
    assert main(["remesh", str(pts), "--vertices", "50", "--out", str(tmp_path / "rp.ply")]) == 2
    assert capsys.readouterr().err.strip() == f"hearshape: error: {pts}: remesh takes a mesh, got a point cloud (hearshape reconstruct makes a mesh of points)"
    # a mesh in two pieces is refused, as --components error says, before anything is written; largest keeps one
    two = hearshape.Mesh(np.concatenate([icosphere(3).verts, icosphere(3).verts + 3]),
                         np.concatenate([icosphere(3).faces, icosphere(3).faces + 642]))
    pieces = hearshape.save(tmp_path / "two.ply", two)
    assert main(["remesh", str(pieces), "--vertices", "300", "--out", str(tmp_path / "t.ply")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "two.ply: mesh has 2 connected components" in err[0] and not (tmp_path / "t.ply").exists()
    assert main(["remesh", str(pieces), "--vertices", "300", "--components", "largest", "--out", str(tmp_path / "t.ply")]) == 0
    assert int(hearshape.load(tmp_path / "t.ply").components().max()) == 0
    # a loose vertex is no second piece
    loose = hearshape.save(tmp_path / "loose.ply", hearshape.Mesh(np.vstack([icosphere(3).verts, [[5.0, 5, 5]]]), icosphere(3).faces))
    assert main(["remesh", str(loose), "--vertices", "300", "--out", str(tmp_path / "l.ply")]) == 0
    # sampling needs no single surface: every piece gets points
    assert main(["sample", str(pieces), "--n", "200", "--method", "uniform", "--out", str(tmp_path / "s.xyz")]) == 0
    pts = hearshape.load(tmp_path / "s.xyz").points
    assert (pts[:, 0] > 1.5).any() and (pts[:, 0] < 1.5).any()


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


def test_a_wrong_out_for_a_point_or_mesh_result_lists_what_that_shape_is_written_as(tmp_path, sphere, capsys):
    from hearshape.cli import main

    mesh = hearshape.save(tmp_path / "s.ply", sphere)
    assert main(["scan", str(mesh), "--out", str(tmp_path / "scan.obj")]) == 2  # OBJ writes meshes, not points
    assert capsys.readouterr().err.strip() == (f"hearshape: error: {tmp_path / 'scan.obj'}: expected a point-cloud file "
                                               "(.ply, .pcd, .xyz, .txt, .npz) for the Scan result")
    assert main(["sample", str(mesh), "--out", str(tmp_path / "points.stl")]) == 2
    assert "expected a point-cloud file (.ply, .pcd, .xyz, .txt, .npz) for the Sample result" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.ply"]
