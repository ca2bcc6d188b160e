"""Axes-level plots of a co-learning study (seaborn's convention).

Every function takes a tidy table and column names, draws on ``ax`` (default: the current Axes)
and returns the Axes; ``**kwargs`` go to exactly one matplotlib call, named in the docstring.
Nothing here calls ``plt.show()`` or saves a file: :mod:`hrcstats.report` does that.

Examples
--------
>>> import matplotlib
>>> matplotlib.use("Agg")
>>> from hrcstats import load_study
>>> from hrcstats.datasets import example_study_path
>>> from hrcstats.measures import block_measures
>>> study = load_study(example_study_path())
>>> blocks = block_measures(study.games[study.games["phase"] == "test"])
>>> ax = learning_curve(blocks, dv="mean_score", hue_order=study.groups)
>>> [t.get_text() for t in ax.get_legend().get_texts()]
['NoTL', 'TL']
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.colors import Colormap

from hrcstats.errors import DesignError

__all__ = [
    "PALETTE",
    "REFERENCE_COLOR",
    "group_colors",
    "group_points",
    "learning_curve",
    "occupancy_heatmap",
    "participant_curves",
    "profile_points",
]

PALETTE: tuple[str, ...] = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")
"""Okabe-Ito colours (readable by colour-blind readers and in greyscale print), in group order."""

REFERENCE_COLOR = "#000000"
"""Colour of reference teams (the expert)."""

ErrorKind = Literal["sd", "se", "none"]


def group_colors(groups: Sequence[str]) -> dict[str, str]:
    """A colour per group, in display order (the first group gets the first colour)."""
    return {g: PALETTE[i % len(PALETTE)] for i, g in enumerate(groups)}


def _require(data: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    missing = [c for c in columns if c not in data.columns]
    if missing:
        raise DesignError(
            f"{what} needs the columns {missing}; the table has {list(data.columns)}"
        )


def _order(data: pd.DataFrame, column: str, order: Sequence[str]) -> list[str]:
    present = list(dict.fromkeys(data[column].astype(str)))
    if not order:
        return sorted(present)
    return [g for g in order if g in present] + sorted(set(present) - set(order))


def _spread(values: pd.core.groupby.SeriesGroupBy, err: ErrorKind) -> pd.Series:
    if err == "sd":
        return values.std(ddof=1)
    if err == "se":
        return values.std(ddof=1) / np.sqrt(values.count())
    if err == "none":
        return values.mean() * 0.0
    raise DesignError(f"err={err!r} is not one of 'sd', 'se', 'none'")


def _block_ticks(ax: Axes, data: pd.DataFrame, x: str, labels: str | None,
                 right: float = 0.5) -> None:
    """Block ticks with their labels, and half a block of room on the left (so that the first
    label, "Baseline", stays clear of the y tick labels) and ``right`` blocks on the right."""
    if labels is not None and labels in data.columns:
        ticks = data[[x, labels]].drop_duplicates(x).sort_values(x)
        ax.set_xticks(ticks[x].to_numpy(dtype=float), ticks[labels].astype(str).tolist())
    else:
        ax.set_xticks(np.sort(data[x].unique()).astype(float))
    values = data[x].to_numpy(dtype=float)
    if len(values):
        ax.set_xlim(values.min() - 0.5, values.max() + right)


def _spread_labels(y: np.ndarray, gap: float) -> np.ndarray:
    """Label heights near ``y`` that are at least ``gap`` apart and keep the order of ``y``:
    labels closer than ``gap`` form a stack centred on the mean of their points, and stacks
    that then come closer than ``gap`` merge, until none do."""
    order = np.argsort(y, kind="stable")
    ys = y[order].astype(float)
    stacks = [[k] for k in range(len(ys))]  # indices into ys, in order

    def placed(stack: list[int]) -> np.ndarray:
        return ys[stack].mean() + (np.arange(len(stack)) - (len(stack) - 1) / 2) * gap

    merged = True
    while merged:
        merged = False
        for s in range(len(stacks) - 1):
            if placed(stacks[s + 1])[0] - placed(stacks[s])[-1] < gap - 1e-9:
                stacks[s:s + 2] = [stacks[s] + stacks[s + 1]]
                merged = True
                break
    out = np.empty(len(ys))
    for stack in stacks:
        out[order[stack]] = placed(stack)
    return out


_END_LABEL_PT = 7.0
"""Size of the participant ids at the ends of the lines."""


def _annotate_ends(ax: Axes, ends: list[tuple[str, float, float, str]], values: np.ndarray
                   ) -> None:
    """Write each id at the end of its line, the ids moved apart vertically so that none
    overlaps another (a thin line joins an id that had to move to its point). The y scale is
    fixed first (a caller drawing several panels on one scale fixes it before)."""
    if ax.get_autoscaley_on():  # the caller has not fixed the scale: fix it now
        finite = values[np.isfinite(values)]
        lo, hi = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
        pad = 0.06 * ((hi - lo) or 1.0)
        ax.set_ylim(lo - pad, hi + pad)
    y0, y1 = ax.get_ylim()
    # the axes' height in points as laid out now; the layout engine shrinks it a little, so
    # the gap asks for 1.4 label heights
    fig = ax.figure
    height_pt = ax.bbox.height * 72 / fig.dpi if fig is not None else 200.0
    gap = 1.4 * _END_LABEL_PT * abs(y1 - y0) / max(height_pt * 0.85, 1.0)
    placed = _spread_labels(np.array([e[2] for e in ends]), gap)
    for (pid, x_end, y_end, c), y_label in zip(ends, placed, strict=True):
        moved = abs(y_label - y_end) > gap / 4
        ax.annotate(pid, (x_end, y_end), xytext=(x_end + 0.12, y_label), textcoords="data",
                    fontsize=_END_LABEL_PT, va="center", color=c, annotation_clip=False,
                    arrowprops={"arrowstyle": "-", "color": c, "linewidth": 0.5,
                                "shrinkA": 0, "shrinkB": 0} if moved else None)


def learning_curve(
    data: pd.DataFrame,
    *,
    dv: str,
    x: str = "block",
    hue: str = "group",
    hue_order: Sequence[str] = (),
    reference: pd.DataFrame | None = None,
    err: ErrorKind = "sd",
    labels: str | None = "block_label",
    colors: Mapping[str, str] | None = None,
    ax: Axes | None = None,
    **kwargs: Any,
) -> Axes:
    """Mean of ``dv`` per ``x`` for each ``hue`` level, with a shaded ± SD band.

    Parameters
    ----------
    data
        One row per participant and block (for example :func:`hrcstats.measures.block_measures`).
    dv
        The column to plot (``"wins"``, ``"mean_score"``, ``"mean_normalized_distance"``).
    x
        The block column.
    hue
        The grouping column; one line per level.
    hue_order
        Display order of the groups (default: sorted).
    reference
        Rows of reference teams (the expert) in the same layout; each ``hue`` level is drawn as
        one black dashed line without a band.
    err
        The band: ``"sd"`` (sample SD), ``"se"`` or ``"none"``.
    labels
        Column with the tick labels of ``x`` (``"Baseline", "2", ...``), or None for numbers.
    colors
        Colour per group (default :func:`group_colors`).
    ax
        Axes to draw on.
    **kwargs
        Passed to :meth:`matplotlib.axes.Axes.plot` for the group lines.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _require(data, [dv, x, hue], "learning_curve")
    ax = plt.gca() if ax is None else ax
    groups = _order(data, hue, hue_order)
    colors = dict(colors) if colors else group_colors(groups)
    for g in groups:
        part = data[data[hue].astype(str) == g].groupby(x, sort=True)[dv]
        mean = part.mean()
        spread = _spread(part, err)
        color = colors.get(g, PALETTE[len(colors) % len(PALETTE)])
        ax.plot(mean.index, mean.to_numpy(), marker="o", color=color, label=f"{g}", **kwargs)
        if err != "none":
            lo = (mean - spread.fillna(0)).to_numpy()
            hi = (mean + spread.fillna(0)).to_numpy()
            ax.fill_between(mean.index, lo, hi, color=color, alpha=0.15, linewidth=0)
    if reference is not None and len(reference):
        _require(reference, [dv, x, hue], "learning_curve(reference=...)")
        styles = ["--", ":", "-."]
        for i, (team, part) in enumerate(reference.groupby(hue, sort=True)):
            mean = part.groupby(x, sort=True)[dv].mean()
            ax.plot(mean.index, mean.to_numpy(), linestyle=styles[i % 3], marker="s",
                    color=REFERENCE_COLOR, label=f"{team} (reference)")
    _block_ticks(ax, pd.concat([data, reference]) if reference is not None else data, x, labels)
    ax.set_xlabel("Test block")
    ax.set_ylabel(dv)
    ax.grid(True, alpha=0.3)
    ax.legend(frameon=False)
    return ax


def participant_curves(
    data: pd.DataFrame,
    *,
    dv: str,
    x: str = "block",
    participant: str = "participant",
    reference: pd.DataFrame | None = None,
    labels: str | None = "block_label",
    color: str | None = None,
    annotate: bool = True,
    ax: Axes | None = None,
    **kwargs: Any,
) -> Axes:
    """One line per participant (thesis Figure 6.13), optionally with the reference team.

    Parameters
    ----------
    data
        One row per participant and block (usually one group's rows).
    dv
        The column to plot.
    x
        The block column.
    participant
        The participant column; one line each.
    reference
        Reference team rows, drawn as a thick black dashed line.
    labels
        Column with the block tick labels, or None.
    color
        Colour of the participant lines (default: one palette colour each).
    annotate
        Write each participant's id at the end of its line.
    ax
        Axes to draw on.
    **kwargs
        Passed to :meth:`matplotlib.axes.Axes.plot` for the participant lines.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _require(data, [dv, x, participant], "participant_curves")
    ax = plt.gca() if ax is None else ax
    ids = _order(data, participant, ())
    ends: list[tuple[str, float, float, str]] = []
    for i, pid in enumerate(ids):
        part = data[data[participant].astype(str) == pid].sort_values(x)
        line_color = color or PALETTE[i % len(PALETTE)]
        ax.plot(part[x].to_numpy(), part[dv].to_numpy(), marker=".", color=line_color,
                alpha=0.8, label=pid, **kwargs)
        if annotate and len(part):
            ends.append((pid, float(part[x].iloc[-1]), float(part[dv].iloc[-1]), line_color))
    if reference is not None and len(reference):
        for team, part in reference.groupby(participant, sort=True):
            part = part.sort_values(x)
            ax.plot(part[x].to_numpy(), part[dv].to_numpy(), linestyle="--", linewidth=2,
                    color=REFERENCE_COLOR, label=f"{team} (reference)")
    if ends:
        values = data[dv].to_numpy(dtype=float)
        if reference is not None and len(reference):
            values = np.concatenate([values, reference[dv].to_numpy(dtype=float)])
        _annotate_ends(ax, ends, values)
    _block_ticks(ax, pd.concat([data, reference]) if reference is not None else data, x, labels,
                 right=0.9 if annotate else 0.5)
    ax.set_xlabel("Test block")
    ax.set_ylabel(dv)
    ax.grid(True, alpha=0.3)
    return ax


def group_points(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str = "group",
    order: Sequence[str] = (),
    colors: Mapping[str, str] | None = None,
    ax: Axes | None = None,
    **kwargs: Any,
) -> Axes:
    """Each participant's value as a point over a box per group (median, quartiles, whiskers to
    the furthest value within 1.5 IQR), all groups in one panel.

    Points are spread horizontally by a fixed, deterministic offset (no random jitter).

    Parameters
    ----------
    data
        One row per participant.
    dv
        The column to plot.
    between
        The grouping column.
    order
        Display order of the groups.
    colors
        Colour per group.
    ax
        Axes to draw on.
    **kwargs
        Passed to :meth:`matplotlib.axes.Axes.scatter`.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _require(data, [dv, between], "group_points")
    ax = plt.gca() if ax is None else ax
    groups = _order(data, between, order)
    colors = dict(colors) if colors else group_colors(groups)
    for i, g in enumerate(groups):
        values = data.loc[data[between].astype(str) == g, dv].to_numpy(dtype=float)
        _box_and_points(ax, values[np.isfinite(values)], i, 0.5,
                        colors.get(g, PALETTE[i % len(PALETTE)]), **kwargs)
    ax.set_xticks(range(len(groups)), groups)
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylabel(dv)
    ax.grid(True, axis="y", alpha=0.3)
    return ax


def _box_and_points(ax: Axes, values: np.ndarray, position: float, width: float, color: str,
                    *, horizontal: bool = False, **kwargs: Any) -> None:
    """A box of ``values`` at ``position`` (median, quartiles, whiskers to the furthest value
    within 1.5 IQR; no outlier marks, since every value is drawn) and the values as points over
    it, spread over the box's width in the order of their values (deterministic)."""
    if not len(values):
        return
    grey = "#333333"
    ax.boxplot(values, positions=[position], widths=width * 0.8, showfliers=False,
               patch_artist=True, manage_ticks=False, zorder=2,
               boxprops={"facecolor": "none", "edgecolor": grey, "linewidth": 0.8},
               medianprops={"color": grey, "linewidth": 1.2},
               whiskerprops={"color": grey, "linewidth": 0.8},
               capprops={"color": grey, "linewidth": 0.8},
               **_BOX_ORIENTATION[horizontal])
    order = np.argsort(values, kind="stable")
    offsets = np.zeros(len(values))
    if len(values) > 1:
        offsets[order] = np.linspace(-width * 0.3, width * 0.3, len(values))
    options = {"s": 14, "alpha": 0.85, "linewidths": 0, **kwargs}
    across = position + offsets
    ax.scatter(*((values, across) if horizontal else (across, values)), color=color, zorder=3,
               **options)


_BOX_ORIENTATION: dict[bool, dict[str, Any]] = (
    {False: {"orientation": "vertical"}, True: {"orientation": "horizontal"}}
    if "orientation" in inspect.signature(Axes.boxplot).parameters  # matplotlib >= 3.10
    else {False: {"vert": True}, True: {"vert": False}})
"""How :meth:`matplotlib.axes.Axes.boxplot` is told its orientation (``vert`` is deprecated
since matplotlib 3.10)."""


def profile_points(
    data: pd.DataFrame,
    *,
    dv: str = "score",
    category: str = "subscale",
    hue: str = "group",
    order: Sequence[str] = (),
    hue_order: Sequence[str] = (),
    colors: Mapping[str, str] | None = None,
    horizontal: bool | None = None,
    ax: Axes | None = None,
    **kwargs: Any,
) -> Axes:
    """Every participant's ``dv`` per ``category`` (the subscales), the groups side by side in
    each cluster: points over a box (median, quartiles, whiskers to 1.5 IQR) per group, as
    Weissgerber et al. (2015) ask of small samples in place of bars of means (the thesis's
    Figures 6.1-6.4, 6.10 drew bars).

    Parameters
    ----------
    data
        One row per participant and category (for example ``Study.scores`` of one instrument).
    dv
        The column to plot.
    category
        One cluster per level (the subscales).
    hue
        One box per group within a cluster.
    order, hue_order
        Display orders (default: order of appearance for categories, sorted for groups).
    colors
        Colour per group.
    horizontal
        Categories down the y axis, top to bottom, with their labels written horizontally
        (default: when there are more than 5, whose labels would not fit side by side).
    ax
        Axes to draw on.
    **kwargs
        Passed to :meth:`matplotlib.axes.Axes.scatter` for the points.

    Returns
    -------
    matplotlib.axes.Axes
    """
    from matplotlib.lines import Line2D

    _require(data, [dv, category, hue], "profile_points")
    ax = plt.gca() if ax is None else ax
    cats = list(order) if order else list(dict.fromkeys(data[category].astype(str)))
    groups = _order(data, hue, hue_order)
    colors = dict(colors) if colors else group_colors(groups)
    width = 0.8 / max(1, len(groups))
    cat_values = data[category].astype(str)
    group_values = data[hue].astype(str)
    horizontal = len(cats) > 5 if horizontal is None else horizontal
    for j, g in enumerate(groups):
        color = colors.get(g, PALETTE[j % len(PALETTE)])
        for k, c in enumerate(cats):
            values = data.loc[(group_values == g) & (cat_values == c), dv].to_numpy(dtype=float)
            _box_and_points(ax, values[np.isfinite(values)], k - 0.4 + width * (j + 0.5), width,
                            color, horizontal=horizontal, **kwargs)
    if horizontal:
        ax.set_yticks(range(len(cats)), cats)
        ax.set_ylim(len(cats) - 0.4, -0.6)  # the first category on top
        ax.set_xlabel(dv)
        ax.grid(True, axis="x", alpha=0.3)
    else:
        ax.set_xticks(range(len(cats)), cats)
        ax.set_xlim(-0.6, len(cats) - 0.4)
        ax.set_ylabel(dv)
        ax.grid(True, axis="y", alpha=0.3)
    if len(groups) > 1:
        ax.legend(handles=[Line2D([], [], marker="o", linestyle="none", color=colors.get(g),
                                  label=g) for g in groups], frameon=False)
    return ax


def occupancy_heatmap(
    grid: pd.DataFrame,
    *,
    value: str = "fraction",
    vmax: float | None = None,
    goal: tuple[float, float] | None = None,
    cmap: str | Colormap = "viridis",
    colorbar: bool = False,
    ax: Axes | None = None,
    **kwargs: Any,
) -> Axes:
    """One occupancy grid (from :func:`hrcstats.measures.occupancy`) as a heatmap in metres.

    Parameters
    ----------
    grid
        The rows of one grid: ``ix, iy, x, y`` and ``value``.
    value
        The column to colour by (``"fraction"``: the share of the block's steps in the cell).
    vmax
        Upper end of the colour scale (default: the grid's maximum); pass one value to make
        several panels comparable.
    goal
        ``(x, y)`` of the goal, marked with a white ring.
    cmap
        The colour map.
    colorbar
        Draw a colour bar beside the Axes.
    ax
        Axes to draw on.
    **kwargs
        Passed to :meth:`matplotlib.axes.Axes.imshow`.

    Returns
    -------
    matplotlib.axes.Axes
    """
    _require(grid, ["ix", "iy", "x", "y", value], "occupancy_heatmap")
    ax = plt.gca() if ax is None else ax
    nx = int(grid["ix"].max()) + 1
    ny = int(grid["iy"].max()) + 1
    values = np.zeros((nx, ny))
    values[grid["ix"].to_numpy(), grid["iy"].to_numpy()] = grid[value].to_numpy(dtype=float)
    xc = np.sort(grid["x"].unique())
    yc = np.sort(grid["y"].unique())
    x_edges = _centres_to_edges(xc)
    y_edges = _centres_to_edges(yc)
    mesh = ax.imshow(values.T, origin="lower", cmap=cmap, vmin=0.0,
                     vmax=vmax if vmax is not None else max(values.max(), 1e-12),
                     extent=(x_edges[0], x_edges[-1], y_edges[0], y_edges[-1]),
                     interpolation="nearest", aspect="equal", **kwargs)
    if goal is not None:
        ax.plot([goal[0]], [goal[1]], marker="o", markersize=9, markerfacecolor="none",
                markeredgecolor="white", markeredgewidth=1.5)
    ax.set_xlabel("x (m), agent axis")
    ax.set_ylabel("y (m), human axis")
    if colorbar:
        ax.figure.colorbar(mesh, ax=ax, label=value)
    return ax


def _centres_to_edges(centres: np.ndarray) -> np.ndarray:
    if len(centres) == 1:
        return np.array([centres[0] - 0.005, centres[0] + 0.005])
    step = np.diff(centres)
    return np.concatenate([[centres[0] - step[0] / 2], centres[:-1] + step / 2,
                           [centres[-1] + step[-1] / 2]])
