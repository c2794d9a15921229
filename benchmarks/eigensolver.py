"""The eigensolver's fast first run against its careful settings, on symmetric shapes and real meshes;
writes its section of docs/benchmarks.md.

    python benchmarks/eigensolver.py [--no-write]

Symmetric shapes (icospheres, a cylinder, a box, a capsule, a torus, a UV sphere) have exactly
repeated eigenvalues, whose copies a Lanczos run stopped early may not all have found. For each, with
LinearFEM and CubicFEM and n = 11, 21, 31 and 46 eigenpairs: how often the fast run alone
(``hearshape.eigen.GUARD_FAST`` more pairs, tolerance ``TOL_FAST``) misses a copy against the careful
settings (``GUARD`` more, full precision; a dense solve where D < 3000), whether every miss is flagged
as a cluster (the signal for the careful second run), whether the mass diagonal gives the shape
away as symmetric (the careful settings at once), whether the eigenvalue count (``eigenvalue_count``)
catches every miss of the fast run and shows no short run whole, and the largest difference of what
``smallest_eigenpairs`` returns, eigenvectors asked for or not. On the real meshes of ../shared/data:
the closest pair of eigenvalues (how far they stay from the cluster threshold) and the shift-invert
steps of each setting. On the CoMA face, a FAUST body and the cat: each installed factorization's
time to factorize and to solve, and the fast run on the standard problem (cvxopt's triangular
halves) against the generalized mode over cvxopt and over cholespy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import DATA, careful, machine, medians, write_section  # noqa: E402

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


def one_run(L, M, n, sigma, guard, tol, factorization="auto", split=True):
    """One ARPACK run of the sparse path by itself (no second run): its eigenvalues and its
    shift-invert steps; ``split=False`` keeps a split factorization to the generalized mode."""
    from hearshape import eigen

    factor = eigen._shift_invert_solver(L, M, sigma, factorization)
    if not split:
        factor = eigen.Factor(factor.solve)
    factor, calls = counted(factor)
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

    from hearshape import eigen

    out = {"cases": 0, "missed": 0, "missed_unflagged": 0, "worst_miss": 0.0, "worst_result": 0.0, "results": 0,
           "problems": 0, "looked_symmetric": 0, "clustered_fast": 0, "count_caught": 0, "count_shown": 0,
           "shown_wrong": 0, "count_none": 0, "count_alarm": 0, "arpack_runs": 0, "hidden_solves": 0, "worst_hidden": 0.0}
    arpack = eigen._arpack

    def spy(*args):
        out["arpack_runs"] += 1
        return arpack(*args)

    for name, p, L, M, D, sigma in problems(symmetric_shapes()):
        out["problems"] += 1
        out["looked_symmetric"] += eigen._looks_symmetric(M)
        for n in (11, 21, 31, 46):
            if D < 3000:
                ref = scipy.linalg.eigh(L.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, n - 1])
            else:
                ref = careful_alone(L, M, n, sigma)[0]
            fast, _ = fast_alone(L, M, n, sigma)
            err = np.max(np.abs(fast[1:n] / ref[1:] - 1))
            missed = bool(err > 1e-9)
            out["cases"] += 1
            out["clustered_fast"] += eigen._clustered(fast)
            if missed:
                out["missed"] += 1
                out["worst_miss"] = max(out["worst_miss"], float(err))
                out["missed_unflagged"] += not eigen._clustered(fast)
            # what the count says of the fast run (which a shape whose symmetry the diagonal does not
            # give away takes first): a miss it showed whole would be a wrong answer
            shown = eigen._certified(L, M, fast, n, "auto")
            out["count_caught"] += missed and shown is False
            out["count_none"] += shown is None
            out["count_alarm"] += not missed and shown is False  # the wanted whole, a guard's copy missing
            out["count_shown"] += bool(shown)
            out["shown_wrong"] += missed and bool(shown)
            for vectors in (False, True):
                w, _ = eigen.smallest_eigenpairs(L, M, n, sigma=sigma, vectors=vectors)
                out["results"] += 1
                out["worst_result"] = max(out["worst_result"], float(np.max(np.abs(w[1:] / ref[1:] - 1))))
                eigen._arpack = spy
                try:
                    w, _ = hidden_symmetry(L, M, n, sigma, vectors)
                finally:
                    eigen._arpack = arpack
                out["hidden_solves"] += D > eigen.DENSE_LIMIT
                out["worst_hidden"] = max(out["worst_hidden"], float(np.max(np.abs(w[1:] / ref[1:] - 1))))
    return out


def problems(meshes, what: str = ""):
    """``(name, p, L, M, D, sigma)`` for each ``(name, mesh)`` of ``meshes`` and p = 1, 3: the FEM
    matrices and the shift of ``laplace_eigenpairs``."""
    from hearshape import fem

    for name, mesh in meshes:
        for p in (1, 3):
            L, M, D = fem.assemble(mesh.verts, mesh.faces, p)
            print(f"  {what}{name} P{p} (D = {D}) ...", file=sys.stderr, flush=True)
            yield name, p, L, M, D, -1e-3 / float(M.sum())


def real(rels: list[str]):
    """``(path, mesh)`` of those of ``rels`` that ../shared/data holds."""
    import hearshape

    return [(rel, hearshape.load(DATA / rel)) for rel in rels if (DATA / rel).exists()]


def real_meshes() -> list[dict]:
    from hearshape import eigen

    rows = []
    for rel, p, L, M, D, sigma in problems(real(REAL)):
        w, steps = fast_alone(L, M, 31, sigma)
        careful, careful_steps = one_run(L, M, 31, sigma, eigen.GUARD, 0.0)
        gaps = np.diff(w[1:]) / w[2:]
        rows.append({"mesh": rel, "order": p, "D": D, "closest": float(gaps.min()), "fast_steps": steps,
                     "looks_symmetric": eigen._looks_symmetric(M),
                     "careful_steps": careful_steps, "clustered": eigen._clustered(w),
                     "difference": float(np.max(np.abs(w[1:31] / careful[1:31] - 1)))})
    return rows


FACTORED = ["coma/pose.mat", "faust/tr_reg_000.off", "animals/cat-00.off"]


def _median(fn, repeats: int) -> float:
    return medians({"fn": fn}, repeats)["fn"]


def factorizations(repeats: int = 5) -> list[dict]:
    """Per real mesh and element: each installed factorization's time to factorize the (condensed)
    shifted operator and to solve once; cvxopt's symbolic analysis alone (what a family in one
    connectivity could share); and the fast run's eigensolve (factorization included) on the
    standard problem over cvxopt's halves, in the generalized mode over the same factorization, and
    in the generalized mode over cholespy, with their shift-invert steps."""
    from hearshape import eigen

    names = [f for f in eigen.available_factorizations() if f in ("cvxopt", "cholespy", "superlu")]
    rows = []
    for rel, p, L, M, D, sigma in problems(real(FACTORED), "factorizations: "):
        A = (L - sigma * M).tocsr()
        parts = eigen._condense(A)
        S = A if parts is None else parts[4]
        y = np.random.default_rng(0).standard_normal(S.shape[0])
        row = {"mesh": rel, "order": p, "D": D, "factorized": S.shape[0]}
        for name in names:
            factor = eigen.FACTORIZATIONS[name](S)
            row[f"{name}_factor"] = _median(lambda: eigen.FACTORIZATIONS[name](S), repeats)
            row[f"{name}_solve"] = _median(lambda: factor(y), 4 * repeats + 1)
        if "cvxopt" in names:
            from cvxopt import cholmod

            X = eigen._cvxopt_lower(S)
            row["cvxopt_symbolic"] = _median(lambda: cholmod.symbolic(X, uplo="L"), repeats)
            runs = {"standard": ("cvxopt", True), "generalized": ("cvxopt", False), "cholespy": ("cholespy", False)}
            for key, (name, split) in runs.items():
                row[f"{key}_steps"] = one_run(L, M, 31, sigma, eigen.GUARD_FAST, eigen.TOL_FAST, name, split)[1]
                row[f"{key}_seconds"] = _median(
                    lambda: one_run(L, M, 31, sigma, eigen.GUARD_FAST, eigen.TOL_FAST, name, split), max(3, repeats // 2 + 1))
        rows.append(row)
    return rows


def render(sw: dict, rows: list[dict], info: str, frows: list[dict] | None = None) -> str:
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
        f"The count (`hearshape.eigen.eigenvalue_count`, Sylvester's inertia over an `L D L^T` factorization "
        f"of `L - tau M`, `tau` in the first gap of at least {eigen.CERTIFY_GAP:g} from the n-th eigenvalue on), "
        f"which a fast run with a cluster goes through before any second run: of the fast runs above, it caught "
        f"**{sw['count_caught']} of the {sw['missed']}** misses and showed **{sw['count_shown']}** of the "
        f"{sw['cases']} runs whole, **{sw['shown_wrong']}** of them wrongly; {sw['count_alarm']} were whole but "
        f"missed a copy among their guards below the count's shift (a second run they did not need), and "
        f"{sw['count_none']} found no gap to count in. Were the diagonal not to give the symmetry away, "
        f"`smallest_eigenpairs` would take {sw['arpack_runs'] / sw['hidden_solves']:.2f} ARPACK runs a sparse "
        f"solve (over {sw['hidden_solves']}); without the count, every fast run with a cluster took a second "
        f"({sw['clustered_fast']} of the {sw['cases']} fast runs above held one).",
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
    if frows:
        names = [n for n in ("cvxopt", "cholespy", "superlu") if f"{n}_factor" in frows[0]]
        lines += [
            "",
            "The factorizations of the shifted operator (P3: its condensed system), milliseconds, medians: "
            "to factorize, and to solve once; cvxopt's symbolic analysis alone (what shapes of one "
            "connectivity could share):",
            "",
            "| mesh | element | factorized | " + " | ".join(f"{n} factorize | {n} solve" for n in names) + " | cvxopt symbolic |",
            "|---|---|---|" + "---|---|" * len(names) + "---|",
        ]
        for r in frows:
            cells = " | ".join(f"{1e3 * r[f'{n}_factor']:.1f} | {1e3 * r[f'{n}_solve']:.2f}" for n in names)
            lines.append(f"| {r['mesh']} | P{r['order']} | {r['factorized']} | {cells} | {1e3 * r.get('cvxopt_symbolic', float('nan')):.1f} |")
        if "standard_seconds" in frows[0]:
            lines += [
                "",
                "The fast run's eigensolve, 31 eigenpairs, factorization included (seconds, medians; steps in "
                "brackets): ARPACK on the standard problem over cvxopt's triangular halves (the default), in its "
                "generalized shift-invert mode over the same factorization, and in the generalized mode over "
                "cholespy (the default before):",
                "",
                "| mesh | element | standard, cvxopt | generalized, cvxopt | generalized, cholespy | cholespy / standard |",
                "|---|---|---|---|---|---|",
            ]
            for r in frows:
                lines.append(f"| {r['mesh']} | P{r['order']} | {r['standard_seconds']:.3f} ({r['standard_steps']}) | "
                             f"{r['generalized_seconds']:.3f} ({r['generalized_steps']}) | "
                             f"{r['cholespy_seconds']:.3f} ({r['cholespy_steps']}) | "
                             f"{r['cholespy_seconds'] / r['standard_seconds']:.2f}x |")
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
    print("factorizations ...", file=sys.stderr)
    frows = factorizations()
    section = render(sw, rows, info, frows)
    print(section)
    if not args.no_write:
        write_section(section, BEGIN, END, heading=None)


if __name__ == "__main__":
    main()
