"""The explorer's state, its server and the explore command (the browser test is test_explorer_browser.py)."""

import numpy as np
import pytest

import hearshape
from hearshape.cli import main
from hearshape.errors import InvalidOptionError


def test_explorer_state_follows_the_sliders(tiny, tmp_path):
    from hearshape.explorer import Explorer

    data, model, _ = tiny
    seeds = {"a": data.evals["test"][0], "b": data.evals["test"][1]}
    ex = Explorer(model, seeds, out_dir=tmp_path / "saved")
    start = ex.verts.copy()
    assert np.allclose(start, model.recover(seeds["a"])[0], atol=1e-6)
    moved = ex.set_factor(0, 1.2)
    assert not np.allclose(moved, start) and np.isclose(ex.spectrum()[0], 1.2 * seeds["a"][0])
    ex.set_factor(3, 1.3)
    assert np.all(np.diff(ex.spectrum()) >= 0)  # kept ascending whatever the sliders say
    assert ex.spectrum()[3] <= ex.spectrum()[4] and np.isclose(ex.factors[3] * seeds["a"][3], ex.spectrum()[3])  # stopped at its neighbour
    assert np.allclose(ex.reset(), start, atol=1e-6)
    assert np.allclose(ex.interpolate("b", 1.0), model.recover(seeds["b"])[0], atol=1e-5)
    ex.pick("b")
    assert ex.toward == 0 and np.allclose(ex.verts, model.recover(seeds["b"])[0], atol=1e-5)
    first, second = ex.save(), ex.save()
    assert first != second and first.exists() and len(hearshape.load(second).verts) == 642
    assert ex.latency_ms < 1000
    with pytest.raises(InvalidOptionError, match="no shape named 'c'"):
        ex.pick("c")
    with pytest.raises(InvalidOptionError, match="needs a shape to start from"):
        Explorer(model, {})


def test_explorer_serves_a_page_on_localhost(tiny, tmp_path):
    import socket
    import urllib.request

    from hearshape.explorer import Explorer

    data, model, _ = tiny
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ex = Explorer(model, {"a": data.evals["test"][0]}, out_dir=tmp_path)
    server = ex.serve("127.0.0.1", port)
    try:
        html = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read().decode()
        assert "<html" in html.lower()
    finally:
        server.stop()


def test_explore_command_prints_its_address_and_serves(tiny, tmp_path):
    import socket
    import subprocess
    import sys
    import urllib.request

    _, _, ckpt = tiny
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "hearshape", "explore", "--model", str(ckpt), "--port", str(port),
                             "--out", str(tmp_path / "saved")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}" in line, (line, proc.stderr.read() if proc.poll() is not None else "")
        assert "<html" in urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read().decode().lower()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert main(["explore", "--model", str(tmp_path / "missing.ckpt")]) == 2
    assert main(["explore", "--model", str(ckpt), "--port", "99999"]) == 2  # viser's thread hung on it, after a traceback




def test_sensitivity_map_is_the_shapes_derivative_along_one_eigenvalue(tiny, tmp_path):
    from hearshape.explorer import Explorer

    data, model, _ = tiny
    ex = Explorer(model, {"a": data.evals["test"][0]}, out_dir=tmp_path)
    ex.set_factor(2, 1.05)
    assert ex.selected == 2
    for i in (0, 5):
        s, exact = ex.sensitivity(i), ex.sensitivity(i, exact=True)  # a central difference, and forward-mode autodiff
        assert s.shape == exact.shape == (model.n_vertices,) and np.all(np.isfinite(s)) and exact.max() > 0
        np.testing.assert_allclose(s, exact, rtol=0.02, atol=0.01 * exact.max())
        other = ex.sensitivity((i + 3) % model.k, exact=True)
        assert np.abs(other - exact).max() > 0.05 * exact.max()  # each eigenvalue has a map of its own
    with pytest.raises(InvalidOptionError, match="eigenvalue index"):
        ex.sensitivity(model.k)


def test_explorer_saves_the_spectrum_beside_the_shape_and_frames_an_open_surface_from_its_front(tiny, tmp_path):
    from types import SimpleNamespace

    import torch

    from hearshape.explorer import Explorer
    from hearshape.spectrum_files import read_spectrum

    data, model, _ = tiny
    ex = Explorer(model, {"a": data.evals["test"][0]}, out_dir=tmp_path)
    ex.set_factor(1, 1.1)
    ply = ex.save()
    lam, _ = read_spectrum(tmp_path / "explored_000.spectrum.txt")
    assert ply.name == "explored_000.ply" and np.allclose(lam, ex.spectrum())
    assert ex.save().name == "explored_001.ply"  # nothing replaced
    closed = ex.framing()  # the tiny model's template is a closed sphere: an oblique view, z up
    assert closed["view"][2] > 0 and np.isclose(closed["up"] @ [0, 0, 1], 1)
    # an open bowl bulging toward -z, lying in the x-y plane (a face seen from its front looks the same way)
    from hearshape.shapes import icosphere

    s = icosphere(3)
    keep = np.flatnonzero(s.verts[:, 2] < 0.3)
    faces = s.faces[np.all(np.isin(s.faces, keep), axis=1)]
    remap = -np.ones(len(s.verts), dtype=int)
    remap[keep] = np.arange(len(keep))
    bowl = SimpleNamespace(mean_shape=torch.as_tensor(s.verts[keep] * [1.5, 1.0, 0.5] + 3.0), faces=remap[faces])
    f = Explorer.framing(SimpleNamespace(model=bowl))
    np.testing.assert_allclose(f["view"], [0, 0, -1], atol=1e-6)
    np.testing.assert_allclose(f["up"], [0, 1, 0], atol=1e-6)  # the file's own +y stays up
    assert np.allclose(f["centre"], bowl.mean_shape.numpy().mean(0)) and f["radius"] > 1
