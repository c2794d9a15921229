"""Figures, rendered headless with matplotlib: meshes with per-vertex colour maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["recovered_beside_truth", "render_meshes", "shape_grid", "spectra_plot", "correspondence_figure"]


def render_meshes(ax_row, meshes, faces, colors=None, vmax=None, cmap="Reds", view=(20, -60)):
    """Draw meshes (list of (V, 3)) on a row of 3D axes, one camera and one scale for all."""
    allv = np.concatenate(meshes)
    lo, hi = allv.min(0), allv.max(0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    import matplotlib

    colormap = matplotlib.colormaps[cmap]
    for ax, v, i in zip(ax_row, meshes, range(len(meshes))):
        tri = v[faces]
        if colors is not None and colors[i] is not None:
            c = colors[i][faces].mean(axis=1) / (vmax or 1.0)
            fc = colormap(np.clip(c, 0, 1))
        else:
            fc = (0.8, 0.8, 0.85, 1.0)
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax.add_collection3d(Poly3DCollection(tri, facecolors=fc, edgecolors=(0, 0, 0, 0.08), linewidths=0.2))
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.view_init(*view)
        ax.set_box_aspect((1, 1, 1), zoom=1.5)
        ax.set_axis_off()


def recovered_beside_truth(recovered: np.ndarray, truth: np.ndarray, faces: np.ndarray, path: str | Path) -> Path:
    """Ground truth above, recovered shape below, coloured by per-vertex error (white to dark red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(recovered)
    err = np.linalg.norm(recovered - truth, axis=-1)  # (n, V)
    vmax = float(err.max()) or 1.0
    fig = plt.figure(figsize=(2.6 * n + 1, 5.4), dpi=110)
    top = [fig.add_subplot(2, n, i + 1, projection="3d") for i in range(n)]
    bottom = [fig.add_subplot(2, n, n + i + 1, projection="3d") for i in range(n)]
    render_meshes(top + bottom, list(truth) + list(recovered), faces, colors=[None] * n + list(err), vmax=vmax)
    top[0].set_title("ground truth", loc="left")
    bottom[0].set_title("recovered from its spectrum", loc="left")
    sm = plt.cm.ScalarMappable(cmap="Reds", norm=plt.Normalize(0, vmax))
    fig.subplots_adjust(left=0.01, right=0.88, top=0.95, bottom=0.02, wspace=0.0, hspace=0.05)
    cax = fig.add_axes([0.9, 0.1, 0.015, 0.35])
    fig.colorbar(sm, cax=cax, label="vertex error")
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def shape_grid(shapes, path: str | Path, titles=None, view=(20, -60), cell: float = 2.4) -> Path:
    """Shapes (a list, or a list of rows) of any connectivity, meshes or point clouds, one camera and
    one scale for all, written as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from hearshape.shapes import Mesh

    rows = [list(r) for r in shapes] if shapes and isinstance(shapes[0], (list, tuple)) else [list(shapes)]
    flat_titles = None
    if titles is not None:
        flat_titles = [t for r in titles for t in r] if titles and isinstance(titles[0], (list, tuple)) else list(titles)
    n_rows, n_cols = len(rows), max(len(r) for r in rows)
    allv = np.concatenate([s.points for r in rows for s in r])
    lo, hi = allv.min(0), allv.max(0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    fig = plt.figure(figsize=(cell * n_cols, cell * n_rows), dpi=110)
    i = 0
    for r, row in enumerate(rows):
        for c, shape in enumerate(row):
            ax = fig.add_subplot(n_rows, n_cols, r * n_cols + c + 1, projection="3d")
            if isinstance(shape, Mesh):
                ax.add_collection3d(Poly3DCollection(shape.verts[shape.faces], facecolors=(0.8, 0.8, 0.85, 1.0),
                                                     edgecolors=(0, 0, 0, 0.08), linewidths=0.2))
            else:
                p = shape.points
                ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=2, c="0.3", depthshade=True)
            for axis, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
                set_lim(centre[axis] - half, centre[axis] + half)
            ax.view_init(*view)
            ax.set_box_aspect((1, 1, 1), zoom=1.4)
            ax.set_axis_off()
            if flat_titles is not None and i < len(flat_titles) and flat_titles[i]:
                ax.set_title(flat_titles[i], fontsize=8)
            i += 1
    fig.subplots_adjust(left=0, right=1, top=0.93, bottom=0, wspace=0, hspace=0.05)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def spectra_plot(spectra: dict, path: str | Path, title: str = "spectra") -> Path:
    """Eigenvalues against their index, one line per named spectrum, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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


def correspondence_figure(a, b, p2p: np.ndarray, path: str | Path, view=(20, -60)) -> Path:
    """Two meshes side by side: the second coloured by its own coordinates, the first by the colour of
    each vertex's match, so a good map shows the same colours at the same places."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    lo, hi = b.verts.min(0), b.verts.max(0)
    colour_b = (b.verts - lo) / np.where(hi > lo, hi - lo, 1)
    colour_a = colour_b[np.asarray(p2p)]
    fig = plt.figure(figsize=(5.2, 2.8), dpi=110)
    for i, (m, c, title) in enumerate(((a, colour_a, "first, coloured through the map"), (b, colour_b, "second"))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        fc = np.clip(c[m.faces].mean(axis=1), 0, 1)
        ax.add_collection3d(Poly3DCollection(m.verts[m.faces], facecolors=fc, edgecolors=(0, 0, 0, 0.05), linewidths=0.2))
        centre, half = (m.verts.min(0) + m.verts.max(0)) / 2, np.ptp(m.verts, axis=0).max() / 2
        for axis, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
            set_lim(centre[axis] - half, centre[axis] + half)
        ax.view_init(*view)
        ax.set_box_aspect((1, 1, 1), zoom=1.4)
        ax.set_axis_off()
        ax.set_title(title, fontsize=8)
    fig.subplots_adjust(left=0, right=1, top=0.9, bottom=0, wspace=0)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
