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
    from hearshape.testing import check_discretization, check_documented

    reg = Registry.from_plugin_manager(build_plugin_manager())
    disc = reg.create("discretization", "UmbrellaLaplacian", weight=1.5)
    check_discretization(disc)
    check_documented(type(disc))  # its options' help, as --discretization.help shows it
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


def _site_with(tmp_path, module: str, body: str):
    """A site folder holding one installed distribution whose ``hearshape`` entry point is ``module``."""
    site = tmp_path / "site"
    info = site / f"{module}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[hearshape]\n{module} = {module}\n")
    (site / f"{module}.py").write_text(body)
    return site


def test_a_plugin_may_import_hearshapes_own_functions_named_like_hooks(tmp_path):
    body = ("import hearshape\nfrom hearshape.remesh import hearshape_decimate  # hearshape's, not a hook of this plugin\n"
            "@hearshape.hookimpl\ndef hearshape_register_discretizations():\n    return []\n")
    out = run_cli(["list", "discretization"], _site_with(tmp_path, "fine_plugin", body))
    assert out.returncode == 0 and "CubicFEM" in out.stdout, out.stderr


@pytest.mark.parametrize("body, said", [
    ("raise RuntimeError('boom at import')\n", "failed to import: RuntimeError: boom at import"),
    ("import hearshape\n@hearshape.hookimpl\ndef hearshape_register_discretizaton():\n    return []\n", "unknown hook"),
    ("import hearshape\n@hearshape.hookimpl\ndef hearshape_register_discretizations():\n    raise ValueError('hook exploded')\n",
     "failed in its hook hearshape_register_discretizations: ValueError: hook exploded"),
    # a hook without its decorator registers nothing: said, not silent (a right name or a typo alike)
    ("def hearshape_register_tasks():\n    return []\n",
     "hearshape_register_tasks is named as a hook but not marked as one; decorate it with @hearshape.hookimpl"),
    ("def hearshape_register_discretizaton():\n    return []\n", "hearshape_register_discretizaton is named as a hook but not marked"),
])
def test_a_broken_installed_plugin_is_one_line_that_names_it(tmp_path, body, said):
    site = _site_with(tmp_path, "broken_plugin", body)
    out = run_cli(["list", "discretization"], site)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "broken_plugin" in lines[0] and said in lines[0], lines
    assert "HEARSHAPE_DISABLE_PLUGIN_AUTOLOAD=1" in lines[0]
    # and the way out it names works
    out = subprocess.run([sys.executable, "-m", "hearshape", "list", "discretization"], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(site), HEARSHAPE_DISABLE_PLUGIN_AUTOLOAD="1"))
    assert out.returncode == 0 and "CubicFEM" in out.stdout, out.stderr
