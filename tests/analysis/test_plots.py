"""Report images (fourtex.analysis.plots): the Pareto plot's labels never overprint, heat maps carry their scale."""

import numpy as np
import pytest
from hypothesis import Phase, example, given, settings
from hypothesis import strategies as st

from fourtex.analysis.plots import (
    BAR_HEIGHT,
    BAR_LABELS,
    BAR_MIN_WIDTH,
    heat_bar,
    heat_image,
    heat_panels,
    pareto_figure,
)
from fourtex.analysis.results import Row, TruthMetrics
from fourtex.analysis.rows import RowSpec

IMG = np.zeros((2, 2, 3))
MASK = np.ones((2, 2), bool)


def _row(label, seconds, rmse, rmse_bl=None, truth=None, precision="float64", filt="fourier"):
    m = TruthMetrics(rmse, 40.0, rmse, 0.0)
    truths = {"bilinear": m, "bandlimited": TruthMetrics(rmse if rmse_bl is None else rmse_bl, 40.0, rmse, 0.0)}
    return Row(RowSpec(label, filt, precision=precision), seconds, [seconds], rmse, 40.0, rmse, 0.0, 4, IMG,
               IMG[:, :, 0], MASK, extra={"truth": truth} if truth else {}, truths=truths)


def _labels(fig):
    """Display boxes of the text of every label drawn in the axes (point labels, the truths' line labels),
    without their leader lines."""
    from matplotlib.text import Text

    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    out = []
    for ax in fig.axes:
        box = ax.get_window_extent(r)
        out.append((box, [(t.get_text(), t.get_gid(), Text.get_window_extent(t, r)) for t in ax.texts]))
    return out


def _check(fig, n_points):
    for box, texts in _labels(fig):
        labels = [t for t in texts if t[1] == "point-label"]
        assert len(labels) == n_points
        for name, _, b in labels:
            assert box.x0 <= b.x0 and b.x1 <= box.x1 and box.y0 <= b.y0 and b.y1 <= box.y1, name
        for i, (na, _, a) in enumerate(texts):
            for nb, _, b in texts[i + 1:]:
                assert not a.overlaps(b), (na, nb)


def _crowd():
    """Rows like a full texture run with GL rows: pairs at nearly the same time and error (the overprint case)."""
    rows = [_row("reference", 3.0, 0.0, 7e-4, truth="bilinear", filt="reference"),
            _row("reference bandlimited", 0.3, 7e-4, 0.0, truth="bandlimited", filt="reference")]
    for k, n in enumerate((8, 16, 32, 64, 128, 256)):
        e = 0.011 * 0.85 ** k
        rows.append(_row(f"fourier n={n}", 0.008 * 1.1 ** k, e))
        rows.append(_row(f"gl-fourier n={n}", 0.0081 * 1.1 ** k, e * 1.001, precision="float32", filt="gl-fourier"))
    rows += [_row("layered 2", 0.02, 0.0184), _row("layered 4", 0.0201, 0.01841), _row("layered 8", 0.0202, 0.01842),
             _row("trilinear", 0.006, 0.024, filt="trilinear"),
             _row("trilinear f32", 0.0061, 0.024, precision="float32", filt="trilinear"),
             _row("ewa", 0.02, 0.003, filt="ewa"), _row("ewa f32", 0.0199, 0.003, precision="float32", filt="ewa")]
    return rows


def test_pareto_labels_of_coincident_points_do_not_overlap():
    import matplotlib.pyplot as plt

    rows = _crowd()
    fig = pareto_figure(rows, truths=["bilinear", "bandlimited"])
    try:
        _check(fig, len(rows) - 2)
    finally:
        plt.close(fig)


# Each example draws a figure (~0.5 s): few examples, no shrinking (a failure shows its unshrunk cloud).
@settings(max_examples=8, deadline=None, phases=(Phase.explicit, Phase.generate))
@given(st.lists(st.tuples(st.floats(1e-4, 10.0), st.floats(1e-4, 0.3)), min_size=1, max_size=30),
       st.integers(0, 3))
@example([(5.0, 0.25), (5.0, 0.25), (8.0, 0.25), (1.0, 0.125)], 0)
def test_pareto_labels_never_overlap(points, dup):
    """Any cloud of rows (including exact duplicates of a point): one label each, inside the axes, none overlapping."""
    import matplotlib.pyplot as plt

    points = points + points[:dup]
    rows = [_row("reference", 12.0, 0.0, truth="bilinear", filt="reference")]
    rows += [_row(f"row {i} n={int(s * 1000)}", s, e) for i, (s, e) in enumerate(points)]
    fig = pareto_figure(rows)
    try:
        _check(fig, len(points))
    finally:
        plt.close(fig)


@pytest.mark.parametrize("width", [2, 60, BAR_MIN_WIDTH, 517])
def test_heat_bar_is_the_colour_map_from_0_to_the_scale(width):
    bar = heat_bar(width, 0.2)
    assert bar.shape == (BAR_HEIGHT + BAR_LABELS, width, 3) and bar.dtype == np.uint8
    ramp = heat_image(np.linspace(0.0, 0.2, width)[None, :], 0.2)[0]
    for y in range(BAR_HEIGHT):
        assert np.array_equal(bar[y], ramp)
    assert np.array_equal(bar[0, 0], heat_image(np.zeros((1, 1)))[0, 0])  # black at 0
    assert np.array_equal(bar[0, -1], heat_image(np.full((1, 1), 1.0))[0, 0])  # saturated at the scale
    labels = bar[BAR_HEIGHT:]
    assert (labels < 128).any() and (labels == 255).any()  # dark text on white


def test_heat_panels_one_panel_is_the_heat_image_then_the_bar():
    err = np.random.default_rng(2).random((30, 200)) * 0.15
    out = heat_panels([err])
    assert out.shape == (30 + 4 + BAR_HEIGHT + BAR_LABELS, 200, 3)
    assert np.array_equal(out[:30], heat_image(err)) and np.array_equal(out[34:], heat_bar(200))
    assert np.all(out[30:34] == 255)
    assert np.array_equal(heat_panels([err], bar=False), heat_image(err))
