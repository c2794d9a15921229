"""hearshape fit / test / recover from the command line, as a user runs them."""

import contextlib
import csv
import io
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

import hearshape
from hearshape.cli import main
from hearshape.registry import get_preset, load_presets

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
SMALL = ["--data.init_args.n_train", "24", "--data.init_args.n_test", "4", "--data.init_args.discretization", "LinearFEM",
         "--data.init_args.k", "8", "--data.init_args.spectra_workers", "1"]


COMMON = ["--data.init_args.discretization", "LinearFEM", "--data.init_args.k", "8", "--data.init_args.spectra_workers", "1"]


def small_data_args(dataset: str, tmp_path: Path) -> list[str]:
    """Options that point a config's dataset at small files written here (the real data is the user's)."""
    from helpers import smal_arrays, write_coma, write_shapenet, _write_chumpy_pickle

    if dataset == "SyntheticShapes":
        return SMALL
    if dataset == "SyntheticContours":
        return ["--data.init_args.n_train", "24", "--data.init_args.n_test", "4", "--data.init_args.n_points", "32",
                "--data.init_args.k", "8", "--data.init_args.spectra_workers", "1"]
    if dataset == "CoMA":
        write_coma(tmp_path / "coma", frames=1)
        return ["--data.init_args.path", str(tmp_path / "coma"), "--data.init_args.remesh", "false", *COMMON]
    if dataset == "SMAL":
        from hearshape.testing import icosphere

        _write_chumpy_pickle(tmp_path / "smal.pkl", smal_arrays(icosphere(2)))
        fam = {"cluster_means": np.zeros((5, 5)), "cluster_cov": np.stack([0.01 * np.eye(5)] * 5)}
        import pickle

        (tmp_path / "smal_data.pkl").write_bytes(pickle.dumps(fam))
        return ["--data.init_args.model_path", str(tmp_path / "smal.pkl"), "--data.init_args.data_path",
                str(tmp_path / "smal_data.pkl"), "--data.init_args.n_shapes", "20", "--data.init_args.remesh", "false", *COMMON]
    if dataset == "ShapeNet":
        write_shapenet(tmp_path / "sn")
        return ["--data.init_args.path", str(tmp_path / "sn"), "--data.init_args.n_points", "64",
                "--data.init_args.n_target", "128", *COMMON]
    raise AssertionError(f"no small data for {dataset}: add it here when adding a config")


def print_config(args: list[str], capsys) -> str:
    """``hearshape fit ARGS --print_config``: the printed YAML, checked to come with no warning at all."""
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(SystemExit) as exit_:  # jsonargparse exits 0 after printing
            main(["fit", *args, "--print_config"])
    out, err = capsys.readouterr()
    assert exit_.value.code == 0, err
    assert not caught and not err, ([str(w.message) for w in caught], err)
    return out


def round_trip(args: list[str], tmp_path: Path, capsys) -> dict:
    """Print the config of ``hearshape fit ARGS``, then run a fast_dev_run of exactly that file."""
    printed = tmp_path / "printed.yaml"
    printed.write_text(print_config(args, capsys))
    cfg = yaml.safe_load(printed.read_text())
    # every component as class_path/init_args: a logger or a callback is never "Unable to serialize"
    for item in [*cfg["trainer"]["logger"], *cfg["trainer"]["callbacks"]]:
        assert set(item) == {"class_path", "init_args"}, item
    assert main(["fit", "--config", str(printed), "--trainer.fast_dev_run", "true"]) == 0
    return cfg


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.name)
def test_print_config_of_every_config_reruns(config, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    dataset = yaml.safe_load(config.read_text())["data"]["class_path"]
    cfg = round_trip(["--config", str(config), *small_data_args(dataset, tmp_path)], tmp_path, capsys)
    assert cfg["model"]["encoder"]["class_path"].endswith(yaml.safe_load(config.read_text())["model"]["encoder"])


TRAINING_PRESETS = sorted(n for n, p in load_presets().items() if p["command"] == "fit")


def test_every_config_is_a_preset():
    named = {str((ROOT / load_presets()[n]["config"]).resolve()) for n in TRAINING_PRESETS}
    assert named == {str(c.resolve()) for c in CONFIGS}


@pytest.mark.parametrize("name", TRAINING_PRESETS)
def test_print_config_of_every_training_preset_reruns(name, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    dataset = yaml.safe_load(Path(get_preset(name)).read_text())["data"]["class_path"]
    round_trip(["--preset", name, *small_data_args(dataset, tmp_path)], tmp_path, capsys)
    assert f"`{name}`" in (ROOT / "docs" / "registry.md").read_text(), f"docs/registry.md does not list preset {name}"


def test_spectrum_preset_on_fit_is_a_clear_error(capsys):
    assert main(["fit", "--preset", "paper-cubic-k30"]) == 2
    assert "is for 'hearshape spectrum', not 'hearshape fit'" in capsys.readouterr().err


def test_fit_help_names_presets_and_a_config_file_cannot_hide_one(tmp_path, monkeypatch, capsys):
    """--preset shows in `hearshape fit --help`; a config file that names one (which only the command
    line expands) is one line, not a preset silently ignored."""
    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    assert "--preset PRESET" in capsys.readouterr().out
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.yaml").write_text("preset: coma-dense\n")
    assert main(["fit", "--config", str(tmp_path / "mine.yaml"), "--data", "SyntheticShapes", *SMALL,
                 "--trainer.fast_dev_run", "true"]) == 2
    err = capsys.readouterr().err
    assert "preset: 'coma-dense' in a config file is not read; give --preset coma-dense" in err and "Traceback" not in err


def test_print_config_and_component_swap(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    # with no config: the default networks, loggers and checkpointing, each as class_path with its options
    cfg = yaml.safe_load(print_config(["--model.decoder.init_args.hidden", "[64]"], capsys))
    assert cfg["model"]["encoder"]["class_path"] == "hearshape.plugins.encoders.mlp.MLPEncoder"
    assert cfg["model"]["encoder"]["init_args"]["hidden"] == [300, 200]
    assert cfg["model"]["decoder"]["init_args"]["hidden"] == [64]
    assert cfg["model"]["pi"]["class_path"].endswith("MLPMapper") and cfg["model"]["rho"]["class_path"].endswith("MLPMapper")
    assert cfg["trainer"]["logger"][0]["class_path"].endswith("CSVLogger") and cfg["trainer"]["logger"][0]["init_args"]["save_dir"] == "runs"
    checkpoint = cfg["trainer"]["callbacks"][0]
    assert checkpoint["class_path"].endswith("ModelCheckpoint") and checkpoint["init_args"]["save_last"] is True
    args = ["--config", str(ROOT / "configs" / "synthetic.yaml"), "--model.encoder", "PointNetEncoder", "--model.encoder.init_args.head", "[32]"]
    cfg = yaml.safe_load(print_config(args, capsys))
    assert cfg["model"]["encoder"]["class_path"].endswith("PointNetEncoder") and cfg["model"]["encoder"]["init_args"]["head"] == [32]
    # k is defined once, on the data; the model's k is a link target, so the config has no second copy
    assert cfg["data"]["init_args"]["k"] == 30 and "k" not in cfg["model"] and "n_vertices" not in cfg["model"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A short real run of `hearshape fit`, then its checkpoint and log folder."""
    tmp = tmp_path_factory.mktemp("fit")
    cwd = os.getcwd()
    os.chdir(tmp)
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said):
            code = main(["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--trainer.max_steps", "30",
                         "--trainer.enable_progress_bar", "false", *SMALL])
    finally:
        os.chdir(cwd)
    (tmp / "fit_stdout.txt").write_text(said.getvalue())  # what the run said, for the tests below
    assert code == 0
    ckpts = sorted(tmp.glob("runs/**/checkpoints/*.ckpt"))
    assert ckpts, list(tmp.rglob("*"))
    return tmp, ckpts[-1]


def test_fit_writes_checkpoint_csv_logs_and_its_config(trained):
    tmp, ckpt = trained
    run = ckpt.parent.parent
    assert (run / "metrics.csv").exists() and (run / "config.yaml").exists()
    assert "train/loss_recon" in (run / "metrics.csv").read_text()
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["data"]["init_args"]["n_train"] == 24
    # the run says where its checkpoint went, and how to test it
    said = [line for line in (tmp / "fit_stdout.txt").read_text().splitlines() if line.startswith("checkpoint: ")]
    assert len(said) == 1 and said[0].split()[1] == str((run / "checkpoints" / "last.ckpt").relative_to(tmp)), said
    assert f"hearshape test --config {(run / 'config.yaml').relative_to(tmp)} --ckpt_path " in said[0]


def test_a_run_prints_no_cloud_logger_advertisement(trained):
    import logging

    from hearshape.training import _NoTip

    record = lambda text: logging.LogRecord("lightning.pytorch.utilities.rank_zero", logging.INFO, "", 0, text, None, None)  # noqa: E731
    kept = [f for f in logging.getLogger("lightning.pytorch.utilities.rank_zero").filters if isinstance(f, _NoTip)]
    assert len(kept) == 1  # installed by the run, once however many runs
    assert not kept[0].filter(record("💡 Tip: For seamless cloud logging and experiment tracking, try installing [litlogger]"))
    assert kept[0].filter(record("GPU available: False, used: False"))


def test_a_saved_config_reruns_and_resumes_the_step_count(trained, tmp_path, monkeypatch, capsys):
    import torch

    old, ckpt = trained
    saved = ckpt.parent.parent / "config.yaml"
    monkeypatch.chdir(tmp_path)
    last = old / "runs" / "lightning_logs" / "version_0" / "checkpoints" / "last.ckpt"
    assert torch.load(last, weights_only=False)["global_step"] == 30
    capsys.readouterr()
    assert main(["fit", "--config", str(saved), "--trainer.max_steps", "34", "--ckpt_path", str(last), "--model.lr", "0.5",
                 "--trainer.log_every_n_steps", "1", "--trainer.enable_progress_bar", "true"]) == 0
    run = tmp_path / "runs" / "lightning_logs" / "version_0"
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 34
    steps = [int(row["step"]) for row in csv.DictReader((run / "metrics.csv").open()) if row["step"]]
    assert steps == [31, 32, 33, 34], steps  # the four steps after the checkpoint's 30, none from 0
    # the bar counts steps against max_steps, from the checkpoint's step, never "Epoch 33/-2"
    out, err = capsys.readouterr()
    assert "34/34" in out and "/-" not in out, out[-2000:]
    assert "v_num" not in out and " loss: " in out, out[-2000:]  # the loss, not the logger's version number
    # the checkpoint's model options win (Lightning's rule), and the one given that they replace is named
    warned = [line for line in err.splitlines() if "the checkpoint's model options replace" in line]
    assert len(warned) == 1 and "model.lr 0.5 -> 0.001" in warned[0], err[-2000:]
    assert yaml.safe_load((run / "config.yaml").read_text())["model"]["lr"] == 0.001
    # the resumed run's config is its recipe: the checkpoint it resumed from is named in a comment, not
    # taken again by a rerun (which had resumed silently in place, and failed elsewhere on the relative path)
    text = (run / "config.yaml").read_text()
    assert text.startswith(f"# this run resumed from {last} (--ckpt_path)") and yaml.safe_load(text)["ckpt_path"] is None
    # a checkpoint past the epochs asked for: one line before any work, no run folder (Lightning's traceback came after its own)
    assert main(["fit", "--config", str(run / "config.yaml"), "--ckpt_path", str(last), "--trainer.max_epochs", "1",
                 "--trainer.enable_progress_bar", "false"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hearshape:")]
    assert len(err) == 1 and f"--ckpt_path {last}: the checkpoint is at epoch " in err[0] and "past --trainer.max_epochs 1" in err[0], err
    assert sorted(p.name for p in (tmp_path / "runs" / "lightning_logs").iterdir()) == ["version_0"]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["fit", "--config", str(run / "config.yaml"), "--trainer.max_steps", "2", "--trainer.enable_progress_bar", "false"]) == 0
    assert torch.load(elsewhere / "runs" / "lightning_logs" / "version_0" / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 2
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    # --ckpt_path last finds no last.ckpt in the new run's folder: Lightning starts from scratch, and the
    # warning names the newest earlier run's file to give instead
    assert main(["fit", "--config", str(saved), "--trainer.max_steps", "2", "--ckpt_path", "last",
                 "--trainer.enable_progress_bar", "false"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "--ckpt_path last:" in line]
    assert len(warned) == 1 and "starts from scratch" in warned[0], warned
    assert warned[0].endswith(f"--ckpt_path {Path('runs') / 'lightning_logs' / 'version_0' / 'checkpoints' / 'last.ckpt'}"), warned


def test_ctrl_c_in_fit_says_where_to_resume_and_exits_130(tmp_path, monkeypatch, capsys):
    """Lightning shuts down on Ctrl-C and exits 1 with no word of it; hearshape's fit exits 130 as its
    other commands do, naming the run's last checkpoint and the command that resumes it."""
    from hearshape.autoencoder import SpectralAutoencoder

    step = SpectralAutoencoder.training_step

    def pressed(self, batch, batch_idx):
        if self.global_step == 5:
            raise KeyboardInterrupt
        return step(self, batch, batch_idx)

    monkeypatch.setattr(SpectralAutoencoder, "training_step", pressed)
    monkeypatch.chdir(tmp_path)
    assert main(["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--trainer.max_epochs", "50",
                 "--trainer.enable_progress_bar", "false", *SMALL]) == 130
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hearshape:")]
    run = Path("runs") / "lightning_logs" / "version_0"
    last = run / "checkpoints" / "last.ckpt"
    assert err == [f"hearshape: stopped at step 5; the run's last checkpoint is {last}: resume with hearshape fit --config "
                   f"{run / 'config.yaml'} --ckpt_path {last}", "hearshape: interrupted"], err
    assert last.exists()
    import signal

    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # Lightning had left it ignored


def test_sigterm_in_fit_is_terminated_and_a_fixed_version_is_named_in_the_resume(tmp_path, monkeypatch, capsys):
    """SIGTERM (a scheduler's stop) had been reported as Ctrl-C; and a run whose logger version is fixed
    was told to resume with its own folder's config, which the next run refuses to replace."""
    import signal

    from hearshape.autoencoder import SpectralAutoencoder

    step = SpectralAutoencoder.training_step

    def stopped(self, batch, batch_idx):
        if self.global_step == 5:
            os.kill(os.getpid(), signal.SIGTERM)  # Lightning's own handler holds it until the step ends
        return step(self, batch, batch_idx)

    monkeypatch.setattr(SpectralAutoencoder, "training_step", stopped)
    monkeypatch.chdir(tmp_path)
    assert main(["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--trainer.max_epochs", "50",
                 "--trainer.logger.init_args.version", "mine", "--trainer.enable_progress_bar", "false", *SMALL]) == 143
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hearshape:")]
    assert len(err) == 2 and err[1] == "hearshape: terminated", err
    assert err[0].endswith("--ckpt_path runs/lightning_logs/mine/checkpoints/last.ckpt --trainer.logger.init_args.version mine-resumed"), err


def test_recover_from_a_mesh_and_from_a_spectrum_file(trained, tmp_path, capsys):
    _, ckpt = trained
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    data = SyntheticShapes(n_train=24, n_test=4, discretization="LinearFEM", k=8)
    remesh = hearshape.save(tmp_path / "low.ply", data.collection.test_remeshed["200"][0])
    out = tmp_path / "rec.ply"
    assert main(["recover", "--model", str(ckpt), "--mesh", str(remesh), "--out", str(out)]) == 0
    rec = hearshape.load(out)
    assert rec.verts.shape == (642, 3)
    capsys.readouterr()
    assert main(["spectrum", str(remesh), "--discretization", "LinearFEM", "-k", "8", "--format", "json"]) == 0
    spec_file = tmp_path / "s.json"
    spec_file.write_text(capsys.readouterr().out)
    out2 = tmp_path / "rec2.ply"
    assert main(["recover", "--model", str(ckpt), "--spectrum", str(spec_file), "--out", str(out2)]) == 0
    np.testing.assert_allclose(hearshape.load(out2).verts, rec.verts, atol=1e-5)


def _cli(args, cwd=None):
    return subprocess.run([sys.executable, "-m", "hearshape", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_recover_bad_inputs_are_one_line(trained, tmp_path):
    _, ckpt = trained
    from hearshape.testing import icosphere

    mesh = hearshape.save(tmp_path / "m.ply", icosphere(2))
    cubic = tmp_path / "cubic.json"
    cubic.write_text(json.dumps({"discretization": "CubicFEM", "k": 8, "eigenvalues": list(range(1, 9))}) + "\n")
    short = tmp_path / "short.json"
    short.write_text(json.dumps({"eigenvalues": [1, 2, 3]}) + "\n")
    pts = tmp_path / "p.npy"
    np.save(pts, np.random.default_rng(0).standard_normal((100, 3)))
    cases = [
        (["--spectrum", str(cubic)], "the spectrum's discretization is 'CubicFEM', the model was trained on 'LinearFEM'"),
        (["--spectrum", str(short)], "k=8 eigenvalues"),
        (["--mesh", str(pts)], "is a point cloud and this model reads LinearFEM spectra"),
        (["--mesh", str(mesh), "--spectrum", str(short)], "exactly one of"),
        (["--mesh", str(tmp_path / "none.ply")], "no such file"),
    ]
    for extra, message in cases:
        out = tmp_path / "x.ply"
        proc = _cli(["recover", "--model", str(ckpt), "--out", str(out), *extra])
        assert proc.returncode == 2, (extra, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr, proc.stderr
        assert not out.exists()
    proc = _cli(["recover", "--model", str(tmp_path / "missing.ckpt"), "--mesh", str(mesh), "--out", str(tmp_path / "y.ply")])
    assert proc.returncode == 2 and "no such checkpoint" in proc.stderr
    (tmp_path / "d.ply").mkdir()  # a folder by the output's name: refused before the work, even with --overwrite
    proc = _cli(["recover", "--model", str(ckpt), "--mesh", str(mesh), "--out", str(tmp_path / "d.ply"), "--overwrite", "true"])
    assert proc.returncode == 2 and proc.stderr.strip() == f"hearshape: error: {tmp_path / 'd.ply'} is a folder; name a file to write (in it, or beside it)"
    # a folder of results (two inputs) inside a folder that does not exist: refused, nothing made
    proc = _cli(["recover", "--model", str(ckpt), "--mesh", str(mesh), str(mesh), "--out", str(tmp_path / "nodir" / "sub")])
    assert proc.returncode == 2 and "its folder" in proc.stderr and "does not exist" in proc.stderr, proc.stderr
    assert not (tmp_path / "nodir").exists()
    # a point format for a model whose answers are meshes: refused before the work
    proc = _cli(["recover", "--model", str(ckpt), "--mesh", str(mesh), "--out", str(tmp_path / "r.xyz")])
    assert proc.returncode == 2 and "this model's answers are meshes, written as .ply, .obj, .off, .stl, .npz; got .xyz" in proc.stderr
    assert not (tmp_path / "r.xyz").exists()


def test_model_commands_repair_and_keep_the_largest_piece_when_asked(trained, tmp_path):
    # what the error messages recommend works on the model commands too, as on `hearshape spectrum`
    _, ckpt = trained
    from hearshape.testing import icosphere

    ico = icosphere(2)
    n_template = int(hearshape.load_model(ckpt).faces.max()) + 1
    corners = ico.verts[ico.faces].reshape(-1, 3)  # a triangle soup: every corner its own vertex
    soup = hearshape.save(tmp_path / "soup.ply", hearshape.Mesh(corners, np.arange(len(corners)).reshape(-1, 3)))
    two = hearshape.save(tmp_path / "two.ply", hearshape.Mesh(np.vstack([ico.verts, 0.2 * ico.verts + 5]),
                                                    np.vstack([ico.faces, ico.faces + len(ico.verts)])))
    for command, mesh, fix, word in (("recover", soup, ["--repair", "true"], "--repair"),
                                     ("superres", two, ["--components", "largest"], "--components largest")):
        out = tmp_path / f"{command}.ply"
        proc = _cli([command, "--model", str(ckpt), "--mesh", str(mesh), "--out", str(out)])
        assert proc.returncode == 2 and word in proc.stderr and not out.exists(), proc.stderr
        assert f"error: {mesh}: " in proc.stderr or f"error: {Path(mesh).stem}: " in proc.stderr, proc.stderr  # the input named
        proc = _cli([command, "--model", str(ckpt), "--mesh", str(mesh), "--out", str(out), *fix])
        assert proc.returncode == 0, proc.stderr
        assert len(hearshape.load(out).verts) == n_template
    # the repaired soup's answer is the icosphere's own
    a = hearshape.load(tmp_path / "recover.ply").verts
    proc = _cli(["recover", "--model", str(ckpt), "--mesh", str(hearshape.save(tmp_path / "ico.ply", ico)), "--out", str(tmp_path / "ico_out.ply")])
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_allclose(a, hearshape.load(tmp_path / "ico_out.ply").verts, atol=1e-5)


def test_fit_bad_values_are_one_line_before_anything_is_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    base = ["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), *SMALL, "--trainer.max_steps", "2"]
    cases = {
        ("--data.init_args.batch_size", "0"): "batch_size should be an integer of at least 1, got 0",
        ("--data.init_args.batch_size", "1"): "batch_size should be at least 2 for training, got 1: batch norm, in pi, normalizes over a batch's shapes",
        ("--data.init_args.n_train", "2"): ("SyntheticShapes: 1 training shape after holding 1 out for validation (val_fraction 0.05); "
                                            "training needs at least 2 (batch norm, in pi, normalizes over a batch's shapes): add training "
                                            "shapes, or set val_fraction 0 (CLI: --data.val_fraction 0) to train on every one"),
        ("--model.lr", "-1"): "lr should be a positive number, got -1.0",
        ("--data.init_args.val_fraction", "1.5"): "val_fraction should be a fraction in [0, 1), got 1.5",
        ("--data.init_args.scan_views", "-1"): "scan_views should be an integer of at least 1, got -1",
    }
    for (flag, value), message in cases.items():
        assert main([*base, flag, value]) == 2, flag
        err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hearshape:")]
        assert err == [f"hearshape: error: {message}"], (flag, err)
    assert not list(tmp_path.iterdir())


def test_a_run_that_fails_on_its_data_leaves_no_empty_folders_but_keeps_the_users(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["fit", "--config", str(ROOT / "configs" / "coma-dense.yaml"), "--data.init_args.path", str(tmp_path / "missing")]
    assert main(args) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # runs/lightning_logs/version_0 was made by the logger, and is gone again
    (tmp_path / "runs").mkdir()  # the user's own (empty) folder stays
    assert main(args) == 2
    assert [p.name for p in tmp_path.iterdir()] == ["runs"] and not list((tmp_path / "runs").iterdir())


def test_a_run_folder_that_holds_a_config_is_one_line_and_kept(trained, monkeypatch, capsys):
    tmp, ckpt = trained
    run = ckpt.parent.parent
    # every file of the run, metrics.csv too: the CSV logger deleted it on starting, before the refusal
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    assert run / "metrics.csv" in before
    monkeypatch.chdir(tmp)
    assert main(["fit", "--config", str(run / "config.yaml"), "--trainer.logger.init_args.version", run.name,
                 "--trainer.max_steps", "2", "--trainer.enable_progress_bar", "false"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hearshape:")]
    assert len(err) == 1 and "config.yaml exists: a run there already saved its config" in err[0], err
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before


def test_a_class_options_wrong_init_args_are_a_short_line_with_the_close_matches(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    config = ["fit", "--config", str(ROOT / "configs" / "synthetic.yaml")]
    cases = {
        ("--data.init_args.n_trian", "24"): ["data (SyntheticShapes): SyntheticShapes takes no option 'n_trian' (did you mean n_train?); "
                                             "its options: template,", " batch_size,"],  # the base data module's options too
        ("--data.init_args.align", "bogus"): ["data (SyntheticShapes): align: expected one of 'none', 'translation', 'rigid', "
                                              "'similarity', got 'bogus'"],
        ("--model.encoder.init_args.hiden", "[3]"): ["model.encoder (MLPEncoder): MLPEncoder takes no option 'hiden' (did you mean hidden?)"],
        # a class option inside the data's: the inner class and its problem, as `hearshape spectrum` says it
        ("--data.discretization.factr", "2"): ["data.discretization (CubicFEM): CubicFEM takes no option 'factr'; it takes no options"],
        ("--data.discretization", "LinearFEM", "--data.discretization.mass", "lumpd"):
            ["data.discretization (LinearFEM): mass: expected one of 'consistent', 'lumped', got 'lumpd'"],
        # a class that refuses its options when it is built (not when parsed): its own message
        ("--data.discretization", "PointCloudLaplacian", "--data.discretization.n_neighbors", "0"):
            ["hearshape: error: PointCloudLaplacian: n_neighbors should be an integer of at least 3, got 0"],
    }
    for extra, said in cases.items():
        assert main([*config, *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and all(part in err[0] for part in said) and len(err[0]) < 700, err
        assert "Union subtypes" not in err[0] and "NestedArg" not in err[0], err
    assert not list(tmp_path.iterdir())


def test_a_typo_in_a_config_file_names_the_file_and_the_close_matches(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    config = ["fit", "--config", str(ROOT / "configs" / "synthetic.yaml")]
    typos = {"model:\n  encodr: mlp\n": "model.encodr in {f}: model takes no option 'encodr' (did you mean encoder",
             "trainer:\n  maxx_epochs: 2\n": "trainer.maxx_epochs in {f}: trainer takes no option 'maxx_epochs' (did you mean max_epochs",
             "data:\n  init_args:\n    kk: 3\n": "data (SyntheticShapes) in {f}: SyntheticShapes takes no option 'kk' (did you mean k?",
             # a value of the wrong type or choice: the file that gave it
             "data:\n  init_args:\n    n_train: many\n": "data.n_train in {f}: expected an int, got 'many'",
             "data:\n  init_args:\n    discretization: {class_path: LinearFEM, init_args: {mass: lumpd}}\n":
                 "data.discretization.mass in {f}: expected one of 'consistent', 'lumped', got 'lumpd'",
             # an unknown component: the registry's answer, as on the command line (it was jsonargparse's Union dump)
             "data:\n  class_path: MeshFoldr\n": "data in {f}: unknown dataset 'MeshFoldr'. Did you mean 'MeshFolder'?",
             "model:\n  encoder: MLPEncodr\n": "model.encoder in {f}: unknown encoder 'MLPEncodr'. Did you mean 'MLPEncoder'?",
             "data:\n  init_args:\n    discretization: LinearFM\n":
                 "data.init_args.discretization in {f}: unknown discretization 'LinearFM'. Did you mean 'LinearFEM'?"}
    for i, (text, said) in enumerate(typos.items()):
        typo = tmp_path / f"typo{i}.yaml"
        typo.write_text(text)
        assert main([*config, "--config", str(typo), "--print_config"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"hearshape: error: {said.format(f=typo)}"), err
    # a config file alone: a typo under trainer, or of a top-level key, gets the same (it listed fit's own options)
    alone = {"trainer:\n  max_stepz: 30\n": "trainer.max_stepz in {f}: trainer takes no option 'max_stepz' (did you mean max_steps",
             "dataa:\n  class_path: SyntheticShapes\n  init_args:\n    k: 3\n": "dataa in {f}: fit takes no option 'dataa' (did you mean data?)"}
    for i, (text, said) in enumerate(alone.items()):
        typo = tmp_path / f"alone{i}.yaml"
        typo.write_text(text)
        assert main(["fit", "--config", str(typo), "--print_config"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"hearshape: error: {said.format(f=typo)}"), err
    assert main([*config, "--trainer.max_stepz", "3"]) == 2  # on the command line: the option it meant
    assert capsys.readouterr().err.strip() == ("hearshape: error: unrecognized arguments: --trainer.max_stepz 3 "
                                               "(did you mean --trainer.max_steps for --trainer.max_stepz?)")
    task = tmp_path / "task.yaml"  # a task's config file is its options, flat
    task.write_text("figur: a.png\nzzz: 1\n")
    assert main(["recover", "--config", str(task)]) == 2
    assert capsys.readouterr().err.strip() == f"hearshape: error: figur in {task}: recover takes no option 'figur' (did you mean figure?)"
    task.write_text("figure: a.png\nfit_iterations: many\n")  # a value of the wrong type there: the file too
    assert main(["superres", "--config", str(task)]) == 2
    assert capsys.readouterr().err.strip() == f"hearshape: error: fit_iterations in {task}: expected an int, got 'many'"
    task.write_text("discretization: {class_path: CubicFM}\n")
    assert main(["spectrum", "--config", str(task), str(tmp_path / "task.yaml")]) == 2
    assert capsys.readouterr().err.strip().startswith(f"hearshape: error: discretization in {task}: unknown discretization 'CubicFM'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["alone0.yaml", "alone1.yaml", "task.yaml", *(f"typo{i}.yaml" for i in range(len(typos)))]


def test_a_discretizations_unknown_option_names_its_options(tmp_path, capsys):
    mesh = hearshape.save(tmp_path / "s.ply", hearshape.testing.icosphere(2))
    assert main(["spectrum", str(mesh), "--discretization", "LinearFEM", "--discretization.mas", "lumped"]) == 2
    assert capsys.readouterr().err.strip() == ('hearshape: error: discretization (LinearFEM): LinearFEM takes no option '
                                               "'mas' (did you mean mass?); its options: mass, nonmanifold")


def test_an_optional_choice_out_of_its_list_is_one_short_line(capsys):
    assert main(["list", "bogus"]) == 2
    assert capsys.readouterr().err.strip() == ('hearshape: error: kind: expected one of \'discretization\', \'encoder\', '
                                               "'decoder', 'mapper', 'dataset', 'task', 'preset', 'model', got 'bogus'")


def test_a_missing_argument_is_named_as_the_command_line_spells_it(capsys):
    for argv, said in ((["style-transfer", "--pose", "a.ply", "--out", "s.ply"], "--style, --model"), (["remesh", "--out", "x.ply"], "mesh")):
        assert main(argv) == 2
        assert capsys.readouterr().err.strip() == f"hearshape: error: the following arguments are required: {said}"
    assert main(["test", "--ckpt_path", "model.ckpt"]) == 2  # a training command without its data: how to give it
    assert capsys.readouterr().err.strip().startswith("hearshape: error: the following arguments are required: --data; "
                                                      "give the data with --config FILE.yaml")


def test_fit_bad_option_is_one_line(tmp_path):
    proc = _cli(["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--model.encoder", "PointNetEncodr"], cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hearshape: error:"), proc.stderr
    # a value the data module itself refuses (jsonargparse wraps its error in its own): one line too, nothing written
    proc = _cli(["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--data.init_args.train_remeshers", "[open3d-quadric]"],
                cwd=tmp_path)
    errors = [line for line in proc.stderr.strip().splitlines() if "error" in line.lower() or "Traceback" in line]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert errors == ["hearshape: error: train_remeshers should name one or more of ['hearshape', 'hearshape-isotropic', 'hearshape-quadric'], got ['open3d-quadric']"]
    assert not list(tmp_path.iterdir())
    # a schedule that needs an end, given a trainer without one: refused as fit starts, one line, nothing written
    proc = _cli(["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--model.lr_schedule", "cosine",
                 "--trainer.max_steps", "-1", "--trainer.max_epochs", "-1", *SMALL], cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("hearshape: error: lr_schedule 'cosine' decays over the training budget")
    assert not list(tmp_path.iterdir())


def test_test_writes_the_table_and_the_plot(trained, tmp_path, monkeypatch, caplog):
    _, ckpt = trained
    monkeypatch.chdir(tmp_path)
    assert main(["test", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--ckpt_path", str(ckpt),
                 "--trainer.enable_progress_bar", "false", *SMALL]) == 0
    reports = list(tmp_path.glob("runs/**/report.md"))
    assert reports, list(tmp_path.rglob("*"))
    metrics = json.loads((reports[0].parent / "metrics.json").read_text())
    assert set(metrics["shape_error"]["model"]) == {"full", "1000", "500", "200"}
    assert (reports[0].parent / "error_vs_resolution.png").exists() and (reports[0].parent / "recovered.png").exists()
    # the sphere's own test copies (Fibonacci lattices, which training never reads), its training copies'
    # remesher (random Delaunay) apart as seen, and the other libraries' as unseen
    assert metrics["remeshed_by"] == "Fibonacci lattices (unseen)"
    assert metrics["unseen"]["random Delaunay"]["seen"] and not metrics["unseen"]["open3d-quadric"]["seen"]
    text = reports[0].read_text()
    assert "| random Delaunay (seen) | 0." in text and "| open3d-quadric (unseen) | - |" in text
    # what was evaluated: the checkpoint and the data, in the metrics and on the report's first lines
    assert metrics["run"]["checkpoint"] == str(ckpt) and metrics["run"]["data"].startswith("SyntheticShapes(")
    assert f"checkpoint: `{ckpt}`, data: `SyntheticShapes(" in text.splitlines()[2]
    from hearshape.plugins.datasets.mesh_folder import MeshFolder
    from hearshape.training import changed_options

    # a subclass's own default is its default (MeshFolder aligns rigidly; the base aligns nothing)
    assert changed_options(MeshFolder, {"path": "f", "align": "rigid", "k": 30, "batch_size": 4}) == {"path": "f", "batch_size": 4}
    # --trainer.default_root_dir moves the default loggers' folder, and with it the report
    assert main(["test", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--ckpt_path", str(ckpt),
                 "--trainer.enable_progress_bar", "false", "--trainer.default_root_dir", "elsewhere", *SMALL]) == 0
    assert len(list(tmp_path.glob("elsewhere/**/report.md"))) == 1 and len(list(tmp_path.glob("runs/**/report.md"))) == 1
    # the labels say what the checkpoint's training read, not what the test data's options would have it read
    assert main(["test", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--ckpt_path", str(ckpt),
                 "--trainer.enable_progress_bar", "false", "--trainer.default_root_dir", "no_copies",
                 "--data.init_args.alt_fraction", "0", *SMALL]) == 0
    text = next(tmp_path.glob("no_copies/**/report.md")).read_text()
    assert "| random Delaunay (seen) | 0." in text
    assert "the report's seen and unseen labels follow the checkpoint" in caplog.text


def test_test_aligns_a_changed_folder_to_the_checkpoints_frame(tmp_path, monkeypatch, capsys):
    """Iterated Procrustes starts from the first training shape's orientation: the same folder with one
    file renamed came out in another frame, and `test` measured the model in it (an error 1500x the
    first, with no word). Against a checkpoint every shape is aligned to the model's own mean shape."""
    import shutil

    from hearshape.data import random_rotation
    from hearshape.testing import icosphere

    rng = np.random.default_rng(3)
    s = icosphere(2)
    folder = tmp_path / "moved"
    folder.mkdir()
    for i in range(14):
        v = s.verts * (1 + 0.15 * np.sin(i + 2 * s.verts[:, :1])) @ random_rotation(rng, "so3").T + rng.normal(size=3)
        hearshape.save(folder / f"shape_{i:02d}{'_test' if i >= 12 else ''}.ply", hearshape.Mesh(v, s.faces))
    renamed = tmp_path / "renamed"
    shutil.copytree(folder, renamed)
    (renamed / "shape_00.ply").rename(renamed / "shape_99.ply")  # another shape is first now
    monkeypatch.chdir(tmp_path)
    data = [*COMMON, "--data.init_args.remesh", "false", "--data.init_args.test_remeshers", "[]",
            "--data.init_args.val_fraction", "0", "--data.init_args.batch_size", "4", "--trainer.enable_progress_bar", "false"]
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["fit", "--data", "MeshFolder", "--data.init_args.path", str(folder), *data, "--trainer.max_steps", "20",
                     "--trainer.default_root_dir", "fit"]) == 0
    # val_fraction 0 says there is no validation: Lightning's "Total length of DataLoader across ranks is zero" asked again
    assert not [w for w in caught if "across ranks is zero" in str(w.message)], [str(w.message) for w in caught]
    ckpt = next(tmp_path.glob("fit/**/checkpoints/last.ckpt"))
    errors = {}
    for name in ("moved", "renamed"):
        assert main(["test", "--data", "MeshFolder", "--data.init_args.path", str(tmp_path / name), *data, "--ckpt_path", str(ckpt),
                     "--trainer.default_root_dir", f"test_{name}"]) == 0
        metrics = json.loads(next(tmp_path.glob(f"test_{name}/**/metrics.json")).read_text())
        errors[name] = metrics["shape_error"]["model"]["full"]
    assert errors["renamed"] == pytest.approx(errors["moved"], rel=1e-4), errors
    # a resumed fit on the changed folder trains on in the checkpoint's frame: its mean shape stays where it was
    import torch

    assert main(["fit", "--data", "MeshFolder", "--data.init_args.path", str(renamed), *data, "--trainer.max_steps", "24",
                 "--ckpt_path", str(ckpt), "--trainer.default_root_dir", "resumed"]) == 0
    before = torch.load(ckpt, weights_only=False)["state_dict"]["mean_shape"]
    after = torch.load(next(tmp_path.glob("resumed/**/checkpoints/last.ckpt")), weights_only=False)["state_dict"]["mean_shape"]
    assert float((after - before).abs().max()) < 1e-4 * float(before.abs().max()), float((after - before).abs().max())


def test_predict_writes_the_answers_of_the_test_split(trained, tmp_path, monkeypatch, capsys):
    _, ckpt = trained
    monkeypatch.chdir(tmp_path)
    assert main(["predict", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--ckpt_path", str(ckpt),
                 "--trainer.enable_progress_bar", "false", *SMALL]) == 0
    found = list(tmp_path.glob("runs/**/predictions.npz"))
    assert len(found) == 1 and "predictions:" in capsys.readouterr().out
    model = hearshape.load_model(ckpt)
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    data = SyntheticShapes(n_train=24, n_test=4, discretization="LinearFEM", k=8, spectra_workers=1)
    data.setup("test")
    with np.load(found[0]) as z:
        assert z["recovered"].shape == (4, 642, 3) and np.array_equal(z["faces"], model.faces)
        np.testing.assert_allclose(z["recovered"], model.recover(data.evals["test"]), atol=1e-5)


def test_a_ckpt_path_lightning_cannot_use_is_one_line(trained, tmp_path, monkeypatch, capsys):
    _, ckpt = trained
    monkeypatch.chdir(tmp_path)
    (tmp_path / "garbage.ckpt").write_bytes(b"not a checkpoint")
    base = ["test", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--trainer.enable_progress_bar", "false", *SMALL]
    cases = {
        "missing.ckpt": "--ckpt_path missing.ckpt: no such checkpoint file",
        "garbage.ckpt": "--ckpt_path garbage.ckpt: not a readable checkpoint (UnpicklingError)",
    }
    for path, message in cases.items():
        assert main([*base, "--ckpt_path", path]) == 2
        assert capsys.readouterr().err.strip().splitlines() == [f"hearshape: error: {message}"]
    # no checkpoint at all: it runs the untrained networks, and says so
    assert main([*base, "--data.init_args.test_remeshers", "[]", "--trainer.default_root_dir", "untrained"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hearshape: warning:")]
    assert any("test without --ckpt_path" in line and "untrained weights" in line for line in warned), warned
    # a checkpoint of other networks (it read k = 8 eigenvalues; this model reads 6)
    assert main([*base, "--ckpt_path", str(ckpt), "--data.init_args.k", "6"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "its networks do not fit the model this command builds: " in err[0], err
    assert "in the checkpoint and" in err[0] and "config.yaml in its run folder" in err[0]
    assert not list(tmp_path.glob("runs/**/report.md"))
    # spectra of another discretization than the checkpoint's: it runs, and says so in one line
    assert main([*base, "--ckpt_path", str(ckpt), "--data.init_args.discretization", "CubicFEM"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if line.startswith("hearshape: warning:")]
    assert len(warned) == 1 and "trained on LinearFEM" in warned[0] and "computes CubicFEM" in warned[0], warned


@pytest.mark.slow
def test_ddp_two_cpu_processes(tmp_path):
    proc = _cli(["fit", "--config", str(ROOT / "configs" / "synthetic.yaml"), "--trainer.strategy", "ddp",
                 "--trainer.devices", "2", "--trainer.accelerator", "cpu", "--trainer.max_steps", "4",
                 "--trainer.enable_progress_bar", "false", *SMALL], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert list(tmp_path.glob("runs/**/checkpoints/*.ckpt"))
    said = [line for line in proc.stdout.splitlines() if line.startswith("checkpoint: ")]
    assert len(said) == 1, proc.stdout[-2000:]  # rank 0 says where the checkpoint went, once


def test_demo_writes_every_result_and_reuses_spectra(tmp_path, monkeypatch, capsys, caplog):
    monkeypatch.setenv("HEARSHAPE_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--n_train", "24", "--n_test", "4", "--steps", "20"]
    from hearshape.registry import Registry

    created, create = [], Registry.create

    def spy(self, kind, name, /, **kwargs):
        obj = create(self, kind, name, **kwargs)
        created.append(obj)
        return obj

    monkeypatch.setattr(Registry, "create", spy)
    monkeypatch.setattr("hearshape.demo.DEMO_FITS", 1)  # the report's surface-fit rows on one shape (44 fits were most of this test)
    with caplog.at_level("INFO"):
        assert main(args) == 0
    said = [r.getMessage() for r in caplog.records]  # Lightning's lines that ask nothing of a user, as fit drops them
    assert not [m for m in said if "Tip: For seamless cloud logging" in m or "`weights_only` was not set" in m], said
    assert json.loads((out / "metrics.json").read_text())["surface_fit"]["n"] == 1
    # hearshape's recipe without the noise on the copies' spectra (the demo family's copies lie close to the exact ones)
    (data,) = [o for o in created if hasattr(o, "spectrum_noise")]
    assert data.spectrum_noise == 0 and data.alt_fraction > 0 and data.collection.train_alt
    # the last line puts the model beside both baselines
    m = json.loads((out / "metrics.json").read_text())
    captured = capsys.readouterr()
    last = captured.out.strip().splitlines()[-1]
    stages = [line for line in captured.err.splitlines() if line.startswith("hearshape demo: ")]
    assert [line.split()[2] for line in stages] == ["1/3", "2/3", "3/3"], captured.err  # a log says where the run is
    assert last == (f"model / nearest neighbour at full resolution: {m['shape_error']['model']['full'] / m['shape_error']['nearest_neighbour']['full']:.2f}; "
                    f"model / the mean training shape: {m['shape_error']['model']['full'] / m['mean_shape']:.2f}")
    for name in ["model.ckpt", "pointcloud.ckpt", "report.md", "metrics.json", "recovered.png", "superres.png", "error_vs_resolution.png"]:
        assert (out / name).exists(), name
    assert len(list((out / "test").glob("*.ply"))) == 4 and len(list((out / "recovered").glob("*.ply"))) == 4
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["shape_error"]) == {"model", "nearest_neighbour"}
    assert set(m["shape_error"]["model"]) == {"full", "1000", "500", "200"}
    assert set(m["spectrum_error"]) == {"model", "point_cloud_laplacian", "nearest_neighbour"}
    assert m["n_test"] == 4 and set(m["seconds"]) == {"spectra", "train"}
    # the dense model is usable by hearshape recover
    assert main(["recover", "--model", str(out / "model.ckpt"), "--mesh", str(out / "test" / "000.ply"), "--out", str(tmp_path / "r.ply")]) == 0
    # never overwritten without asking; a second run computes no spectrum again
    before = (out / "report.md").read_text()
    assert main(args) == 2 and (out / "report.md").read_text() == before
    cached = sorted((tmp_path / "cache").rglob("*.npz"))
    assert main(args + ["--overwrite", "true"]) == 0
    assert sorted((tmp_path / "cache").rglob("*.npz")) == cached


def test_demo_refuses_a_budget_that_trains_nothing_or_forever(tmp_path, capsys):
    for flag, value, message in (("--steps", "0", "steps should be an integer of at least 1, got 0"),
                                 ("--steps", "-1", "steps should be an integer of at least 1, got -1"),
                                 ("--n_test", "0", "n_test should be an integer of at least 1, got 0")):
        assert main(["demo", "--out", str(tmp_path / "demo"), flag, value]) == 2
        assert capsys.readouterr().err.strip() == f"hearshape: error: {message}"
    assert not (tmp_path / "demo").exists()


def test_register_a_trained_model_and_recover_by_name(trained, tmp_path, monkeypatch, capsys):
    _, ckpt = trained
    reg = tmp_path / "registry.yaml"
    reg.write_text("# my registry\npresets: {}\nmodels: {}\n# kept, too\n")
    local = tmp_path / "models" / "face.ckpt"
    local.parent.mkdir()
    local.write_bytes(ckpt.read_bytes())
    assert main(["register", "face", str(local), "--registry", str(reg)]) == 0
    text = reg.read_text()
    assert text.startswith("# my registry\npresets: {}\n") and text.endswith("# kept, too\n")
    entry = yaml.safe_load(text)["models"]["face"]
    from hearshape.training import sha256

    assert entry["file"] == "models/face.ckpt" and entry["sha256"] == sha256(local)
    assert entry["dataset"] == "SyntheticShapes" and entry["discretization"]["class_path"] == "LinearFEM" and entry["k"] == 8
    assert main(["register", "face", str(local), "--registry", str(reg)]) == 2
    assert "registered already" in capsys.readouterr().err
    # the user's own notes inside models: survive a new entry and a replaced one
    reg.write_text(text.replace("  face:\n", "  # trained on Monday\n  face:\n") + "")
    assert main(["register", "face2", str(local), "--registry", str(reg)]) == 0
    assert main(["register", "face", str(local), "--registry", str(reg), "--overwrite", "true"]) == 0
    text = reg.read_text()
    assert "  # trained on Monday\n  face:\n" in text and text.endswith("# kept, too\n"), text
    assert list(yaml.safe_load(text)["models"]) == ["face", "face2"]
    monkeypatch.setenv("HEARSHAPE_REGISTRY", str(reg))
    capsys.readouterr()
    assert main(["list", "model"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert listed[0] == f"# {reg}" and listed[2].split() == ["face", "SyntheticShapes", "LinearFEM", "8", "models/face.ckpt"], listed
    assert listed[3].split()[0] == "face2", listed
    spec = tmp_path / "s.npz"
    np.savez(spec, eigenvalues=np.linspace(1, 30, 8))
    assert main(["recover", "--model", "face", "--spectrum", str(spec), "--out", str(tmp_path / "r.ply")]) == 0
    assert len(hearshape.load(tmp_path / "r.ply").verts) == 642
    local.write_bytes(local.read_bytes() + b"x")  # the file changed after registration
    assert main(["recover", "--model", "face", "--spectrum", str(spec), "--out", str(tmp_path / "r2.ply")]) == 2
    assert "does not match the registry" in capsys.readouterr().err and not (tmp_path / "r2.ply").exists()
    assert main(["register", "face2", str(tmp_path / "nothing.ckpt"), "--registry", str(reg)]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


def test_a_malformed_registry_is_one_line_that_says_what_is_wrong_and_stays_as_it_was(tmp_path, monkeypatch, capsys):
    spec = tmp_path / "s.npz"
    np.savez(spec, eigenvalues=np.linspace(1, 30, 8))
    cases = {"presets:\n  a: [1\nmodels: {}\n": "not valid YAML at line 3",
             "- just\n- a list\n": "expected a registry (a mapping with presets: and models:), got a list",
             "models: [1, 2]\n": "models: expected a mapping of names to entries, got a list",
             "models: {x: 5}\n": "models.x: expected a mapping, got 5",
             "models: {x: {sha256: abc}}\n": "models.x: expected file: the checkpoint's path, got None"}
    reg = tmp_path / "registry.yaml"
    monkeypatch.setenv("HEARSHAPE_REGISTRY", str(reg))
    for text, said in cases.items():
        reg.write_text(text)
        for argv in (["register", "m", str(tmp_path / "any.ckpt"), "--registry", str(reg)],
                     ["recover", "--model", "x", "--spectrum", str(spec), "--out", str(tmp_path / "r.ply")],
                     ["spectrum", str(spec), "--preset", "linear-lumped-k30"], ["fit", "--preset", "synthetic", "--print_config"],
                     ["list", "model"]):
            assert main(argv) == 2, (text, argv)
            err = capsys.readouterr().err.strip().splitlines()
            assert err == [f"hearshape: error: {reg}: {said}" + err[0].partition(said)[2]] and said in err[0], (argv, err)
        assert reg.read_text() == text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["registry.yaml", "s.npz"]


def test_the_papers_configs_are_exactly_the_papers_recipe_and_hearshapes_have_their_own_names(capsys):
    from hearshape.data import PAPER_RECIPE

    for config in CONFIGS:
        text = config.read_text()
        data = yaml.safe_load(text)["data"]["init_args"]
        if text.startswith("# The paper's"):  # a config that says it is the paper's setup
            # no remeshed or resampled training copies, no augmentation, the defaults included: what the paper trains on
            resolved = yaml.safe_load(print_config(["--config", str(config)], capsys))["data"]["init_args"]
            assert all(resolved.get(k) == v for k, v in PAPER_RECIPE.items()), (config.name, resolved)
            assert not resolved.get("n_train_resamples", False), config.name
        if config.stem.endswith("-hearshape") and "Contours" in yaml.safe_load(text)["data"]["class_path"]:
            # the contour datasets' own defaults, which benchmarks/contours.py measures as hearshape's recipe
            from hearshape.plugins.datasets.contours import SyntheticContours

            default = SyntheticContours()
            assert data["n_train_resamples"] and data["alt_fraction"] == default.alt_fraction > 0, config.name
            assert data["spectrum_noise"] == default.spectrum_noise, config.name
        elif config.stem.endswith("-hearshape"):
            assert data["spectrum_noise"] > 0 and data["n_train_remeshes"] > 0, config.name
            assert set(data["train_remeshers"]) == {"hearshape", "hearshape-isotropic"}, config.name  # copies of two kinds
            assert yaml.safe_load(text)["model"]["exact_pi"] is True, config.name  # and the exact spectra's own mapper
        elif text.startswith("# The paper's"):
            assert not yaml.safe_load(text)["model"].get("exact_pi", False), config.name
    assert {c.stem for c in CONFIGS} >= {"coma-dense", "coma-hearshape", "smal-dense", "smal-hearshape", "contours", "contours-hearshape"}
