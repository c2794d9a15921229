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


