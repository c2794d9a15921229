"""Spectrum speed, side by side with the peers in one process; writes its section of docs/benchmarks.md.

    python benchmarks/spectra.py [--repeats 5] [--quick]

Compared, k = 30 non-zero eigenvalues each:
- hearshape LinearFEM against LaPy's ``Solver(mesh).eigs`` (assembly included) and robust_laplacian's
  ``mesh_laplacian`` + scipy ``eigsh(L, 31, M, sigma=1e-8)``, as their documentation shows;
- hearshape CubicFEM against hearshape LinearFEM, and hearshape's eigensolver against scipy's default
  shift-invert (``eigsh(L, 31, M, sigma=...)``, SuperLU) on the same P3 matrices;
- both as they are, without cvxopt (cholespy's factorization and ARPACK's generalized mode, the
  factorization before 2026-12-16's split one), and along the path of 2026-12-15 (cholespy and the
  eigensolver's careful settings alone, ``hearshape.eigen.FAST_FIRST = False``: 10 guard pairs at
  full precision);
- peak memory of CubicFEM at 40962 vertices (a child process's maximum resident set);
- a family in one connectivity (deformed copies of the CoMA face, as a template dataset): CubicFEM
  throughput of ``hearshape.spectra`` (its assembly pattern built once) against the per-shape path
  (the pattern built for every shape, as a lone shape is), with 1 and 2 workers, and the per-shape
  path without cvxopt and along the path of 2026-12-15 (that the dataset goal is a multiple of).
Single shapes are timed cold: the assembly pattern is cleared before every call.
Times are medians of ``--repeats`` runs (at 40962 vertices the slow scipy default and CubicFEM
without cvxopt and along the path of 2026-12-15: one run).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("HEARSHAPE_TEST_DATA", ROOT.parent / "shared" / "data"))
DOC = ROOT / "docs" / "benchmarks.md"
BEGIN, END = "<!-- spectra:begin -->", "<!-- spectra:end -->"


# the vertex optimization the tasks and refinement figures were measured with: Adam on the
# objective's weights of the time (hearshape's default is now Levenberg-Marquardt with lighter
# weights and no volume term, and its early stages on linear FEM; benchmarks/isospectral.py measures it)
ADAM = dict(solver="adam", w_smooth=1.0, w_volume=1.0, w_displacement=0.1, early_stages="same")


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    import scipy

    import hearshape
    from hearshape.eigen import available_factorizations

    return (
        f"{cpu}, {os.cpu_count()} cores, {mem:.0f} GiB; Python {platform.python_version()}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, hearshape {hearshape.__version__}, "
        f"factorizations here: {', '.join(available_factorizations())}; {time.strftime('%Y-%m-%d')}"
    )


def median_time(fn, repeats: int) -> float:
    return medians({"x": fn}, repeats)["x"]


def medians(fns: dict, repeats: int, slow: dict | None = None) -> dict[str, float]:
    """Median seconds of each function, run round-robin so that drift in the machine's load hits all alike.

    ``slow`` maps names to a smaller number of repeats for those (they drop out of later rounds).
    """
    times = {name: [] for name in fns}
    for i in range(repeats):
        for name, fn in fns.items():
            if i >= (slow or {}).get(name, repeats):
                continue
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    return {name: float(np.median(t)) for name, t in times.items()}


def shapes(quick: bool):
    import hearshape
    from hearshape.shapes import icosphere

    out = [("icosphere 2562", icosphere(4)), ("icosphere 10242", icosphere(5))]
    if not quick:
        out.append(("icosphere 40962", icosphere(6)))
    for label, rel in [("CoMA face", "coma/pose.mat"), ("FAUST body", "faust/tr_reg_000.off"), ("cat", "animals/cat-00.off")]:
        if (DATA / rel).exists():
            out.append((label, hearshape.load(DATA / rel)))
    return out


@contextlib.contextmanager
def careful():
    """The eigensolver's careful settings alone within the block (``hearshape.eigen.FAST_FIRST = False``)."""
    from hearshape import eigen

    before, eigen.FAST_FIRST = eigen.FAST_FIRST, False
    try:
        yield
    finally:
        eigen.FAST_FIRST = before


@contextlib.contextmanager
def without_cvxopt():
    """``"auto"`` as if cvxopt were not installed within the block: cholespy's factorization and
    ARPACK's generalized shift-invert mode, the path before 2026-12-16's split factorization."""
    from hearshape import eigen

    saved = dict(eigen._MODULES)
    eigen._MODULES.pop("cvxopt", None)
    try:
        yield
    finally:
        eigen._MODULES.clear()
        eigen._MODULES.update(saved)


@contextlib.contextmanager
def path_of_2026_12_15():
    """The eigensolver as it was on 2026-12-15: careful settings, cholespy, the generalized mode."""
    with careful(), without_cvxopt():
        yield


def speed_rows(repeats: int, quick: bool) -> list[dict]:
    import lapy
    import robust_laplacian
    from scipy.sparse.linalg import eigsh

    import hearshape
    from hearshape import eigen, fem

    reg = hearshape.default_registry()
    cubic = reg.create("discretization", "CubicFEM")
    rows = []
    for label, mesh in shapes(quick):
        print(f"  {label} ...", file=sys.stderr, flush=True)
        row = {"shape": label, "V": len(mesh.verts)}

        def rl():
            L, M = robust_laplacian.mesh_laplacian(np.array(mesh.verts), np.array(mesh.faces))
            eigsh(L, 31, M, sigma=1e-8)

        L, M = cubic.assemble(mesh)
        sigma = -1e-3 / float(M.sum())
        row["D"] = L.shape[0]
        def cold(disc):
            fem.clear_patterns()  # a lone shape: its connectivity's pattern is built in the call
            return hearshape.spectrum(mesh, disc, k=30)

        def cold_before(disc):
            with path_of_2026_12_15():
                return cold(disc)

        def cold_cholespy(disc):
            with without_cvxopt():
                return cold(disc)

        row.update(
            medians(
                {
                    "linear": lambda: cold("LinearFEM"),
                    "linear_cholespy": lambda: cold_cholespy("LinearFEM"),
                    "linear_before": lambda: cold_before("LinearFEM"),
                    "lapy": lambda: lapy.Solver(lapy.TriaMesh(mesh.verts, mesh.faces)).eigs(k=31),
                    "robust_laplacian": rl,
                    "cubic": lambda: cold(cubic),
                    "cubic_cholespy": lambda: cold_cholespy(cubic),
                    "cubic_before": lambda: cold_before(cubic),
                    "cubic_solver": lambda: eigen.smallest_eigenpairs(L, M, 31, sigma=sigma),
                    "scipy_default": lambda: eigsh(L, 31, M, sigma=sigma),
                },
                repeats,
                # at 40962 vertices the slow scipy default and the two older paths run once (the
                # icospheres take the careful settings anyway: those two differ by the factorization alone)
                slow={name: repeats if row["D"] < 200_000 else 1 for name in ("scipy_default", "cubic_cholespy", "cubic_before")},
            )
        )
        rows.append(row)
    return rows


def peak_memory() -> dict:
    """Maximum resident set of a child that reads the 40962-vertex sphere, then computes its spectrum."""
    import tempfile

    import hearshape
    from hearshape.shapes import icosphere

    with tempfile.TemporaryDirectory() as tmp:
        path = hearshape.save(Path(tmp) / "sphere.npz", icosphere(6))
        code = (  # VmHWM: this process's own peak (ru_maxrss would carry the parent's over fork and exec)
            "import re, sys, hearshape\n"
            "hwm = lambda: int(re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1))\n"
            "m = hearshape.load(sys.argv[1])\n"
            "hearshape.default_registry().names('discretization')\n"
            "base = hwm()\n"
            "s = hearshape.spectrum(m, 'CubicFEM', k=30)\n"
            "print(base, hwm(), s.n_dofs)\n"
        )
        out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True)
    base, peak, dofs = (int(x) for x in out.stdout.split())
    return {"V": 40962, "D": dofs, "base_MiB": base / 1024, "peak_MiB": peak / 1024}


def family(n: int = 8) -> list:
    """``n`` deformed copies of the CoMA face in its one connectivity (a smooth displacement of up
    to 5% of sqrt(area) each), or of the 2562-vertex sphere where ../shared/data is absent."""
    import hearshape
    from hearshape.shapes import icosphere

    path = DATA / "coma" / "pose.mat"
    base = hearshape.load(path) if path.exists() else icosphere(4)
    x = (base.verts - base.verts.mean(axis=0)) / np.sqrt(base.area)
    return [hearshape.Mesh(base.verts + 0.05 * np.sqrt(base.area) * np.sin(3 * x[:, [1, 2, 0]] + i), base.faces)
            for i in range(n)]


def _per_shape(shape):
    """The per-shape path: the assembly pattern built for this shape alone (in a worker process)."""
    import hearshape
    from hearshape import fem

    fem.clear_patterns()
    return hearshape.spectrum(shape, "CubicFEM", k=30)


def _per_shape_before(shape):
    """The per-shape path of 2026-12-15: the pattern built for this shape alone, the careful
    eigensolve over cholespy."""
    with path_of_2026_12_15():
        return _per_shape(shape)


def _per_shape_cholespy(shape):
    """Today's per-shape path without cvxopt."""
    with without_cvxopt():
        return _per_shape(shape)


def throughput(repeats: int) -> dict:
    """Shapes per second of CubicFEM k = 30 on a family in one connectivity."""
    from concurrent.futures import ProcessPoolExecutor

    import hearshape
    from hearshape import fem

    batch = family()
    out = {"shapes": len(batch), "V": len(batch[0].verts), "label": "CoMA face" if len(batch[0].verts) == 3931 else "icosphere"}

    def per_shape(workers, one=_per_shape):
        if workers == 1:
            for m in batch:
                one(m)
        else:
            import multiprocessing as mp

            from hearshape.spectrum import _worker_init

            # the pool hearshape.spectra starts, so that both pay the same start-up
            with ProcessPoolExecutor(workers, mp_context=mp.get_context("forkserver"), initializer=_worker_init) as pool:
                list(pool.map(one, batch))

    def shared(workers):
        fem.clear_patterns()  # built once in the run (once per worker), not carried over from the last
        hearshape.spectra(batch, "CubicFEM", k=30, workers=workers, cache=False, progress=False)

    for workers in (1, 2):
        t = medians({"before": lambda: per_shape(workers, _per_shape_before),
                     "cholespy": lambda: per_shape(workers, _per_shape_cholespy), "per_shape": lambda: per_shape(workers),
                     "shared": lambda: shared(workers)}, max(3, repeats // 2))
        for name in t:
            out[f"{name}_{workers}"] = len(batch) / t[name]
    return out


def render(rows, mem, thr, info, repeats) -> str:
    lines = [
        BEGIN,
        "## Spectra (`benchmarks/spectra.py`)",
        "",
        f"Machine: {info}. Medians of {repeats} runs in one process, the methods run round-robin (at 40962 vertices the scipy default and the two older CubicFEM paths: one run);",
        "k = 30 non-zero eigenvalues. Ratios are this run's; the machine is shared and noisy.",
        "",
        "### Linear FEM against the peers (seconds; ratio = peer / hearshape)",
        "",
        "| shape | V | hearshape LinearFEM | without cvxopt | the path of 2026-12-15 | LaPy `Solver.eigs` | robust_laplacian + `eigsh` | faster peer / hearshape |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        best = min(r["lapy"], r["robust_laplacian"])
        lines.append(
            f"| {r['shape']} | {r['V']} | {r['linear']:.3f} | {r['linear_cholespy']:.3f} | {r['linear_before']:.3f} | {r['lapy']:.3f} | "
            f"{r['robust_laplacian']:.3f} | {best / r['linear']:.2f}x |"
        )
    lines += [
        "",
        "### Cubic FEM (seconds)",
        "",
        "| shape | V | D (P3) | CubicFEM | without cvxopt | the path of 2026-12-15 | CubicFEM / LinearFEM | hearshape solver on P3 | scipy default on P3 | speed-up over the default |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['shape']} | {r['V']} | {r['D']} | {r['cubic']:.3f} | {r['cubic_cholespy']:.3f} | {r['cubic_before']:.3f} | {r['cubic'] / r['linear']:.1f}x | "
            f"{r['cubic_solver']:.3f} | {r['scipy_default']:.3f} | {r['scipy_default'] / r['cubic_solver']:.1f}x |"
        )
    lines += [
        "",
        f"Peak memory of `hearshape.spectrum(icosphere(6), 'CubicFEM', k=30)` (V = {mem['V']}, D = {mem['D']}): "
        f"{mem['peak_MiB']:.0f} MiB maximum resident set, {mem['peak_MiB'] - mem['base_MiB']:.0f} MiB above the "
        f"{mem['base_MiB']:.0f} MiB of the process before the call.",
        "",
        f"Throughput of CubicFEM k = 30 on a family in one connectivity ({thr['shapes']} deformed copies of the "
        f"{thr['label']}, {thr['V']} vertices), cache off, in shapes per second:",
        "",
        "| workers | the per-shape path of 2026-12-15 | today's per-shape path without cvxopt | per-shape path (pattern built every shape) | `hearshape.spectra` (pattern shared) | over the 2026-12-15 path |",
        "|---|---|---|---|---|---|",
        *[f"| {w} | {thr[f'before_{w}']:.2f} | {thr[f'cholespy_{w}']:.2f} | {thr[f'per_shape_{w}']:.2f} | {thr[f'shared_{w}']:.2f} | {thr[f'shared_{w}'] / thr[f'before_{w}']:.2f}x |"
          for w in (1, 2)],
        "",
        f"At the faster shared rate, the 1953 spectra of the CoMA-like benchmark take "
        f"{1953 / max(thr['shared_1'], thr['shared_2']) / 60:.1f} minutes here.",
        END,
    ]
    return "\n".join(lines)


def write_section(section: str, begin: str = BEGIN, end: str = END, heading: str | None = None) -> None:
    """Replace the text between ``begin`` and ``end`` in docs/benchmarks.md (``section`` includes both
    markers), or append it under ``heading``."""
    text = DOC.read_text() if DOC.exists() else "# Benchmarks\n\nWritten by `make bench`.\n"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + section + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + "\n\n" + (f"## {heading}\n\n" if heading else "") + section + "\n"
    DOC.write_text(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="skip the 40962-vertex sphere")
    parser.add_argument("--no-write", action="store_true", help="print, do not touch docs/benchmarks.md")
    args = parser.parse_args()
    info = machine()
    print("speed ...", file=sys.stderr)
    rows = speed_rows(args.repeats, args.quick)
    print("memory ...", file=sys.stderr)
    mem = peak_memory()
    print("throughput ...", file=sys.stderr)
    thr = throughput(args.repeats)
    section = render(rows, mem, thr, info, args.repeats)
    print(section)
    out = ROOT / "benchmarks" / "results"
    out.mkdir(exist_ok=True)
    (out / "spectra.json").write_text(json.dumps({"machine": info, "rows": rows, "memory": mem, "throughput": thr}, indent=1))
    if not args.no_write:
        write_section(section)


if __name__ == "__main__":
    main()
