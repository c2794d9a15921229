"""Figures are checked as images: their size, that shapes fill their cells, that colours sit where the values are."""

import numpy as np
import pytest
from matplotlib.image import imread

from hearshape.figures import BAR_MARGIN, correspondence_figure, error_plot, recovered_beside_truth, shape_grid, spectra_plot
from hearshape.shapes import PointCloud
from hearshape.testing import icosphere


def ink(img: np.ndarray) -> np.ndarray:
    """Pixels that are not (near) white."""
    return img[..., :3].min(axis=-1) < 0.9


def test_a_mesh_fills_its_cell_and_the_png_has_the_asked_size(tmp_path):
    path = shape_grid([icosphere(2)], tmp_path / "one.png", cell=2.0)
    img = imread(path)
    assert img.shape[:2] == (220, 220)  # 2 inches at 110 dpi
    assert 0.15 < ink(img).mean() < 0.9


def test_grid_cells_each_hold_a_shape_at_one_scale(tmp_path):
    s = icosphere(2)
    small = type(s)(s.verts * 0.5, s.faces)
    img = imread(shape_grid([[s, small, PointCloud(s.verts)], [s, s, s]], tmp_path / "grid.png", cell=2.0))
    assert img.shape[:2] == (440, 660)
    cells = [ink(img[r * 220:(r + 1) * 220, c * 220:(c + 1) * 220]).mean() for r in range(2) for c in range(3)]
    assert min(cells) > 0.02, cells
    assert cells[1] < 0.5 * cells[0]  # one camera and scale: the half-size sphere covers about a quarter


def test_each_cell_is_centred_on_its_shape_unless_the_frame_is_shared(tmp_path):
    """An input in its own frame beside an answer in another stays in view (one scale, each its centre);
    ``centre="shared"`` keeps one frame, where places compare (a scan beside its mesh)."""
    s = icosphere(2)
    far = type(s)(s.verts + np.array([40.0, -25.0, 10.0]), s.faces)
    each = imread(shape_grid([s, far], tmp_path / "each.png", cell=2.0))
    cells = [ink(each[:, c * 220:(c + 1) * 220]).mean() for c in range(2)]
    assert min(cells) > 0.15 and abs(cells[0] - cells[1]) < 0.02 * cells[0], cells  # the same sphere, the same picture
    shared = imread(shape_grid([s, far], tmp_path / "shared.png", cell=2.0, centre="shared"))
    assert max(ink(shared[:, c * 220:(c + 1) * 220]).mean() for c in range(2)) < 0.1 * min(cells)  # small in a big frame
    with pytest.raises(ValueError, match="centre should be 'each' or 'shared', got 'middle'"):
        shape_grid([s], tmp_path / "bad.png", centre="middle")
    assert not (tmp_path / "bad.png").exists()


def test_the_colour_maps_extreme_is_where_the_value_is_largest(tmp_path):
    s = icosphere(3)
    err = np.clip(s.verts[:, 2], 0, None) ** 4  # zero on the lower half, largest at the top pole
    img = imread(shape_grid([s], tmp_path / "err.png", values=[err], cell=3.0))[..., :3]
    h, w = img.shape[:2]
    grid = int(w * 3.0 / (3.0 + BAR_MARGIN))  # the shapes' 3 inches, then the colour bar's margin
    scene = img[:, :grid]
    dark_red = (scene[..., 0] > 0.35) & (scene[..., 1] < 0.15) & (scene[..., 2] < 0.15)
    rows = np.nonzero(dark_red)[0]
    assert rows.size > 20 and rows.mean() < 0.45 * h  # the darkest red sits high, at the top pole
    bar = img[:, grid:]
    marks = np.nonzero(ink(img).any(axis=0))[0]
    assert marks.max() > grid + 0.7 * 110 and not ink(img)[:, -5:].any()  # the bar's label drawn whole, not cut at the edge
    assert ((bar[..., 0] > 0.35) & (bar[..., 1] < 0.15)).any() and (bar.min(axis=-1) > 0.95).any()  # a colour bar, red to white


def test_recovered_beside_truth_colours_only_the_recovered_row(tmp_path):
    s = icosphere(2)
    truth = np.stack([s.verts, s.verts * 1.1])
    rec = truth + np.array([0, 0, 0.2]) * (s.verts[:, 2:] > 0.5)
    img = imread(recovered_beside_truth(rec, truth, s.faces, tmp_path / "f.png"))[..., :3]
    h, w = img.shape[:2]
    img = img[:, : int(w * 4.8 / (4.8 + BAR_MARGIN))]  # the two columns of shapes, left of the colour bar
    red = (img[..., 0] - img[..., 2]) > 0.3
    assert red[h // 2:].sum() > 10 * max(1, red[: h // 2].sum())


def test_plots_of_spectra_errors_and_maps(tmp_path):
    p = spectra_plot({"truth": np.arange(1, 31.0), "model": np.arange(1, 31.0) * 1.02}, tmp_path / "s.png")
    assert ink(imread(p)).mean() > 0.02
    p = error_plot({"hearshape": {"full": 1.0, "200": 1.3}, "baseline": {"full": 3.0, "200": 2.0}}, tmp_path / "e.png", "vertices")
    assert ink(imread(p)).mean() > 0.02
    s = icosphere(2)
    p = correspondence_figure(s, s, np.arange(len(s.verts)), tmp_path / "m.png")
    img = imread(p)[..., :3]
    half = img.shape[1] // 2
    assert np.abs(img[:, :half].mean((0, 1)) - img[:, half:].mean((0, 1))).max() < 0.02  # the identity map: same colours


def test_shape_grid_needs_shapes(tmp_path):
    with pytest.raises(ValueError, match="needs at least one shape, got none"):
        shape_grid([], tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()


def test_superres_figure_colours_the_answers(tiny, tmp_path):
    from hearshape.figures import superres_figure

    data, model, _ = tiny
    c = data.collection
    from hearshape.tasks import SuperResolution

    lows = [c.test_remeshed[r][0] for r in ("1000", "200")]
    img = imread(superres_figure(lows, [SuperResolution()(model, m).shape for m in lows], c.test[0], tmp_path / "sr.png"))[..., :3]
    h, w = img.shape[:2]
    shapes = img[:, : int(w * 4.8 / (4.8 + BAR_MARGIN))]  # the two columns, left of the colour bar
    red = (shapes[..., 0] - shapes[..., 2]) > 0.2
    assert red[h // 2:].sum() > 100 and red[: h // 2].sum() < 0.05 * red[h // 2:].sum()  # inputs grey, answers coloured


def test_shapes_of_sizes_far_apart_are_each_drawn_at_their_own_scale(tmp_path):
    """A mesh in millimetres beside an answer in metres: at one scale the answer was a dot in its cell.
    Sizes more than OWN_SCALE apart are each drawn at their own, and the titles say so; sizes of one
    order keep the common scale, where they compare."""
    from hearshape.figures import OWN_SCALE

    s = icosphere(2)
    big = type(s)(s.verts * 1000.0, s.faces)
    img = imread(shape_grid([big, s], tmp_path / "units.png", titles=["input, mm", "answer"], cell=2.0))
    cells = [ink(img[:, c * 220:(c + 1) * 220]).mean() for c in range(2)]
    assert min(cells) > 0.1 and abs(cells[0] - cells[1]) < 0.05 * cells[0], cells  # the same sphere, the same picture
    near = type(s)(s.verts * (OWN_SCALE / 2), s.faces)
    img = imread(shape_grid([near, s], tmp_path / "near.png", cell=2.0))
    cells = [ink(img[:, c * 220:(c + 1) * 220]).mean() for c in range(2)]
    assert cells[1] < 0.1 * cells[0], cells  # one scale: five times smaller covers a twenty-fifth
    assert shape_grid([[s], []], tmp_path / "ragged.png", cell=2.0).exists()  # a row without shapes, as before
