"""A wheel built from the checkout, installed without ``-e`` and run from outside the checkout.

The wheel must carry registry.yaml and configs/ (setup.py copies them into ``hearshape/_data``),
and the installed package must find them. The venv also holds an editable install of hearshape,
so every check first proves which copy was imported.
"""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import hearshape.registry

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import json, sys
import hearshape, hearshape.registry, hearshape.plugins.discretizations
reg = hearshape.registry
try:
    reg.registry_file(writing=True)
    refusal = None
except hearshape.HearshapeError as exc:
    refusal = str(exc)
print(json.dumps({
    "files": sorted(m.__file__ for n, m in sys.modules.items() if n.split(".")[0] == "hearshape" and getattr(m, "__file__", None)),
    "registry": str(reg.registry_file()),
    "preset": str(reg.get_preset("coma-dense", command="fit")),
    "refusal": refusal,
}))
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    """The wheel and the folder it was installed into with ``pip install --target``."""
    tmp = tmp_path_factory.mktemp("packaging")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input", "-q"]
    stale = ROOT / "build" / "lib" / "hearshape" / "_data" / "configs" / "deleted-since.yaml"
    stale.parent.mkdir(parents=True, exist_ok=True)
    stale.write_text("# what an earlier build copied of a config deleted since: the wheel must not ship it\n")
    subprocess.run([*pip, "wheel", str(ROOT), "--no-deps", "--no-build-isolation", "-w", str(tmp / "dist")],
                   check=True, capture_output=True, cwd=tmp)
    (wheel,) = (tmp / "dist").glob("hearshape-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(tmp / "site"), str(wheel)],
                   check=True, capture_output=True, cwd=tmp)
    work = tmp / "work"
    work.mkdir()
    return {"wheel": wheel, "site": tmp / "site", "work": work}


def run_installed(installed, *args, **env) -> subprocess.CompletedProcess:
    """``python ARGS`` outside the checkout, the installed wheel first on the path; dependencies come
    from the venv's site-packages."""
    environ = {k: v for k, v in os.environ.items() if k not in ("HEARSHAPE_REGISTRY", "PYTHONPATH")}
    environ.update(PYTHONPATH=str(installed["site"]), **env)
    return subprocess.run([sys.executable, *args], cwd=installed["work"], env=environ, capture_output=True,
                          text=True, timeout=120)


def write_sphere_off(path: Path, n: int = 400) -> None:
    """A unit sphere: the convex hull of a Fibonacci point set, faces oriented outwards."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    verts = np.c_[np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z]
    faces = ConvexHull(verts).simplices
    a, b, c = (verts[faces[:, j]] for j in range(3))
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) < 0
    faces[inward] = faces[inward][:, ::-1]
    lines = ["OFF", f"{len(verts)} {len(faces)} 0"]
    lines += [f"{x:.17g} {y:.17g} {w:.17g}" for x, y, w in verts]
    lines += [f"3 {p} {q} {r}" for p, q, r in faces]
    path.write_text("\n".join(lines) + "\n")


def test_wheel_carries_registry_and_configs(installed):
    with zipfile.ZipFile(installed["wheel"]) as whl:
        names = set(whl.namelist())
        expected = ["registry.yaml", *(f"configs/{p.name}" for p in sorted((ROOT / "configs").glob("*.yaml")))]
        for name in expected:
            assert f"hearshape/_data/{name}" in names, f"the wheel lacks hearshape/_data/{name}"
            assert whl.read(f"hearshape/_data/{name}") == (ROOT / name).read_bytes()
        assert {n for n in names if n.startswith("hearshape/_data/")} == {f"hearshape/_data/{n}" for n in expected}
    assert not any(n.startswith(("framework/", "plugins/", "configs/")) or n == "registry.yaml" for n in names)


def test_installed_package_finds_its_registry(installed):
    proc = run_installed(installed, "-c", PROBE)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    site = installed["site"].resolve()
    # the wheel, not the editable install of the checkout, was imported: every hearshape module
    assert out["files"]
    for file in out["files"]:
        assert Path(file).resolve().is_relative_to(site), f"{file} was imported from outside {site}"
    data = site / "hearshape" / "_data"
    assert Path(out["registry"]) == data / "registry.yaml" and (data / "registry.yaml").is_file()
    preset = Path(out["preset"])
    assert preset == data / "configs" / "coma-dense.yaml" and preset.is_file()
    assert out["refusal"] and "--registry FILE" in out["refusal"] and "HEARSHAPE_REGISTRY" in out["refusal"]


def test_installed_cli_list_spectrum_and_register(installed):
    listing = run_installed(installed, "-m", "hearshape", "list", "discretization")
    assert listing.returncode == 0, listing.stderr
    assert "LinearFEM" in listing.stdout

    write_sphere_off(installed["work"] / "sphere.off")
    proc = run_installed(installed, "-m", "hearshape", "spectrum", "--preset", "linear-lumped-k30", "sphere.off",
                         "--format", "json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["discretization"] == "LinearFEM" and result["options"]["mass"] == "lumped"
    assert result["k"] == 30
    # the unit sphere's first non-zero eigenvalue is 2 with multiplicity 3, then 6 with multiplicity 5
    np.testing.assert_allclose(result["eigenvalues"][:8], [2] * 3 + [6] * 5, rtol=0.03)

    # register never writes into the installed package: without --registry it stops before reading
    # the checkpoint; with HEARSHAPE_REGISTRY it gets past the registry to the (missing) checkpoint
    refused = run_installed(installed, "-m", "hearshape", "register", "demo", "missing.ckpt")
    assert refused.returncode == 2 and "--registry FILE" in refused.stderr, refused.stderr
    own = run_installed(installed, "-m", "hearshape", "register", "demo", "missing.ckpt",
                        HEARSHAPE_REGISTRY=str(installed["work"] / "mine.yaml"))
    assert own.returncode == 2 and "no such checkpoint" in own.stderr, own.stderr
    assert (installed["site"] / "hearshape" / "_data" / "registry.yaml").read_bytes() == (ROOT / "registry.yaml").read_bytes()


def test_checkout_uses_the_root_registry(monkeypatch):
    """The editable install and a source checkout read registry.yaml and configs/ at the project root."""
    monkeypatch.delenv("HEARSHAPE_REGISTRY", raising=False)
    assert not hearshape.registry.PACKAGED_REGISTRY.exists()
    assert hearshape.registry.registry_file() == ROOT / "registry.yaml"
    assert hearshape.registry.registry_file(writing=True) == ROOT / "registry.yaml"
    assert hearshape.registry.get_preset("coma-dense") == ROOT / "configs" / "coma-dense.yaml"
    monkeypatch.setenv("HEARSHAPE_REGISTRY", str(ROOT / "elsewhere.yaml"))
    assert hearshape.registry.registry_file(writing=True) == ROOT / "elsewhere.yaml"
    # a registry of one's own not written yet (register writes it) reads as empty, over the built-in presets
    assert hearshape.registry.load_presets() == hearshape.registry.read_registry(ROOT / "registry.yaml")["presets"]
