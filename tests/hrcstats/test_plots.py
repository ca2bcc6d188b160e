"""Axes-level plots (hrcstats.plots): inspect the artists they draw."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from hrcstats import plots
from hrcstats.errors import DesignError
from hrcstats.measures import occupancy


@pytest.fixture
def blocks() -> pd.DataFrame:
    rows = []
    for group, base in (("NoTL", 1.0), ("TL", 3.0)):
        for p in range(3):
            for b in (1, 2, 3):
                rows.append({"participant": f"{group}{p}", "group": group, "block": b,
                             "block_label": "Baseline" if b == 1 else str(b),
                             "wins": base + b + p})
    return pd.DataFrame(rows)


def test_learning_curve_draws_group_means_bands_and_reference(blocks):
    ref = pd.DataFrame({"participant": "expert", "group": "expert", "block": [1, 2, 3],
                        "block_label": ["Baseline", "2", "3"], "wins": [9, 9, 10]})
    ax = plots.learning_curve(blocks, dv="wins", hue_order=["TL", "NoTL"], reference=ref)
    lines = ax.get_lines()
    assert [line.get_label() for line in lines] == ["TL", "NoTL", "expert (reference)"]
    np.testing.assert_allclose(lines[0].get_ydata(), [5.0, 6.0, 7.0])  # TL mean per block
    np.testing.assert_allclose(lines[2].get_ydata(), [9, 9, 10])
    assert len(ax.collections) == 2  # one +-SD band per group
    assert [t.get_text() for t in ax.get_xticklabels()] == ["Baseline", "2", "3"]
    assert lines[0].get_color() == plots.PALETTE[0]


def test_learning_curve_rejects_missing_column(blocks):
    with pytest.raises(DesignError, match="mean_score"):
        plots.learning_curve(blocks, dv="mean_score")


def test_learning_curve_kwargs_go_to_plot(blocks):
    ax = plots.learning_curve(blocks, dv="wins", err="none", linewidth=4)
    assert all(line.get_linewidth() == 4 for line in ax.get_lines())
    assert len(ax.collections) == 0


def test_participant_curves_one_line_each_and_labels(blocks):
    _, ax = plt.subplots()
    out = plots.participant_curves(blocks[blocks["group"] == "TL"], dv="wins", ax=ax)
    assert out is ax
    assert [line.get_label() for line in ax.get_lines()] == ["TL0", "TL1", "TL2"]
    assert [t.get_text() for t in ax.texts] == ["TL0", "TL1", "TL2"]


def test_group_points_is_deterministic_and_marks_the_mean(blocks):
    per = blocks.groupby(["participant", "group"], as_index=False)["wins"].sum()
    ax = plots.group_points(per, dv="wins", order=["NoTL", "TL"])
    offsets = [c.get_offsets() for c in ax.collections if len(c.get_offsets()) == 3]
    assert len(offsets) == 2
    np.testing.assert_allclose(np.sort(offsets[1][:, 1]), [15.0, 18.0, 21.0])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["NoTL", "TL"]


def test_profile_points_show_every_participant_over_a_box_per_group():
    data = pd.DataFrame({"group": ["A"] * 3 + ["B"] * 4, "subscale": ["x"] * 7,
                         "score": [1.0, 3.0, 2.0, 4.0, 4.0, 7.0, 5.0]})
    ax = plots.profile_points(data, hue_order=["A", "B"])
    points = [c.get_offsets() for c in ax.collections]
    assert [len(p) for p in points] == [3, 4]  # every participant, no bars
    np.testing.assert_array_equal(np.sort(points[1][:, 1]), [4.0, 4.0, 5.0, 7.0])
    medians = [line.get_ydata()[0] for line in ax.lines
               if len(line.get_xdata()) == 2 and line.get_color() == "#333333"
               and line.get_linewidth() == 1.2]
    assert medians == [np.median([1.0, 3.0, 2.0]), np.median([4.0, 4.0, 7.0, 5.0])]
    assert not ax.patches or all(p.get_facecolor()[3] == 0 for p in ax.patches)  # hollow boxes
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["A", "B"]


def test_profile_points_lay_many_subscales_down_the_side():
    data = pd.DataFrame({"group": "A", "subscale": [f"s{k}" for k in range(8)],
                         "score": np.arange(8.0)})
    ax = plots.profile_points(data)
    assert [t.get_text() for t in ax.get_yticklabels()] == [f"s{k}" for k in range(8)]
    assert ax.get_ylim()[0] > ax.get_ylim()[1]  # the first subscale on top
    points = np.vstack([c.get_offsets() for c in ax.collections])  # one per subscale
    np.testing.assert_array_equal(points[:, 0], np.arange(8.0))  # the scores along x
    np.testing.assert_allclose(points[:, 1], np.arange(8.0))  # each on its subscale's row


def test_end_labels_are_spread_at_least_a_gap_apart_in_order():
    y = np.array([5.0, 0.0, 0.5, 0.6, 9.0])
    placed = plots._spread_labels(y, 1.0)
    order = np.argsort(y, kind="stable")
    assert (np.diff(placed[order]) >= 1.0 - 1e-12).all()
    assert placed[0] == 5.0 and placed[4] == 9.0  # alone: not moved
    assert placed[[1, 2, 3]].mean() == pytest.approx(y[[1, 2, 3]].mean())  # a stack, centred


def test_occupancy_heatmap_places_cells_in_metres():
    steps = pd.DataFrame({"participant": "p", "group": "g", "phase": "test", "block": 1,
                          "x": [-0.265, -0.265, -0.300], "y": [0.251, 0.251, 0.200]})
    grid = occupancy(steps)
    ax = plots.occupancy_heatmap(grid, goal=(-0.265, 0.251), colorbar=True)
    image = ax.images[0]
    values = image.get_array()
    assert values.max() == pytest.approx(2 / 3)
    left, _, bottom, _ = image.get_extent()
    assert left == pytest.approx(-0.359) and bottom == pytest.approx(0.160)
    # the cell holding two of three steps is the goal's cell
    iy, ix = np.unravel_index(np.argmax(values), values.shape)
    assert left + 0.01 * ix <= -0.265 < left + 0.01 * (ix + 1)
    assert bottom + 0.01 * iy <= 0.251 < bottom + 0.01 * (iy + 1)
    assert len(ax.figure.axes) == 2  # the colour bar
