"""Refining a recovery on the CoMA-like face: the network's answer, the vertex polish and the latent refinement.

    python benchmarks/refinement.py [--model benchmarks/results/coma_like/paper.ckpt] [--n 4] [--latent-steps 120]

Reads a model that ``benchmarks/coma_like.py`` trained (``make bench-coma``; by default the run of
``--n-train 600 --n-test 40``, whose family and spectra it rebuilds from the cache) and, on its first
``--n`` held-out faces: the Table-1 shape error and the spectral error (sum over k of relative
errors of the result's own cubic FEM spectrum) of the network's answer, of 30 vertex-polish steps
at k = 30 (``Isospectralize`` from the recovery) and of ``--latent-steps`` latent-refinement steps
(``Isospectralize(mode="latent")``), then 30 polish steps from there (what ``residual_steps=30`` does), with
seconds per face. The demo family's figures are in the
tasks section (``benchmarks/tasks.py``). Writes docs/benchmarks.md's section.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from coma_like import face_family  # noqa: E402
from spectra import ADAM, ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- refinement:begin -->", "<!-- refinement:end -->"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "benchmarks" / "results" / "coma_like" / "paper.ckpt"))
    ap.add_argument("--n-train", type=int, default=600, help="the family the model was trained on (coma_like.py's --n-train)")
    ap.add_argument("--n-test", type=int, default=40)
    ap.add_argument("--n", type=int, default=4, help="held-out faces refined")
    ap.add_argument("--latent-steps", type=int, default=120)
    ap.add_argument("--no-write", action="store_true", help="print, do not touch docs/benchmarks.md")
    args = ap.parse_args(argv)
    if not Path(args.model).exists():
        print(f"no model at {args.model}: run make bench-coma (benchmarks/coma_like.py) first", file=sys.stderr)
        return 2
    import torch

    from hearshape.data import PAPER_RECIPE
    from hearshape.evaluate import shape_error, spectrum_error
    from hearshape.shapes import Mesh
    from hearshape.spectrum import spectrum
    from hearshape.tasks import Isospectralize
    from hearshape.training import load_model

    torch.set_num_threads(1)
    model = load_model(args.model)
    data = face_family(args.n_train, args.n_test, **(PAPER_RECIPE if Path(args.model).stem == "paper" else {}))
    faces, lam, truth = data.collection.faces, data.evals["test"], data.collection.test
    rows: dict[str, list] = {"hearshape": [], "hearshape + polish": [], "hearshape + latent refinement": [],
                             "hearshape + latent refinement + polish": []}
    for i in range(args.n):
        t = time.perf_counter()
        rec = model.recover(lam[i])[0]
        t_net = time.perf_counter() - t
        own = spectrum(Mesh(rec, faces), "CubicFEM", k=30).eigenvalues
        rows["hearshape"].append((shape_error(rec[None], truth[i:i + 1]), spectrum_error(own[None], lam[i:i + 1]), t_net))
        r = Isospectralize("CubicFEM", stages=[30], steps=30, **ADAM)(None, lam[i], Mesh(rec, faces))
        rows["hearshape + polish"].append((shape_error(r.shape.verts[None], truth[i:i + 1]), r.info["spectral_error_after"],
                                           t_net + r.info["seconds"]))
        r = Isospectralize("CubicFEM", stages=[30], steps=args.latent_steps, mode="latent")(model, lam[i])
        rows["hearshape + latent refinement"].append((shape_error(r.shape.verts[None], truth[i:i + 1]),
                                                      r.info["spectral_error_after"], t_net + r.info["seconds"]))
        t_latent = t_net + r.info["seconds"]
        r = Isospectralize("CubicFEM", stages=[30], steps=30, **ADAM)(None, lam[i], r.shape)  # residual_steps=30 with Adam, as measured
        rows["hearshape + latent refinement + polish"].append((shape_error(r.shape.verts[None], truth[i:i + 1]),
                                                               r.info["spectral_error_after"], t_latent + r.info["seconds"]))
        print(i, {k: tuple(round(float(x), 8) for x in v[-1]) for k, v in rows.items()}, flush=True)
    mean = {k: np.mean(v, axis=0) for k, v in rows.items()}
    net = mean["hearshape"][0]
    lines = [
        BEGIN,
        f"`python benchmarks/refinement.py --model {Path(args.model).relative_to(ROOT) if Path(args.model).is_relative_to(ROOT) else args.model}"
        f" --n {args.n} --latent-steps {args.latent_steps}` on {machine()}; torch 1 thread. The first {args.n} held-out faces "
        f"of the CoMA-like family ({len(truth[0])} vertices, cubic FEM k = 30); shape error x 1e-5 (m^2), spectral error: "
        "sum over k of the relative errors of the result's own spectrum.",
        "",
        "| method | shape error | x the network's | spectral error | seconds per face |",
        "|---|---|---|---|---|",
    ]
    for name, (shape, spec, sec) in mean.items():
        lines.append(f"| {name} | {1e5 * shape:.3f} | {shape / net:.2f}x | {spec:.3f} | {sec:.3g} |")
    lines.append(END)
    section = "\n".join(lines)
    print(section)
    if not args.no_write:
        write_section(section, BEGIN, END, heading="Refining a recovery on the CoMA-like face")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
