"""Spectra of a family split across ranks on one machine: the BLAS threads each rank computes with.

    python benchmarks/ranks.py [--shapes 8] [--ranks 2] [--repeats 3] [--print-only]

Under Lightning's DDP every rank of a machine loads its own BLAS, and each one starts as many threads
as the machine has cores (torchrun sets ``OMP_NUM_THREADS=1``; Lightning's own launcher does not).
``hearshape.spectra(rank=, world_size=)`` shares the cores among the ranks of a machine
(``hearshape.spectrum.rank_threads``). This times CubicFEM k = 30 on the family of
``benchmarks/spectra.py`` (deformed copies of the CoMA face, one connectivity): one process alone, and
``--ranks`` processes as ranks of one job (each its share into a fresh cache, then a barrier), with
every core's worth of threads each (what they ran with before) and with the cores shared. Every
process has imported and built the pattern before its clock starts, and writes a fresh cache. Seconds
from the ranks' common start to the last one done; medians of ``--repeats``; the runs round-robin.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import family, machine, write_section  # noqa: E402

BEGIN, END = "<!-- ranks:begin -->", "<!-- ranks:end -->"


def ranks_run(n: int, world: int, threads) -> float:
    """Seconds for ``world`` rank processes to end with all ``n`` spectra (the slowest rank's)."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    start, done = ctx.Barrier(world, timeout=1800), ctx.Barrier(world, timeout=1800)  # a rank that dies frees the others
    results = ctx.Queue()
    with tempfile.TemporaryDirectory() as cache:
        procs = [ctx.Process(target=_timed_rank, args=(rank, world, threads, start, done, cache, n, results))
                 for rank in range(world)]
        for p in procs:
            p.start()
        try:
            times = [results.get(timeout=1800) for _ in procs]
        except Exception:  # a rank died before it put its time
            times = []
        for p in procs:
            p.join(timeout=60)
            if p.is_alive():
                p.terminate()
        if any(p.exitcode for p in procs) or len(times) != world:
            raise RuntimeError(f"a rank failed (exit codes {[p.exitcode for p in procs]})")
    return max(times)


def _timed_rank(rank, world, threads, start, done, cache, n, results) -> None:
    import hearshape
    from hearshape.spectrum import _load_factorizations

    shapes = family(n)
    _load_factorizations()
    hearshape.spectrum(shapes[0], "CubicFEM", k=30)  # imports and the pattern, before the clock, as alone's
    start.wait()
    t = time.perf_counter()
    hearshape.spectra(shapes, "CubicFEM", k=30, cache=cache, progress=False, rank=rank, world_size=world,
                      barrier=done.wait, threads=threads)
    results.put(time.perf_counter() - t)


def alone_run(n: int) -> float:
    import hearshape

    shapes = family(n)
    with tempfile.TemporaryDirectory() as cache:  # a fresh cache written, as the ranks write theirs
        t = time.perf_counter()
        hearshape.spectra(shapes, "CubicFEM", k=30, cache=cache, progress=False)
        return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shapes", type=int, default=8)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--print-only", action="store_true", help="print the section, leave docs/benchmarks.md alone")
    args = ap.parse_args()
    import hearshape
    from hearshape.spectrum import _cores, rank_threads

    cores = _cores()
    from hearshape.spectrum import _load_factorizations

    _load_factorizations()
    hearshape.spectrum(family(1)[0], "CubicFEM", k=30)  # imports and the pattern, before the clock
    runs = {"alone": [], "every core each": [], "cores shared": []}
    for _ in range(args.repeats):
        runs["alone"].append(alone_run(args.shapes))
        runs["every core each"].append(ranks_run(args.shapes, args.ranks, cores))
        runs["cores shared"].append(ranks_run(args.shapes, args.ranks, None))
        print({k: round(v[-1], 2) for k, v in runs.items()}, flush=True)
    t = {k: float(np.median(v)) for k, v in runs.items()}
    rate = {k: args.shapes / v for k, v in t.items()}
    shared = rank_threads(args.ranks, local=args.ranks)
    section = f"""{BEGIN}
`python benchmarks/ranks.py --shapes {args.shapes} --ranks {args.ranks} --repeats {args.repeats}` on {machine()}: CubicFEM k = 30 on {args.shapes} deformed copies of the CoMA
face (one connectivity), cache fresh; seconds from the common start to the last rank holding every
spectrum, medians of {args.repeats}.

| run | BLAS threads a process | seconds | shapes per second | over one process alone |
|---|---|---|---|---|
| one process alone | {cores} | {t['alone']:.2f} | {rate['alone']:.2f} | 1.00x |
| {args.ranks} ranks, every core's worth of threads each (before) | {cores} | {t['every core each']:.2f} | {rate['every core each']:.2f} | {rate['every core each'] / rate['alone']:.2f}x |
| {args.ranks} ranks, the cores shared (`rank_threads`) | {shared} | {t['cores shared']:.2f} | {rate['cores shared']:.2f} | {rate['cores shared'] / rate['alone']:.2f}x |

Sharing the cores makes the ranks {t['every core each'] / t['cores shared']:.2f}x faster than each running every core's worth of threads.
{END}"""
    if not args.print_only:
        write_section(section, BEGIN, END, heading="Spectra across ranks on one machine")
    print(section)


if __name__ == "__main__":
    main()
