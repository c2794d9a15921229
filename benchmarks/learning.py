"""Training throughput and recovery latency of the paper's model; writes its section of docs/benchmarks.md.

    python benchmarks/learning.py [--repeats 5] [--quick]

- training throughput, shapes per second on the CPU: the SpectralAutoencoder's own training loss
  (encoder, decoder, pi, rho, the three terms), backward and an Adam step, at batch 16 and 64;
- recovery latency, ms per shape: ``model.recover(evals)`` (checks and one forward pass of
  ``D(pi(lam))``) at batch 1 and 256;
- both for the 3931-vertex architecture and for V = 642, 2562 and 10242 (how each grows with V);
- beside them, in the same run, what recovery replaces: one sparse cubic FEM eigensolve of a
  3931-vertex face (the least that one step of an optimization method such as isospectralization
  needs; it takes thousands of steps).
Each figure is the median of ``--repeats`` timed windows.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import DATA, machine, medians, write_section  # noqa: E402

BEGIN, END = "<!-- learning:begin -->", "<!-- learning:end -->"
SIZES = (642, 2562, 3931, 10242)


def build(V: int, k: int = 30):
    import torch

    from hearshape.autoencoder import SpectralAutoencoder

    torch.manual_seed(0)
    model = SpectralAutoencoder(V, k=k, latent_dim=30, lr=1e-4)
    opt = model.configure_optimizers()
    model.log_dict = lambda *a, **kw: None  # outside a Trainer: nothing to log to
    model.log = lambda *a, **kw: None
    return model, opt


def batch(V: int, B: int, k: int = 30):
    import torch

    g = torch.Generator().manual_seed(B)
    evals = torch.sort(torch.rand(B, k, generator=g) * 100 + 1, dim=1).values
    return {"verts": torch.randn(B, V, 3, generator=g) * 0.1, "evals": evals, "evals_in": evals}


def train_window(model, opt, b, steps: int):
    def run():
        for _ in range(steps):
            opt.zero_grad()
            model._shared_step(b, "train").backward()
            opt.step()
    return run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="small sizes, no doc update")
    args = ap.parse_args(argv)
    import torch

    sizes = (642, 3931) if args.quick else SIZES
    steps = 3 if args.quick else 10
    rows = []
    for V in sizes:
        model, opt = build(V)
        model.train()
        fns = {}
        for B in (16, 64):
            b = batch(V, B)
            train_window(model, opt, b, 2)()  # warm up
            fns[f"train{B}"] = train_window(model, opt, b, steps)
        model.eval()
        for B in (1, 256):
            evals = batch(V, B)["evals"].numpy()
            model.recover(evals)
            fns[f"recover{B}"] = (lambda e: (lambda: [model.recover(e) for _ in range(steps)]))(evals)
        t = medians(fns, args.repeats)
        rows.append({
            "V": V, "params": sum(p.numel() for p in model.parameters()),
            "train16": 16 * steps / t["train16"], "train64": 64 * steps / t["train64"],
            "recover1": 1e3 * t["recover1"] / steps, "recover256": 1e3 * t["recover256"] / (256 * steps),
        })
        print(rows[-1], flush=True)
    eig = None
    face = DATA / "coma" / "pose.mat"
    if face.exists():
        import hearshape

        mesh = hearshape.load(face)
        eig = medians({"e": lambda: hearshape.spectrum(mesh, "CubicFEM", k=30)}, args.repeats)["e"]
        print(f"cubic FEM eigensolve of the CoMA face: {eig:.3f} s", flush=True)
    if not args.quick:
        write_doc(rows, eig, args, torch.get_num_threads())
    return 0


def write_doc(rows, eig, args, threads: int) -> None:
    r3931 = next(r for r in rows if r["V"] == 3931)
    lines = [
        BEGIN,
        f"`python benchmarks/learning.py --repeats {args.repeats}` on {machine()}; torch {threads} threads, float32.",
        "",
        "| V | parameters | train, shapes/s, batch 16 | batch 64 | recover, ms/shape, batch 1 | batch 256 |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['V']} | {r['params'] / 1e6:.2f} M | {r['train16']:.0f} | {r['train64']:.0f} | "
                     f"{r['recover1']:.2f} | {r['recover256']:.3f} |")
    lines.append("")
    first, last = rows[0], rows[-1]
    grow = last["V"] / first["V"]
    lines.append(
        f"From V = {first['V']} to {last['V']} ({grow:.0f}x the vertices): training throughput at batch 16 falls "
        f"{first['train16'] / last['train16']:.1f}x, recovery at batch 256 costs {last['recover256'] / first['recover256']:.1f}x "
        "per shape: less than linear, since fixed costs (pi, rho, the small layers, the optimizer's step) weigh in at "
        "small V; the first encoder and last decoder layers, linear in V, take over as V grows."
    )
    if eig is not None:
        lines.append(
            f"Recovering one 3931-vertex shape takes {r3931['recover1']:.2f} ms; one cubic FEM eigensolve of the same face "
            f"takes {eig * 1e3:.0f} ms, {eig * 1e3 / r3931['recover1']:.0f}x longer, and an optimization method needs one per "
            "step for thousands of steps (PAPER.md: isospectralization's own code, 22.9 s per step at 3931 vertices)."
        )
    lines.append(END)
    write_section("\n".join(lines), BEGIN, END, heading="Training throughput and recovery latency")


if __name__ == "__main__":
    raise SystemExit(main())
