"""A real third-party plugin, installed from examples/ into a temporary folder."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "hearshape-umbrella"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--disable-pip-version-check", "--target", str(target), str(EXAMPLE)],
        check=True, capture_output=True, text=True,
    )
    assert (target / "hearshape_umbrella.py").exists()
    return target


def run_cli(args, site, **kw):
    env = dict(os.environ, PYTHONPATH=str(site))
    return subprocess.run([sys.executable, "-m", "hearshape", *args], env=env, capture_output=True, text=True, **kw)


def test_listed_by_the_cli(installed):
    out = run_cli(["list", "discretization"], installed)
    assert out.returncode == 0, out.stderr
    line = next(l for l in out.stdout.splitlines() if "UmbrellaLaplacian" in l)
    assert "hearshape_umbrella" in line and "uniform" in line


def test_works_in_hearshape_spectrum(installed, tmp_path):
    import hearshape
    from hearshape.testing import icosphere

    mesh = hearshape.save(tmp_path / "s.ply", icosphere(2))
    out = run_cli(["spectrum", str(mesh), "--discretization", "UmbrellaLaplacian", "--discretization.weight", "2",
                   "-k", "5", "--format", "json"], installed)
    assert out.returncode == 0, out.stderr
    import json

    rec = json.loads(out.stdout)
    assert rec["discretization"] == "UmbrellaLaplacian" and rec["options"] == {"weight": 2.0}
    assert len(rec["eigenvalues"]) == 5 and rec["eigenvalues"] == sorted(rec["eigenvalues"])


def test_passes_the_contract_checks(installed, monkeypatch):
    monkeypatch.syspath_prepend(str(installed))
    import importlib

    importlib.invalidate_caches()
    from hearshape.registry import Registry, build_plugin_manager
    from hearshape.testing import check_discretization

    reg = Registry.from_plugin_manager(build_plugin_manager())
    disc = reg.create("discretization", "UmbrellaLaplacian", weight=1.5)
    check_discretization(disc)
    # and the umbrella operator really is the uniform graph Laplacian
    from hearshape.testing import example_shape
    from hearshape import Mesh

    L, _ = disc.assemble(example_shape(Mesh))
    off = L.toarray()[~np.eye(L.shape[0], dtype=bool)]
    assert set(np.unique(off)) <= {0.0, -1.5}


def test_a_third_party_task_is_a_subcommand_and_in_hearshape_tasks(installed, tiny, tmp_path):
    import hearshape

    data, model, ckpt = tiny
    low = hearshape.save(tmp_path / "low.ply", data.collection.test_remeshed["500"][0])
    helped = run_cli(["reflect", "--help"], installed)
    assert helped.returncode == 0 and "the coordinate to flip" in helped.stdout, helped.stderr
    out = run_cli(["reflect", "--model", str(ckpt), "--mesh", str(low), "--axis", "1", "--out", str(tmp_path / "r.ply")], installed)
    assert out.returncode == 0 and "mirrored along axis 1" in out.stdout, out.stderr
    mirrored = hearshape.load(tmp_path / "r.ply").verts
    assert np.allclose(mirrored * [1, -1, 1], model.shape_of(hearshape.load(low)), atol=1e-5)
    code = "from hearshape.tasks import Reflect; print(Reflect.__module__, Reflect(axis=2).axis)"
    env = dict(os.environ, PYTHONPATH=str(installed))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.stdout.split() == ["hearshape_umbrella", "2"], proc.stderr
    bad = run_cli(["reflect", "--model", str(ckpt), "--mesh", str(low), "--axis", "5", "--out", str(tmp_path / "x.ply")], installed)
    assert bad.returncode == 2 and "axis should be 0, 1 or 2" in bad.stderr and not (tmp_path / "x.ply").exists()
