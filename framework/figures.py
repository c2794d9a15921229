"""Figures, rendered headless with matplotlib (no display, no GPU): shapes, colour maps, grids, plots.

One drawing core serves every figure: :func:`shape_grid` draws meshes (of any connectivity) and
point clouds in a grid with one camera direction and one scale for all (each cell centred on its
shape, or on one shared centre for shapes in one frame), optionally coloured by a per-vertex
value with a shared colour bar (``"Reds"``: white for no error to dark red, as in the paper). The
demo, ``hearshape test`` and every task's ``--figure`` use these functions.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

__all__ = ["shape_grid", "recovered_beside_truth", "superres_figure", "spectra_plot", "error_plot", "correspondence_figure",
           "labels_figure", "contours_beside_truth"]

LIGHT = (0.8, 0.8, 0.85, 1.0)
VIEW = (20, -60)
TOP = (90, -90)  # planar shapes in the xy plane, x to the right
BAR_MARGIN = 1.25  # inches right of a coloured grid: the colour bar, its ticks and its label (0.9 cut the label off)
OWN_SCALE = 10.0  # sizes further apart than this in one grid: each shape at its own scale (shape_grid)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rows(items):
    if items is None:
        return None
    return [list(r) for r in items] if len(items) and isinstance(items[0], (list, tuple)) else [list(items)]


def _draw(ax, shape, values=None, *, cmap=None, norm=None, face_colors=None, centre, half, view=VIEW) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from hearshape.shapes import Contour, Mesh

    if isinstance(shape, Mesh):
        if face_colors is not None:
            fc = face_colors
        elif values is not None:
            fc = cmap(norm(np.asarray(values)[shape.faces].mean(axis=1)))
        else:
            fc = LIGHT
        from matplotlib.colors import LightSource

        plain = face_colors is None and values is None  # colour maps stay true to their bar: no shading on them
        ax.add_collection3d(Poly3DCollection(shape.verts[shape.faces], facecolors=fc, edgecolors=(0, 0, 0, 0.06), linewidths=0.2,
                                             shade=plain, lightsource=LightSource(azdeg=300, altdeg=35) if plain else None))
    elif isinstance(shape, Contour):  # a closed curve, its points coloured when values are given
        p = _xyz(shape)
        loop = np.vstack([p, p[:1]])
        ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], color="0.25", linewidth=1.2)
        if values is not None:
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=8, c=cmap(norm(np.asarray(values))), depthshade=False)
    else:
        p = shape.points
        c = cmap(norm(np.asarray(values))) if values is not None else "0.3"
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=3, c=c, depthshade=True)
    _frame(ax, centre, half, view)


def _xyz(shape) -> np.ndarray:
    """(N, 3) points of any shape or (N, 2 or 3) array (a planar contour's get z = 0)."""
    p = np.asarray(getattr(shape, "points", shape), dtype=np.float64)
    return np.c_[p, np.zeros(len(p))] if p.shape[1] == 2 else p


def _frame(ax, centre, half, view=VIEW) -> None:
    """One camera: the cube of half-side ``half`` around ``centre``, seen from ``view``, no axes."""
    for axis, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        set_lim(centre[axis] - half, centre[axis] + half)
    ax.view_init(*view)
    ax.set_box_aspect((1, 1, 1), zoom=1.4)
    ax.set_axis_off()


def _reach(points: np.ndarray, centre: np.ndarray) -> float:
    """How far ``points`` reach from ``centre``: the radius a camera frame must hold in any view (half
    the largest extent along an axis left a cube's corners, which face the camera, outside its cell)."""
    return float(np.sqrt(((np.asarray(points, dtype=np.float64) - centre) ** 2).sum(axis=1).max())) if len(points) else 0.0


def cell_frames(rows, shared: bool = False) -> tuple[list[list[np.ndarray]], float]:
    """Each shape's cell centre and the one half-side of all cells, what :func:`shape_grid` frames:
    the middle of each shape's bounding box and the farthest any shape reaches from its centre;
    ``shared``: the middle of the bounding box of them all, for every cell, and how far they reach from it."""
    points = [list(map(_xyz, row)) for row in rows]
    boxes = [[(p.min(0), p.max(0)) for p in row] for row in points]
    if shared:
        lo = np.min([b[0] for row in boxes for b in row], axis=0)
        hi = np.max([b[1] for row in boxes for b in row], axis=0)
        centre = (lo + hi) / 2
        return [[centre for _ in row] for row in boxes], (max(_reach(p, centre) for row in points for p in row) or 1.0)
    centres = [[(lo + hi) / 2 for lo, hi in row] for row in boxes]
    half = max(_reach(p, c) for row, cs in zip(points, centres) for p, c in zip(row, cs))
    return centres, (half or 1.0)


def shape_grid(shapes, path: str | Path, titles=None, values=None, *, vmax: float | None = None, cmap: str = "Reds",
               label: str = "vertex error", row_titles=None, view=VIEW, cell: float = 2.4, centre: str = "each") -> Path:
    """Shapes (a list, or a list of rows) as one PNG: one camera direction and one scale for all, each
    cell centred on its own shape (so that sizes compare, and a shape in another place, such as an
    input in its own frame beside an answer in the template's, stays in view). Shapes whose sizes lie
    more than ``OWN_SCALE`` apart (another unit) are each drawn at their own scale instead, every title
    marked "(own scale)".

    ``values``: per shape (same nesting), a per-vertex array or None; coloured with ``cmap`` from 0
    to ``vmax`` (default: the largest value) with one colour bar labelled ``label``.
    ``centre``: ``"each"`` (the default) or ``"shared"``: one centre for every cell, the middle of all
    the shapes together, for shapes in one frame whose places compare (a scan beside its mesh).
    """
    plt = _plt()
    import matplotlib

    rows, titles, values = _rows(shapes) or [], _rows(titles), _rows(values)
    if not rows or not any(rows):
        from hearshape.errors import InvalidOptionError

        raise InvalidOptionError("shape_grid needs at least one shape, got none")
    n_rows, n_cols = len(rows), max(len(r) for r in rows)
    from hearshape.shapes import Contour

    if all(isinstance(s, Contour) for r in rows for s in r):
        view = TOP  # planar curves, seen from above
    if centre not in ("each", "shared"):
        from hearshape.errors import InvalidOptionError

        raise InvalidOptionError(f"centre should be 'each' or 'shared', got {centre!r}")
    centres, half = cell_frames(rows, shared=centre == "shared")
    halves = [[half for _ in row] for row in rows]
    reaches = [[_reach(_xyz(shape), c) or half for shape, c in zip(row, cs)] for row, cs in zip(rows, centres)]
    if centre == "each" and half > OWN_SCALE * min(min(r) for r in reaches if r):  # a row may be empty
        # sizes orders of magnitude apart (an input in millimetres beside an answer in metres): one scale
        # would leave the small ones a dot, so each is drawn at its own, and its title says so
        halves = reaches
        titles = [[f"{t} (own scale)" if t else "(own scale)" for t in (titles[r] if titles is not None and r < len(titles) else [""] * len(row))]
                  for r, row in enumerate(rows)]
    coloured = values is not None and any(v is not None for r in values for v in r)
    norm = colormap = None
    if coloured:
        top = vmax if vmax is not None else max(float(np.max(v)) for r in values for v in r if v is not None)
        norm, colormap = matplotlib.colors.Normalize(0, top or 1.0), matplotlib.colormaps[cmap]
    width = cell * n_cols + (BAR_MARGIN if coloured else 0)
    fig = plt.figure(figsize=(width, cell * n_rows + (0.3 if titles else 0)), dpi=110)
    for r, row in enumerate(rows):
        for c, shape in enumerate(row):
            ax = fig.add_subplot(n_rows, n_cols, r * n_cols + c + 1, projection="3d")
            v = values[r][c] if coloured and c < len(values[r]) else None
            _draw(ax, shape, v, cmap=colormap, norm=norm, centre=centres[r][c], half=halves[r][c], view=view)
            if titles is not None and r < len(titles) and c < len(titles[r]) and titles[r][c]:
                ax.set_title(titles[r][c], fontsize=8)
            if row_titles is not None and c == 0:
                ax.text2D(0.0, 0.5, row_titles[r], transform=ax.transAxes, rotation=90, va="center", fontsize=8)
    right = 1 - BAR_MARGIN / width if coloured else 1
    fig.subplots_adjust(left=0, right=right, top=0.93 if titles else 1, bottom=0, wspace=0, hspace=0.05)
    if coloured:
        cax = fig.add_axes([(cell * n_cols + 0.14) / width, 0.15, 0.18 / width, 0.7])  # inches from the grid
        fig.colorbar(plt.cm.ScalarMappable(cmap=colormap, norm=norm), cax=cax, label=label)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def recovered_beside_truth(recovered: np.ndarray, truth: np.ndarray, faces: np.ndarray, path: str | Path) -> Path:
    """Ground truth above, recovered shape below, coloured by per-vertex error (white to dark red)."""
    from hearshape.shapes import Mesh

    err = np.linalg.norm(np.asarray(recovered) - truth, axis=-1)  # (n, V)
    n = len(recovered)
    return shape_grid(
        [[Mesh(v, faces) for v in truth], [Mesh(v, faces) for v in recovered]], path,
        titles=[["ground truth"] + [""] * (n - 1), ["recovered from its spectrum"] + [""] * (n - 1)],
        values=[[None] * n, list(err)],
    )


def contours_beside_truth(recovered: np.ndarray, truth: np.ndarray, path: str | Path, titles=None) -> Path:
    """Closed planar curves, one panel each: the ground truth (grey) under the recovered contour (red).
    ``recovered`` and ``truth``: (n, V, 2 or 3) points in order along each curve."""
    plt = _plt()
    n = len(recovered)
    fig, axes = plt.subplots(1, n, figsize=(2.2 * n, 2.4), dpi=110, squeeze=False)
    for i, ax in enumerate(axes[0]):
        for pts, colour, width, label in ((truth[i], "0.55", 2.4, "ground truth"), (recovered[i], "#c0392b", 1.1, "recovered")):
            loop = np.vstack([pts[:, :2], pts[:1, :2]])
            ax.plot(loop[:, 0], loop[:, 1], color=colour, linewidth=width, label=label)
        ax.set_aspect("equal")
        ax.set_axis_off()
        if titles is not None and i < len(titles):
            ax.set_title(titles[i], fontsize=8)
    axes[0][0].legend(fontsize=6, loc="lower left", frameon=False)
    fig.subplots_adjust(left=0.01, right=0.99, top=0.88 if titles else 0.98, bottom=0.02, wspace=0.05)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def superres_figure(inputs: list, outputs: list, truth: np.ndarray, path: str | Path) -> Path:
    """Super-resolution of one shape: its low-resolution inputs above, the template-resolution answers
    (Meshes) below, coloured by their per-vertex error against ``truth`` (V, 3)."""
    return shape_grid(
        [list(inputs), list(outputs)], path,
        titles=[[f"input, {m.n_points} vertices" for m in inputs], [f"output, {m.n_points} vertices" for m in outputs]],
        values=[[None] * len(inputs), [np.linalg.norm(m.verts - truth, axis=1) for m in outputs]],
    )


def spectra_plot(spectra: dict, path: str | Path, title: str = "spectra") -> Path:
    """Eigenvalues against their index, one line per named spectrum (``truth`` drawn with markers)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    for name, evals in spectra.items():
        e = np.asarray(evals, dtype=float).ravel()
        ax.plot(np.arange(1, len(e) + 1), e, "o-" if name == "truth" else ".-", ms=3, label=name.replace("_", " "))
    ax.set_xlabel("index")
    ax.set_ylabel("eigenvalue")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def error_plot(series: dict, path: str | Path, xlabel: str, ylabel: str = "mean squared vertex error",
               title: str = "", log: bool = True) -> Path:
    """Errors against resolution, k, or anything else: ``{label: {x: error}}``, one line each."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    for (label, points), style in zip(series.items(), itertools.cycle(("o-", "s--", "^:", "d-.", "v-", "x--"))):
        xs = list(points)
        ax.plot([str(x) for x in xs], [points[x] for x in xs], style, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def matching_curves_figure(curves: dict, path: str | Path, title: str = "Matching") -> Path:
    """Princeton curves: for each method ``name -> (thresholds, fraction of matches within each)``
    (``hearshape.plugins.tasks.match.cumulative_curve``), one line."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=120)
    for name, (t, frac) in curves.items():
        ax.plot(t, frac, label=name)
    ax.set_xlabel("geodesic error / sqrt(area)")
    ax.set_ylabel("fraction of matches")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def correspondence_figure(a, b, p2p: np.ndarray, path: str | Path, view=VIEW) -> Path:
    """Two meshes side by side: the second coloured by its own coordinates, the first by the colour of
    each vertex's match, so a good map shows the same colours at the same places."""
    plt = _plt()
    lo, hi = b.verts.min(0), b.verts.max(0)
    colour_b = (b.verts - lo) / np.where(hi > lo, hi - lo, 1)
    colour_a = colour_b[np.asarray(p2p)]
    fig = plt.figure(figsize=(5.2, 2.8), dpi=110)
    for i, (m, c, title) in enumerate(((a, colour_a, "first, coloured through the map"), (b, colour_b, "second"))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        centre = (m.verts.min(0) + m.verts.max(0)) / 2
        half = _reach(m.verts, centre)
        _draw(ax, m, face_colors=np.clip(c[m.faces].mean(axis=1), 0, 1), centre=centre, half=half, view=view)
        ax.set_title(title, fontsize=8)
    fig.subplots_adjust(left=0, right=1, top=0.9, bottom=0, wspace=0)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def labels_figure(items, path: str | Path, view=VIEW) -> Path:
    """Shapes coloured by integer part labels, side by side, each in its own frame: ``items`` is a list
    of ``(shape, labels, title)``, labels per vertex (a mesh's faces take their first vertex's) or per
    point; one label, one colour, in every panel."""
    plt = _plt()
    import matplotlib

    top = max(int(np.max(lab)) for _, lab, _ in items) + 1
    palette = matplotlib.colormaps["tab10" if top <= 10 else "tab20"]
    colour = lambda lab: palette(np.asarray(lab) % palette.N)  # noqa: E731
    fig = plt.figure(figsize=(3.0 * len(items), 2.8), dpi=110)
    from hearshape.shapes import Mesh

    for i, (shape, lab, title) in enumerate(items):
        ax = fig.add_subplot(1, len(items), i + 1, projection="3d")
        p = shape.points
        centre = (p.min(0) + p.max(0)) / 2
        half = _reach(p, centre)
        if isinstance(shape, Mesh):
            _draw(ax, shape, face_colors=colour(np.asarray(lab)[shape.faces[:, 0]]), centre=centre, half=half, view=view)
        else:
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=3, c=colour(lab), depthshade=True)
            _frame(ax, centre, half, view)
        ax.set_title(title, fontsize=8)
    fig.subplots_adjust(left=0, right=1, top=0.9, bottom=0, wspace=0)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
