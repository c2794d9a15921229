"""Unaligned collections: the same shapes under random rigid motions, trained with and without alignment;
writes its section of docs/benchmarks.md.

    python benchmarks/alignment.py [--n-train 200] [--steps 800]

A folder of the synthetic family as it is, and the same folder with every shape moved by a random
rotation and translation; each is trained as a MeshFolder (LinearFEM k = 20, the same seed, steps and
learning rate), with ``align: none`` and ``align: rigid``. The shape error of D(pi(lam)) on the
held-out shapes is measured in each dataset's own frame (the aligned frame, or the moved poses
without alignment), beside that dataset's nearest neighbour in eigenvalue space.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import machine, write_section  # noqa: E402

BEGIN, END = "<!-- alignment:begin -->", "<!-- alignment:end -->"


def write_folders(root: Path, n_train: int, n_test: int) -> None:
    import hearshape
    from hearshape.data import random_rotation
    from hearshape.registry import default_registry
    from hearshape.shapes import Mesh

    data = default_registry().create("dataset", "SyntheticShapes", n_train=n_train, n_test=n_test, remesh=False, cache=False)
    c = data.collection
    rng = np.random.default_rng(3)
    for folder, move in (("aligned", False), ("moved", True)):
        (root / folder).mkdir()
        for part, shapes in (("train", c.train), ("test", c.test)):
            for i, v in enumerate(shapes):
                if move:
                    v = v @ random_rotation(rng, "so3").T + rng.normal(scale=0.5, size=3)
                hearshape.save(root / folder / f"{part}_{i:04d}.ply", Mesh(v, c.faces))


def run(folder: Path, align: str, steps: int) -> dict:
    import lightning as L

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.evaluate import NearestNeighbour, shape_error
    from hearshape.plugins.datasets.mesh_folder import MeshFolder

    data = MeshFolder(str(folder), test_pattern="test_*", align=align, discretization="LinearFEM", k=20, remesh=False,
                      spectra_workers=2, batch_size=16)
    data.setup("fit")
    L.seed_everything(0, verbose=False)
    model = SpectralAutoencoder(data.n_vertices, k=20, lr=1e-3)
    t = time.perf_counter()
    trainer = L.Trainer(max_steps=steps, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu", devices=1, check_val_every_n_epoch=1000)
    trainer.fit(model, datamodule=data)
    c = data.collection
    nn = NearestNeighbour(data.evals["train"][data._train_idx], c.train[data._train_idx])
    return {"model": shape_error(model.recover(data.evals["test"]), c.test),
            "nearest_neighbour": shape_error(nn.recover(data.evals["test"]), c.test), "seconds": time.perf_counter() - t}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-train", type=int, default=200)
    ap.add_argument("--n-test", type=int, default=24)
    ap.add_argument("--steps", type=int, default=800)
    args = ap.parse_args()
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        write_folders(root, args.n_train, args.n_test)
        for folder, align in (("aligned", "none"), ("aligned", "rigid"), ("moved", "rigid"), ("moved", "none")):
            res[(folder, align)] = run(root / folder, align, args.steps)
            print(folder, align, res[(folder, align)], flush=True)
    base = res[("aligned", "rigid")]["model"]
    rows = "\n".join(f"| {f} | {a} | {r['model']:.4g} | {r['model'] / base:.2f}x | {r['nearest_neighbour']:.4g} |"
                     for (f, a), r in res.items())
    moved = res[("moved", "rigid")]["model"] / base
    section = f"""{BEGIN}
`python benchmarks/alignment.py --n-train {args.n_train} --steps {args.steps}` on {machine()}: the synthetic
family as a MeshFolder of PLY files ({args.n_train} training and {args.n_test} held-out shapes, LinearFEM
k = 20, {args.steps} steps), as it is and with every shape moved by a random rotation and translation.
Shape error of D(pi(lam)) on the held-out shapes, in each dataset's own frame.

| folder | align | shape error | against the aligned folder, align rigid | nearest neighbour |
|---|---|---|---|---|
{rows}

The moved folder with `align: rigid` errs {moved:.2f}x the aligned folder's error with the same setting
(goal: within 10%).
Without alignment the model must learn the poses too, which a spectrum cannot tell apart: a rigid
motion leaves it unchanged.
{END}"""
    write_section(section, BEGIN, END, heading="Unaligned collections")
    print(section)


if __name__ == "__main__":
    main()
