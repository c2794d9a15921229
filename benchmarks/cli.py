"""Instant recovery from the command line: wall time of ``hearshape recover``, one shape and many; writes
its section of docs/benchmarks.md.

    python benchmarks/cli.py [--repeats 5] [--n 100]

Each figure is the median of ``--repeats`` runs of a fresh process (``python -m hearshape recover``),
so it includes starting Python, importing hearshape and torch, reading the checkpoint, the spectra
(cubic FEM, no cache) and writing the PLY files. The model has the demo's architecture (V = 642,
k = 30, cubic FEM), saved as training saves it; its weights do not change the time. Beside them, in the
same run: the same recovery through Lightning's ``load_from_checkpoint`` (what the command did
before), and ``python -c "import lightning"`` alone.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import machine, write_section  # noqa: E402

BEGIN, END = "<!-- cli:begin -->", "<!-- cli:end -->"


def make_model(folder: Path, n: int):
    """A demo-architecture model saved in the checkpoint layout training writes, and n meshes it reads."""
    import numpy as np
    import torch

    import hearshape
    from hearshape.model import SpectralModel, SpectrumSpec
    from hearshape.registry import default_registry

    data = default_registry().create("dataset", "SyntheticShapes", n_train=16, n_test=n, cache=False)
    c = data.collection
    torch.manual_seed(0)
    model = SpectralModel(c.train.shape[1], k=30)
    spec = SpectrumSpec("CubicFEM", dict(hearshape.default_registry().create("discretization", "CubicFEM").options), 30, "none")
    lam = np.sort(np.random.default_rng(0).uniform(1, 50, (16, 30)), axis=1)
    model.attach(mean_shape=c.train.mean(0), spectra=lam, faces=c.faces, spectrum=spec, dataset="SyntheticShapes",
                 train_shapes=c.train)
    hp = {"n_vertices": model.n_vertices, "k": 30, "latent_dim": 30, "lr": 1e-4}
    ckpt = folder / "model.ckpt"
    torch.save({"hyper_parameters": hp, "state_dict": model.state_dict(), "hearshape": model.metadata(),
                "pytorch-lightning_version": "2.6.6", "epoch": 0, "global_step": 0}, ckpt)
    meshes = [hearshape.save(folder / f"low_{i:03d}.ply", m) for i, m in enumerate(c.test_remeshed["500"])]
    np.save(folder / "lam.npy", lam[0])
    np.save(folder / "many.npy", np.sort(np.random.default_rng(1).uniform(1, 50, (n, 30)), axis=1))
    return ckpt, meshes


def timed(cmd: list[str], env: dict, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        times.append(time.perf_counter() - t)
        if proc.returncode:
            raise SystemExit(f"{' '.join(cmd[:6])} ... failed: {proc.stderr.strip()[-500:]}")
    return sorted(times)[len(times) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n", type=int, default=100, help="shapes in the many-input call")
    args = ap.parse_args()
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ckpt, meshes = make_model(tmp, args.n)
        env = {**os.environ, "HEARSHAPE_CACHE_DIR": str(tmp / "cache")}
        rec = [py, "-m", "hearshape", "recover", "--model", str(ckpt), "--overwrite", "true"]
        lightning_load = (
            "from hearshape.autoencoder import SpectralAutoencoder; import numpy as np; "
            f"m = SpectralAutoencoder.load_from_checkpoint({str(ckpt)!r}, map_location='cpu', weights_only=False); "
            f"m.recover(np.load({str(tmp / 'lam.npy')!r}))"
        )
        commands = {
            "one spectrum (.npy)": rec + ["--spectrum", str(tmp / "lam.npy"), "--out", str(tmp / "r.ply")],
            f"{args.n} spectra (one (n, k) .npy)": rec + ["--spectrum", str(tmp / "many.npy"), "--out", str(tmp / "manyspec")],
            "one 500-vertex mesh": rec + ["--mesh", str(meshes[0]), "--out", str(tmp / "r.ply")],
            f"{args.n} meshes, --workers 2": rec + ["--mesh", *map(str, meshes), "--workers", "2", "--out", str(tmp / "many")],
            f"{args.n} meshes, --workers 1": rec + ["--mesh", *map(str, meshes), "--out", str(tmp / "many")],
            "one spectrum through Lightning's load_from_checkpoint": [py, "-c", lightning_load],
            "`import lightning` alone": [py, "-c", "import lightning"],
            "`import torch` alone": [py, "-c", "import torch"],
        }
        # round robin, so that the machine's noise falls on every command alike; a fresh spectrum cache each run
        times = {name: [] for name in commands}
        for r in range(args.repeats):
            for name, cmd in commands.items():
                times[name].append(timed(cmd, {**env, "HEARSHAPE_CACHE_DIR": str(tmp / f"cache{r}-{len(times[name])}-{hash(name)}")}, 1))
        res = {name: sorted(t)[len(t) // 2] for name, t in times.items()}
    one, one_mesh = res["one spectrum (.npy)"], res["one 500-vertex mesh"]
    many, many_meshes = res[f"{args.n} spectra (one (n, k) .npy)"], res[f"{args.n} meshes, --workers 2"]
    rows = "\n".join(f"| {k} | {v:.2f} |" for k, v in res.items())
    section = f"""{BEGIN}
`python benchmarks/cli.py --repeats {args.repeats} --n {args.n}` on {machine()}: wall time of a fresh
`hearshape recover` process, median of {args.repeats} runs taken round robin, each computing its cubic FEM spectra anew.

| command | seconds |
|---|---|
{rows}

One shape from its spectrum in **{one:.2f} s** (goal < 2 s), from a 500-vertex mesh in {one_mesh:.2f} s;
{args.n} shapes from their spectra in one call in **{many:.2f} s**, **{many / one:.2f}x** the one-shape time
(goal < 2x). From {args.n} meshes the call takes {many_meshes:.2f} s ({many_meshes / one_mesh:.1f}x one mesh): there the
time is the {args.n} cubic FEM eigensolves, not the recovery. Recovery loads the checkpoint with plain
`torch.load` and never imports Lightning, which alone takes longer than the whole command; of the
one-shape time, {res["`import torch` alone"]:.2f} s is starting Python and importing torch.
{END}"""
    write_section(section, BEGIN, END, heading="Recovery from the command line")
    print(section)


if __name__ == "__main__":
    main()
