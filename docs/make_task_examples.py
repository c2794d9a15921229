"""Run docs/tasks.md's worked examples on the demo model and write their figures (and the demo's) into docs/images/.

    python docs/make_task_examples.py [--demo runs/demo] [--inputs-only]

Needs ``make demo`` first (``runs/demo/model.ckpt``, ``pointcloud.ckpt`` and ``test/*.ply``). The
inputs (a 200-vertex remesh, a point cloud, four held-out shapes, the mean shape) go to
``runs/demo/tasks/``; every command is the one docs/tasks.md shows, run through ``hearshape.cli.main``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", default=str(ROOT / "runs" / "demo"))
    ap.add_argument("--inputs-only", action="store_true",
                    help="only write the examples' inputs into DEMO/tasks/ (without it, every command runs and rewrites docs/images/)")
    args = ap.parse_args(argv)
    demo = Path(args.demo)
    if not (demo / "model.ckpt").exists():
        print(f"{demo}/model.ckpt is missing: run make demo first", file=sys.stderr)
        return 2
    import numpy as np

    import hearshape
    from hearshape.cli import main as cli
    from hearshape.plugins.datasets.synthetic import SyntheticShapes

    inputs = demo / "tasks"
    inputs.mkdir(exist_ok=True)
    data = SyntheticShapes(n_train=600, n_test=48)  # the demo's dataset; its shapes are cheap to rebuild
    c = data.collection
    hearshape.save(inputs / "low_200.ply", c.test_remeshed["200"][0], overwrite=True)
    np.savetxt(inputs / "points.xyz", c.test_points[0])
    # four corners far apart in the family (the extremes of the first and third scale), each in its own random mesh
    train_t, _ = data.parameters()
    corners = [int(np.argmin(np.abs(train_t[:, 0] - u) + np.abs(train_t[:, 2] - v))) for u, v in ((0, 0), (1, 0), (0, 1), (1, 1))]
    for name, i in zip("abcd", corners):
        hearshape.save(inputs / f"{name}.ply", c.train_alt[i], overwrite=True)
    hearshape.save(inputs / "b_500.ply", c.test_remeshed["500"][5], overwrite=True)
    from hearshape.align import Similarity
    from hearshape.data import random_rotation

    turn = Similarity(random_rotation(np.random.default_rng(1), "so3"), 1.0, np.array([2.0, -1.0, 0.5]))
    b = c.test_remeshed["500"][5]
    hearshape.save(inputs / "b_500_moved.ply", hearshape.Mesh(turn(b.verts), b.faces), overwrite=True)  # another pose
    hearshape.save(inputs / "mean.ply", hearshape.Mesh(c.train.mean(axis=0), c.faces), overwrite=True)
    hearshape.save(inputs / "truth_000.ply", hearshape.Mesh(c.test[0], c.faces), overwrite=True)
    if args.inputs_only:
        print(f"the examples' inputs are in {inputs}/: {', '.join(sorted(f.name for f in inputs.iterdir() if f.is_file()))}")
        return 0
    img = ROOT / "docs" / "images"
    t, m, p = inputs, demo / "model.ckpt", demo / "pointcloud.ckpt"
    commands = [
        f"superres --model {m} --mesh {t}/low_200.ply --out {t}/high.ply --figure {img}/task_superres.png",
        f"estimate-spectrum --model {p} --points {t}/points.xyz --truth {t}/truth_000.ply --out {t}/spectra.npz "
        f"--figure {img}/task_estimate_spectrum.png",
        f"interpolate --model {m} {t}/a.ply {t}/b.ply {t}/c.ply {t}/d.ply --steps 4 --out {t}/grid --figure {img}/task_interpolate.png",
        f"edit-spectrum --model {m} --mesh {t}/truth_000.ply --scale 0:10*1.15 --out {t}/edited.ply --figure {img}/task_edit_spectrum.png",
        f"style-transfer --model {m} --pose {t}/a.ply --style {t}/b_500.ply --out {t}/styled.ply --figure {img}/task_style_transfer.png",
        f"match {t}/a.ply {t}/b_500.ply --model {m} --out {t}/match.npz --figure {img}/task_match.png",
        f"segment {t}/b_500_moved.ply --model {m} --parts 8 --out {t}/segment.npz --figure {img}/task_segment.png",
        f"isospectralize --target {t}/truth_000.ply --model {m} --steps 30 --solver adam --out {t}/refined.ply --figure {img}/task_isospectralize.png",
    ]
    for command in commands:
        print(f"$ hearshape {command}", flush=True)
        code = cli([*shlex.split(command), "--overwrite", "true"])
        if code:
            return code
    import shutil

    from hearshape.checkpoints import load_model
    from hearshape.figures import superres_figure
    from hearshape.tasks import SuperResolution

    model = load_model(m)
    lows = [c.test_remeshed[r][0] for r in ("1000", "500", "200")]
    superres_figure(lows, [SuperResolution()(model, low).shape for low in lows], c.test[0], img / "demo_superres.png")
    # the demo's held-out shapes beside their recoveries, drawn again from the files it saved (with
    # today's figure code); its error plot as it drew it
    truths, answers = sorted((demo / "test").glob("*.ply"))[:4], sorted((demo / "recovered").glob("*.ply"))[:4]
    if truths and len(truths) == len(answers):
        from hearshape.figures import recovered_beside_truth

        recovered_beside_truth(np.stack([hearshape.load(p).verts for p in answers]), np.stack([hearshape.load(p).verts for p in truths]),
                               hearshape.load(truths[0]).faces, img / "demo_recovered.png")
    if (demo / "error_vs_resolution.png").exists():  # for the README
        shutil.copyfile(demo / "error_vs_resolution.png", img / "demo_error_vs_resolution.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
