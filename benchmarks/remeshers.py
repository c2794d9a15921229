"""Every remesher on the real meshes of a data folder: vertex count, seconds, and how far each copy lies
from the surface; writes its section of docs/benchmarks.md.

    python benchmarks/remeshers.py [--data ../shared/data] [--vertices 1000 500 200]

For each mesh (FAUST, the animals, the SMAL horse, the FLAME face template, where present) and each
remesher of ``hearshape.remesh.REMESHERS`` at each target: the vertex count reached, the seconds it took,
:func:`hearshape.remesh.surface_gap` (area and boundary length over the full mesh's, mean distance
between the two surfaces over sqrt(area)) and the spread of the edge lengths (their standard
deviation over their mean). A remesher that cannot remesh a mesh is reported with its error.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import machine, write_section  # noqa: E402

BEGIN, END = "<!-- remeshers:begin -->", "<!-- remeshers:end -->"
MESHES = ("faust/tr_reg_000.off", "animals/cat-00.off", "animals/lion-00.off", "animals/camel_gallop/camel-gallop-01.off",
          "smal/horse.off", "coma/flame_template.obj")


def edge_spread(mesh) -> float:
    e = mesh.verts[mesh.edges()[0]]
    lengths = np.linalg.norm(e[:, 0] - e[:, 1], axis=1)
    return float(lengths.std() / lengths.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1].parent / "shared" / "data"))
    ap.add_argument("--vertices", type=int, nargs="+", default=[1000, 500, 200])
    args = ap.parse_args()

    import hearshape
    from hearshape.errors import HearshapeError
    from hearshape.remesh import REMESHERS, remesh, surface_gap

    paths = [Path(args.data) / m for m in MESHES if (Path(args.data) / m).exists()]
    if not paths:
        sys.exit(f"remeshers: none of {', '.join(MESHES)} is under {args.data}; pass --data")
    rows, failures = [], []
    for path in paths:
        mesh = hearshape.load(path)
        for n in args.vertices:
            for method in REMESHERS:
                t = time.perf_counter()
                try:
                    coarse = remesh(mesh, n, method)
                except HearshapeError as e:
                    failures.append(f"- {path.name}, {n} vertices, `{method}`: {str(e).splitlines()[0]}")
                    print(path.name, n, method, "failed:", e, flush=True)
                    continue
                seconds = time.perf_counter() - t
                g = surface_gap(coarse, mesh)
                rows.append(f"| {path.name} ({len(mesh.verts)}) | {n} | `{method}` | {len(coarse.verts)} | {seconds:.1f} | "
                            f"{g['area_ratio']:.3f} | {g['boundary_ratio']:.3f} | {g['distance']:.4f} | {edge_spread(coarse):.2f} |")
                print(rows[-1], flush=True)
    failed = "\n".join(failures) if failures else "- none"
    section = f"""{BEGIN}
`python benchmarks/remeshers.py --vertices {' '.join(map(str, args.vertices))}` on {machine()}: every
remesher on the real meshes of the data folder. Area and boundary are the copy's over the
full mesh's (for a closed mesh, boundary is 1 when the copy is closed too and 0 when it has holes),
distance is the mean distance between the two surfaces over sqrt(area), spread is the edge lengths'
standard deviation over their mean.

| mesh (vertices) | target | remesher | vertices | seconds | area | boundary | distance | edge spread |
|---|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Remeshes that failed, with the error the user sees:

{failed}
{END}"""
    write_section(section, BEGIN, END, heading="Remeshers on real meshes")
    print(section)


if __name__ == "__main__":
    main()
