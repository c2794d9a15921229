"""The eigensolver's fast first run against its careful settings, on symmetric shapes and real meshes;
writes its section of docs/benchmarks.md.

    python benchmarks/eigensolver.py [--no-write]

Symmetric shapes (icospheres, a cylinder, a box, a capsule, a torus, a UV sphere) have exactly
repeated eigenvalues, whose copies a Lanczos run stopped early may not all have found. For each, with
LinearFEM and CubicFEM and n = 11, 21, 31 and 46 eigenpairs: how often the fast run alone
(``hearshape.eigen.GUARD_FAST`` more pairs, tolerance ``TOL_FAST``) misses a copy against the careful
settings (``GUARD`` more, full precision; a dense solve where D < 3000), whether every miss is flagged
as a cluster (the signal for the careful second run), whether the mass diagonal gives the shape
away as symmetric (the careful settings at once), and the largest difference of what
``smallest_eigenpairs`` returns, eigenvectors asked for or not. On the real meshes of ../shared/data:
the closest pair of eigenvalues (how far they stay from the cluster threshold) and the shift-invert
steps of each setting.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import DATA, careful, machine, write_section  # noqa: E402

BEGIN, END = "<!-- eigensolver:begin -->", "<!-- eigensolver:end -->"
REAL = ["coma/pose.mat", "faust/tr_reg_000.off", "animals/cat-00.off", "animals/lion-00.off", "smal/horse.off",
        "shapenet/bottle_modelS.obj"]


def symmetric_shapes():
    import trimesh

    from hearshape import Mesh
    from hearshape.shapes import icosphere

    def tm(m):
        return Mesh(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))

    return [("icosphere(2)", icosphere(2)), ("icosphere(3)", icosphere(3)), ("icosphere(4)", icosphere(4)),
            ("cylinder", tm(trimesh.creation.cylinder(1.0, 2.0, sections=32).subdivide().subdivide())),
            ("box", tm(trimesh.creation.box().subdivide().subdivide().subdivide().subdivide())),
            ("capsule", tm(trimesh.creation.capsule(2.0, 1.0, count=[24, 24]))),
            ("torus", tm(trimesh.creation.torus(2.0, 0.7, major_sections=48, minor_sections=24))),
            ("UV sphere", tm(trimesh.creation.uv_sphere(1.0, count=[30, 30])))]


def counted(factor):
    """``factor`` with its shift-invert steps counted (a full solve each, or on the standard problem
    one ``R^-1``), and the counter, a one-element list."""
    from hearshape.eigen import Factor

    calls = [0]

    def tick(f):
        def g(x):
            calls[0] += 1
            return f(x)

        return g

    if factor.split:
        return Factor(factor.solve, tick(factor.rinv), factor.rinv_t), calls
    return Factor(tick(factor.solve)), calls


def one_run(L, M, n, sigma, guard, tol):
    """One ARPACK run of the sparse path by itself (no second run): its eigenvalues and its
    shift-invert steps."""
    from hearshape import eigen

    factor, calls = counted(eigen._shift_invert_solver(L, M, sigma, "auto"))
    v0 = np.random.default_rng(0).standard_normal(L.shape[0])
    w, _ = eigen._arpack(L, M, factor, n, sigma, v0, False, guard, tol)
    return w, calls[0]


def fast_alone(L, M, n, sigma):
    """The fast run by itself, and its shift-invert steps."""
    from hearshape import eigen

    return one_run(L, M, n, sigma, eigen.GUARD_FAST, eigen.TOL_FAST)


def careful_alone(L, M, n, sigma, vectors=False):
    from hearshape import eigen

    with careful():
        return eigen.smallest_eigenpairs(L, M, n, sigma=sigma, vectors=vectors)


def hidden_symmetry(L, M, n, sigma, vectors):
    """``smallest_eigenpairs`` as if the mass diagonal did not give the symmetry away: the fast run,
    then the careful one where it shows a cluster."""
    from hearshape import eigen

    looks = eigen._looks_symmetric
    eigen._looks_symmetric = lambda M: False
    try:
        return eigen.smallest_eigenpairs(L, M, n, sigma=sigma, vectors=vectors)
    finally:
        eigen._looks_symmetric = looks


def sweep() -> dict:
    import scipy.linalg

    from hearshape import eigen, fem

    out = {"cases": 0, "missed": 0, "missed_unflagged": 0, "worst_miss": 0.0, "worst_result": 0.0, "results": 0,
           "problems": 0, "looked_symmetric": 0}
    for name, mesh in symmetric_shapes():
        for p in (1, 3):
            L, M, D = fem.assemble(mesh.verts, mesh.faces, p)
            sigma = -1e-3 / float(M.sum())
            print(f"  {name} P{p} (D = {D}) ...", file=sys.stderr, flush=True)
            out["problems"] += 1
            out["looked_symmetric"] += eigen._looks_symmetric(M)
            for n in (11, 21, 31, 46):
                if D < 3000:
                    ref = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, n - 1])
                else:
                    ref = careful_alone(L, M, n, sigma)[0]
                fast, _ = fast_alone(L, M, n, sigma)
                err = np.max(np.abs(fast[1:n] / ref[1:] - 1))
                out["cases"] += 1
                if err > 1e-9:
                    out["missed"] += 1
                    out["worst_miss"] = max(out["worst_miss"], float(err))
                    out["missed_unflagged"] += not eigen._clustered(fast)
                for vectors in (False, True):
                    w, _ = eigen.smallest_eigenpairs(L, M, n, sigma=sigma, vectors=vectors)
                    out["results"] += 1
                    out["worst_result"] = max(out["worst_result"], float(np.max(np.abs(w[1:] / ref[1:] - 1))))
                    w, _ = hidden_symmetry(L, M, n, sigma, vectors)
                    out["worst_hidden"] = max(out.get("worst_hidden", 0.0), float(np.max(np.abs(w[1:] / ref[1:] - 1))))
    return out


def real_meshes() -> list[dict]:
    import hearshape
    from hearshape import eigen, fem

    rows = []
    for rel in REAL:
        if not (DATA / rel).exists():
            continue
        mesh = hearshape.load(DATA / rel)
        for p in (1, 3):
            L, M, D = fem.assemble(mesh.verts, mesh.faces, p)
            sigma = -1e-3 / float(M.sum())
            print(f"  {rel} P{p} ...", file=sys.stderr, flush=True)
            w, steps = fast_alone(L, M, 31, sigma)
            careful, careful_steps = one_run(L, M, 31, sigma, eigen.GUARD, 0.0)
            gaps = np.diff(w[1:]) / w[2:]
            rows.append({"mesh": rel, "order": p, "D": D, "closest": float(gaps.min()), "fast_steps": steps,
                         "looks_symmetric": eigen._looks_symmetric(M),
                         "careful_steps": careful_steps, "clustered": eigen._clustered(w),
                         "difference": float(np.max(np.abs(w[1:31] / careful[1:31] - 1)))})
    return rows


def render(sw: dict, rows: list[dict], info: str) -> str:
    from hearshape import eigen

    lines = [
        BEGIN,
        "## The eigensolver's fast first run (`benchmarks/eigensolver.py`)",
        "",
        f"Machine: {info}.",
        "",
        f"Symmetric shapes (icospheres of 162 to 2562 vertices, a cylinder, a box, a capsule, a torus, a UV "
        f"sphere; LinearFEM and CubicFEM; n = 11, 21, 31, 46 eigenpairs): the fast run alone "
        f"({eigen.GUARD_FAST} guard pairs, tolerance {eigen.TOL_FAST:g}) missed a copy of a repeated eigenvalue in "
        f"**{sw['missed']} of {sw['cases']}** solves (errors up to {sw['worst_miss']:.0%}, the next eigenvalue in "
        f"the copy's place); **{sw['missed_unflagged']}** of those misses went unflagged. The mass "
        f"diagonal gives {sw['looked_symmetric']} of the {sw['problems']} problems away as symmetric (fewer than "
        f"{eigen.SYMMETRIC_DISTINCT:.0%} of its values distinct), so they take the careful settings at once. What "
        f"`smallest_eigenpairs` returns, with and without eigenvectors, differs from the careful settings or a "
        f"dense solve by at most {sw['worst_result']:.0e} relative over all {sw['results']}; were the diagonal not "
        f"to give the symmetry away (the fast run, then the careful one where it shows a cluster), by at most "
        f"{sw['worst_hidden']:.0e}.",
        "",
        "Real meshes, 31 eigenpairs: whether the mass diagonal looks symmetric, the closest two "
        f"eigenvalues (relative; a cluster is {eigen.CLUSTER_RTOL:g}), the shift-invert steps of each setting, "
        "and the largest difference:",
        "",
        "| mesh | element | D | looks symmetric | closest pair | cluster | steps, fast | steps, careful | difference |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['mesh']} | P{r['order']} | {r['D']} | {'yes' if r['looks_symmetric'] else 'no'} | "
                     f"{r['closest']:.1e} | {'yes' if r['clustered'] else 'no'} | "
                     f"{r['fast_steps']} | {r['careful_steps']} | {r['difference']:.0e} |")
    lines.append(END)
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-write", action="store_true", help="print, do not touch docs/benchmarks.md")
    args = parser.parse_args()
    info = machine()
    print("symmetric shapes ...", file=sys.stderr)
    sw = sweep()
    print("real meshes ...", file=sys.stderr)
    rows = real_meshes()
    section = render(sw, rows, info)
    print(section)
    if not args.no_write:
        write_section(section, BEGIN, END, heading=None)


if __name__ == "__main__":
    main()
