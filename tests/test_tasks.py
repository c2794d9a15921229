"""The tasks on a tiny trained model: in Python, composed, and from the command line."""

import numpy as np
import pytest

import hearshape
from hearshape.cli import main
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.evaluate import NearestNeighbour, shape_error
from hearshape.plugins.tasks.edit_spectrum import EditSpectrum
from hearshape.plugins.tasks.estimate_spectrum import EstimateSpectrum
from hearshape.plugins.tasks.interpolate import Interpolate
from hearshape.plugins.tasks.style_transfer import StyleTransfer
from hearshape.plugins.tasks.superres import SuperResolution
from hearshape.shapes import Mesh, PointCloud


def test_every_task_is_registered_with_a_subcommand():
    from hearshape.cli import tasks

    reg = hearshape.default_registry()
    assert {"SuperResolution", "EstimateSpectrum", "Interpolate", "EditSpectrum", "StyleTransfer", "Match",
            "Isospectralize"} <= set(reg.names("task"))
    assert {"superres", "estimate-spectrum", "interpolate", "edit-spectrum", "style-transfer", "match",
            "isospectralize"} <= set(tasks())


def test_superres_gives_the_template_resolution_in_correspondence(tiny):
    data, model, _ = tiny
    c = data.collection
    task = SuperResolution(model)
    low = c.test_remeshed["1000"]
    out = [task(m) for m in low]
    assert all(isinstance(o, Mesh) and len(o.verts) == 642 and np.array_equal(o.faces, c.faces) for o in out)
    assert np.allclose(out[0].verts, model.recover(data.evals["test_1000"][0])[0], atol=1e-5)
    err = shape_error(np.stack([o.verts for o in out]), c.test)
    nn = NearestNeighbour(data.evals["train"][data._train_idx], c.train[data._train_idx])
    nn_err = shape_error(nn.recover(data.evals["test_1000"]), c.test)
    assert err < nn_err, (err, nn_err)
    with pytest.raises(InvalidShapeError, match="point cloud .* dense model"):
        task(PointCloud(c.test_points[0]))


def test_estimate_spectrum_from_points(tiny_points, tiny):
    data, model, _ = tiny_points
    c = data.collection
    est = EstimateSpectrum(model)(PointCloud(c.test_points[0]))
    assert set(est) == {"model", "point_cloud_laplacian"}
    assert est["model"].shape == (12,) and est["point_cloud_laplacian"].shape == (12,)
    truth = data.evals["test"][0]
    assert np.abs(est["model"] - truth).sum() < np.abs(data.evals["train"].mean(0) * 3 - truth).sum()
    with pytest.raises(InvalidShapeError, match="needs a point-cloud model"):
        EstimateSpectrum(tiny[1])
    with pytest.raises(InvalidShapeError, match="too few points for a spectrum estimate: 5"):
        EstimateSpectrum(model)(PointCloud(c.test_points[0][:5]))


def test_interpolation_ends_are_the_inputs_recoveries(tiny):
    data, model, _ = tiny
    c = data.collection
    a, b, d = c.test_remeshed["500"][0], c.test_remeshed["1000"][1], data.evals["test"][2]
    rec = lambda s: SuperResolution(model)(s).verts  # noqa: E731
    for space in ("latent", "spectrum"):
        seq = Interpolate(model, steps=4, space=space)(a, b)
        assert len(seq) == 4
        assert np.allclose(seq[0].verts, rec(a), atol=1e-5) and np.allclose(seq[-1].verts, rec(b), atol=1e-5)
        assert not np.allclose(seq[1].verts, seq[2].verts)
        grid = Interpolate(model, steps=3, space=space)(a, b, a, d)
        assert len(grid) == 3 and all(len(r) == 3 for r in grid)
        assert np.allclose(grid[0][2].verts, rec(b), atol=1e-5)
        assert np.allclose(grid[2][2].verts, model.recover(d)[0], atol=1e-5)
    with pytest.raises(InvalidOptionError, match="got three"):
        Interpolate(model)(a, b, a)
    with pytest.raises(InvalidOptionError, match="steps should be"):
        Interpolate(model, steps=1)
    with pytest.raises(InvalidOptionError, match="space should be"):
        Interpolate(model, space="pixels")


def test_edit_spectrum(tiny):
    data, model, _ = tiny
    lam = data.evals["test"][0]
    task = EditSpectrum(model)
    same, lam0 = task(lam)
    assert np.allclose(same.verts, model.recover(lam)[0]) and np.allclose(lam0, lam)
    scaled, lam1 = task(lam, scale={(0, 4): 1.1})
    assert np.allclose(lam1[:4], 1.1 * lam[:4]) and np.allclose(lam1[4:], lam[4:])
    assert not np.allclose(scaled.verts, same.verts)
    _, lam2 = task(lam, set={3: (lam[2] + lam[4]) / 2})
    assert lam2[3] == (lam[2] + lam[4]) / 2
    with pytest.raises(InvalidOptionError, match="should still ascend, but eigenvalue 0 .* now exceeds eigenvalue 1"):
        task(lam, set={0: lam[-1] * 2})
    with pytest.raises(InvalidOptionError, match="index should be in 0..11"):
        task(lam, set={12: 1.0})
    with pytest.raises(InvalidOptionError, match="a band should be"):
        task(lam, scale={(5, 2): 1.1})


def test_style_transfer_moves_toward_the_style_donor(tiny):
    data, model, _ = tiny
    c = data.collection
    pose, style = c.test_remeshed["1000"][0], c.test_remeshed["500"][5]
    shape, info = StyleTransfer(model, steps=150)(pose, style)
    assert isinstance(shape, Mesh) and len(shape.verts) == 642
    assert info["spectral_distance_after"] < 0.5 * info["spectral_distance_before"]
    with pytest.raises(InvalidOptionError, match="lr should be positive"):
        StyleTransfer(model, lr=0)


def test_tasks_compose_as_plain_python(tiny):
    data, model, _ = tiny
    low = data.collection.test_remeshed["200"][0]
    high = SuperResolution(model)(low)
    edited, _ = EditSpectrum(model)(high, scale={(0, 12): 1.05})
    frames = Interpolate(model, steps=3)(high, edited)
    assert len(frames) == 3 and all(len(f.verts) == 642 for f in frames)


def test_task_subcommands_write_their_files(tiny, tmp_path, capsys):
    data, model, ckpt = tiny
    c = data.collection
    low = hearshape.save(tmp_path / "low.ply", c.test_remeshed["200"][0])
    other = hearshape.save(tmp_path / "other.ply", c.test_remeshed["500"][1])
    out = tmp_path / "high.ply"
    assert main(["superres", "--model", str(ckpt), "--mesh", str(low), "--out", str(out), "--figure", str(tmp_path / "sr.png")]) == 0
    assert len(hearshape.load(out).verts) == 642 and (tmp_path / "sr.png").stat().st_size > 10_000
    assert main(["superres", "--model", str(ckpt), "--mesh", str(low), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), "--steps", "3", "--out", str(tmp_path / "seq")]) == 0
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == ["step_000.ply", "step_001.ply", "step_002.ply"]
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), str(low), "--out", str(tmp_path / "bad")]) == 2
    assert "2 shapes (a sequence) or 4" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    assert main(["edit-spectrum", "--model", str(ckpt), "--mesh", str(low), "--scale", "0:6*1.1", "--set", "11=500",
                 "--out", str(tmp_path / "edit.ply")]) == 0
    with np.load(tmp_path / "edit.spectrum.npz") as z:
        assert np.isclose(z["eigenvalues"][11], 500) and np.allclose(z["eigenvalues"][:6], 1.1 * z["original"][:6])
    assert main(["edit-spectrum", "--model", str(ckpt), "--mesh", str(low), "--set", "three=2", "--out", str(tmp_path / "e2.ply")]) == 2
    assert "expected 'INDEX=VALUE'" in capsys.readouterr().err and not (tmp_path / "e2.ply").exists()
    assert main(["edit-spectrum", "--model", str(ckpt), "--mesh", str(low), "--out", str(tmp_path / "e3.npz")]) == 2
    assert "should be a mesh file" in capsys.readouterr().err and not (tmp_path / "e3.npz").exists()
    keep = tmp_path / "mine"
    keep.mkdir()
    (keep / "notes.txt").write_text("mine")
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), "--out", str(keep), "--overwrite", "true"]) == 2
    assert "holds other files" in capsys.readouterr().err and (keep / "notes.txt").read_text() == "mine"
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), "--steps", "2", "--out", str(tmp_path / "seq"),
                 "--overwrite", "true"]) == 0  # an earlier interpolation's folder may be replaced
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == ["step_000.ply", "step_001.ply"]
    assert main(["style-transfer", "--model", str(ckpt), "--pose", str(low), "--style", str(other), "--steps", "50",
                 "--out", str(tmp_path / "st.ply")]) == 0
    assert "spectral distance" in capsys.readouterr().out
    pts = tmp_path / "p.xyz"
    np.savetxt(pts, c.test_points[0])
    assert main(["superres", "--model", str(ckpt), "--mesh", str(pts), "--out", str(tmp_path / "x.ply")]) == 2
    assert "dense model" in capsys.readouterr().err and not (tmp_path / "x.ply").exists()


def test_estimate_spectrum_subcommand(tiny_points, tmp_path, capsys):
    data, _, ckpt = tiny_points
    c = data.collection
    pts = tmp_path / "p.xyz"
    np.savetxt(pts, c.test_points[0])
    truth = hearshape.save(tmp_path / "t.ply", Mesh(c.test[0], c.faces))
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(pts), "--truth", str(truth),
                 "--out", str(tmp_path / "s.npz"), "--figure", str(tmp_path / "s.png")]) == 0
    with np.load(tmp_path / "s.npz") as z:
        assert set(z.files) == {"model", "point_cloud_laplacian", "truth"}
    assert "error" in capsys.readouterr().out and (tmp_path / "s.png").exists()


# -- isospectralization ----------------------------------------------------------------------------


def test_isospectralize_lowers_the_spectral_error():
    from hearshape.plugins.tasks.isospectralize import Isospectralize
    from hearshape.testing import icosphere

    m = icosphere(2)
    target = Mesh(m.verts * [1.3, 1.0, 0.8], m.faces)
    out, info = Isospectralize("LinearFEM", stages=(4, 8), steps=25, lr=5e-3)(target, m)
    assert info["spectral_error_after"] < 0.5 * info["spectral_error_before"], info
    assert np.array_equal(out.faces, m.faces) and info["steps"] == 50
    with pytest.raises(InvalidOptionError, match="ascending"):
        Isospectralize(stages=(20, 10))
    with pytest.raises(InvalidOptionError, match="differentiates"):
        Isospectralize("PointCloudLaplacian")
    with pytest.raises(InvalidShapeError, match="deforms a mesh"):
        Isospectralize("LinearFEM", stages=(4,), steps=1)(target, PointCloud(m.verts))
    with pytest.raises(InvalidOptionError, match="the last stage needs 8"):
        Isospectralize("LinearFEM", stages=(4, 8), steps=1)(np.arange(1.0, 5.0), m)


def test_isospectral_refinement_of_a_recovery(tiny, tmp_path, capsys):
    data, model, ckpt = tiny  # LinearFEM, k = 12
    lam = data.evals["test"][0]
    from hearshape.plugins.tasks.isospectralize import Isospectralize

    start = SuperResolution(model)(data.collection.test_remeshed["1000"][0])
    out, info = Isospectralize("LinearFEM", stages=(12,), steps=30, lr=2e-3)(lam, start)
    assert info["spectral_error_after"] < info["spectral_error_before"], info
    target = hearshape.save(tmp_path / "target.ply", data.collection.test_remeshed["1000"][0])
    assert main(["isospectralize", "--model", str(ckpt), "--target", str(target), "--stages", "[12]", "--steps", "5",
                 "--out", str(tmp_path / "refined.ply")]) == 0
    assert "spectral error" in capsys.readouterr().out and len(hearshape.load(tmp_path / "refined.ply").verts) == 642
    assert main(["isospectralize", "--target", str(target), "--out", str(tmp_path / "x.ply")]) == 2
    assert "exactly one of --init" in capsys.readouterr().err


# -- matching --------------------------------------------------------------------------------------


def _remesh_pair(data, i=0, j=1):
    """Two held-out shapes remeshed to 1000 and 500 vertices, and the true map between them."""
    from scipy.spatial import cKDTree

    from hearshape.plugins.datasets.synthetic import fibonacci_sphere

    c = data.collection
    truth = cKDTree(fibonacci_sphere(500)).query(fibonacci_sphere(1000))[1]  # the same point of the sphere
    return c.test_remeshed["1000"][i], c.test_remeshed["500"][j], truth


def test_match_through_the_template_beats_descriptors(tiny):
    from hearshape.plugins.tasks.match import Match, cumulative_curve, geodesic_errors

    data, model, _ = tiny
    a, b, truth = _remesh_pair(data)
    ours = geodesic_errors(Match(model, refine=False)(a, b), truth, b)
    refined = geodesic_errors(Match(model)(a, b), truth, b)
    descriptors = geodesic_errors(Match(method="descriptors")(a, b), truth, b)
    assert ours.shape == (1000,) and refined.mean() < 0.05
    assert refined.mean() < descriptors.mean() / 3, (refined.mean(), descriptors.mean())
    t, frac = cumulative_curve(refined)
    assert t[-1] == 0.25 and np.all(np.diff(frac) >= 0) and frac[-1] > 0.95
    exact = geodesic_errors(truth, truth, b)
    assert np.allclose(exact, 0)
    with pytest.raises(InvalidOptionError, match="needs a model"):
        Match(method="hearshape")
    with pytest.raises(InvalidShapeError, match="the second is a point cloud"):
        Match(model)(a, PointCloud(b.verts))


def test_match_subcommand(tiny, tmp_path, capsys):
    data, _, ckpt = tiny
    a, b, _ = _remesh_pair(data)
    fa, fb = hearshape.save(tmp_path / "a.ply", a), hearshape.save(tmp_path / "b.ply", b)
    assert main(["match", str(fa), str(fb), "--model", str(ckpt), "--out", str(tmp_path / "m.npz"),
                 "--figure", str(tmp_path / "m.png")]) == 0
    with np.load(tmp_path / "m.npz") as z:
        assert z["p2p"].shape == (1000,) and z["p2p"].max() < 500
    assert (tmp_path / "m.png").exists()
    assert main(["match", str(fa), str(fb), "--out", str(tmp_path / "m2.npz")]) == 2
    assert "needs a model" in capsys.readouterr().err and not (tmp_path / "m2.npz").exists()


def test_a_preset_on_a_task_subcommand_is_a_clear_error(capsys):
    assert main(["superres", "--preset", "coma-dense", "--model", "m.ckpt", "--mesh", "a.ply", "--out", "b.ply"]) == 2
    assert "is for 'hearshape fit', not 'hearshape superres'" in capsys.readouterr().err
