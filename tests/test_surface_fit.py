"""The surface fit: a recovery's code and the input's pose fitted to the input's own surface."""

import json

import numpy as np
import pytest
import torch

from hearshape.cli import main
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.evaluate import shape_error
from hearshape.shapes import Contour, Mesh, PointCloud
from hearshape.surface_fit import fit_surface
from hearshape.tasks import SuperResolution
from hearshape.testing import random_rotation, transform


def _moved(mesh: Mesh, seed: int) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """The mesh under a random rigid motion, its vertices in a random order; the motion's R and t."""
    rng = np.random.default_rng(seed)
    R, t = random_rotation(rng), rng.normal(size=3)
    order = rng.permutation(mesh.n_points)
    inverse = np.argsort(order)
    moved = transform(Mesh(mesh.verts[order], inverse[mesh.faces]), R, t)
    return moved, R, t


def _decoded(model, z: torch.Tensor) -> np.ndarray:
    with torch.no_grad():
        return model.decode(z)[0].numpy().astype(np.float64)


def test_a_decoded_shape_is_found_again_from_a_far_code_in_any_pose(tiny):
    """The input is a shape the decoder can make exactly, moved and relabelled; from a code far from its
    own, the fit finds it again, in the template's frame, and the motion it reports undoes the move."""
    data, model, _ = tiny
    z_true = model.code_of(data.evals["test"][0])
    truth = _decoded(model, z_true)
    start = model.code_of(data.evals["test"][5])  # another held-out shape's code
    moved, R, t = _moved(Mesh(truth, model.faces), seed=1)
    fit = fit_surface(model, moved, start, curved=False)  # its flat faces are exactly the decoder's
    before = shape_error(_decoded(model, start)[None], truth[None])
    after = shape_error(fit.vertices[None], truth[None])
    assert after < 1e-3 * before, (before, after)
    assert fit.distance < 0.1 * fit.start_distance  # its floor: the curvature between samples
    assert fit.iterations >= 1
    # the reported motion undoes the move: T(R x + t) = x
    size = np.sqrt(((truth - truth.mean(0)) ** 2).sum(1).mean())
    assert np.allclose(fit.transform.rotation @ R, np.eye(3), atol=1e-2)
    assert np.linalg.norm(fit.transform.translation + t @ fit.transform.rotation.T) < 1e-2 * size
    # the input moved into the template's frame lies on the answer (what the tasks' figures draw)
    from scipy.spatial import cKDTree

    on = fit.registered(moved)
    assert isinstance(on, Mesh) and np.array_equal(on.faces, moved.faces)
    assert cKDTree(fit.vertices).query(on.verts)[0].max() < 1e-2 * size
    cloud = fit.registered(PointCloud(moved.verts))
    assert isinstance(cloud, PointCloud) and np.allclose(cloud.points, on.verts)


def test_a_model_deaf_to_size_fits_an_input_of_any_size(tiny):
    """With area-normalized spectra the answer has the family's size whatever the input's: the input
    is scaled to the start's area, and the transform reports that scale."""
    import copy
    from dataclasses import replace

    data, model, _ = tiny
    deaf = copy.deepcopy(model)
    deaf.spec = replace(model.spectrum_spec, normalize="area")
    truth = _decoded(model, model.code_of(data.evals["test"][2]))
    moved = _moved(Mesh(truth * 1.7, model.faces), seed=2)[0]
    fit = fit_surface(deaf, moved, model.code_of(data.evals["test"][4]), curved=False)
    assert fit.transform.scale == pytest.approx(1 / 1.7, rel=0.05)
    assert shape_error(fit.vertices[None], truth[None]) < 0.05 * shape_error(_decoded(model, model.code_of(data.evals["test"][4]))[None], truth[None])


def test_the_fit_brings_remeshed_copies_closer_than_their_spectra(tiny):
    """From coarse copies of held-out shapes (hearshape's remesher, moved rigidly and relabelled),
    the fitted answers err less than D(pi(lam)) from the same copies' spectra."""
    data, model, _ = tiny
    c = data.collection
    only, fitted, flat = [], [], []
    for i, low in enumerate(c.test_remeshed["200"][:6]):
        moved = _moved(low, seed=10 + i)[0]
        code = model.code_of(moved)
        only.append(_decoded(model, code))
        fitted.append(fit_surface(model, moved, code).vertices)
        flat.append(fit_surface(model, moved, code, curved=False).vertices)
    e_only, e_fit = shape_error(np.stack(only), c.test[:6]), shape_error(np.stack(fitted), c.test[:6])
    assert e_fit < 0.5 * e_only, (e_only, e_fit)
    # read as curved patches, the coarse copies' surfaces lie closer to the shapes they were cut from
    assert e_fit < shape_error(np.stack(flat), c.test[:6]), (e_fit, shape_error(np.stack(flat), c.test[:6]))


def test_curved_samples_follow_the_sphere_a_coarse_mesh_was_cut_from():
    from hearshape.align import surface_samples
    from hearshape.surface_fit import curved_samples
    from hearshape.testing import icosphere

    coarse = icosphere(1)  # 42 vertices on the unit sphere
    points, normals = curved_samples(coarse, 5000)
    flat = surface_samples(coarse, 5000)[0]
    gap = lambda p: np.abs(np.linalg.norm(p, axis=1) - 1).mean()  # noqa: E731
    assert gap(points) < 0.1 * gap(flat), (gap(points), gap(flat))
    radial = points / np.linalg.norm(points, axis=1, keepdims=True)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1) and (normals * radial).sum(1).min() > 0.99


def test_a_partial_point_cloud_fits_by_its_points_alone(tiny):
    """A scan sees part of the shape: the points of one half of a decoded shape, moved, bring a far
    start onto the whole shape, since only the points' distance to the decoded surface is read."""
    data, model, _ = tiny
    z_true = model.code_of(data.evals["test"][1])
    truth = _decoded(model, z_true)
    half = truth[truth[:, 0] > np.median(truth[:, 0])]
    rng = np.random.default_rng(3)
    R = random_rotation(rng)
    points = PointCloud(half @ R.T + 0.3)
    start = model.code_of(data.evals["test"][7])
    fit = fit_surface(model, points, start)
    before = shape_error(_decoded(model, start)[None], truth[None])
    after = shape_error(fit.vertices[None], truth[None])
    assert after < 0.05 * before, (before, after)
    # it read half of the answer, and says so where no prior holds the rest; the whole shape is covered
    from hearshape.task import partial_fit_warning

    whole = fit_surface(model, PointCloud(truth @ R.T + 0.3), start)
    assert 0.3 < fit.coverage < 0.7 and whole.coverage > 0.95, (fit.coverage, whole.coverage)
    assert fit.summary()["coverage"] == fit.coverage
    said = partial_fit_warning(fit, "half")
    assert said.startswith(f"half: the input lies near only {fit.coverage:.0%} of the fitted surface") and "fit_prior=0.3" in said
    assert partial_fit_warning(whole, "whole") is None
    assert partial_fit_warning(fit_surface(model, points, start, prior=0.3), "half") is None


def test_the_code_prior_holds_the_code_where_the_points_say_nothing(tiny):
    """With a prior, the fit of a half shape from a far start moves the code less the heavier the
    prior (the distance in the training codes' metric that it reports), and a prior far heavier than
    the points keeps the answer at the start; the distance it reports is the points' alone."""
    data, model, _ = tiny
    truth = _decoded(model, model.code_of(data.evals["test"][1]))
    points = PointCloud(truth[truth[:, 0] > np.median(truth[:, 0])])
    start = model.code_of(data.evals["test"][7])
    fits = {w: fit_surface(model, points, start, prior=w) for w in (0.0, 1.0, 1e6)}
    moved = {w: fits[w].code_distance for w in fits}
    assert moved[0.0] > moved[1.0] > moved[1e6] >= 0, moved
    assert moved[1e6] < 0.01 * moved[0.0], moved
    assert [fits[w].prior for w in fits] == [0.0, 1.0, 1e6] and fits[1.0].summary()["prior"] == 1.0
    stuck = shape_error(fits[1e6].vertices[None], _decoded(model, start)[None])
    assert stuck < 1e-3 * shape_error(truth[None], _decoded(model, start)[None])
    # the whitening is the training codes' own: their Mahalanobis distance, recomputed here
    from hearshape.surface_fit import CODE_RIDGE

    codes = np.asarray(model.calibration["train_codes"], dtype=np.float64)
    cov = np.cov(codes.T)
    cov += CODE_RIDGE * np.trace(cov) / len(cov) * np.eye(len(cov))
    step = (fits[1.0].code - start).numpy().astype(np.float64).ravel()
    assert fits[1.0].code_distance == pytest.approx(np.sqrt(step @ np.linalg.solve(cov, step)), rel=1e-6)
    assert fits[0.0].distance < fits[1.0].distance  # the free fit lies closer on the points


def test_the_reported_distance_is_the_points_alone(tiny, monkeypatch):
    """The prior's rows are part of the cost, not of the distance: every distance the fit computes
    reads as many residuals as the start's, which has no prior rows."""
    import hearshape.surface_fit as sf

    data, model, _ = tiny
    truth = _decoded(model, model.code_of(data.evals["test"][1]))
    points = PointCloud(truth[truth[:, 0] > np.median(truth[:, 0])])
    start = model.code_of(data.evals["test"][7])
    lengths, rms = [], sf._rms
    monkeypatch.setattr(sf, "_rms", lambda r, kept: lengths.append(len(r)) or rms(r, kept))
    fit = fit_surface(model, points, start, prior=1.0)
    assert fit.iterations >= 1 and len(lengths) == 2 and lengths[0] == lengths[1], lengths
    # and it is the distance of the answer: a fit from the answer, without steps or the prior, starts there
    again = fit_surface(model, fit.registered(points), fit.code, iterations=0)
    assert again.distance == pytest.approx(fit.distance, rel=0.05)


def test_a_model_without_training_codes_refuses_the_prior(tiny):
    import copy

    data, model, _ = tiny
    bare = copy.deepcopy(model)
    bare.calibration = {}
    points = PointCloud(_decoded(model, model.code_of(data.evals["test"][2])))
    start = model.code_of(data.evals["test"][6])
    with pytest.raises(InvalidOptionError, match="needs the model's training codes"):
        fit_surface(bare, points, start, prior=10.0)
    fit = fit_surface(bare, points, start)  # without the prior it fits as any model does
    assert fit.prior == 0.0 and fit.code_distance is None
    assert np.allclose(fit.vertices, fit_surface(model, points, start).vertices)


def test_no_iterations_answer_the_start(tiny):
    data, model, _ = tiny
    low = data.collection.test_remeshed["500"][0]
    code = model.code_of(low)
    fit = fit_surface(model, low, code, iterations=0)
    assert fit.iterations == 0 and np.allclose(fit.vertices, _decoded(model, code))
    assert fit.distance == pytest.approx(fit.start_distance)


def test_bad_options_and_inputs_are_refused(tiny):
    data, model, _ = tiny
    low = data.collection.test_remeshed["500"][0]
    with pytest.raises(InvalidOptionError, match="iterations"):
        fit_surface(model, low, iterations=-1)
    with pytest.raises(InvalidOptionError, match="trim"):
        fit_surface(model, low, trim=1.0)
    with pytest.raises(InvalidShapeError, match="3D mesh or point cloud, got a contour"):
        fit_surface(model, Contour(np.c_[np.cos(np.linspace(0, 6, 40)), np.sin(np.linspace(0, 6, 40))]))
    with pytest.raises(InvalidOptionError, match="fit should be one of"):
        SuperResolution(fit="mesh")
    for bad in (-1.0, float("nan"), float("inf"), True, "1"):
        with pytest.raises(InvalidOptionError, match="prior should be a non-negative number"):
            fit_surface(model, low, prior=bad)
    assert fit_surface(model, low, prior=np.float32(0.5), iterations=0).prior == 0.5  # numpy scalars are numbers
    from hearshape.tasks import EstimateSpectrum, Recover

    for task in (SuperResolution, Recover, EstimateSpectrum):
        with pytest.raises(InvalidOptionError, match="fit_prior should be a non-negative number"):
            task(fit="surface", fit_prior=-0.5)


def test_superres_fit_surface_from_python_and_the_command_line(tiny, tmp_path, capsys):
    """``fit="surface"`` answers the fitted shape and reports the fit; the CLI writes it beside the mesh."""
    from hearshape.io import save

    data, model, ckpt = tiny
    c = data.collection
    low = _moved(c.test_remeshed["200"][2], seed=4)[0]
    plain, fitted = SuperResolution()(model, low), SuperResolution(fit="surface")(model, low)
    assert shape_error(fitted.shape.verts[None], c.test[2:3]) < shape_error(plain.shape.verts[None], c.test[2:3])
    info = fitted.info["surface_fit"]
    assert info["distance"] < info["start_distance"] and np.allclose(np.linalg.det(info["rotation"]), 1)
    assert "surface_fit" not in plain.info
    from matplotlib.image import imread

    img = imread(fitted.figure(tmp_path / "fitted.png"))[..., :3]  # the input drawn registered, beside the answer
    half = img.shape[1] // 2
    assert (img[:, :half].min(-1) < 0.9).mean() > 0.05 and (img[:, half:].min(-1) < 0.9).mean() > 0.05
    save(tmp_path / "low.ply", low)
    out = tmp_path / "high.ply"
    assert main(["superres", "--model", str(ckpt), "--mesh", str(tmp_path / "low.ply"), "--fit", "surface", "--out", str(out)]) == 0
    assert "surface fit: rms distance to the input" in capsys.readouterr().out
    (side,) = tmp_path.glob("high.*.npz")
    assert json.loads(str(np.load(side)["info"]))["surface_fit"]["iterations"] >= 1
    flat = tmp_path / "flat.ply"
    assert main(["superres", "--model", str(ckpt), "--mesh", str(tmp_path / "low.ply"), "--fit", "surface",
                 "--fit_curved", "false", "--out", str(flat)]) == 0
    from hearshape.io import load

    assert np.allclose(load(flat).verts, SuperResolution(fit="surface", fit_curved=False)(model, load(tmp_path / "low.ply")).shape.verts,
                       atol=1e-5)
    assert not np.allclose(load(flat).verts, load(out).verts, atol=1e-5)
    assert main(["superres", "--model", str(ckpt), "--mesh", str(tmp_path / "low.ply"), "--fit", "mesh",
                 "--out", str(tmp_path / "other.ply")]) == 2
    assert not (tmp_path / "other.ply").exists()


def test_recover_fits_each_mesh_and_refuses_a_spectrum(tiny):
    from hearshape.tasks import Recover

    data, model, _ = tiny
    c = data.collection
    lows = [_moved(c.test_remeshed["200"][i], seed=20 + i)[0] for i in (3, 4)]
    out = Recover(fit="surface")(model, *lows, names=["a", "b"])
    for low, name in zip(lows, ["a", "b"]):
        assert np.allclose(out[name].verts, fit_surface(model, low).vertices)
        assert out.info["surface_fit"][name]["distance"] < out.info["surface_fit"][name]["start_distance"]
    held = Recover(fit="surface", fit_prior=1e6)(model, lows[0])  # the task hands its prior to the fit
    assert held.info["surface_fit"]["shape_000"]["prior"] == 1e6
    assert np.allclose(held.shape.verts, fit_surface(model, lows[0], prior=1e6).vertices)
    with pytest.raises(InvalidOptionError, match="a spectrum has none"):
        Recover(fit="surface")(model, data.evals["test"][0])


def test_the_evaluation_reports_the_fit_beside_the_spectrum_only_answers(tiny, tmp_path):
    from hearshape.evaluate import evaluate, write_report

    data, model, _ = tiny
    metrics = evaluate(model, data, fit_surface=2)
    rows = metrics["surface_fit"]
    assert rows["n"] == 2 and set(rows["fitted"]) == set(rows["spectrum_only"]) == {"own", *data.collection.test_unseen}
    assert set(rows["fitted"]["own"]) == {"full", *data.collection.test_remeshed}
    assert rows["fitted"]["own"]["200"] < rows["spectrum_only"]["own"]["200"]
    text = write_report(metrics, tmp_path).read_text()
    assert f"| {metrics['remeshed_by']} | surface fit |" in text and "Fitted to the input's surface" in text
