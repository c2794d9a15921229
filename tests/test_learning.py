"""The learning stack: networks, the spectral autoencoder, the synthetic data, recovery and evaluation."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import hearshape
from hearshape import InvalidOptionError
from hearshape.data import RESOLUTIONS
from hearshape.evaluate import NearestNeighbour, evaluate, shape_error, spectrum_error, write_report
from hearshape.autoencoder import SpectralAutoencoder
from hearshape.model import SpectrumSpec, chamfer
from hearshape.plugins.datasets.synthetic import SyntheticShapes, deform, fibonacci_sphere
from hearshape.remesh import UNSEEN
from hearshape.shapes import Mesh

REG = hearshape.default_registry()
ROOT = Path(__file__).resolve().parents[1]


# -- networks: every registered one, its shapes and its gradients ---------------------------------------


@pytest.mark.parametrize("name", REG.names("encoder"))
def test_encoders(name):
    enc = REG.create("encoder", name, n_vertices=50, latent_dim=7)
    x = torch.randn(4, 50, 3, requires_grad=True)
    z = enc(x)
    assert z.shape == (4, 7)
    z.sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    assert all(p.grad is not None for p in enc.parameters() if p.requires_grad)
    if enc.input == "points":  # order and count of points are free
        enc.eval()
        perm = torch.randperm(50)
        torch.testing.assert_close(enc(x[:, perm]), enc(x))
        assert enc(torch.randn(2, 123, 3)).shape == (2, 7)


@pytest.mark.parametrize("name", REG.names("decoder"))
def test_decoders(name):
    dec = REG.create("decoder", name, n_vertices=50, latent_dim=7)
    z = torch.randn(4, 7, requires_grad=True)
    x = dec(z)
    assert x.shape == (4, 50, 3)
    x.sum().backward()
    assert torch.isfinite(z.grad).all()


@pytest.mark.parametrize("name", REG.names("mapper"))
def test_mappers(name):
    m = REG.create("mapper", name, in_features=30, out_features=12)
    x = torch.randn(8, 30, requires_grad=True)
    y = m(x)
    assert y.shape == (8, 12)
    y.sum().backward()
    assert torch.isfinite(x.grad).all()


def test_paper_layer_sizes():
    enc = REG.create("encoder", "MLPEncoder", n_vertices=3931, latent_dim=30)
    sizes = [m.out_features for m in enc.modules() if isinstance(m, torch.nn.Linear)]
    assert sizes == [300, 200, 30] and isinstance(list(enc.net)[-1], torch.nn.Tanh)
    mapper = REG.create("mapper", "MLPMapper", in_features=30, out_features=30)
    sizes = [m.out_features for m in mapper.modules() if isinstance(m, torch.nn.Linear)]
    assert sizes == [80, 160, 320, 640, 320, 160, 80, 30]
    assert isinstance(list(mapper.net)[0], torch.nn.BatchNorm1d)
    assert sum(isinstance(m, torch.nn.SELU) for m in mapper.modules()) == 7


def test_chamfer_is_zero_on_itself_and_symmetric():
    a, b = torch.randn(2, 30, 3), torch.randn(2, 40, 3)
    assert torch.allclose(chamfer(a, a), torch.zeros(2), atol=1e-5)
    assert torch.allclose(chamfer(a, b), chamfer(b, a))


def test_chamfer_has_the_value_and_gradient_of_the_min_over_all_pairs():
    """The nearest points come from a search outside autograd (a k-d tree on the CPU, blocks of
    distances elsewhere); the loss and its gradient are those of the min over the full distance matrix."""
    from hearshape.model import _nearest, _nearest_by_products

    torch.manual_seed(0)
    a = torch.randn(3, 120, 3, dtype=torch.float64, requires_grad=True)
    b = torch.randn(3, 90, 3, dtype=torch.float64, requires_grad=True)
    d = torch.cdist(a, b).pow(2)
    full = d.min(dim=2).values.mean(dim=1) + d.min(dim=1).values.mean(dim=1)
    ours = chamfer(a, b)
    torch.testing.assert_close(ours, full)
    for g, h in zip(torch.autograd.grad(ours.sum(), (a, b)), torch.autograd.grad(full.sum(), (a, b))):
        torch.testing.assert_close(g, h)
    x, y = a.detach(), b.detach()
    assert torch.equal(_nearest(x, y), _nearest_by_products(x, y))  # the accelerator's search, run on CPU tensors
    assert torch.equal(_nearest(y, x), d.detach().argmin(dim=1))


# -- the synthetic family ------------------------------------------------------------------------------


def test_synthetic_family_is_deterministic_and_held_out():
    a, b = SyntheticShapes(n_train=30, n_test=5, seed=3), SyntheticShapes(n_train=30, n_test=5, seed=3)
    np.testing.assert_array_equal(a.collection.train, b.collection.train)
    train, test = a.parameters()
    assert train.shape == (30, 10) and test.shape == (5, 10)
    # the held-out subject: no training identity comes near a test identity
    gap = np.linalg.norm(train[:, None, :8] - test[None, :, :8], axis=-1).min()
    assert gap > a.test_radius
    c = a.collection
    assert c.train.shape == (30, 642, 3) and c.faces.shape == (1280, 3)
    assert {r: len(m) for r, m in c.test_remeshed.items()} == {r: 5 for r in RESOLUTIONS}
    assert abs(len(c.test_remeshed["200"][0].verts) - 200) <= 2
    assert c.train_points.shape == (30, 500, 3)


def test_deformation_is_not_an_isometry_and_has_no_mirror_twins():
    rng = np.random.default_rng(0)
    centers = rng.standard_normal((5, 3))
    centers /= np.linalg.norm(centers, axis=1, keepdims=True)
    from hearshape.testing import icosphere

    sphere = icosphere(2)
    t = np.full(10, 0.5)
    a = hearshape.Mesh(deform(sphere.verts, t, centers), sphere.faces)
    assert abs(a.area / sphere.area - 1) > 0.05  # area changes: not isometric
    # a mirror image has the same spectrum, so the family must not contain one: each shape's mirror
    # lies farther from the family (Chamfer distance, blind to vertex order) than its nearest relative
    fam = torch.tensor(SyntheticShapes(n_train=300, n_test=1).collection.train, dtype=torch.float32)
    for i in range(5):
        shape = fam[i : i + 1]
        nearest = chamfer(shape.expand(len(fam), -1, -1), fam)
        nearest[i] = float("inf")
        mirrored = chamfer((shape * torch.tensor([-1.0, 1, 1])).expand(len(fam), -1, -1), fam)
        assert mirrored.min() > 1.5 * nearest.min()


def test_fibonacci_remesh_is_a_clean_sphere():
    from hearshape.plugins.datasets.synthetic import sphere_mesh

    m = sphere_mesh(fibonacci_sphere(500))
    assert hearshape.shapes.mesh_problems(m) == []
    w = hearshape.spectrum(m, "CubicFEM", k=3).eigenvalues
    np.testing.assert_allclose(w, 2.0, rtol=2e-2)


# -- a tiny model, trained once for the tests below ---------------------------------------------------


def test_tiny_model_beats_the_nearest_neighbour_on_held_out_shapes(tiny):
    data, model, _ = tiny
    m = evaluate(model, data)
    se = m["shape_error"]
    assert set(se["model"]) == {"full", *RESOLUTIONS}
    assert se["model"]["full"] < 0.7 * se["nearest_neighbour"]["full"], se
    # the unseen remeshers' copies are evaluated apart, each against the same ground truth, and so are
    # the sphere's copies by its training copies' own remesher (random Delaunay), marked seen
    assert set(m["unseen"]) == {*UNSEEN, "random Delaunay"}
    assert m["unseen"]["random Delaunay"]["seen"] and not any(m["unseen"][u]["seen"] for u in UNSEEN)
    assert set(m["unseen"]["random Delaunay"]["model"]) == set(RESOLUTIONS)  # it refines as well as coarsens
    for name in UNSEEN:
        row = m["unseen"][name]
        assert set(row["model"]) == set(row["nearest_neighbour"]) == {"500", "200"}
        assert all(0.8 < row["surface"][r]["area_ratio"] <= 1.01 for r in row["surface"])
        # the part of each copy's error its lost area alone gives: a copy of less area errs more
        assert set(row["area_loss"]) == {"500", "200"} and 0 < row["area_loss"]["500"] < row["area_loss"]["200"]
    assert set(m["area_loss"]) == set(RESOLUTIONS) and all(v > 0 for v in m["area_loss"].values())


def test_checkpoint_round_trip(tiny, tmp_path):
    data, model, ckpt = tiny
    loaded = hearshape.load_model(ckpt)
    evals = data.evals["test"][:3]
    np.testing.assert_allclose(loaded.recover(evals), model.recover(evals), atol=1e-6)
    np.testing.assert_array_equal(loaded.faces, data.collection.faces)
    assert loaded.discretization.name == "LinearFEM" and loaded.k == 12
    # recover from a mesh of another connectivity: its spectrum comes from the model's own discretization
    remesh = data.collection.test_remeshed["500"][0]
    spec = hearshape.spectrum(remesh, loaded.discretization, k=12)
    out = loaded.recover(spec.eigenvalues)
    assert out.shape == (1, data.n_vertices, 3)


def test_a_model_that_reads_the_resolution_takes_it_from_each_mesh(tmp_path):
    import lightning as L

    data = SyntheticShapes(n_train=24, n_test=3, discretization="LinearFEM", k=6, spectra_workers=1, cache=False,
                           batch_size=8, spectrum_noise=0.1, test_remeshers=[])
    model = SpectralAutoencoder(data.n_vertices, k=6, latent_dim=6, resolution_input=True)
    assert model.pi(torch.zeros(2, 7)).shape == (2, 6)  # k eigenvalues and the resolution
    trainer = L.Trainer(max_steps=3, logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(model, datamodule=data)
    V = data.n_vertices
    np.testing.assert_allclose(model.resolution([V, V // 2, 2 * V], 3).numpy(), [0, np.log(V / (V // 2)), 0], rtol=1e-6)
    coarse = data.collection.test_remeshed["200"][0]
    lam = data.evals["test_200"][:1]
    # a mesh gives pi its own vertex count; a bare spectrum is read as the template's resolution
    np.testing.assert_allclose(model.shape_of(coarse), model.recover(lam, len(coarse.verts))[0], atol=1e-5)
    assert not np.allclose(model.recover(lam)[0], model.recover(lam, len(coarse.verts))[0], atol=1e-6)
    trainer.save_checkpoint(tmp_path / "r.ckpt")
    loaded = hearshape.load_model(tmp_path / "r.ckpt")
    assert loaded.resolution_input
    np.testing.assert_allclose(loaded.recover(lam, 200), model.recover(lam, 200), atol=1e-6)
    # the calibration ranks held-out copies at their own resolutions
    assert len(loaded.calibration["heldout_cycle_residual"]) == 2 * len(data._val_idx)


def _lr_after(model, **trainer_options):
    import lightning as L

    data = SyntheticShapes(n_train=24, n_test=3, discretization="LinearFEM", k=6, spectra_workers=1, cache=False,
                           batch_size=8, test_remeshers=[])
    seen = []

    class Record(L.Callback):
        def on_train_batch_end(self, trainer, *args):
            seen.append(trainer.optimizers[0].param_groups[0]["lr"])

    trainer = L.Trainer(logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                        num_sanity_val_steps=0, limit_val_batches=0, callbacks=[Record()], **trainer_options)
    trainer.fit(model, datamodule=data)
    return seen


def test_the_cosine_schedule_decays_to_its_floor_over_max_steps_or_max_epochs():
    steps = _lr_after(SpectralAutoencoder(642, k=6, latent_dim=6, lr=1e-3, lr_schedule="cosine", lr_final=0.1), max_steps=20)
    assert len(steps) == 20
    assert steps[0] < 1e-3 and steps[0] > 0.99e-3  # after one of 20 steps
    assert all(a > b for a, b in zip(steps, steps[1:]))  # falls at every step
    assert steps[9] == pytest.approx(1e-4 + 0.9e-3 * 0.5 * (1 + np.cos(np.pi * 10 / 20)))
    assert steps[-1] == pytest.approx(1e-4)  # lr * lr_final once the budget is spent
    # max_epochs: 24 training shapes less the held-out ones, batch 8, the same decay over every epoch's batches
    epochs = _lr_after(SpectralAutoencoder(642, k=6, latent_dim=6, lr=1e-3, lr_schedule="cosine", lr_final=0.0), max_epochs=3)
    assert epochs[-1] == pytest.approx(0.0, abs=1e-12) and len(epochs) % 3 == 0
    constant = _lr_after(SpectralAutoencoder(642, k=6, latent_dim=6, lr=1e-3), max_steps=5)
    assert constant == [1e-3] * 5  # the paper's


def test_the_cosine_schedule_follows_max_time_and_refuses_a_run_without_end():
    import time

    from lightning.pytorch.callbacks import Timer

    from hearshape.autoencoder import training_budget

    class Run:  # what training_budget reads of a trainer
        estimated_stepping_batches, global_step = float("inf"), 0
        callbacks = [Timer(duration={"seconds": 2})]

    run = Run()
    run.callbacks[0].on_train_start(run, None)
    spent = training_budget(run)
    time.sleep(0.5)
    assert 0.2 < spent() < 0.5  # a quarter of 2 s, whatever the steps say
    run.estimated_stepping_batches, run.global_step = 10.0, 9  # steps end it first: the larger of the two
    assert training_budget(run)() == pytest.approx(0.9)
    run.callbacks = []
    run.estimated_stepping_batches = float("inf")
    with pytest.raises(InvalidOptionError, match="give it max_steps, max_epochs or max_time"):
        training_budget(run)
    with pytest.raises(InvalidOptionError, match="give it max_steps, max_epochs or max_time"):
        _lr_after(SpectralAutoencoder(642, k=6, latent_dim=6, lr_schedule="cosine"), max_steps=-1, max_epochs=-1)


def test_exact_pi_answers_exact_spectra_and_leaves_the_rest_to_pi(tmp_path):
    import lightning as L

    data = SyntheticShapes(n_train=40, n_test=4, discretization="LinearFEM", k=6, spectra_workers=1, cache=False,
                           batch_size=8, spectrum_noise=0.05)
    model = SpectralAutoencoder(data.n_vertices, k=6, latent_dim=6, lr=1e-3, exact_pi=True)
    trainer = L.Trainer(max_steps=60, logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(model, datamodule=data)
    assert "exact_gate" not in model.calibration  # until the checkpoint calibrates it, pi alone answers
    lam = torch.tensor(data.evals["test"], dtype=torch.float32)
    model.eval()
    with torch.no_grad():
        robust, exact = model.pi(model.transform(lam)), model.pi_exact(model.transform(lam))
        gaps = model.answer_gap(exact, robust).numpy()
    np.testing.assert_allclose(model.recover(lam.numpy()), model.decode(robust).detach().numpy(), atol=1e-6)
    trainer.save_checkpoint(tmp_path / "e.ckpt")
    gate = float(model.calibration["exact_gate"][0])
    held = data.evals["train"][data._val_idx]
    with torch.no_grad():
        t = model.transform(torch.tensor(held, dtype=torch.float32))
        held_gaps = model.answer_gap(model.pi_exact(t), model.pi(t)).numpy()
    assert gate == pytest.approx(np.quantile(held_gaps, 0.99), rel=1e-5)  # of the held-out exact spectra
    # each spectrum takes pi_exact's answer where the two agree within the gate, pi's elsewhere
    model.calibration["exact_gate"] = np.array([np.median(gaps)])
    take = gaps <= np.median(gaps)
    assert 0 < take.sum() < len(take)
    want = np.where(take[:, None, None], model.decode(exact).detach().numpy(), model.decode(robust).detach().numpy())
    np.testing.assert_allclose(model.recover(lam.numpy()), want, atol=1e-6)
    # the template's vertex count (or more) keeps the gate's choice; a coarser mesh's spectrum always takes pi's
    V = data.n_vertices
    np.testing.assert_allclose(model.recover(lam.numpy(), vertices=V), want, atol=1e-6)
    np.testing.assert_allclose(model.recover(lam.numpy(), vertices=V - 1), model.decode(robust).detach().numpy(), atol=1e-6)
    mixed = np.where(take, V - 1, V)  # one count per spectrum: the coarse ones lose pi_exact's answer
    np.testing.assert_allclose(model.recover(lam.numpy(), vertices=mixed), model.decode(robust).detach().numpy(), atol=1e-6)
    one = int(np.flatnonzero(take)[0])  # a spectrum the gate gives pi_exact, from a coarser mesh than the others
    counts, want_one = np.full(len(take), V), want.copy()
    counts[one], want_one[one] = V - 1, model.decode(robust[one:one + 1]).detach().numpy()[0]
    np.testing.assert_allclose(model.recover(lam.numpy(), vertices=counts), want_one, atol=1e-6)
    loaded = hearshape.load_model(tmp_path / "e.ckpt")
    assert loaded.exact_pi and float(loaded.calibration["exact_gate"][0]) == pytest.approx(gate)
    # the second mapper learns from the training loss and follows the codes: it does not move the encoder
    model.train()
    model.log_dict = model.log = lambda *a, **k: None  # the step outside a trainer's loop
    batch = next(iter(data.train_dataloader()))

    def grads():
        model.zero_grad()
        model._shared_step(batch, "train").backward()
        return [p.grad.clone() for p in model.encoder.parameters()], [p.grad for p in model.pi_exact.parameters()]

    enc, mapper = grads()
    assert any(g is not None and g.abs().sum() > 0 for g in mapper)
    with torch.no_grad():
        for p in model.pi_exact.parameters():
            p.add_(0.1 * torch.randn_like(p))
    for a, b in zip(enc, grads()[0]):
        torch.testing.assert_close(a, b)


def test_training_copies_carry_their_vertex_count_and_only_they_get_noise():
    data = SyntheticShapes(n_train=24, n_test=3, discretization="LinearFEM", k=6, spectra_workers=1, cache=False,
                           alt_fraction=1.0, spectrum_noise=0.2, test_remeshers=[])
    data.setup("fit")
    batch = next(iter(data.train_dataloader()))
    counts = {float(len(m.verts)) for m in data.collection.train_alt}
    assert set(batch["vertices_in"].tolist()) <= counts
    own = torch.as_tensor(data.evals["train_alt"][data._train_idx], dtype=torch.float32)
    assert not any(torch.allclose(b, o) for b in batch["evals_in"] for o in own)  # noisy copies
    data.alt_fraction = 0.0
    clean = next(iter(data.train_dataloader()))
    assert clean["vertices_in"].eq(data.n_vertices).all() and torch.equal(clean["evals_in"], clean["evals"])


def test_corrupted_checkpoint_and_checksum_mismatch(tiny, tmp_path):
    _, _, ckpt = tiny
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(ckpt.read_bytes()[:1000])
    with pytest.raises(hearshape.ShapeIOError, match="not a readable hearshape checkpoint"):
        hearshape.load_model(bad)
    reg = tmp_path / "registry.yaml"
    reg.write_text(f"models:\n  tiny:\n    file: {ckpt}\n    sha256: '{'0' * 64}'\n    k: 12\n")
    with pytest.raises(hearshape.HearshapeError, match="does not match the registry"):
        hearshape.load_model("tiny", registry_path=reg)
    reg.write_text(f"models:\n  tiny:\n    file: {ckpt}\n    sha256: {'0' * 64}\n")  # unquoted: YAML reads 0
    with pytest.raises(hearshape.HearshapeError, match="expected 64 hex digits, quoted in YAML"):
        hearshape.load_model("tiny", registry_path=reg)
    from hearshape.training import sha256

    reg.write_text(f"models:\n  tiny:\n    file: {ckpt}\n    sha256: {sha256(ckpt)}\n")
    assert hearshape.load_model("tiny", registry_path=reg).k == 12
    with pytest.raises(hearshape.UnknownComponentError, match="no model named 'nope'.*registered models: tiny"):
        hearshape.load_model("nope", registry_path=reg)


@pytest.mark.parametrize(
    "evals,message",
    [
        (np.arange(1, 11.0), "k=12 eigenvalues, got shape"),
        (np.r_[np.nan, np.arange(2, 13.0)], "finite"),
        (np.r_[-1.0, np.arange(2, 13.0)], "positive"),
        (np.arange(12, 0, -1.0), "ascend"),
    ],
)
def test_recover_refuses_bad_spectra(tiny, evals, message):
    _, model, _ = tiny
    with pytest.raises(InvalidOptionError, match=message):
        model.recover(evals)


def test_estimate_spectrum_refuses_what_does_not_fit(tiny):
    data, model, _ = tiny
    with pytest.raises(hearshape.InvalidShapeError, match="takes a Mesh in its template's connectivity, got PointCloud"):
        model.estimate_spectrum(hearshape.PointCloud(data.collection.test_points[0]))
    with pytest.raises(hearshape.InvalidShapeError, match="642 vertices, got 200"):
        model.estimate_spectrum(data.collection.test_remeshed["200"][0])
    est = model.estimate_spectrum(hearshape.Mesh(data.collection.test[0], data.collection.faces))
    assert est.shape == (12,)


def test_metrics_and_report(tmp_path):
    true = np.zeros((2, 5, 3))
    assert shape_error(true + [1, 0, 0], true) == pytest.approx(1.0)
    assert spectrum_error(np.array([[2.0, 4.0]]), np.array([[1.0, 4.0]])) == pytest.approx(1.0)
    nn = NearestNeighbour(np.array([[1.0, 2], [5, 6]]), np.stack([true[0], true[0] + 1]))
    np.testing.assert_array_equal(nn.index(np.array([[4.9, 6.1], [0, 0]])), [1, 0])
    metrics = {"shape_error": {"model": {"full": 1.0, "200": 1.2}, "nearest_neighbour": {"full": 4.0, "200": 4.0}}, "n_test": 2}
    report = write_report(metrics, tmp_path)
    text = report.read_text()
    assert "| hearshape | 1 | 1.2 |" in text and "| hearshape / nearest neighbour | 0.25 | 0.30 |" in text
    assert json.loads((tmp_path / "metrics.json").read_text()) == metrics
    assert (tmp_path / "error_vs_resolution.png").stat().st_size > 1000


def test_report_shows_seen_and_unseen_remeshers_in_separate_rows(tmp_path):
    surface = {"200": {"area_ratio": 0.95, "boundary_ratio": 1.0, "distance": 0.004}}
    metrics = {"shape_error": {"model": {"full": 1.0, "200": 1.2}, "nearest_neighbour": {"full": 4.0, "200": 4.0}}, "n_test": 2,
               "unseen": {"open3d-quadric": {"model": {"200": 3.0}, "nearest_neighbour": {"200": 5.0},
                                             "vertices": {"200": 201.0}, "surface": surface}}}
    text = write_report(metrics, tmp_path).read_text()
    assert "| the dataset's own remesher (seen) | 1.2 (1.20x; NN 4) |" in text
    assert "| open3d-quadric (unseen) | 3 (3.00x; NN 5) | area 0.950, boundary 1.00 |" in text
    assert "The area a copy lost" not in text  # no area-loss figures, no table of them
    metrics["unseen"]["open3d-quadric"]["area_loss"] = {"200": 0.5}
    text = write_report(metrics, tmp_path).read_text()
    assert "| open3d-quadric (unseen) | 0.5 (0.50x) |" in text and "| the dataset's own remesher (seen) | - |" in text
    assert "mean training shape" not in text  # metrics of earlier releases have none
    metrics["mean_shape"] = 4.0
    assert "errs 4: hearshape's full-resolution error is 0.25x of it." in write_report(metrics, tmp_path).read_text()


def test_evaluating_a_collection_without_a_template_leaves_the_area_loss_out(tmp_path):
    # ShapeNet-like folders: every shape its own connectivity, compared as point samples; their unseen
    # copies have no template to shrink (this crashed `hearshape test` on such a model)
    from helpers import write_shapenet
    from hearshape.data import unseen_job
    from hearshape.plugins.datasets.shapenet import ShapeNet
    from hearshape.plugins.encoders.pointnet import PointNetEncoder

    write_shapenet(tmp_path / "sn")
    data = ShapeNet(path=str(tmp_path / "sn"), n_points=64, n_target=128, discretization="LinearFEM", k=8, spectra_workers=1)
    data.setup("fit")
    c = data.collection
    assert c.template_kind == "points"
    c.test_unseen = {"open3d-quadric": {"500": list(c.test_meshes)}}
    data.evals[unseen_job("open3d-quadric", "500")] = data.evals["test"]
    model = SpectralAutoencoder(data.n_vertices, k=8, encoder=PointNetEncoder)
    m = evaluate(model, data)
    assert "area_loss" not in m and m["unseen"]["open3d-quadric"]["area_loss"] == {}
    assert m["unseen"]["open3d-quadric"]["model"]["500"] == pytest.approx(m["shape_error"]["model"]["full"])


def test_area_loss_error_is_the_truth_shrunk_to_its_copys_area():
    from hearshape.evaluate import area_loss_error

    mesh = hearshape.shapes.icosphere(2)
    true = np.stack([mesh.verts + [1.0, 2.0, 3.0], 2 * mesh.verts])  # the centroid is the pivot
    copies = [Mesh(0.9 * mesh.verts, mesh.faces), Mesh(mesh.verts, mesh.faces)]  # areas 0.81 and 0.25 of the truths'
    radius2 = (mesh.verts ** 2).sum(1).mean()
    expected = (0.1 ** 2 * radius2 + (2 - 1) ** 2 * radius2) / 2  # shrunk by 0.9, and from radius 2 to 1
    assert area_loss_error(true, mesh.faces, copies) == pytest.approx(expected, rel=1e-9)
    assert area_loss_error(true[:1], mesh.faces, [Mesh(mesh.verts + 5.0, mesh.faces)]) == pytest.approx(0, abs=1e-20)


def test_bad_model_options():
    with pytest.raises(InvalidOptionError, match="spectrum_transform should be one of"):
        SpectralAutoencoder(10, spectrum_transform="sqrt")
    with pytest.raises(InvalidOptionError, match="n_vertices should be a positive integer"):
        SpectralAutoencoder(0)
    with pytest.raises(InvalidOptionError, match="lr_schedule should be 'constant' or 'cosine', got 'linear'"):
        SpectralAutoencoder(10, lr_schedule="linear")
    with pytest.raises(InvalidOptionError, match=r"lr_final should be a fraction of lr in \[0, 1\], got 2"):
        SpectralAutoencoder(10, lr_final=2)


@pytest.mark.parametrize("transform", ["raw", "log", "standardize"])
def test_spectrum_transforms_invert(transform):
    model = SpectralAutoencoder(10, k=4, spectrum_transform=transform)
    model.attach(mean_shape=np.zeros((10, 3)), spectra=np.array([[1.0, 2, 3, 4], [2, 3, 5, 8]]), faces=[[0, 1, 2]],
                 spectrum=SpectrumSpec("LinearFEM", {}, 4, "none"), dataset="x")
    lam = torch.tensor([[1.5, 2.5, 4.0, 6.0]])
    torch.testing.assert_close(model.untransform(model.transform(lam)), lam)


def _write_family(folder, n=6):
    from hearshape.testing import icosphere

    s = icosphere(2)
    folder.mkdir()
    for i in range(n):
        name = f"shape_{i:02d}{'_test' if i >= n - 2 else ''}.off"
        hearshape.save(folder / name, hearshape.Mesh(s.verts * (1 + 0.1 * i * s.verts[:, :1] ** 2), s.faces))
    return s


def test_mesh_folder_splits_by_pattern_and_trains(tmp_path, caplog):
    from hearshape.plugins.datasets.mesh_folder import MeshFolder

    _write_family(tmp_path / "f")
    data = MeshFolder(str(tmp_path / "f"), test_pattern="*_test*", discretization="LinearFEM", k=6,
                      batch_size=2, cache=False, spectra_workers=1, n_points=50)
    assert data.n_vertices == 162
    c = data.collection
    assert c.train.shape == (4, 162, 3) and c.test.shape == (2, 162, 3) and c.test_points.shape == (2, 50, 3)
    data.setup("fit")
    batch = next(iter(data.train_dataloader()))
    assert batch["verts"].shape[1:] == (162, 3) and batch["evals"].shape[1] == 6
    glob_data = MeshFolder(str(tmp_path / "f" / "*.off"), test_pattern="shape_05*")
    assert glob_data.collection.test.shape[0] == 1
    # notes and point clouds beside the meshes are skipped, with a word; the meshes are the same six
    (tmp_path / "f" / "notes.txt").write_text("my notes\n")
    hearshape.save(tmp_path / "f" / "scan.xyz", hearshape.PointCloud(np.random.default_rng(0).normal(size=(20, 3))))
    np.savez(tmp_path / "f" / "spectra.npz", eigenvalues=np.arange(1.0, 7.0))  # what hearshape spectrum --out writes
    (tmp_path / "f" / "old_runs").mkdir()
    with_notes = MeshFolder(str(tmp_path / "f"), test_pattern="*_test*")
    with caplog.at_level("WARNING"):
        assert [f.suffix for f in with_notes.files()] == [".off"] * 6
        assert np.array_equal(with_notes.collection.train, c.train) and with_notes.n_vertices == 162
    said = [r.getMessage() for r in caplog.records if "skipped" in r.getMessage()]
    assert len(said) == 1 and "skipped 4 entries" in said[0] and "old_runs/" in said[0], said  # once, folders named


def test_mesh_folder_errors_name_the_file(tmp_path):
    from hearshape.plugins.datasets.mesh_folder import MeshFolder
    from hearshape.testing import icosphere

    s = _write_family(tmp_path / "f")
    with pytest.raises(InvalidOptionError, match="matches 0 of 6 files"):
        MeshFolder(str(tmp_path / "f"), test_pattern="nothing*").collection
    hearshape.save(tmp_path / "f" / "shape_99.off", icosphere(1))
    with pytest.raises(hearshape.InvalidShapeError, match="shape_99.off: has 42 vertices, expected 162"):
        MeshFolder(str(tmp_path / "f")).collection
    (tmp_path / "f" / "shape_99.off").unlink()
    hearshape.save(tmp_path / "f" / "shape_98.off", hearshape.Mesh(s.verts, s.faces[:, ::-1]))
    with pytest.raises(hearshape.InvalidShapeError, match="shape_98.off: its faces differ"):
        MeshFolder(str(tmp_path / "f")).collection
    with pytest.raises(InvalidOptionError, match="no mesh files"):
        MeshFolder(str(tmp_path / "empty*")).collection
    with pytest.raises(InvalidOptionError, match="'.*nowhere' does not exist"):
        MeshFolder(str(tmp_path / "nowhere")).collection
    (tmp_path / "f" / "shape_98.off").unlink()
    # a relative path names the folder it was read from; a folder of other files names them and the glob
    with pytest.raises(InvalidOptionError, match=r"'nowhere' does not exist \(read from the current folder, .*\)"):
        MeshFolder("nowhere").collection
    (tmp_path / "npz").mkdir()
    hearshape.save(tmp_path / "npz" / "a.npz", s)
    (tmp_path / "npz" / "sub").mkdir()
    with pytest.raises(InvalidOptionError, match=r"no mesh files .* it holds 1 other file \(a.npz\); and folders \(sub\), "
                                                 r"which are not read; a glob reads other files that hold meshes, such as '.*npz/\*.npz'"):
        MeshFolder(str(tmp_path / "npz")).collection
    # too few shapes to train on: refused when training starts, with the way out; testing takes any size
    (tmp_path / "few").mkdir()
    for name in ("a.off", "b.off", "c_test.off"):
        hearshape.save(tmp_path / "few" / name, s)
    few = dict(discretization="LinearFEM", k=4, cache=False, remesh=False, test_remeshers=[])
    with pytest.raises(InvalidOptionError, match=r"MeshFolder: 1 training shape after holding 1 out for validation \(val_fraction 0.05\); "
                                                 r"training needs at least 2 .*: add training shapes, or set val_fraction 0"):
        MeshFolder(str(tmp_path / "few"), **few).setup("fit")
    MeshFolder(str(tmp_path / "few"), val_fraction=0, **few).setup("fit")
    one = MeshFolder(str(tmp_path / "few"), batch_size=1, **few)
    with pytest.raises(InvalidOptionError, match="batch_size should be at least 2 for training, got 1: batch norm"):
        one.setup("fit")
    one.setup("test")  # a batch of one is fine for testing (batch norm in eval mode), and so is one training shape
    assert len(next(iter(one.test_dataloader()))["verts"]) == 1


def test_mesh_folder_keeps_the_largest_component_when_asked(tmp_path, caplog):
    """Meshes of several components (a head and its eyeballs) are refused with the dataset's own way
    out; components='largest' keeps the same vertices of every shape, and says so once."""
    from hearshape.plugins.datasets.mesh_folder import MeshFolder
    from hearshape.testing import icosphere

    big, eye = icosphere(2), icosphere(1)
    (tmp_path / "heads").mkdir()
    for i in range(5):
        verts = np.vstack([big.verts * (1 + 0.1 * i * big.verts[:, :1] ** 2), 0.2 * eye.verts + [3.0, 0, 0]])
        name = f"head_{i}{'_test' if i == 4 else ''}.ply"
        hearshape.save(tmp_path / "heads" / name, hearshape.Mesh(verts, np.vstack([big.faces, eye.faces + len(big.verts)])))
    with pytest.raises(hearshape.InvalidShapeError, match=r"head_0.ply: has 2 connected components .* --data.components largest"):
        MeshFolder(str(tmp_path / "heads")).collection
    with caplog.at_level("WARNING"):
        data = MeshFolder(str(tmp_path / "heads"), components="largest", remesh=False, test_remeshers=[], n_points=30)
        c = data.collection
    assert data.n_vertices == len(big.verts) == c.train.shape[1] and np.array_equal(c.faces, big.faces)
    assert [r.getMessage().count("kept the largest of 2 components, 162 of 204 vertices") for r in caplog.records] == [1]
    assert c.train.shape[0] == 4 and np.abs(c.train_points).max() < 2  # the eyeball's vertices are no shape's points
    with pytest.raises(InvalidOptionError, match="components should be 'error' or 'largest'"):
        MeshFolder(str(tmp_path / "heads"), components="all")


def test_contours_train_recover_and_super_resolve_end_to_end(tmp_path, capsys):
    """A contour model from the command line's point of view: trained on PlanarDomain spectra, it beats
    the nearest neighbour; recover and superres read contour files and write contours."""
    import lightning as L

    from hearshape.cli import main
    from hearshape.plugins.datasets.contours import SyntheticContours

    data = SyntheticContours(n_train=80, n_test=6, n_points=40, k=10, cache=str(tmp_path / "cache"), spectra_workers=1)
    L.seed_everything(0, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=10, lr=1e-3)
    trainer = L.Trainer(max_steps=500, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu", devices=1, check_val_every_n_epoch=100)
    trainer.fit(model, datamodule=data)
    ckpt = tmp_path / "contours.ckpt"
    trainer.save_checkpoint(ckpt)
    m = evaluate(model.eval(), data)
    se = m["shape_error"]
    assert set(se["model"]) == {"full", "20", "10"}
    assert se["model"]["full"] < 0.7 * se["nearest_neighbour"]["full"], se
    # the answer that hears nothing: the mean of the shapes trained on, and the model hears more than it
    c = data.collection
    mean = c.train[data._train_idx].mean(axis=0)
    assert m["mean_shape"] == pytest.approx(shape_error(np.broadcast_to(mean, c.test.shape), c.test))
    assert se["model"]["full"] < m["mean_shape"]
    loaded = hearshape.load_model(ckpt)
    assert loaded.template_kind == "contour" and len(loaded.faces) == 0
    c = data.collection
    np.savetxt(tmp_path / "coarse.txt", c.test_remeshed["20"][0].points)
    assert main(["superres", "--model", str(ckpt), "--mesh", str(tmp_path / "coarse.txt"), "--out", str(tmp_path / "fine.txt"),
                 "--figure", str(tmp_path / "sr.png")]) == 0
    assert "40 vertices from 20" in capsys.readouterr().out
    fine = hearshape.load(tmp_path / "fine.txt")
    assert isinstance(fine, hearshape.Contour) and fine.points.shape == (40, 2)
    assert shape_error(fine.points[None], c.test[:1, :, :2]) < 2 * se["model"]["20"] + 1e-3
    assert main(["recover", "--model", str(ckpt), "--mesh", str(tmp_path / "coarse.txt"), "--out", str(tmp_path / "r.ply")]) == 2
    assert "a contour is written as .xyz, .txt, .npz; got .ply" in capsys.readouterr().err and not (tmp_path / "r.ply").exists()
    np.savetxt(tmp_path / "other.txt", c.test_remeshed["10"][1].points)
    assert main(["recover", "--model", str(ckpt), "--mesh", str(tmp_path / "coarse.txt"), str(tmp_path / "other.txt"),
                 "--out", str(tmp_path / "many")]) == 0  # several contours: a folder of two-column files
    assert sorted(f.name for f in (tmp_path / "many").glob("*.txt")) == ["coarse.txt", "other.txt"]
    # the explorer takes a contour model: seen from above, saved as text with its spectrum
    from hearshape.explorer import Explorer

    ex = Explorer(loaded, {"a": data.evals["test"][0]}, out_dir=tmp_path / "explored")
    np.testing.assert_allclose(ex.framing()["view"], [0, 0, 1])
    assert ex.save().name == "explored_000.txt" and (tmp_path / "explored" / "explored_000.spectrum.txt").exists()
    assert ex.sensitivity(3).shape == (40,)
