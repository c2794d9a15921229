"""The tasks on a tiny trained model: the one contract, in Python, composed, and from the command line."""

import inspect
import json
import re

import numpy as np
import pytest
import yaml

import hearshape
from conftest import data_file
from hearshape.cli import main
from hearshape.errors import InvalidOptionError, InvalidShapeError
from hearshape.evaluate import NearestNeighbour, shape_error
from hearshape.shapes import Mesh, PointCloud
from hearshape.task import Result, Task, confidence_report, mesh_spectra
from hearshape.tasks import EditSpectrum, EstimateSpectrum, Interpolate, Recover, StyleTransfer, SuperResolution

TASKS = hearshape.default_registry().names("task")


def test_a_tasks_options_in_python_are_checked_as_the_command_line_checks_them(tmp_path):
    """Built in Python, a task's options meet their type hints, as jsonargparse makes them meet on the
    command line: a string where a flag is asked was taken as True, an integer where a list is asked
    failed later on a bare TypeError."""
    from hearshape.tasks import Isospectralize, Match

    cases = [(lambda: Match(refine="false"), "Match: refine should be True or False, got 'false'"),
             (lambda: Isospectralize(stages=10), "Isospectralize: stages should be a list of integers or None, got 10"),
             (lambda: Isospectralize(stages=["10"]), r"Isospectralize: stages should be a list of integers or None, got \['10'\]"),
             (lambda: Recover(workers=2.5), "Recover: workers should be an integer, got 2.5"),
             (lambda: Recover(fit="surfce"), "Recover: fit should be one of 'none', 'surface', got 'surfce'")]
    for make, said in cases:
        with pytest.raises(InvalidOptionError, match=said):
            make()
    assert Isospectralize(stages=np.array([10, 20])).stages == (10, 20) and Match(refine=False).refine is False
    assert inspect.signature(Match).parameters["refine"].annotation in (bool, "bool")  # the command line reads the same signature


def test_every_task_is_registered_with_a_subcommand():
    from hearshape.cli import tasks

    assert {"Recover", "SuperResolution", "EstimateSpectrum", "Interpolate", "EditSpectrum", "StyleTransfer", "Match",
            "Isospectralize"} <= set(TASKS)
    assert {"recover", "superres", "estimate-spectrum", "interpolate", "edit-spectrum", "style-transfer", "match",
            "isospectralize"} <= set(tasks())
    import hearshape.tasks

    assert set(dir(hearshape.tasks)) == set(TASKS) and hearshape.tasks.Match is hearshape.default_registry().get("task", "Match")
    with pytest.raises(ImportError):
        from hearshape.tasks import NoSuchTask  # noqa: F401


@pytest.mark.parametrize("name", TASKS)
def test_task_contract_options_in_the_constructor_and_a_parser_from_its_signature(name, tmp_path):
    """Options only in __init__ (every one typed and documented), defaults written once: the
    subcommand's defaults are the signature's, and a YAML config of class_path/init_args builds it."""
    from jsonargparse import ArgumentParser

    cls = hearshape.default_registry().get("task", name)
    params = [p for p in inspect.signature(cls.__init__).parameters.values() if p.name != "self"]
    assert all(p.annotation is not inspect.Parameter.empty for p in params), name
    assert "model" not in [p.name for p in params], "a task's constructor takes only options"
    parser = cls.parser()
    defaults = parser.get_defaults()
    helps = {a.dest: a.help for a in parser._actions}
    for p in params:
        if p.name == "discretization" and cls.discretization_default is not None:
            # None in Python means this discretization; the command line spells it out, so that
            # --discretization.OPTION alone refines it
            got = defaults[p.name].as_dict()
            assert p.default is None and got["class_path"] == cls.discretization_default["class_path"], name
            assert cls(discretization=got).discretization.options == cls().basis_discretization().options, name
        else:
            assert defaults[p.name] == p.default, (name, p.name)
        assert helps.get(p.name), f"{name}: option {p.name} has no help: document it in the docstring's Parameters"
    # the same options as a class_path/init_args config, as YAML users write them
    cfg_parser = ArgumentParser(exit_on_error=False)
    cfg_parser.add_argument("--task", type=Task)
    init = {p.name: p.default for p in params}
    text = yaml.safe_dump({"task": {"class_path": name, "init_args": init}})
    cfg = cfg_parser.parse_string(text)
    task = cfg_parser.instantiate(cfg).task
    assert type(task) is cls
    again = cfg_parser.parse_string(cfg_parser.dump(cfg))
    assert again.task == cfg.task


def test_superres_gives_the_template_resolution_in_correspondence(tiny):
    data, model, _ = tiny
    c = data.collection
    task = SuperResolution()
    low = c.test_remeshed["1000"]
    out = [task(model, m) for m in low]
    assert all(isinstance(o, Result) and isinstance(o.shape, Mesh) for o in out)
    assert all(len(o.shape.verts) == 642 and np.array_equal(o.shape.faces, c.faces) for o in out)
    assert np.allclose(out[0].shape.verts, model.recover(data.evals["test_1000"][0])[0], atol=1e-5)
    err = shape_error(np.stack([o.shape.verts for o in out]), c.test)
    nn = NearestNeighbour(data.evals["train"][data._train_idx], c.train[data._train_idx])
    nn_err = shape_error(nn.recover(data.evals["test_1000"]), c.test)
    assert err < nn_err, (err, nn_err)
    with pytest.raises(InvalidShapeError, match="point cloud .* dense model"):
        task(model, PointCloud(c.test_points[0]))


def test_the_python_api_takes_what_a_user_would_pass_and_names_what_it_cannot(tiny, tmp_path):
    data, model, ckpt = tiny
    c = data.collection
    mesh = c.test_remeshed["500"][0]
    # a task's model as a checkpoint path; model.recover of meshes, as every task reads them
    by_path = SuperResolution()(str(ckpt), mesh)
    np.testing.assert_allclose(by_path.shape.verts, SuperResolution()(model, mesh).shape.verts, atol=1e-6)
    np.testing.assert_allclose(model.recover(mesh)[0], by_path.shape.verts, atol=1e-6)
    assert model.recover([mesh, c.test_remeshed["200"][0]]).shape == (2, 642, 3)
    refused = [
        (lambda: SuperResolution()(None, mesh), "SuperResolution needs a model: .* got None"),
        (lambda: SuperResolution()(3, mesh), "should be a SpectralModel, .* got a value of type int"),
        (lambda: model.recover("abc"), r"expected a spectrum of k=12 eigenvalues \(numbers\), got a str \('abc'\)"),
        (lambda: hearshape.save(tmp_path / "x.ply", mesh.verts), "expected a Mesh, PointCloud or Contour .* got a ndarray"),
        (lambda: hearshape.save(mesh, str(tmp_path / "x.ply")), "the path comes first"),
        (lambda: hearshape.repair(PointCloud(mesh.verts)), "repair fixes meshes; got a point cloud"),
        (lambda: hearshape.spectra(str(tmp_path / "x.ply"), "LinearFEM", k=3), "spectra takes a list of shapes or paths, got one path"),
        (lambda: hearshape.spectrum(mesh, "LinearFEM", k=3, repair="no"), "repair should be True or False, got 'no'"),
    ]
    for call, message in refused:
        with pytest.raises((InvalidOptionError, InvalidShapeError), match=message):
            call()
    assert not (tmp_path / "x.ply").exists()
    # repair reads a path as load does
    path = hearshape.save(tmp_path / "m.ply", mesh)
    assert np.array_equal(hearshape.repair(path).faces, hearshape.repair(mesh).faces)


def test_a_point_model_whose_rho_gives_no_spectrum_still_answers_and_says_so(tiny_points):
    # an under-trained point model: rho(E(P)) has eigenvalues <= 0; D(E(P)) does not need them
    data, model, _ = tiny_points
    P = PointCloud(data.collection.test_points[0])
    hook = model.rho.register_forward_hook(lambda module, args, out: -out.abs() - 1)
    try:
        result = Recover()(model, P)
    finally:
        hook.remove()
    assert np.allclose(result.shape.verts, Recover()(model, P).shape.verts, atol=1e-6)  # the same shape as without the hook
    c = result.info["confidence"]
    assert c["cycle_residual"] is None and c["beyond_99th"] and "eigenvalues <= 0" in c["note"]
    assert len(result.warnings) == 1 and "undefined (rho gives eigenvalues <= 0)" in result.warnings[0]
    # ranked among the held-out point clouds: a residual that is undefined has no percentile to show
    assert c["reference"] == "point clouds" and c["cycle_residual_percentile"] is None
    assert "eigenvalues <= 0)):" in result.warnings[0] and "percentile 0" not in result.warnings[0], result.warnings[0]


def test_one_rule_for_point_clouds_in_every_task(tiny_points):
    """A point cloud enters through the point encoder, z = E(P), in recover, superres, interpolate,
    style transfer and edit-spectrum alike; a mesh through pi of its spectrum."""
    import torch

    data, model, _ = tiny_points
    c = data.collection
    P = PointCloud(c.test_points[0])
    with torch.no_grad():
        z = model.encode(torch.tensor(np.array(P.points), dtype=torch.float32)[None])
        expected = model.decode(z)[0].numpy()
        rho = np.sort(model.untransform(model.rho(z))[0].numpy())
    assert np.allclose(Recover()(model, P).shape.verts, expected, atol=1e-5)
    assert np.allclose(SuperResolution()(model, P).shape.verts, expected, atol=1e-5)
    assert np.allclose(Interpolate(steps=2)(model, P, c.test_remeshed["500"][0])["step_000"].verts, expected, atol=1e-5)
    assert np.allclose(model.spectrum_of(P), rho, atol=1e-5)
    edited = EditSpectrum()(model, P)
    assert np.allclose(edited.arrays["original"], rho, atol=1e-5)
    mesh = c.test_remeshed["500"][0]
    assert np.allclose(Recover()(model, mesh).shape.verts, model.recover(model.spectrum_spec.compute(mesh))[0], atol=1e-5)


def test_recover_many_inputs_in_one_batch(tiny, tmp_path):
    data, model, _ = tiny
    c = data.collection
    inputs = [c.test_remeshed["500"][0], c.test_remeshed["200"][1], data.evals["test"][2]]
    many = Recover()(model, *inputs, names=["a", "b", "c"])
    assert list(many.shapes) == ["a", "b", "c"]
    for name, x in zip("abc", inputs):
        assert np.allclose(many[name].verts, Recover()(model, x).shape.verts, atol=1e-5)
    written = many.save(tmp_path / "out")
    assert sorted(p.name for p in written) == ["a.ply", "b.ply", "c.ply"] and all(p.exists() for p in written)
    with pytest.raises(hearshape.ShapeIOError, match="exists"):
        many.save(tmp_path / "out")
    assert len(many.save(tmp_path / "out", overwrite=True)) == 3  # an earlier result's folder may be replaced
    # an (n, k) array is n spectra, as SpectralModel.recover takes it, beside other inputs
    rows = Recover()(model, data.evals["test"][:2], inputs[0])
    assert list(rows.shapes) == ["shape_000", "shape_001", "shape_002"] and len(rows.info["confidence"]) == 3
    assert np.allclose(rows["shape_001"].verts, model.recover(data.evals["test"][1]), atol=1e-5)
    named = Recover()(model, data.evals["test"][:2], inputs[0], names=["pair", "one"])  # an array's name is its rows'
    assert list(named.shapes) == ["pair_000", "pair_001", "one"]
    with pytest.raises(InvalidOptionError, match="names should give one name per input: 1 names for 2 inputs"):
        Recover()(model, inputs[0], inputs[1], names=["a"])
    with pytest.raises(InvalidShapeError, match=r"expected a shape here .*got an array of shape \(5, 3\); wrap vertex arrays"):
        SuperResolution()(model, np.zeros((5, 3)))
    # a figure in Python follows the command line's rules: an image format, and nothing replaced unasked
    for bad in ("f.gif", "f.xyz", "f"):
        with pytest.raises(hearshape.ShapeIOError, match=f"{bad}: expected an image path"):
            rows.figure(tmp_path / bad)
    assert rows.figure(tmp_path / "f.png").stat().st_size > 0
    with pytest.raises(hearshape.ShapeIOError, match=r"f.png exists; pass overwrite=True \(CLI: --overwrite true\)"):
        rows.figure(tmp_path / "f.png")
    rows.figure(tmp_path / "f.png", overwrite=True)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")] and not (tmp_path / "f.gif").exists()


def test_estimate_spectrum_from_points(tiny_points, tiny):
    data, model, _ = tiny_points
    c = data.collection
    est = EstimateSpectrum()(model, PointCloud(c.test_points[0]))
    assert set(est.arrays) == {"model", "point_cloud_laplacian"} and not est.shapes
    assert est["model"].shape == (12,) and est["point_cloud_laplacian"].shape == (12,)
    truth = data.evals["test"][0]
    assert np.abs(est["model"] - truth).sum() < np.abs(data.evals["train"].mean(0) * 3 - truth).sum()
    scored = EstimateSpectrum()(model, PointCloud(c.test_points[0]), Mesh(c.test[0], c.faces))
    assert np.allclose(scored["truth"], truth, rtol=1e-6) and scored["error_model"] < scored["error_point_cloud_laplacian"]
    with pytest.raises(InvalidShapeError, match="needs a point-cloud model"):
        EstimateSpectrum()(tiny[1], PointCloud(c.test_points[0]))
    with pytest.raises(InvalidShapeError, match="too few points for this point-cloud model: 5"):
        EstimateSpectrum()(model, PointCloud(c.test_points[0][:5]))


def test_estimate_spectrum_fitted_to_the_points(tiny_points):
    """``fit="surface"``: rho at the code fitted to the points (the same fit as fit_surface's), the
    one-pass estimate kept as ``unfitted``, and the fit's distances in ``info``."""
    from hearshape.surface_fit import fit_surface

    data, model, _ = tiny_points
    c = data.collection
    points, truth = PointCloud(c.test_points[3]), Mesh(c.test[3], c.faces)
    from hearshape.surface_fit import SPECTRUM_PRIOR

    plain = EstimateSpectrum()(model, points, truth)
    assert EstimateSpectrum(fit="surface").fit_prior == SPECTRUM_PRIOR == 0.3  # a fit for rho keeps the code where rho learned
    for prior in (0.0, 0.3):
        est = EstimateSpectrum(fit="surface", fit_prior=prior)(model, points, truth)
        assert set(est.arrays) == {"model", "unfitted", "point_cloud_laplacian", "truth"}
        assert np.allclose(est["unfitted"], plain["model"])
        assert np.allclose(est["model"], model.spectrum_of_code(fit_surface(model, points, prior=prior).code))
        assert np.all(np.diff(est["model"]) >= 0) and not np.allclose(est["model"], est["unfitted"])
        fit = est.info["surface_fit"]
        assert fit["prior"] == prior and fit["distance"] < fit["start_distance"] and fit["iterations"] >= 1
        assert est.info["error_unfitted"] == pytest.approx(plain.info["error_model"])
        assert "surface fit: rms distance to the points" in est.message


def test_interpolation_ends_are_the_inputs_recoveries(tiny, tmp_path, capsys):
    data, model, ckpt = tiny
    c = data.collection
    a, b, d = c.test_remeshed["500"][0], c.test_remeshed["1000"][1], data.evals["test"][2]
    rec = lambda s: SuperResolution()(model, s).shape.verts  # noqa: E731
    for space in ("latent", "spectrum"):
        seq = Interpolate(steps=4, space=space)(model, a, b)
        assert list(seq.shapes) == ["step_000", "step_001", "step_002", "step_003"]
        assert np.allclose(seq["step_000"].verts, rec(a), atol=1e-5) and np.allclose(seq["step_003"].verts, rec(b), atol=1e-5)
        assert not np.allclose(seq["step_001"].verts, seq["step_002"].verts)
        grid = Interpolate(steps=3, space=space)(model, a, b, a, d)
        assert len(grid.shapes) == 9
        assert np.allclose(grid["row_0_col_2"].verts, rec(b), atol=1e-5)
        assert np.allclose(grid["row_2_col_2"].verts, model.recover(d)[0], atol=1e-5)
    with pytest.raises(InvalidOptionError, match="got 3"):
        Interpolate()(model, a, b, a)
    two = tmp_path / "two.npz"  # two spectra in one file: never the first of them without a word
    np.savez(two, eigenvalues=data.evals["test"][:2])
    with pytest.raises(hearshape.ShapeIOError, match="two.npz: holds 2 spectra; expected one here"):
        Interpolate()(model, str(two), b)
    for argv, out in ((["interpolate", str(two), str(two)], "frames"), (["edit-spectrum", "--mesh", str(two)], "e.ply")):
        assert main([*argv, "--model", str(ckpt), "--out", str(tmp_path / out)]) == 2
        assert "holds 2 spectra; expected one here" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "cache") == ["two.npz"]  # (the spectra's cache: conftest's)
    with pytest.raises(InvalidOptionError, match="steps should be"):
        Interpolate(steps=1)
    with pytest.raises(InvalidOptionError, match="space should be"):
        Interpolate(space="pixels")


def test_edit_spectrum(tiny):
    data, model, _ = tiny
    lam = data.evals["test"][0]
    same = EditSpectrum()(model, lam)
    assert np.allclose(same.shape.verts, model.recover(lam)[0]) and np.allclose(same["eigenvalues"], lam)
    scaled = EditSpectrum(scale=["0:4*1.1"])(model, lam)
    assert np.allclose(scaled["eigenvalues"][:4], 1.1 * lam[:4]) and np.allclose(scaled["eigenvalues"][4:], lam[4:])
    far = EditSpectrum(scale=[f"0:{len(lam)}*50"])(model, lam)  # far past the family: the answer says so
    assert far.info["confidence"]["beyond_99th"] and not same.info["confidence"]["beyond_99th"]
    assert far.warnings == [w for w in far.warnings if w.startswith("the edited spectrum: pi and rho disagree")] != []
    assert not np.allclose(scaled.shape.verts, same.shape.verts)
    mid = (lam[2] + lam[4]) / 2
    assert EditSpectrum(set=[f"3={float(mid)!r}"])(model, lam)["eigenvalues"][3] == mid
    with pytest.raises(InvalidOptionError, match="should still ascend, but eigenvalue 0 .* now exceeds eigenvalue 1"):
        EditSpectrum(set=[f"0={lam[-1] * 2}"])(model, lam)
    with pytest.raises(InvalidOptionError, match="index should be in 0..11"):
        EditSpectrum(set=["12=1.0"])(model, lam)
    with pytest.raises(InvalidOptionError, match="a band should be"):
        EditSpectrum(scale=["5:2*1.1"])(model, lam)
    with pytest.raises(InvalidOptionError, match="expected 'LO:HI\\*FACTOR'"):
        EditSpectrum(scale=["5*1.1"])


def test_style_transfer_moves_toward_the_style_donor(tiny):
    data, model, _ = tiny
    c = data.collection
    pose, style = c.test_remeshed["1000"][0], c.test_remeshed["500"][5]
    result = StyleTransfer()(model, pose, style)
    assert isinstance(result.shape, Mesh) and len(result.shape.verts) == 642
    assert result["spectral_distance_after"] < 0.75 * result["spectral_distance_before"]
    # the optimization keeps going toward the donor's spectrum: twice the steps, closer still
    longer = StyleTransfer(steps=600)(model, pose, style)
    assert longer["spectral_distance_after"] < 0.9 * result["spectral_distance_after"]
    with pytest.raises(InvalidOptionError, match="lr should be positive"):
        StyleTransfer(lr=0)


def test_each_mesh_input_is_solved_once(tiny, tmp_path, monkeypatch):
    """A task that reads a mesh shares its one eigensolve between the code, the target and the
    confidence (interpolate and style transfer solved every mesh twice); the answers are unchanged."""
    import sys

    spectrum_module = sys.modules["hearshape.spectrum"]  # (hearshape.spectrum is the function)
    data, model, _ = tiny
    c = data.collection
    a, b = c.test_remeshed["500"][0], c.test_remeshed["1000"][1]
    own = {"a": model.confidence(a), "b": model.confidence(b)}  # each mesh read on its own, as before
    ends = (SuperResolution()(model, a).shape.verts, SuperResolution()(model, b).shape.verts)
    solved = []
    plain = spectrum_module.spectrum

    def counted(shape, *args, **kwargs):
        solved.append(shape)
        return plain(shape, *args, **kwargs)

    monkeypatch.setattr(spectrum_module, "spectrum", counted)
    runs = {"sequence": (lambda: Interpolate(steps=3)(model, a, b), 2), "grid": (lambda: Interpolate(steps=2)(model, a, b, b, a), 2),  # a mesh given twice: solved once
            "transfer": (lambda: StyleTransfer(steps=5)(model, a, b), 2), "superres": (lambda: SuperResolution()(model, a), 1),
            "edit": (lambda: EditSpectrum()(model, b), 1)}
    results = {}
    for name, (call, n) in runs.items():
        monkeypatch.setenv("HEARSHAPE_CACHE_DIR", str(tmp_path / name))  # an empty cache: every spectrum is solved here
        del solved[:]
        results[name] = call()
        assert len(solved) == n, (name, len(solved))
    seq, grid, transfer, superres, edit = results.values()
    assert np.allclose(superres.shape.verts, ends[0]) and superres.info["confidence"] == own["a"]
    assert np.allclose(edit.shape.verts, ends[1], atol=1e-5)
    exact = model.spectrum_spec.compute(b)  # the solver's float64 values, not the networks' float32 copy
    assert edit["eigenvalues"].dtype == np.float64 and np.array_equal(edit["eigenvalues"], exact)
    assert np.allclose(seq["step_000"].verts, ends[0], atol=1e-5) and np.allclose(seq["step_002"].verts, ends[1], atol=1e-5)
    assert np.allclose(grid["row_1_col_0"].verts, ends[1], atol=1e-5)
    assert seq.info["confidence"] == {"input 1": own["a"], "input 2": own["b"]}
    assert transfer.info["confidence"] == {"the pose donor": own["a"], "the style donor": own["b"]}


def test_tasks_compose_as_plain_python(tiny, tmp_path):
    data, model, _ = tiny
    low = data.collection.test_remeshed["200"][0]
    high = SuperResolution()(model, low)
    edited = EditSpectrum(scale=["0:12*1.05"])(model, high)
    frames = Interpolate(steps=3)(model, high, edited)
    assert len(frames.shapes) == 3 and all(len(f.verts) == 642 for f in frames.shapes.values())
    assert np.allclose(frames["step_000"].verts, Recover()(model, high.shape).shape.verts, atol=1e-5)
    frames.figure(tmp_path / "frames.png")
    assert (tmp_path / "frames.png").stat().st_size > 10_000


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
    # a figure or an output that cannot be written is refused before the work, in one line, with nothing written
    for figure, said in ((tmp_path / "nowhere" / "sr.png", "its folder"), (tmp_path / "sr.gif", "expected an image path")):
        assert main(["superres", "--model", str(ckpt), "--mesh", str(low), "--out", str(tmp_path / "h2.ply"), "--figure", str(figure)]) == 2
        err = capsys.readouterr().err
        assert said in err and "Traceback" not in err and not (tmp_path / "h2.ply").exists() and not figure.exists()
    assert main(["superres", "--model", str(ckpt), "--mesh", str(low), "--out", str(tmp_path / "nowhere" / "h2.ply")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporary files left
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), "--steps", "3", "--out", str(tmp_path / "seq")]) == 0
    assert sorted(p.name for p in (tmp_path / "seq").glob("*.ply")) == ["step_000.ply", "step_001.ply", "step_002.ply"]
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
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), "--out", str(keep), "--overwrite", "true",
                 "--figure", str(tmp_path / "keep.png")]) == 2
    assert "holds other files" in capsys.readouterr().err and (keep / "notes.txt").read_text() == "mine"
    assert main(["superres", "--model", str(ckpt), "--mesh", str(low), "--out", str(keep)]) == 2  # one shape, a folder
    assert "exists, a folder: for one shape name a file (.ply" in capsys.readouterr().err
    assert not (tmp_path / "keep.png").exists()  # drawn beside its place, and dropped when the save failed
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), "--steps", "2", "--out", str(tmp_path / "seq"),
                 "--overwrite", "true"]) == 0  # an earlier interpolation's folder may be replaced
    assert sorted(p.name for p in (tmp_path / "seq").glob("*.ply")) == ["step_000.ply", "step_001.ply"]
    # a file of the user's own put into an earlier result's folder: the folder is no longer replaced
    (tmp_path / "seq" / "mynotes.txt").write_text("precious")
    assert main(["interpolate", "--model", str(ckpt), str(low), str(other), "--steps", "2", "--out", str(tmp_path / "seq"),
                 "--overwrite", "true"]) == 2
    assert "did not write (mynotes.txt)" in capsys.readouterr().err and (tmp_path / "seq" / "mynotes.txt").read_text() == "precious"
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
        assert set(z.files) == {"model", "point_cloud_laplacian", "truth", "info"}
        scores = json.loads(str(z["info"]))
        assert scores["error_model"] < scores["error_point_cloud_laplacian"], scores
    assert "error" in capsys.readouterr().out and (tmp_path / "s.png").exists()
    # a true surface that no spectrum can be computed of: its file is named, nothing written
    pieces = hearshape.save(tmp_path / "two.ply", Mesh(np.vstack([c.test[0], c.test[0] + 5]), np.vstack([c.faces, c.faces + len(c.test[0])])))
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(pts), "--truth", str(pieces), "--out", str(tmp_path / "x.npz")]) == 2
    assert f"{pieces}: LinearFEM: mesh has 2 connected components" in capsys.readouterr().err and not (tmp_path / "x.npz").exists()
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(pts), "--fit", "surface", "--fit_prior", "0.3",
                 "--out", str(tmp_path / "f.npz")]) == 0
    with np.load(tmp_path / "f.npz") as z:
        assert {"model", "unfitted"} <= set(z.files) and json.loads(str(z["info"]))["surface_fit"]["prior"] == 0.3
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(pts), "--fit", "surface", "--fit_prior", "-1",
                 "--out", str(tmp_path / "bad.npz")]) == 2
    assert "fit_prior should be a non-negative number" in capsys.readouterr().err and not (tmp_path / "bad.npz").exists()


# -- isospectralization ----------------------------------------------------------------------------


@pytest.mark.parametrize("solver,steps", [("gauss-newton", 5), ("adam", 25)])
def test_isospectralize_lowers_the_spectral_error(solver, steps):
    from hearshape.tasks import Isospectralize
    from hearshape.testing import icosphere

    m = icosphere(2)
    target = Mesh(m.verts * [1.3, 1.0, 0.8], m.faces)
    result = Isospectralize("LinearFEM", stages=[4, 8], steps=steps, lr=5e-3, solver=solver)(None, target, m)
    out, info = result.shape, result.info
    # Levenberg-Marquardt in 5 trials a stage goes further than Adam in 25 (the objective is the same)
    assert info["spectral_error_after"] < (0.1 if solver == "gauss-newton" else 0.5) * info["spectral_error_before"], info
    assert np.array_equal(out.faces, m.faces) and info["solver"] == solver
    # Adam takes every step; Levenberg-Marquardt at most that many, ending a stage once it has converged
    assert info["steps"] == 2 * steps if solver == "adam" else 2 <= info["steps"] <= 2 * steps
    # every evaluation is counted; after each stage's first, most are Ritz steps from the last basis
    counts = info["eigensolves"]
    assert counts["lanczos"] + counts["ritz"] == (2 * steps if solver == "adam" else info["steps"] + 2), counts
    assert counts["ritz"] >= 0.5 * info["steps"], counts
    with pytest.raises(InvalidOptionError, match="ascending"):
        Isospectralize(stages=[20, 10])
    with pytest.raises(InvalidOptionError, match="discretization should be one of .CubicFEM., .LinearFEM. or None, got .PointCloudLaplacian."):
        Isospectralize("PointCloudLaplacian")
    with pytest.raises(InvalidShapeError, match="deforms a mesh"):
        Isospectralize("LinearFEM", stages=[4], steps=1)(None, target, PointCloud(m.verts))
    with pytest.raises(InvalidOptionError, match="the last stage needs 8"):
        Isospectralize("LinearFEM", stages=[4, 8], steps=1)(None, np.arange(1.0, 5.0), m)


def test_cubic_isospectralization_runs_its_early_stages_on_linear_fem():
    """early_stages='linear': every stage but the last on LinearFEM toward the scaled target, the last on
    CubicFEM; the reported error is the output's own cubic one; a trial moves no vertex beyond the radius."""
    from hearshape.evaluate import spectrum_error
    from hearshape.tasks import Isospectralize
    from hearshape.testing import icosphere

    m = icosphere(2)
    target = Mesh(m.verts * [1.3, 1.0, 0.8], m.faces)
    mu = hearshape.spectrum(target, "CubicFEM", k=8).eigenvalues
    info = {}
    for early in ("linear", "same"):
        result = Isospectralize(stages=[4, 8], steps=5, early_stages=early)(None, target, m)
        info[early] = result.info
        own = hearshape.spectrum(result.shape, "CubicFEM", k=8).eigenvalues
        np.testing.assert_allclose(result.info["spectral_error_after"], spectrum_error(own[None], mu[None]), rtol=1e-6)
        assert result.info["spectral_error_after"] < 0.1 * result.info["spectral_error_before"], result.info
    assert info["linear"]["stages"] == ["k=4 LinearFEM", "k=8 CubicFEM"]
    assert info["same"]["stages"] == ["k=4 CubicFEM", "k=8 CubicFEM"]
    one = Isospectralize(stages=[8], steps=1)(None, target, m).shape  # one trial: within 5% of the size
    size = np.sqrt(((m.verts - m.verts.mean(0)) ** 2).sum(1).mean())
    assert 0 < np.abs(one.verts - m.verts).max() <= 0.05 * size * (1 + 1e-9)
    with pytest.raises(InvalidOptionError, match="early_stages should be one of"):
        Isospectralize(early_stages="cubic")
    # a stage already below the tolerance takes no trial, and the reported error is the start's
    stopped = Isospectralize(stages=[4, 8], tolerance=1e9)(None, target, m).info
    assert stopped["steps"] == 0 and stopped["spectral_error_after"] == pytest.approx(stopped["spectral_error_before"], rel=1e-9)
    small = icosphere(1)  # 42 vertices: too few for linear FEM's k = 45, so every stage stays cubic
    info = Isospectralize(stages=[45, 50], steps=1)(None, Mesh(small.verts * [1.1, 1, 1], small.faces), small).info
    assert info["stages"] == ["k=45 CubicFEM", "k=50 CubicFEM"]


def test_levenberg_marquardt_trials_take_ritz_steps_and_the_answer_a_lanczos_run():
    """ritz_rtol: the trials' eigenpairs from Ritz steps over the last accepted iterate's eigenvectors
    (counted in info), each stage's start and the answer's eigenvalues from Lanczos runs (the
    reported error is the output's own); as close to the target as a Lanczos run every trial."""
    from hearshape.evaluate import spectrum_error
    from hearshape.tasks import Isospectralize
    from hearshape.testing import icosphere

    m = icosphere(3)
    target = Mesh(m.verts * [1.2, 1.0, 0.9] + 0.05 * m.verts[:, :1] ** 2, m.faces)
    mu = hearshape.spectrum(target, "CubicFEM", k=12).eigenvalues
    info = {}
    for rtol in (None, 0):
        result = Isospectralize(stages=[6, 12], steps=6, ritz_rtol=rtol)(None, target, m)
        info[rtol] = result.info
        own = hearshape.spectrum(result.shape, "CubicFEM", k=12).eigenvalues
        np.testing.assert_allclose(result.info["spectral_error_after"], spectrum_error(own[None], mu[None]), rtol=1e-6)
    ritz, lanczos = info[None]["eigensolves"], info[0]["eigensolves"]
    assert ritz["ritz"] > 0 and ritz["lanczos"] >= 2 and lanczos["ritz"] == 0, info
    evaluations = {key: c["lanczos"] + c["ritz"] for key, c in ((None, ritz), (0, lanczos))}
    assert evaluations == {None: info[None]["steps"] + 2, 0: info[0]["steps"] + 2}  # a start per stage
    assert lanczos["ritz_declined"] == 0 and ritz["ritz_declined"] <= ritz["lanczos"] - 2
    assert info[None]["spectral_error_after"] < 0.1 * info[None]["spectral_error_before"], info
    assert info[None]["spectral_error_after"] <= 1.25 * info[0]["spectral_error_after"], info  # 0.0199 and 0.0200 here
    # one stage: the start's error is its first evaluation's, the same as a spectrum of its own
    one = Isospectralize(stages=[12], steps=2)(None, target, m).info
    start = hearshape.spectrum(m, "CubicFEM", k=12).eigenvalues
    assert one["spectral_error_before"] == pytest.approx(spectrum_error(start[None], mu[None]), rel=1e-9)
    assert one["eigensolves"]["lanczos"] >= 1 and one["eigensolves"]["lanczos"] + one["eigensolves"]["ritz"] == one["steps"] + 1, one
    # Adam stopping on its tolerance at a Ritz step: confirmed by a Lanczos run, then stopped
    m2 = icosphere(2)
    t2 = Mesh(m2.verts * [1.3, 1.0, 0.8], m2.faces)
    early = Isospectralize("LinearFEM", stages=[8], steps=40, lr=5e-3, solver="adam", tolerance=3e-3)(None, t2, m2).info
    assert early["steps"] < 40 and early["eigensolves"]["ritz"] >= early["steps"] - 1, early
    for bad in (-0.1, 1.0, "x", False):
        with pytest.raises(InvalidOptionError, match="ritz_rtol should be"):
            Isospectralize(ritz_rtol=bad)


def test_the_reference_recipe_and_the_nearest_start(tmp_path, capsys):
    """recipe='cosmo' (lumped linear FEM, absolute constants, early stop); a list of starts: the nearest is deformed."""
    from hearshape.tasks import Isospectralize
    from hearshape.testing import icosphere

    m = icosphere(2)
    start, target = Mesh(0.2 * m.verts, m.faces), Mesh(0.2 * m.verts * [1.3, 1.0, 0.8], m.faces)  # the reference's scale
    task = Isospectralize(recipe="cosmo", stages=[4, 8], steps=150)
    assert (task.discretization, task.mass, task.solver) == ("LinearFEM", "lumped", "adam")
    assert Isospectralize(recipe="cosmo").stages == (9, 19, 29) and Isospectralize(recipe="cosmo").steps == 2000
    info = task(None, target, start).info
    assert info["spectral_error_after"] < 0.3 * info["spectral_error_before"] and info["recipe"] == "cosmo", info
    # a stage ends at its first checkpoint once the spectral term is below the tolerance
    assert Isospectralize(recipe="cosmo", stages=[4], tolerance=1e9)(None, target, start).info["steps"] == 0
    with pytest.raises(InvalidOptionError, match="'lumped' with LinearFEM"):
        Isospectralize("CubicFEM", mass="lumped")
    with pytest.raises(InvalidOptionError, match="recipe should be one of"):
        Isospectralize(recipe="paper")
    # the initialization of a list: the candidate nearest the target in eigenvalues
    near = Mesh(1.02 * target.verts, m.faces)
    info = Isospectralize("LinearFEM", stages=[4], steps=1)(None, target, [start, near, Mesh(3 * m.verts, m.faces)]).info
    assert info["init_index"] == 1
    folder = tmp_path / "train"
    folder.mkdir()
    for i, shape in enumerate([start, near]):
        hearshape.save(folder / f"{i}.ply", shape)
    hearshape.save(tmp_path / "t.ply", target)
    assert main(["isospectralize", "--target", str(tmp_path / "t.ply"), "--init", str(folder), "--stages", "[4]", "--steps", "2",
                 "--discretization", "LinearFEM", "--out", str(tmp_path / "o.ply")]) == 0
    assert "spectral error" in capsys.readouterr().out and (tmp_path / "o.ply").exists()
    (tmp_path / "empty").mkdir()
    assert main(["isospectralize", "--target", str(tmp_path / "t.ply"), "--init", str(tmp_path / "empty"),
                 "--out", str(tmp_path / "e.ply")]) == 2
    assert "found no mesh in the folder" in capsys.readouterr().err and not (tmp_path / "e.ply").exists()
    cloud = hearshape.save(tmp_path / "t.xyz", hearshape.PointCloud(target.verts))  # no FEM spectrum to match without a model
    assert main(["isospectralize", "--target", str(cloud), "--init", str(folder), "--out", str(tmp_path / "e.ply")]) == 2
    assert "the target should be a mesh or a spectrum without a model, got a point cloud" in capsys.readouterr().err
    # a target spectrum of another discretization than the recipe's: one line, nothing written
    assert main(["spectrum", str(tmp_path / "t.ply"), "--discretization", "CubicFEM", "--k", "8", "--out", str(tmp_path / "t.npz")]) == 0
    capsys.readouterr()
    assert main(["isospectralize", "--target", str(tmp_path / "t.npz"), "--init", str(folder / "0.ply"), "--recipe", "cosmo",
                 "--stages", "[4]", "--out", str(tmp_path / "c.ply")]) == 2
    assert "the spectrum is CubicFEM" in capsys.readouterr().err and not (tmp_path / "c.ply").exists()


def test_an_out_path_the_result_cannot_take_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """Task.out_kind: a shape result given a folder-like or .json --out, an arrays result given a
    .ply, is one line and exit 2 before the task runs (it used to run for seconds, then refuse)."""
    from hearshape.cli import tasks
    from hearshape.errors import ShapeIOError
    from hearshape.task import _check_out_kind
    from hearshape.testing import icosphere

    kinds = {name: cls.out_kind for name, cls in tasks().items()}
    assert kinds["isospectralize"] == "shape" and kinds["estimate-spectrum"] == "arrays" and kinds["recover"] is None
    for name, cls in tasks().items():
        good = {"shape": "o.ply", "arrays": "o.npz", None: "o"}[cls.out_kind]
        _check_out_kind(cls, tmp_path / good)  # no error
        assert "{" not in cls.out_text(), name
        if cls.out_kind == "shape":  # every suffix its --help lists is taken (recover's left out .stl, which it took)
            for suffix in re.findall(r"\.[a-z]{3}\b", cls.out_text().split("goes beside")[0]):
                _check_out_kind(cls, tmp_path / f"o{suffix}")
        if cls.out_kind is not None:
            with pytest.raises(ShapeIOError, match="expected"):
                _check_out_kind(cls, tmp_path / ("o.json" if cls.out_kind == "shape" else "o.ply"))

    import hearshape.tasks

    def never(*args, **kwargs):
        raise AssertionError("the task ran")

    monkeypatch.setattr(hearshape.tasks.Isospectralize, "__call__", never)
    m = icosphere(1)
    hearshape.save(tmp_path / "t.ply", m)
    for out in ("result", "result.json"):
        assert main(["isospectralize", "--target", str(tmp_path / "t.ply"), "--init", str(tmp_path / "t.ply"),
                     "--out", str(tmp_path / out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "expected a shape file" in err and "Isospectralize" in err, err
        assert not (tmp_path / out).exists()


def test_a_sidecar_is_never_written_over_another_outputs_or_a_users_file(tmp_path, capsys, monkeypatch):
    """body.ply and body.obj share body.result.npz: writing body.obj with overwrite had replaced
    body.ply's confidence with its own, leaving body.ply paired with another shape's numbers; and a
    user's own file of that name went the same way. Both are refused, overwrite or not, and before
    the work from the command line; a result's own sidecar is still replaced with overwrite."""
    from hearshape.errors import ShapeIOError
    from hearshape.testing import icosphere

    def result(value):
        return Result(task="Recover", shapes={"recovered": icosphere(1)}, info={"value": value})

    result(1).save(tmp_path / "body.ply")
    with np.load(tmp_path / "body.result.npz") as z:
        assert str(z["shape_file"]) == "body.ply"
    for overwrite in (False, True):
        with pytest.raises(ShapeIOError, match="holds the result of body.ply, and body.obj's would replace it"):
            result(2).save(tmp_path / "body.obj", overwrite=overwrite)
        assert not (tmp_path / "body.obj").exists()
    result(3).save(tmp_path / "body.ply", overwrite=True)  # its own: replaced when asked
    with np.load(tmp_path / "body.result.npz") as z:
        assert json.loads(str(z["info"])) == {"value": 3}
    (tmp_path / "mine.result.npz").write_bytes(b"my notes")
    with pytest.raises(ShapeIOError, match="is no sidecar that hearshape wrote"):
        result(4).save(tmp_path / "mine.ply", overwrite=True)
    assert (tmp_path / "mine.result.npz").read_bytes() == b"my notes" and not (tmp_path / "mine.ply").exists()
    # a sidecar written before sidecars named their shape file: the one shape file of its stem beside it
    result(5).save(tmp_path / "old.ply")
    np.savez(tmp_path / "old.result.npz", info=json.dumps({"value": 5}))
    with pytest.raises(ShapeIOError, match="holds the result of old.ply"):
        result(6).save(tmp_path / "old.off", overwrite=True)
    result(7).save(tmp_path / "old.ply", overwrite=True)
    (tmp_path / "body.ply").unlink()  # an orphan sidecar, its shape file gone: replaced as any output is, when asked
    with pytest.raises(ShapeIOError, match="body.result.npz exists; pass overwrite=True"):
        result(8).save(tmp_path / "body.obj")
    result(8).save(tmp_path / "body.obj", overwrite=True)
    with np.load(tmp_path / "body.result.npz") as z:
        assert str(z["shape_file"]) == "body.obj"
    (tmp_path / "body.obj").unlink()
    result(1).save(tmp_path / "body.ply", overwrite=True)  # for the command line's refusal below

    import hearshape.tasks

    def never(*args, **kwargs):
        raise AssertionError("the task ran")

    monkeypatch.setattr(hearshape.tasks.Isospectralize, "__call__", never)
    hearshape.save(tmp_path / "t.ply", icosphere(1))
    assert main(["isospectralize", "--target", str(tmp_path / "t.ply"), "--init", str(tmp_path / "t.ply"),
                 "--out", str(tmp_path / "body.off"), "--overwrite", "true"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "body.result.npz holds the result of body.ply" in err, err
    # what writes no sidecar is not refused for one there (a shape alone, an arrays result of that stem)
    assert main(["sample", str(tmp_path / "t.ply"), "--n", "50", "--out", str(tmp_path / "body.xyz")]) == 0
    Result(task="Match", arrays={"p2p": np.arange(3)}).save(tmp_path / "body.npz")
    # and no output is written over a sidecar whose shape file is there
    with pytest.raises(ShapeIOError, match="body.result.npz is the sidecar of body.ply"):
        Result(task="Match", arrays={"p2p": np.arange(3)}).save(tmp_path / "body.result.npz", overwrite=True)
    assert main(["sample", str(tmp_path / "t.ply"), "--n", "50", "--out", str(tmp_path / "body.result.npz"), "--overwrite", "true"]) == 2
    assert "body.result.npz is the sidecar of body.ply (its arrays and info)" in capsys.readouterr().err


def test_isospectral_refinement_of_a_recovery(tiny, tmp_path, capsys):
    data, model, ckpt = tiny  # LinearFEM, k = 12
    lam = data.evals["test"][0]
    from hearshape.tasks import Isospectralize

    start = SuperResolution()(model, data.collection.test_remeshed["1000"][0])
    info = Isospectralize("LinearFEM", stages=[12], steps=30, lr=2e-3)(None, lam, start).info
    assert info["spectral_error_after"] < info["spectral_error_before"], info
    target = hearshape.save(tmp_path / "target.ply", data.collection.test_remeshed["1000"][0])
    assert main(["isospectralize", "--model", str(ckpt), "--target", str(target), "--stages", "[12]", "--steps", "5",
                 "--out", str(tmp_path / "refined.ply")]) == 0
    assert "spectral error" in capsys.readouterr().out and len(hearshape.load(tmp_path / "refined.ply").verts) == 642
    assert main(["isospectralize", "--target", str(target), "--out", str(tmp_path / "x.ply")]) == 2
    assert "exactly one of --init" in capsys.readouterr().err


def test_latent_refinement_moves_the_code_not_the_network(tiny, tmp_path, capsys):
    """mode='latent': the decoded shape's spectrum approaches the target; the weights stay as they were."""
    import torch

    from hearshape.tasks import Isospectralize

    data, model, ckpt = tiny  # LinearFEM, k = 12
    lam = data.evals["test"][0]
    before = [(p.detach().clone(), None if p.grad is None else p.grad.clone(), p.requires_grad) for p in model.parameters()]
    result = Isospectralize("LinearFEM", stages=[12], steps=15, mode="latent", latent_lr=0.05)(model, lam)
    info = result.info
    assert info["spectral_error_after"] < 0.8 * info["spectral_error_before"], info
    assert info["steps"] == 15 and info["code_change"] > 0
    assert info["eigensolves"]["lanczos"] >= 1 and info["eigensolves"]["ritz"] >= 10, info["eigensolves"]
    exact = Isospectralize("LinearFEM", stages=[12], steps=15, mode="latent", latent_lr=0.05, ritz_rtol=0)(model, lam).info
    assert exact["eigensolves"] == {"lanczos": 15, "ritz": 0, "ritz_declined": 0}
    assert info["spectral_error_after"] == pytest.approx(exact["spectral_error_after"], rel=0.05), (info, exact)
    assert np.array_equal(result.shape.faces, model.faces)
    for p, (w, g, r) in zip(model.parameters(), before):  # no weight moved, no gradient reached them
        assert torch.equal(p, w) and p.requires_grad == r and (p.grad is None if g is None else torch.equal(p.grad, g))
    polished = Isospectralize("LinearFEM", stages=[12], steps=15, mode="latent", residual_steps=5)(model, lam).info
    assert 15 < polished["steps"] <= 20  # then at most 5 polish steps (Levenberg-Marquardt stops once converged)
    with pytest.raises(InvalidOptionError, match="mode 'latent' optimizes the model's latent code"):
        Isospectralize("LinearFEM", mode="latent")(None, lam, data.collection.test_remeshed["1000"][0])
    with pytest.raises(InvalidOptionError, match="latent_lr should be a positive number"):
        Isospectralize(mode="latent", latent_lr=0)
    with pytest.raises(InvalidOptionError, match="mode should be one of"):
        Isospectralize(mode="codes")
    target = hearshape.save(tmp_path / "target.ply", data.collection.test_remeshed["1000"][0])
    assert main(["isospectralize", "--model", str(ckpt), "--target", str(target), "--mode", "latent", "--stages", "[12]",
                 "--steps", "3", "--out", str(tmp_path / "z.ply")]) == 0
    assert "spectral error" in capsys.readouterr().out and len(hearshape.load(tmp_path / "z.ply").verts) == 642


# -- matching --------------------------------------------------------------------------------------


def _remesh_pair(data, i=0, j=1):
    """Two held-out shapes remeshed to 1000 and 500 vertices, and the true map between them."""
    from scipy.spatial import cKDTree

    from hearshape.plugins.datasets.synthetic import fibonacci_sphere

    c = data.collection
    truth = cKDTree(fibonacci_sphere(500)).query(fibonacci_sphere(1000))[1]  # the same point of the sphere
    return c.test_remeshed["1000"][i], c.test_remeshed["500"][j], truth


def test_match_through_the_template_beats_descriptors(tiny):
    from hearshape.plugins.tasks.match import cumulative_curve, geodesic_errors
    from hearshape.tasks import Match

    data, model, _ = tiny
    a, b, truth = _remesh_pair(data)
    ours = geodesic_errors(Match(refine=False)(model, a, b)["p2p"], truth, b)
    refined = geodesic_errors(Match()(model, a, b)["p2p"], truth, b)
    descriptors = geodesic_errors(Match(method="descriptors")(None, a, b)["p2p"], truth, b)
    assert ours.shape == (1000,) and refined.mean() < 0.05
    assert refined.mean() < descriptors.mean() / 3, (refined.mean(), descriptors.mean())
    t, frac = cumulative_curve(refined)
    assert t[-1] == 0.25 and np.all(np.diff(frac) >= 0) and frac[-1] > 0.95
    exact = geodesic_errors(truth, truth, b)
    assert np.allclose(exact, 0)
    with pytest.raises(InvalidOptionError, match="needs a model"):
        Match(method="hearshape")(None, a, b)
    with pytest.raises(InvalidShapeError, match="the second is a point cloud"):
        Match()(model, a, PointCloud(b.verts))


def test_match_through_the_template_registers_meshes_in_other_poses(tiny):
    """A spectrum says nothing of pose: each mesh is registered onto its recovery before the mapping."""
    from scipy.spatial.transform import Rotation

    from hearshape.plugins.tasks.match import geodesic_errors
    from hearshape.tasks import Match

    data, model, _ = tiny
    a, b, truth = _remesh_pair(data)
    moved = [Mesh(m.verts @ Rotation.from_rotvec(r).as_matrix().T + t, m.faces)
             for m, r, t in ((a, [0.4, 2.2, -0.9], [0.3, -0.2, 0.5]), (b, [-1.9, 0.3, 1.1], [-0.4, 0.1, 0.2]))]
    aligned = geodesic_errors(Match(refine=False)(model, a, b)["p2p"], truth, b).mean()
    result = Match(refine=False)(model, *moved)
    posed = geodesic_errors(result["p2p"], truth, b).mean()
    plain = Match(refine=False, align="none")(model, *moved)
    unregistered = geodesic_errors(plain["p2p"], truth, b).mean()
    assert posed < 1.2 * aligned + 0.005 and unregistered > 4 * posed, (aligned, posed, unregistered)
    assert (result.info["align"], plain.info["align"]) == ("rigid", "none")  # the answer says how it was made
    with pytest.raises(InvalidOptionError, match="align should be"):
        Match(align="principal")


def test_match_subcommand(tiny, tmp_path, capsys):
    data, _, ckpt = tiny
    a, b, truth = _remesh_pair(data)
    fa, fb = hearshape.save(tmp_path / "a.ply", a), hearshape.save(tmp_path / "b.ply", b)
    assert main(["match", str(fa), str(fb), "--model", str(ckpt), "--out", str(tmp_path / "m.npz"),
                 "--figure", str(tmp_path / "m.png")]) == 0
    assert "(hearshape)" in capsys.readouterr().out  # auto: through the template when a model is given
    with np.load(tmp_path / "m.npz") as z:
        assert z["p2p"].shape == (1000,) and z["p2p"].max() < 500
    assert (tmp_path / "m.png").exists()
    assert main(["match", str(fa), str(fb), "--out", str(tmp_path / "f.npz")]) == 0  # no model: functional maps
    assert "(fmap)" in capsys.readouterr().out
    assert main(["match", str(fa), str(fb), "--method", "hearshape", "--out", str(tmp_path / "m2.npz")]) == 2
    assert "needs a model" in capsys.readouterr().err and not (tmp_path / "m2.npz").exists()


def test_fmap_on_a_remeshed_pair_beats_descriptors_and_keeps_its_landmarks(tiny, tmp_path, capsys):
    from hearshape.plugins.tasks.match import geodesic_errors
    from hearshape.tasks import Match

    data, _, _ = tiny
    a, b, truth = _remesh_pair(data)
    fmap = Match(method="fmap")(None, a, b)
    descriptors = geodesic_errors(Match(method="descriptors")(None, a, b)["p2p"], truth, b)
    e = geodesic_errors(fmap["p2p"], truth, b)
    assert e.mean() < descriptors.mean() / 2 and e.mean() < 0.1, (e.mean(), descriptors.mean())
    assert fmap.info["k_init"] in Match().k_init and (fmap.info["k_final"], fmap.info["k_select"]) == (50, 100)
    lm = np.array([[0, truth[0]], [500, truth[500]], [999, (truth[999] + 7) % 500]])  # the last one deliberately off
    guided = Match(method="fmap")(None, a, b, landmarks=lm)["p2p"]
    assert np.array_equal(guided[lm[:, 0]], lm[:, 1])  # a user's landmarks are kept as given
    # the command line reads them from a file: first mesh, second mesh, one pair a line
    fa, fb = hearshape.save(tmp_path / "a.ply", a), hearshape.save(tmp_path / "b.ply", b)
    (tmp_path / "lm.txt").write_text("# first second\n" + "".join(f"{i}, {j}\n" for i, j in lm))
    assert main(["match", str(fa), str(fb), "--landmarks", str(tmp_path / "lm.txt"), "--out", str(tmp_path / "g.npz")]) == 0
    assert "3 landmarks" in capsys.readouterr().out
    with np.load(tmp_path / "g.npz") as z:
        assert np.array_equal(z["p2p"], guided)


def test_fmap_gives_the_same_map_every_run(tiny, monkeypatch):
    """The candidate maps are refined on farthest-point samples; a random first sample made two runs differ."""
    import hearshape.plugins.tasks.match as match

    data, _, _ = tiny
    a, b, _ = _remesh_pair(data)
    monkeypatch.setattr(match, "SELECT_POINTS", 300)  # this 1000-vertex pair then takes the sampled path
    first, second = (match.Match(method="fmap", k_final=40)(None, a, b)["p2p"] for _ in range(2))
    assert np.array_equal(first, second)


def test_edits_and_weights_that_cannot_give_a_spectrum_or_a_descent_are_refused_in_words(tiny):
    from hearshape.tasks import Isospectralize

    data, model, _ = tiny
    lam = data.evals["test"][0]
    with pytest.raises(InvalidOptionError, match="should stay positive .* eigenvalue 0 is now"):
        EditSpectrum(scale=["0:12*-1"])(model, lam)
    with pytest.raises(InvalidOptionError, match=r"scale: expected 'LO:HI\*FACTOR', got 'abc'"):
        EditSpectrum(scale=["abc"])
    for name in ("w_smooth", "w_volume", "w_displacement", "w_code"):
        with pytest.raises(InvalidOptionError, match=f"{name} should be a number of at least 0, got -1"):
            Isospectralize(**{name: -1})


def test_repair_is_offered_where_the_answer_does_not_index_the_inputs_vertices():
    for name in TASKS:
        cls = hearshape.default_registry().get("task", name)
        dests = {a.dest for a in cls.parser()._actions}
        offered = {"repair", "components"} <= dests
        assert offered == (cls.command not in ("match", "segment")), cls.command


def test_a_k_final_beyond_the_meshes_is_refused_before_the_eigensolves(tiny):
    from hearshape.plugins.tasks import match

    data, _, _ = tiny
    a, b = data.collection.test_remeshed["500"][:2]
    with pytest.raises(InvalidOptionError, match=f"k_final=1000 needs as many eigenfunctions, but the first mesh has {len(a.verts)} vertices"):
        match.Match(method="fmap", k_final=1000)(None, a, b)


def test_candidates_are_refined_to_k_select_and_the_chosen_map_to_k_final(tiny, monkeypatch):
    """The orientation test compares candidates refined to k_select; only the chosen one goes on,
    on every vertex, to k_final."""
    import hearshape.plugins.tasks.match as match

    data, _, _ = tiny
    a, b, _ = _remesh_pair(data)
    calls, refine = [], match.Match._refine

    def spy(self, fm, C, k_final, subsample=None):
        out = refine(self, fm, C, k_final, subsample)
        calls.append((C.shape[1], out.shape[1], subsample is None))
        return out

    monkeypatch.setattr(match.Match, "_refine", spy)
    m = match.Match(method="fmap", k_init=[10, 20], k_final=30, k_select=45)
    result = m(None, a, b)
    *candidates, final = calls
    assert [c[:2] for c in candidates] == [(10, 45), (20, 45)]  # each candidate to k_select
    assert final == (result.info["k_init"], 30, True)  # the chosen one, on every vertex, to k_final
    with pytest.raises(hearshape.InvalidOptionError, match="k_select"):
        match.Match(k_select=5)


def test_match_refuses_bad_landmarks_and_names_the_mesh_it_cannot_discretize(tiny, tmp_path, capsys):
    from hearshape.tasks import Match

    data, _, _ = tiny
    a, b, _ = _remesh_pair(data)
    fa, fb = hearshape.save(tmp_path / "a.ply", a), hearshape.save(tmp_path / "b.ply", b)
    out = tmp_path / "m.npz"
    cases = {
        "0 10\n1000 20\n": "landmark 2 names vertex 1000 of the first mesh, which has 1000 vertices",
        "0 10\n5 500\n": "landmark 2 names vertex 500 of the second mesh, which has 500 vertices",
        "0\n1\n": "line 1: expected two vertex indices (first mesh, second mesh), got 1 values",
        "0 1 2\n": "line 1: expected two vertex indices (first mesh, second mesh), got 3 values",
        "0 x\n": "expected two integer vertex indices",
        "# nothing\n": "no landmark pairs",
    }
    for text, message in cases.items():
        (tmp_path / "lm.txt").write_text(text)
        assert main(["match", str(fa), str(fb), "--landmarks", str(tmp_path / "lm.txt"), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and not out.exists(), (text, err)
    with pytest.raises(InvalidOptionError, match="shape \\(3,\\)"):
        Match()(None, a, b, landmarks=np.array([1, 2, 3]))
    with pytest.raises(InvalidOptionError, match="method 'descriptors' does not read them"):
        Match(method="descriptors")(None, a, b, landmarks=np.array([[1, 2]]))
    # a fin on one edge: a non-manifold mesh, refused by default, accepted by the tufted Laplacian
    v = np.vstack([b.verts, b.verts[b.faces[0, :2]].mean(axis=0) + 0.3 * b.verts[b.faces[0, 0]]])
    fin = Mesh(v, np.vstack([b.faces, [[b.faces[0, 0], b.faces[0, 1], len(b.verts)]]]))
    ff = hearshape.save(tmp_path / "fin.ply", fin)
    assert main(["match", str(fa), str(ff), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"the second mesh, {ff}: LinearFEM: mesh has 1 non-manifold edge shared" in err and not out.exists(), err
    assert "--discretization.nonmanifold tufted" in err
    assert main(["match", str(fa), str(ff), "--discretization.nonmanifold", "tufted", "--out", str(out)]) == 0
    with np.load(out) as z:
        assert z["p2p"].shape == (1000,) and z["p2p"].max() <= len(b.verts)
    out.unlink()
    # a vertex no face uses: the way out it names is one match has (it takes no --repair)
    loose = hearshape.save(tmp_path / "loose.ply", Mesh(np.vstack([b.verts, [[9.0, 9, 9]]]), b.faces))
    assert main(["match", str(fa), str(loose), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "1 unreferenced vertex (first" in err and "match takes no --repair" in err and "or --repair" not in err, err
    # a mesh in two pieces: the way out is Python's, not a --components match does not take
    two = hearshape.save(tmp_path / "two.ply", Mesh(np.vstack([b.verts, b.verts + 5]), np.vstack([b.faces, b.faces + len(b.verts)])))
    assert main(["match", str(fa), str(two), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert ("mesh has 2 connected components; expected one. Keep the largest with hearshape.largest_component(mesh)[0] "
            "and hearshape.save, or split the mesh first (hearshape match takes no --repair or --components") in err, err
    assert "CLI: --components" not in err and not out.exists()
    assert main(["match", str(ff), str(fa), "--out", str(tmp_path / "n.npz")]) == 2
    assert f"the first mesh, {ff}" in capsys.readouterr().err


def test_fmap_on_a_real_faust_pair_from_two_remeshers():
    """Two FAUST bodies (one connectivity, so the truth is known), remeshed by different remeshers."""
    from scipy.spatial import cKDTree

    from hearshape.plugins.tasks.match import geodesic_errors
    from hearshape.remesh import remesh
    from hearshape.tasks import Match

    A, B = (hearshape.load(data_file(f"faust/tr_reg_{n}.off")) for n in ("000", "043"))
    a, b = remesh(A, 1000, "open3d-quadric"), remesh(B, 800, "hearshape")
    truth = cKDTree(b.verts).query(B.verts[cKDTree(A.verts).query(a.verts)[1]])[1]
    e = geodesic_errors(Match(method="fmap")(None, a, b)["p2p"], truth, b)
    base = geodesic_errors(Match(method="descriptors")(None, a, b)["p2p"], truth, b)
    assert e.mean() < 0.06 and base.mean() > 3 * e.mean(), (e.mean(), base.mean())


def test_every_task_that_computes_spectra_takes_a_discretization(tiny, tmp_path, capsys):
    from hearshape.cli import tasks

    for name, cls in tasks().items():
        if getattr(cls.__call__, "reads_spectra", False) or name in ("match", "isospectralize"):
            assert "discretization" in cls.options(), name
    assert {n for n, c in tasks().items() if getattr(c.__call__, "reads_spectra", False)} >= {
        "recover", "superres", "interpolate", "style-transfer", "edit-spectrum", "estimate-spectrum"}
    data, model, ckpt = tiny  # trained on LinearFEM spectra
    low = data.collection.test_remeshed["500"][0]
    own = SuperResolution()(model, low)
    same = SuperResolution(discretization={"class_path": "LinearFEM"})(model, low)
    other = SuperResolution(discretization="CubicFEM")(model, low)
    assert not own.warnings and not same.warnings and np.allclose(own.shape.verts, same.shape.verts)
    assert "trained on LinearFEM(mass=consistent, nonmanifold=error) spectra and reads CubicFEM() ones" in other.warnings[0]
    assert not np.allclose(own.shape.verts, other.shape.verts)
    assert model.spectrum_spec.discretization == "LinearFEM"  # the model is as it was
    f = hearshape.save(tmp_path / "low.ply", low)
    assert main(["superres", "--model", str(ckpt), "--mesh", str(f), "--discretization", "CubicFEM",
                 "--out", str(tmp_path / "hi.ply")]) == 0
    assert "reads CubicFEM() ones" in capsys.readouterr().err
    assert main(["superres", "--model", str(ckpt), "--mesh", str(f), "--discretization.mass", "lumped",
                 "--out", str(tmp_path / "x.ply")]) == 2
    assert "--discretization.mass refines a discretization: name it first" in capsys.readouterr().err
    # a spectrum file made with the discretization the task is told to read passes its check
    assert main(["spectrum", str(f), "--discretization", "CubicFEM", "-k", "12", "--out", str(tmp_path / "s.npz")]) == 0
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "s.npz"), "--out", str(tmp_path / "r.ply")]) == 2
    assert "the model was trained on 'LinearFEM'" in capsys.readouterr().err
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "s.npz"), "--discretization", "CubicFEM",
                 "--out", str(tmp_path / "r.ply")]) == 0
    # a file that matches the model but not the discretization the task was told to read says which is which
    assert main(["spectrum", str(f), "--discretization", "LinearFEM", "-k", "12", "--out", str(tmp_path / "own.npz")]) == 0
    capsys.readouterr()
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "own.npz"), "--discretization", "CubicFEM",
                 "--out", str(tmp_path / "r2.ply")]) == 2
    assert ("the spectrum's discretization is 'LinearFEM', the task reads 'CubicFEM' (its discretization option; "
            "the model was trained on 'LinearFEM')") in capsys.readouterr().err


def test_a_preset_on_a_task_subcommand_is_a_clear_error(capsys):
    # a task has no presets: said so, whatever the name (an unknown one listed every other command's presets)
    for name in ("coma-dense", "x"):
        assert main(["superres", "--preset", name, "--model", "m.ckpt", "--mesh", "a.ply", "--out", "b.ply"]) == 2
        assert capsys.readouterr().err.strip() == ("hearshape: error: hearshape superres takes no --preset: presets are for "
                                                   "hearshape fit and hearshape spectrum; give superres's options, or --config FILE.yaml")


def test_recover_every_spectrum_of_a_file_into_a_folder(tiny, tmp_path, capsys):
    data, _, ckpt = tiny
    c = data.collection
    meshes = [hearshape.save(tmp_path / f"{n}.ply", c.test_remeshed["500"][i]) for i, n in enumerate(("left", "right"))]
    assert main(["spectrum", *map(str, meshes), "--discretization", "LinearFEM", "-k", "12", "--out", str(tmp_path / "s.npz")]) == 0
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "s.npz"), "--out", str(tmp_path / "r.ply")]) == 2
    assert "holds 2 shapes; give a folder" in capsys.readouterr().err and not (tmp_path / "r.ply").exists()
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "s.npz"), "--out", str(tmp_path / "both")]) == 0
    assert sorted(p.name for p in (tmp_path / "both").glob("*.ply")) == ["left.ply", "right.ply"]
    assert main(["recover", "--model", str(ckpt), "--mesh", *map(str, meshes), "--out", str(tmp_path / "again")]) == 0
    for name in ("left", "right"):
        np.testing.assert_allclose(hearshape.load(tmp_path / "both" / f"{name}.ply").verts,
                                   hearshape.load(tmp_path / "again" / f"{name}.ply").verts, atol=1e-6)
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "s.npz"), "--index", "1",
                 "--out", str(tmp_path / "one.ply")]) == 0
    np.testing.assert_allclose(hearshape.load(tmp_path / "one.ply").verts, hearshape.load(tmp_path / "both" / "right.ply").verts, atol=1e-6)
    np.save(tmp_path / "plain.npy", data.evals["test"][0])  # a plain NumPy array, the most common way to keep eigenvalues
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "plain.npy"), "--out", str(tmp_path / "p.ply")]) == 0
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(tmp_path / "bad.npy"), "--out", str(tmp_path / "b.ply")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.npy: not a NumPy .npy file" in err[0] and not (tmp_path / "b.ply").exists()


def test_an_unlearned_rho_leaves_the_ranking_to_the_codes_distance_and_an_unranked_input_is_not_false(tiny, capsys):
    """A short run on raw eigenvalues in m^-2 leaves rho answering about 0 for every input: its held-out
    cycle residuals all lay between 0.999 and 1.001, their percentiles were noise, and spectra of the
    family were warned of. Then the code's distance decides, and the line says why; a checkpoint with
    no held-out values (val_fraction 0) answers beyond_99th None, not a False that reads as trusted."""
    from hearshape.checkpoints import load_model
    from hearshape.task import confidence_report

    data, _, ckpt = tiny
    model = load_model(ckpt)
    familiar = data.evals["test"]
    rng = np.random.default_rng(0)
    model.calibration["heldout_cycle_residual"] = np.sort(rng.uniform(0.999, 1.001, 40))  # what an unlearned rho gives
    model.calibration["heldout_latent_distance"] = np.sort(np.r_[[model.confidence(lam)["latent_distance"] for lam in familiar]] * 1.5)
    found = [model.confidence(lam) for lam in familiar]
    assert not any(f["beyond_99th"] for f in found) and all("rho has not learned" in f["note"] for f in found), found
    info, line, warnings = confidence_report(model, [familiar[0]], ["face.ply"])
    assert "rho has not learned the spectra" in line and not warnings, (line, warnings)
    model.calibration["heldout_latent_distance"] = model.calibration["heldout_latent_distance"] * 1e-3  # now every code is far
    assert all(model.confidence(lam)["beyond_99th"] is True for lam in familiar)  # the distance decides, not the residual
    info, line, warnings = confidence_report(model, [familiar[0]], ["face.ply"])
    assert len(warnings) == 1 and "distances to the training codes" in warnings[0] and "rho is unlearned" in warnings[0], warnings
    for key in ("heldout_cycle_residual", "heldout_latent_distance"):
        del model.calibration[key]
    unranked = model.confidence(familiar[0])
    assert unranked["beyond_99th"] is None and unranked["cycle_residual_percentile"] is None, unranked


def test_a_model_trained_on_similarity_aligned_shapes_reads_a_mesh_at_the_training_size(tiny, tmp_path):
    """`align: similarity` scales every training shape to one size, yet recover read a user's mesh at
    its own: the same held-out shape at 0.5x, 1x and 2x gave three answers, each 1.3x off. Such a model
    reads a mesh's eigenvalues as those of the mesh scaled to the training shapes' area (the answer at
    that size, in the aligned frame); a model aligned otherwise hears size, as before."""
    from hearshape.checkpoints import load_model
    from hearshape.shapes import Mesh

    data, _, ckpt = tiny
    model = load_model(ckpt)
    shape = Mesh(data.collection.test[0], data.collection.faces)
    sizes = [Mesh(shape.verts * f, shape.faces) for f in (0.5, 1.0, 2.0)]
    heard = [model.recover(m)[0] for m in sizes]
    assert np.abs(heard[0] - heard[2]).max() > 1e-3  # a model of align none hears the size
    model.align = "similarity"
    read = [model.recover(m)[0] for m in sizes]
    np.testing.assert_allclose(read[0], read[2], atol=1e-5)
    np.testing.assert_allclose(read[1], read[2], atol=1e-5)
    lam = [model.spectrum_of(m) for m in sizes]
    np.testing.assert_allclose(lam[0], lam[2], rtol=1e-8)  # what every task reads: one spectrum, at the training size
    (given,), _ = mesh_spectra(model, [sizes[0]])
    np.testing.assert_allclose(given, lam[2], rtol=1e-8)
    assert model.confidence(sizes[0])["cycle_residual"] == pytest.approx(model.confidence(sizes[2])["cycle_residual"], rel=1e-6)
    assert load_model(ckpt).align == data.align  # what the checkpoint records
    import dataclasses

    model.spec = dataclasses.replace(model.spec, normalize="area")  # eigenvalues that already hear no size: left as they are
    np.testing.assert_array_equal(model.at_training_size(lam[0], sizes[2]), lam[0])


def test_confidence_ranks_inputs_against_the_held_out_spectra(tiny, tmp_path, capsys):
    """Every checkpoint carries the training codes and the held-out spectra's cycle residuals and latent
    distances; a spectrum of the training family ranks among them, a shape the model never saw lies
    beyond their 99th percentile and the command says so in one line."""
    from hearshape.checkpoints import load_model
    from hearshape.shapes import icosphere

    data, _, ckpt = tiny
    model = load_model(ckpt)
    cal = model.calibration
    assert cal["train_codes"].shape == (len(data._train_idx), model.latent_dim)
    assert len(cal["heldout_cycle_residual"]) == 2 * len(data._val_idx) and np.all(np.diff(cal["heldout_cycle_residual"]) >= 0)
    familiar = [model.confidence(lam) for lam in data.evals["test"]]
    assert np.mean([c["beyond_99th"] for c in familiar]) <= 0.2, familiar
    s = icosphere(3)
    needle = Mesh(s.verts * [3.0, 0.25, 0.25], s.faces)  # a needle: nothing like a deformed sphere
    far = model.confidence(needle)
    assert far["beyond_99th"] and far["cycle_residual"] > np.max(cal["heldout_cycle_residual"]), far
    # a batch gets one answer per input (it answered for the first row alone)
    batch = model.confidence([data.evals["test"][0], needle])
    assert [b["beyond_99th"] for b in batch] == [familiar[0]["beyond_99th"], True]
    assert [b["cycle_residual"] for b in model.confidence(data.evals["test"][:3])] == [f["cycle_residual"] for f in familiar[:3]]
    assert model.confidence(list(map(float, data.evals["test"][0])))["cycle_residual"] == familiar[0]["cycle_residual"]  # one, as a list
    assert far["latent_distance"] > np.median([c["latent_distance"] for c in familiar])
    path = hearshape.save(tmp_path / "needle.ply", needle)
    capsys.readouterr()
    assert main(["recover", "--model", str(ckpt), "--mesh", str(path), "--out", str(tmp_path / "r.ply")]) == 0
    out, err = capsys.readouterr()
    assert "confidence: cycle residual" in out and "of held-out)" in out
    warning = [line for line in err.splitlines() if "warning" in line]
    assert len(warning) == 1 and "beyond the 99th percentile of the held-out spectra" in warning[0], err
    with np.load(tmp_path / "r.result.npz") as z:
        assert json.loads(str(z["info"]))["confidence"]["beyond_99th"] is True
    low = hearshape.save(tmp_path / "low.ply", data.collection.test_remeshed["1000"][0])
    assert main(["superres", "--model", str(ckpt), "--mesh", str(low), "--out", str(tmp_path / "h.ply")]) == 0
    assert "confidence: cycle residual" in capsys.readouterr().out
    # several inputs: the count within the 99th percentile, then each input's own numbers, named
    assert main(["recover", "--model", str(ckpt), "--mesh", str(path), str(low), "--out", str(tmp_path / "many")]) == 0
    out = capsys.readouterr().out
    assert "confidence: 1 of 2 inputs within" in out and "\n  needle: cycle residual" in out and "\n  low: cycle residual" in out, out


def test_a_point_cloud_is_ranked_among_held_out_point_clouds(tiny_points, tmp_path, capsys):
    """A point-cloud checkpoint also carries its validation shapes' point inputs' cycle residuals and
    code distances; a point cloud ranks among those, not among spectra (rho(E(P)) is rho's own
    output, which pi reads back well from any points), and either number beyond their 99th
    percentile warns in one line that says so."""
    from hearshape.checkpoints import load_model
    from hearshape.shapes import icosphere

    data, _, ckpt = tiny_points
    model = load_model(ckpt)
    cal = model.calibration
    for name in ("heldout_points_cycle_residual", "heldout_points_latent_distance"):
        assert len(cal[name]) == len(data._val_idx) and np.all(np.diff(cal[name]) >= 0), name
    c = data.collection
    familiar = [model.confidence(PointCloud(p)) for p in c.test_points]
    assert all(f["reference"] == "point clouds" for f in familiar)
    assert all(f["reference_size"] == len(data._val_idx) for f in familiar)
    # an under-trained model's held-out clouds may have no cycle residual (rho gave no spectrum): the
    # size is that of the reference that does rank it, the codes' distances
    kept = dict(cal)
    try:
        model.calibration = {**cal, "heldout_points_cycle_residual": np.zeros(0)}
        assert model.confidence(PointCloud(c.test_points[0]))["reference_size"] == len(data._val_idx)
        model.calibration = {}  # trained with val_fraction 0: nothing to rank among, and the line says so
        _, line, warned = confidence_report(model, [PointCloud(c.test_points[0])], ["t"])
        assert "not ranked" in line and not warned, line
    finally:
        model.calibration = kept
    _, line, _ = confidence_report(model, [PointCloud(c.test_points[0])], ["t"])
    few = len(data._val_idx) < 20  # a tiny model's handful: the line says how few its percentiles rank among
    assert (f"ranked among only {len(data._val_idx)} held-out point clouds" in line) == few, line
    # the family's point clouds rank among the held-out ones (a tiny model's 8 of them: its 99th
    # percentile is about their largest, so some of the test subject's lie beyond it)
    assert np.median([f["latent_distance_percentile"] for f in familiar]) < 100, familiar
    s = icosphere(3)
    scale = np.abs(c.train[0] - c.train[0].mean(0)).max() / 3.0
    needle = Mesh(s.verts * [3.0, 0.25, 0.25] * scale + c.train[0].mean(0), s.faces)  # the family's size, nothing like its shapes
    points = hearshape.sample(needle, c.test_points.shape[1], seed=0)
    far = model.confidence(points)
    assert far["beyond_99th"] and far["reference"] == "point clouds", far
    assert far["latent_distance"] > max(cal["heldout_points_latent_distance"].max(), max(f["latent_distance"] for f in familiar)), far
    path = hearshape.save(tmp_path / "needle.xyz", points)
    capsys.readouterr()
    assert main(["estimate-spectrum", "--model", str(ckpt), "--points", str(path), "--out", str(tmp_path / "s.npz")]) == 0
    out, err = capsys.readouterr()
    warning = [line for line in err.splitlines() if "warning" in line]
    assert len(warning) == 1 and "beyond the 99th percentile of the held-out point clouds (code distance" in warning[0], err
    assert warning[0].startswith("hearshape: warning: needle: "), warning  # named by its file, as recover names its inputs
    with np.load(tmp_path / "s.npz") as z:
        assert json.loads(str(z["info"]))["confidence"]["reference"] == "point clouds"
    # a checkpoint written before the point clouds' calibration ranks them among the spectra, as it did
    model.calibration = {k: v for k, v in cal.items() if not k.startswith("heldout_points_")}
    old = model.confidence(points)
    assert old["reference"] == "spectra" and old["beyond_99th"] == (old["cycle_residual"] > np.quantile(cal["heldout_cycle_residual"], 0.99))


def test_a_mesh_input_costs_one_eigensolve(tiny, monkeypatch):
    """recover and superres answer and report their confidence from one spectrum of each mesh."""
    from hearshape import eigen

    data, model, _ = tiny
    calls = []
    real = eigen.laplace_eigenpairs
    monkeypatch.setattr(eigen, "laplace_eigenpairs", lambda *a, **kw: calls.append(1) or real(*a, **kw))
    low = data.collection.test_remeshed["500"][3]
    Recover()(model, low)
    assert len(calls) == 1, len(calls)
    SuperResolution()(model, data.collection.test_remeshed["200"][3])
    assert len(calls) == 2, len(calls)


def test_register_undoes_a_rigid_motion_from_any_pose_and_from_part_of_the_surface():
    from hearshape.align import Similarity, register
    from hearshape.data import random_rotation
    from hearshape.align import surface_samples

    rng = np.random.default_rng(3)
    from hearshape.shapes import icosphere

    s = icosphere(3)
    shape = Mesh(s.verts * [2.0, 1.2, 0.7] + 0.15 * np.sin(3 * s.verts[:, :1]), s.faces)  # no symmetry to confuse the fit
    target, normals = surface_samples(shape)
    for part in (np.arange(len(shape.verts)), np.flatnonzero(shape.verts[:, 2] > 0)):  # all of it, then one side (a scan)
        pts = shape.verts[part]
        move = Similarity(random_rotation(rng, "so3"), 1.0, rng.normal(0, 3, 3))
        found = register(move(pts), target, normals)
        back = found.transform(move(pts))
        assert np.abs(back - pts).max() < 1e-3 and found.rms < 2e-2, (np.abs(back - pts).max(), found.rms)
        # the points alone, without normals (Kabsch steps), from a small motion
        near = Similarity(np.eye(3), 1.0, np.array([0.05, 0.0, 0.0]))
        assert register(near(pts), target, starts="identity").rms < 2e-2 and register(near(pts), target, starts="centroid").rms < 2e-2
    with pytest.raises(InvalidOptionError, match="one per target point"):
        register(shape.verts, target, normals[:5])


def _labelled_copy(data, model, i=0, res="500", seed=0):
    """Held-out shape i remeshed (the dataset's own remesher), permuted and moved: the copy, its true
    labels (each vertex the part of the nearest vertex of the true shape), and the template's labels."""
    from hearshape.align import Similarity
    from hearshape.data import random_rotation
    from hearshape.plugins.tasks.segmentation import geodesic_parts, transfer
    from hearshape.tasks import SegmentationTransfer

    c = data.collection
    labels = geodesic_parts(SegmentationTransfer().template(model), 6)
    m = c.test_remeshed[res][i]
    truth = transfer(labels, c.test[i], m.verts)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(m.verts))
    move = Similarity(random_rotation(rng, "so3"), 1.0, rng.normal(0, 2, 3))
    return Mesh(move(m.verts[order]), np.argsort(order)[m.faces]), truth[order], labels


def test_segmentation_transfer_carries_the_templates_parts_to_a_moved_remesh(tiny):
    from hearshape.plugins.tasks.segmentation import geodesic_parts
    from hearshape.tasks import SegmentationTransfer

    data, model, _ = tiny
    copy, truth, labels = _labelled_copy(data, model)
    assert len(np.unique(labels)) == 6 and np.array_equal(labels, geodesic_parts(SegmentationTransfer().template(model), 6))
    r = SegmentationTransfer()(model, copy, labels=labels)
    acc = (r["labels"] == truth).mean()
    assert r["labels"].shape == (len(copy.verts),) and acc > 0.85, acc
    assert np.array_equal(r["template_labels"], labels) and "cycle_residual" in r.info["confidence"]
    # without the registration, the moved copy's labels are read in the wrong frame
    assert (SegmentationTransfer(align="none")(model, copy, labels=labels)["labels"] == truth).mean() < acc - 0.2
    # the baseline: a functional map to the template
    fmap = SegmentationTransfer(method="fmap")(model, copy, labels=labels)
    assert fmap.info["method"] == "fmap" and fmap["labels"].shape == truth.shape
    # without labels: the template's own geodesic parts
    assert len(np.unique(SegmentationTransfer(parts=4)(model, copy)["template_labels"])) == 4
    with pytest.raises(InvalidOptionError, match="labels or a number of parts, not both"):
        SegmentationTransfer(parts=4)(model, copy, labels=labels)
    with pytest.raises(InvalidOptionError, match="labels for a template of"):
        SegmentationTransfer()(model, copy, labels=labels[:-1])
    with pytest.raises(InvalidShapeError, match="got a spectrum"):
        SegmentationTransfer()(model, data.evals["test"][0])
    with pytest.raises(InvalidShapeError, match="point cloud"):
        SegmentationTransfer(method="fmap")(model, PointCloud(copy.verts))
    with pytest.raises(InvalidShapeError, match="use a point-cloud model"):
        SegmentationTransfer()(model, PointCloud(copy.verts))


def test_segment_subcommand_reads_labels_and_refuses_bad_ones(tiny, tmp_path, capsys):
    data, model, ckpt = tiny
    copy, truth, labels = _labelled_copy(data, model, i=1)
    f = hearshape.save(tmp_path / "copy.ply", copy)
    (tmp_path / "labels.txt").write_text("# one label per template vertex\n" + "".join(f"{v}\n" for v in labels))
    out = tmp_path / "seg.npz"
    assert main(["segment", str(f), "--model", str(ckpt), "--labels", str(tmp_path / "labels.txt"), "--out", str(out),
                 "--figure", str(tmp_path / "seg.png")]) == 0
    assert "vertices labelled (hearshape)" in capsys.readouterr().out
    with np.load(out) as z:
        assert (z["labels"] == truth).mean() > 0.85 and np.array_equal(z["template_labels"], labels)
    assert (tmp_path / "seg.png").stat().st_size > 0
    np.save(tmp_path / "short.npy", labels[:10])
    assert main(["segment", str(f), "--model", str(ckpt), "--labels", str(tmp_path / "short.npy"), "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert "10 labels for a template of" in err and "Traceback" not in err and not (tmp_path / "x.npz").exists()
    assert main(["segment", str(f), "--model", str(ckpt), "--labels", str(tmp_path / "labels.txt"), "--parts", "4",
                 "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert "not both" in err and "Traceback" not in err and not (tmp_path / "x.npz").exists()
    (tmp_path / "bad.txt").write_text("1\nleft\n")
    assert main(["segment", str(f), "--model", str(ckpt), "--labels", str(tmp_path / "bad.txt"), "--out", str(tmp_path / "x.npz")]) == 2
    assert "one integer label per line" in capsys.readouterr().err


def test_a_task_is_a_class_path_entry_in_a_users_own_parser_as_docs_tasks_md_says():
    from jsonargparse import ArgumentParser

    import hearshape.task

    hearshape.default_registry().names("task")  # imports every registered task, so that short names resolve
    parser = ArgumentParser()
    parser.add_argument("--task", type=hearshape.task.Task)
    for name in ("Interpolate", "hearshape.plugins.tasks.interpolate.Interpolate"):
        cfg = parser.parse_string(f"task: {{class_path: {name}, init_args: {{steps: 7}}}}")
        task = parser.instantiate_classes(cfg).task
        assert type(task).__name__ == "Interpolate" and task.steps == 7


def test_a_model_takes_hearshapes_own_spectrum_and_checks_it(tiny):
    from hearshape.tasks import Interpolate

    data, model, _ = tiny
    mesh = Mesh(data.collection.test[0], data.collection.faces)
    own = hearshape.spectrum(mesh, model.spectrum_spec.build(), k=model.k)
    assert np.allclose(model.recover(own), model.recover(own.eigenvalues, vertices=own.n_vertices))
    with pytest.raises(InvalidOptionError, match="this model reads LinearFEM.*this Spectrum is CubicFEM"):
        model.recover(hearshape.spectrum(mesh, "CubicFEM", k=model.k))
    with pytest.raises(InvalidOptionError, match="vertices should be the vertex count"):
        model.recover(own.eigenvalues, vertices=-1)
    with pytest.raises(InvalidOptionError, match="Interpolate: missing a required argument: 'b'; it takes \\(model, a, b"):
        Interpolate()(model, mesh)


def test_recover_takes_index_only_with_a_spectrum_file_and_match_names_a_bad_file_once(tiny, tmp_path, capsys):
    _, _, ckpt = tiny
    mesh = hearshape.save(tmp_path / "a.ply", hearshape.testing.icosphere(2))
    assert main(["recover", "--model", str(ckpt), "--mesh", str(mesh), "--index", "0", "--out", str(tmp_path / "r.ply")]) == 2
    assert "--index picks one spectrum of a --spectrum file" in capsys.readouterr().err  # not ignored without a word
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    assert main(["match", str(mesh), str(empty), "--out", str(tmp_path / "m.npz")]) == 2
    assert capsys.readouterr().err.strip() == f"hearshape: error: the second mesh, {empty}: file is empty"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.ply", "empty.ply"]
