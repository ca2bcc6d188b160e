"""Objective measures of the co-learning game, per game and per block.

All functions take the tidy ``games`` or ``steps`` table of a :class:`~hrcstats.study.Study`
(columns in :mod:`hrcstats.columns`) and return tidy DataFrames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
import pandas as pd

from hrcstats.columns import BLOCK_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.machine import format_size

__all__ = [
    "AGENT_COLUMNS",
    "MAX_GRID_CELLS",
    "WALL_MARGIN_M",
    "WORKSPACE",
    "DistanceNormalization",
    "agent_behaviour",
    "block_measures",
    "grid_shape",
    "group_summary",
    "interaction_time",
    "normalized_distance",
    "occupancy",
]

DistanceNormalization = Literal["max_game", "block_max", "run_max"]
"""How travelled distance is normalised by duration.

``"max_game"``
    distance x duration / maximum game duration (the design's ``max_game_s``, 30 s). Comparable
    across blocks, participants and studies; the default.
``"block_max"``
    distance x duration / longest game of the participant's block, as the original
    ``statistics.py`` (and so the thesis's robust ANOVA, Table 6.4) did.
``"run_max"``
    distance x duration / longest game of the participant's phase file, as the original plots
    (``datanalysis.py``, Figure 6.7) did.
"""

WORKSPACE: dict[str, tuple[float, float]] = {"x": (-0.359, -0.179), "y": (0.160, 0.340)}
"""The square the end effector moves in, in metres in the robot base frame (real logs)."""

_BLOCK_KEYS = ["participant", "group", "phase", "block", "block_label"]


def _require(data: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    missing = [c for c in columns if c not in data.columns]
    if missing:
        raise DesignError(
            f"{what} needs the columns {missing}, which the table lacks; its columns are "
            f"{list(data.columns)}. Pass the games or steps table of a Study."
        )


def normalized_distance(
    games: pd.DataFrame, *, by: DistanceNormalization = "max_game", max_game_s: float = 30.0
) -> pd.Series:
    """Travelled distance weighted by the game's share of the longest duration.

    Parameters
    ----------
    games
        The games table (``participant, phase, block, duration_s, distance_m``).
    by
        ``"max_game"``, ``"block_max"`` or ``"run_max"``; see :data:`DistanceNormalization`.
    max_game_s
        The maximum game duration, used by ``"max_game"``.

    Returns
    -------
    pandas.Series
        ``distance_m * duration_s / reference_duration``, aligned with ``games``.

    Notes
    -----
    A fast, direct game has a small value; a long wandering one a large value. The original
    scripts used ``"block_max"`` for the statistics and ``"run_max"`` for the plots; the two
    differ in the third decimal.
    """
    _require(games, ["participant", "phase", "block", "duration_s", "distance_m"],
             "normalized_distance")
    if by == "max_game":
        if not max_game_s > 0:
            raise DesignError(f"max_game_s must be positive, got {max_game_s!r}")
        reference = pd.Series(float(max_game_s), index=games.index)
    elif by == "block_max":
        reference = games.groupby(["participant", "phase", "block"], observed=True)[
            "duration_s"
        ].transform("max")
    elif by == "run_max":
        reference = games.groupby(["participant", "phase"], observed=True)["duration_s"].transform(
            "max"
        )
    else:
        raise DesignError(
            f"by={by!r} is not a distance normalisation; use 'max_game', 'block_max' or 'run_max'"
        )
    return (games["distance_m"] * games["duration_s"] / reference).rename("normalized_distance")


def block_measures(games: pd.DataFrame) -> pd.DataFrame:
    """One row per participant, phase and block: wins, mean score, distance, interaction time.

    Parameters
    ----------
    games
        The games table of a study (any subset of phases or participants).

    Returns
    -------
    pandas.DataFrame
        Columns ``participant, group, phase, block, block_label, n_games, wins, mean_score,
        mean_steps, mean_duration_s, mean_distance_m, mean_normalized_distance,
        interaction_min`` (sum of the block's game durations in minutes), sorted by
        participant, phase (test first) and block.
    """
    _require(games, [*_BLOCK_KEYS, "outcome", "score", "steps", "duration_s", "distance_m",
                     "normalized_distance"], "block_measures")
    grouped = games.assign(win=games["outcome"].eq("win")).groupby(
        _BLOCK_KEYS, observed=True, sort=False
    )
    table = grouped.agg(
        n_games=("game", "size"),
        wins=("win", "sum"),
        mean_score=("score", "mean"),
        mean_steps=("steps", "mean"),
        mean_duration_s=("duration_s", "mean"),
        mean_distance_m=("distance_m", "mean"),
        mean_normalized_distance=("normalized_distance", "mean"),
        interaction_min=("duration_s", "sum"),
    ).reset_index()
    table["interaction_min"] /= 60.0
    table["wins"] = table["wins"].astype(np.int64)
    table["n_games"] = table["n_games"].astype(np.int64)
    phase_order = table["phase"].map({"test": 0, "train": 1})
    table = table.assign(_p=phase_order).sort_values(
        ["participant", "_p", "block"], kind="stable"
    ).drop(columns="_p")
    return table.reset_index(drop=True)[list(BLOCK_COLUMNS)]


WALL_MARGIN_M = 0.005
"""How close to a wall of the agent's axis (x) the end effector counts as *at the wall*, in
metres: an agent that keeps accelerating into a wall holds the end effector there (the game
stops the axis 10 ms of travel before it)."""

AGENT_COLUMNS = ("participant", "group", "phase", "block", "n_steps", "agent_entropy",
                 "agent_repeat", "agent_at_wall")
"""The columns of :func:`agent_behaviour`."""


def agent_behaviour(steps: pd.DataFrame, x_range: tuple[float, float], *,
                    wall_margin_m: float = WALL_MARGIN_M) -> pd.DataFrame:
    """What the agent did, per participant, phase and block, from the step rows of the logs.

    Parameters
    ----------
    steps
        The steps table of a study (any subset of phases or participants; ROS logs and MCAP
        bags give the same table).
    x_range
        The workspace on the agent's axis, ``(x_min, x_max)`` in metres (the design's
        ``workspace[0]``).
    wall_margin_m
        Distance from a wall within which a step counts as at the wall.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`AGENT_COLUMNS`: ``n_steps`` (the block's step rows), ``agent_entropy``
        (the entropy, in nats, of the block's frequencies of the agent's actions: ln 3 = 1.099
        for actions used equally often, 0 for one action only), ``agent_repeat`` (the share of
        steps, after each game's first, whose action is the previous step's: 1/3 for a
        uniformly random agent) and ``agent_at_wall`` (the share of steps with the end effector
        within ``wall_margin_m`` of a wall of the agent's axis), sorted by participant, phase
        (test first) and block. Participants without step rows have no rows.

    Notes
    -----
    The frequencies describe the actions the agent took, not its policy: an agent that chooses
    well by state can use all three actions equally often. A stochastic policy near its
    maximum entropy (ln 3) repeats its action with probability near 1/3 and leaves little of
    the team's result to the agent.
    """
    _require(steps, ["participant", "group", "phase", "block", "game", "step", "x",
                     "agent_action"], "agent_behaviour")
    lo, hi = x_range
    if not lo < hi:
        raise DesignError(f"agent_behaviour: the agent's axis {x_range} is not (min, max)")
    keys = ["participant", "group", "phase", "block"]
    if steps.empty:
        return pd.DataFrame({c: pd.Series(dtype=steps[c].dtype if c in steps else float)
                             for c in AGENT_COLUMNS})
    s = steps.sort_values(["participant", "phase", "game", "step"], kind="stable")
    action = s["agent_action"].to_numpy()
    same_game = np.r_[False, (s["participant"].to_numpy()[1:] == s["participant"].to_numpy()[:-1])
                      & (s["phase"].to_numpy()[1:] == s["phase"].to_numpy()[:-1])
                      & (s["game"].to_numpy()[1:] == s["game"].to_numpy()[:-1])]
    repeat = np.where(same_game, np.r_[False, action[1:] == action[:-1]], np.nan)
    x = s["x"].to_numpy(dtype=float)
    s = s.assign(_repeat=repeat, _wall=(x < lo + wall_margin_m) | (x > hi - wall_margin_m))
    grouped = s.groupby(keys, observed=True, sort=False)
    table = grouped.agg(n_steps=("step", "size"), agent_repeat=("_repeat", "mean"),
                        agent_at_wall=("_wall", "mean")).reset_index()
    counts = s.groupby([*keys, "agent_action"], observed=True, sort=False).size()
    p = counts / counts.groupby(level=list(range(len(keys))), observed=True).transform("sum")
    entropy = (-(p * np.log(p))).groupby(level=list(range(len(keys))), observed=True).sum()
    table = table.merge(entropy.rename("agent_entropy").reset_index(), on=keys, how="left")
    table["n_steps"] = table["n_steps"].astype(np.int64)
    table = table.assign(_p=table["phase"].map({"test": 0, "train": 1})).sort_values(
        ["participant", "_p", "block"], kind="stable").drop(columns="_p")
    return table.reset_index(drop=True)[list(AGENT_COLUMNS)]


def interaction_time(games: pd.DataFrame, *, phase: str | None = "test") -> pd.DataFrame:
    """Total interaction time per participant, in minutes.

    Parameters
    ----------
    games
        The games table.
    phase
        ``"test"`` (the thesis's measure: the sum of the test games' durations), ``"train"``,
        or ``None`` for all games.

    Returns
    -------
    pandas.DataFrame
        Columns ``participant, group, n_games, interaction_min``.
    """
    _require(games, ["participant", "group", "phase", "duration_s"], "interaction_time")
    subset = games if phase is None else games[games["phase"] == phase]
    table = subset.groupby(["participant", "group"], observed=True, sort=True).agg(
        n_games=("duration_s", "size"), interaction_min=("duration_s", "sum")
    )
    table["interaction_min"] /= 60.0
    return table.reset_index()


def group_summary(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str = "group",
    order: Sequence[str] = (),
    ddof: int = 1,
) -> pd.DataFrame:
    """Mean and standard deviation of ``dv`` per group, saying which SD it is.

    Parameters
    ----------
    data
        One row per participant (for example from :func:`interaction_time`).
    dv
        The column to summarise.
    between
        The grouping column.
    order
        Group order for the rows (default: sorted).
    ddof
        1 for the sample SD (divisor n - 1, what statistics packages report), 0 for the
        population SD (divisor n, what the thesis printed for interaction times).

    Returns
    -------
    pandas.DataFrame
        Columns ``group, n, mean, sd, sd_kind, min, max`` (``sd_kind`` is ``"sample (n-1)"``
        or ``"population (n)"``).
    """
    _require(data, [dv, between], "group_summary")
    if ddof not in (0, 1):
        raise DesignError(f"ddof must be 0 (population SD) or 1 (sample SD), got {ddof!r}")
    stats = data.groupby(between, observed=True)[dv].agg(
        n="size", mean="mean", sd=lambda s: s.std(ddof=ddof), min="min", max="max"
    )
    if order:
        unknown = [g for g in order if g not in stats.index]
        if unknown:
            raise DesignError(f"groups {unknown} in order= have no rows in the data")
        stats = stats.loc[list(order)]
    stats.insert(3, "sd_kind", "sample (n-1)" if ddof == 1 else "population (n)")
    return stats.rename_axis("group").reset_index()


MAX_GRID_CELLS = 250_000
"""Most cells an occupancy grid may have (500 x 500; the 1 cm default has 19 x 19 over the
game's workspace): each cell is one row of :func:`occupancy`'s table."""


def grid_shape(workspace: dict[str, tuple[float, float]], cell_m: float) -> tuple[int, int]:
    """Cells along x and y of an occupancy grid with cells of ``cell_m`` over ``workspace``.

    Raises
    ------
    DesignError
        ``cell_m`` is not positive, or the grid would have more than :data:`MAX_GRID_CELLS`
        cells (the message gives its size and the smallest cell that fits).

    Examples
    --------
    >>> grid_shape({"x": (-0.356, -0.174), "y": (0.162, 0.343)}, 0.01)
    (19, 19)
    """
    if not (isinstance(cell_m, int | float) and math.isfinite(cell_m) and cell_m > 0):
        raise DesignError(f"cell_m must be a positive number of metres, got {cell_m!r}")
    width = workspace["x"][1] - workspace["x"][0]
    height = workspace["y"][1] - workspace["y"][0]
    nx, ny = (max(1, math.ceil(round(span / cell_m, 9))) for span in (width, height))
    if nx * ny > MAX_GRID_CELLS:
        smallest = math.sqrt(width * height / MAX_GRID_CELLS)
        raise DesignError(
            f"cell_m = {cell_m:g} needs a grid of {nx:,} x {ny:,} = {nx * ny:,} cells "
            f"({format_size(nx * ny * 8)} for its counts alone); at most {MAX_GRID_CELLS:,} cells "
            f"are drawn: choose cell_m >= {smallest:.2g} m for this workspace"
        )
    return nx, ny



def occupancy(
    steps: pd.DataFrame,
    *,
    by: Sequence[str] = ("participant", "group", "phase", "block"),
    cell_m: float = 0.01,
    workspace: dict[str, tuple[float, float]] | None = None,
    bins: int | None = None,
) -> pd.DataFrame:
    """Where the end effector spent its time: an occupancy grid per block.

    Each step row is one 200 ms decision; its start position is counted once.

    Parameters
    ----------
    steps
        The steps table (``x, y`` plus the ``by`` columns).
    by
        Columns that define one grid (default: one per participant, phase and block). Pass
        ``("group", "phase", "block")`` to pool a group.
    cell_m
        Cell size in metres on a grid over ``workspace`` (default 1 cm, as the thesis states);
        at most :data:`MAX_GRID_CELLS` cells (:func:`grid_shape`).
    workspace
        ``{"x": (low, high), "y": (low, high)}``; default :data:`WORKSPACE`. Positions outside
        are counted in the nearest edge cell.
    bins
        If given, reproduce the original scripts instead: ``numpy.histogram2d(x, y, bins=bins)``
        over each grid's own data range (the thesis code used 50). ``cell_m`` and
        ``workspace`` are then ignored.

    Returns
    -------
    pandas.DataFrame
        One row per grid and cell: the ``by`` columns, ``ix, iy`` (cell indices), ``x, y``
        (cell centres), ``count`` (steps in the cell) and ``fraction`` (count / steps of the
        grid, so each grid sums to 1).
    """
    by = list(by)
    _require(steps, [*by, "x", "y"], "occupancy")
    if steps.empty:
        return pd.DataFrame(columns=[*by, "ix", "iy", "x", "y", "count", "fraction"])
    frames = []
    if bins is None:
        ws = WORKSPACE if workspace is None else workspace
        grid_shape(ws, cell_m)
        x_edges = _edges(ws["x"], cell_m)
        y_edges = _edges(ws["y"], cell_m)
    for key, part in steps.groupby(by, observed=True, sort=True):
        x = part["x"].to_numpy()
        y = part["y"].to_numpy()
        if bins is None:
            ix = np.clip(np.searchsorted(x_edges, x, side="right") - 1, 0, len(x_edges) - 2)
            iy = np.clip(np.searchsorted(y_edges, y, side="right") - 1, 0, len(y_edges) - 2)
            counts = np.zeros((len(x_edges) - 1, len(y_edges) - 1), dtype=np.int64)
            np.add.at(counts, (ix, iy), 1)
            xe, ye = x_edges, y_edges
        else:
            hist, xe, ye = np.histogram2d(x, y, bins=bins)
            counts = hist.astype(np.int64)
        gx, gy = np.meshgrid(np.arange(counts.shape[0]), np.arange(counts.shape[1]), indexing="ij")
        frame = pd.DataFrame(
            {
                "ix": gx.ravel(),
                "iy": gy.ravel(),
                "x": ((xe[:-1] + xe[1:]) / 2)[gx.ravel()],
                "y": ((ye[:-1] + ye[1:]) / 2)[gy.ravel()],
                "count": counts.ravel(),
                "fraction": counts.ravel() / counts.sum(),
            }
        )
        for name, value in zip(by, key if isinstance(key, tuple) else (key,), strict=True):
            frame.insert(len(frame.columns) - 6, name, value)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def _edges(bounds: tuple[float, float], cell: float) -> np.ndarray:
    low, high = bounds
    n = max(1, int(np.ceil(round((high - low) / cell, 9))))
    return low + cell * np.arange(n + 1)
