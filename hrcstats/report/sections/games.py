"""Sections about the games: ``interaction_time``, ``learning_curves``, ``distance`` and
``heatmaps`` (the objective measures of :mod:`hrcstats.measures`)."""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Sequence

import pandas as pd
from markupsafe import Markup
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from hrcstats import plots
from hrcstats.errors import DesignError
from hrcstats.measures import group_summary, occupancy
from hrcstats.report.figures import COLUMN_WIDTH_IN, PAGE_HEIGHT_IN, PAGE_WIDTH_IN
from hrcstats.report.formatting import fmt_mean_sd, fmt_num, fmt_range, sd_note
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.options import (
    DistanceOptions,
    HeatmapsOptions,
    InteractionTimeOptions,
    LearningCurvesOptions,
)
from hrcstats.report.views import Cell, Section, TableView, integer, num, text

__all__ = ["curve_table", "distance", "dv_label", "heatmaps", "interaction_time",
           "learning_curves"]

_DV_LABELS = {
    "wins": "Wins (of 10 games)",
    "mean_score": "Mean score",
    "mean_normalized_distance": "Normalised distance (m)",
    "interaction_min": "Interaction time (min)",
}


def dv_label(dv: str) -> str:
    """How a block measure is named on axes and in headers."""
    return _DV_LABELS.get(dv, dv.replace("_", " ").capitalize())


def interaction_time(run: ReportRun, opts: InteractionTimeOptions, title: str) -> Section:
    """Total interaction time in the test games per participant and group (both SDs)."""
    inp = run.inputs
    if inp.test_games.empty:
        return Section("interaction_time", title or "Interaction time",
                       note="No test games in this study.")
    per, ref = inp.interaction, inp.ref_interaction
    present = [g for g in inp.groups if g in set(per["group"])]
    rows, raw = [], []
    if present:
        sample = group_summary(per, dv="interaction_min", order=present, ddof=1)
        population = group_summary(per, dv="interaction_min", order=present, ddof=0)
        for s, p in zip(sample.itertuples(index=False), population.itertuples(index=False),
                        strict=True):
            rows.append((text(s.group), integer(s.n), num(s.mean), num(s.sd), num(p.sd),
                         text(fmt_range(s.min, s.max, 1))))
            raw.append({"group": s.group, "n": s.n, "mean_min": s.mean, "sd_sample": s.sd,
                        "sd_population": p.sd, "min": s.min, "max": s.max})
    for _, r in ref.iterrows():
        rows.append((text(f"{r['participant']} (reference)"), integer(1),
                     num(r["interaction_min"]), text(None), text(None), text(None)))
    table = TableView(
        "table-interaction-time", "Total interaction time in the test games, in minutes",
        ("Group", Markup("<i>n</i>"), Markup("<i>M</i>"), Markup("<i>SD</i> (<i>n</i> \u2212 1)"),
         Markup("<i>SD</i> (<i>n</i>)"), "Range"),
        tuple(rows), csv="tables/interaction_time.csv",
        note="Sum of the durations of each participant's test games. The thesis printed the "
             "population SD (divisor n).")
    summary = Markup("; ").join(
        Markup("{}: {} min ({} participants)").format(
            r["group"], fmt_mean_sd(r["mean_min"], r["sd_sample"], 1), r["n"]) for r in raw)
    per_all = pd.concat([per, ref], ignore_index=True)

    def draw(fig: Figure) -> None:
        ax = fig.subplots()
        plots.group_points(per, dv="interaction_min", order=inp.groups, colors=inp.colors, ax=ax)
        for _, r in ref.iterrows():
            ax.axhline(r["interaction_min"], color=plots.REFERENCE_COLOR, linestyle="--",
                       linewidth=1)
            ax.annotate(f"{r['participant']} (reference)", (len(inp.groups) - 0.45,
                        r["interaction_min"]), xytext=(0, 2), textcoords="offset points",
                        fontsize=7, va="bottom", ha="right")
        ax.set_ylabel("Interaction time (min)")

    fig = run.figures.make("interaction_time", "Total test interaction time per participant; "
                           "boxes: median and quartiles, whiskers to 1.5 IQR",
                           "Interaction time per participant and group", draw,
                           size=(COLUMN_WIDTH_IN, 3.0))
    return Section("interaction_time", title or "Interaction time",
                   paragraphs=(Markup("Mean ± SD: ") + summary + Markup("."),),
                   figures=(fig,), tables=(table,),
                   csv_tables={"interaction_time": pd.DataFrame(raw),
                               "interaction_time_participants": per_all})


def curve_table(inp: StudyInputs, dvs: Sequence[str], ddof: int, *,
                data: pd.DataFrame | None = None, reference: pd.DataFrame | None = None,
                label: Callable[[str], str] = dv_label,
                ) -> tuple[tuple[object, ...], tuple[tuple[Cell, ...], ...], pd.DataFrame]:
    """Header, rows and raw table of the per-block mean ± SD of ``dvs`` per group, with the
    reference teams' values. ``data`` and ``reference`` (default: the test blocks of the
    participants and of the reference teams) have one row per team and block with columns
    ``group, block, block_label`` and ``dvs``; ``label`` names a measure in the header."""
    data = inp.blocks if data is None else data
    reference = inp.ref_blocks if reference is None else reference
    both = pd.concat([data.assign(team="group"), reference.assign(team="reference")],
                     ignore_index=True)
    summary = (both.groupby(["team", "group", "block", "block_label"], sort=False)[list(dvs)]
               .agg(["count", "mean", lambda s: s.std(ddof=ddof)]))
    summary.columns = [f"{dv}_{stat if stat != '<lambda_0>' else 'sd'}"
                       for dv, stat in summary.columns]
    summary = summary.reset_index()
    order = {g: i for i, g in enumerate(inp.groups)}
    summary = summary.assign(_o=summary["group"].map(order).fillna(len(order))).sort_values(
        ["_o", "group", "block"], kind="stable").drop(columns="_o").reset_index(drop=True)
    header: list[object] = ["Group", "Block", Markup("<i>n</i>")]
    header += [Markup("{} <i>M</i> ± <i>SD</i>").format(label(dv)) for dv in dvs]
    rows = []
    for _, r in summary.iterrows():
        team = r["group"] if r["team"] == "group" else f"{r['group']} (reference)"
        cells = [text(team), text(r["block_label"]), integer(r[f"{dvs[0]}_count"])]
        for dv in dvs:
            cells.append(text(fmt_mean_sd(r[f"{dv}_mean"], r[f"{dv}_sd"]) if r["team"] == "group"
                              else fmt_num(r[f"{dv}_mean"])))
        rows.append(tuple(cells))
    return tuple(header), tuple(rows), summary


def learning_curves(run: ReportRun, opts: LearningCurvesOptions, title: str) -> Section:
    """Wins and mean score per test block (thesis Figures 6.5, 6.6 and 6.13)."""
    inp = run.inputs
    sid = "learning_curves"
    if inp.blocks.empty:
        return Section(sid, title or "Learning curves", note="No test games in this study.")
    figures = []
    refs = ", ".join(t.label or t.id for t in inp.study.references) or "none"
    for dv, fig_no in (("wins", "6.5"), ("mean_score", "6.6")):
        def draw(fig: Figure, dv: str = dv) -> None:
            ax = fig.subplots()
            plots.learning_curve(inp.blocks, dv=dv, hue_order=inp.groups, reference=inp.ref_blocks,
                                 colors=inp.colors, ax=ax)
            ax.set_ylabel(dv_label(dv))
        figures.append(run.figures.make(
            f"learning_{dv}", f"{dv_label(dv)} per test block, group mean ± SD (band), with the "
            f"reference team ({refs}); cf. thesis Figure {fig_no}",
            f"Learning curve of {dv_label(dv)} per group", draw))
    if opts.individual:
        for dv in opts.individual_dvs:
            def draw_ind(fig: Figure, dv: str = dv) -> None:
                axes = fig.subplots(1, len(inp.groups), sharey=True, squeeze=False)[0]
                values = pd.concat([inp.blocks[dv], inp.ref_blocks[dv]]).dropna()
                if len(values):  # one scale for all panels, before the ids are spread on it
                    lo, hi = float(values.min()), float(values.max())
                    pad = 0.06 * ((hi - lo) or 1.0)
                    axes[0].set_ylim(lo - pad, hi + pad)
                for ax, g in zip(axes, inp.groups, strict=True):
                    plots.participant_curves(inp.blocks[inp.blocks["group"] == g], dv=dv,
                                             reference=inp.ref_blocks.rename(
                                                 columns={"group": "_g"}), ax=ax)
                    ax.set_title(g)
                    ax.set_ylabel(dv_label(dv) if ax is axes[0] else "")
            figures.append(run.figures.make(
                f"participants_{dv}", f"{dv_label(dv)} per test block for each participant, "
                "one panel per group; dashed: reference team (cf. thesis Figure 6.13)",
                f"Per-participant curves of {dv_label(dv)}", draw_ind,
                size=(PAGE_WIDTH_IN, 3.4)))
    header, rows, summary = curve_table(inp, ["wins", "mean_score"], opts.ddof)
    table = TableView("table-learning-curves", "Wins and mean score per test block", header, rows,
                      csv="tables/learning_curves.csv", note=sd_note(opts.ddof))
    blocks = pd.concat([inp.blocks, inp.ref_blocks], ignore_index=True)
    blocks.insert(blocks.columns.get_loc("mean_normalized_distance") + 1,
                  "distance_normalization", inp.normalization)
    return Section(sid, title or "Learning curves", figures=tuple(figures), tables=(table,),
                   csv_tables={"learning_curves": summary, "blocks": blocks})


def distance(run: ReportRun, opts: DistanceOptions, title: str) -> Section:
    """Normalised travelled distance per test block (thesis Figure 6.7)."""
    inp = run.inputs
    sid = "distance"
    if inp.blocks.empty:
        return Section(sid, title or "Normalised travelled distance",
                       note="No test games in this study.")
    dv = "mean_normalized_distance"

    def draw(fig: Figure) -> None:
        ax = fig.subplots()
        plots.learning_curve(inp.blocks, dv=dv, hue_order=inp.groups, reference=inp.ref_blocks,
                             colors=inp.colors, ax=ax)
        ax.set_ylabel(dv_label(dv))

    fig = run.figures.make("distance", "Normalised travelled distance per test block, group "
                           "mean ± SD (band), with the reference team; cf. thesis Figure 6.7",
                           "Normalised distance per block and group", draw)
    header, rows, summary = curve_table(inp, [dv], opts.ddof)
    table = TableView("table-distance", "Normalised travelled distance per test block",
                      header, rows, csv="tables/distance.csv", note=sd_note(opts.ddof))
    para = Markup("Normalised distance of a game = {}; a block's value is the mean of its "
                  "games. Lower is better (a short, direct path).").format(inp.normalization_text)
    return Section(sid, title or "Normalised travelled distance", paragraphs=(para,),
                   figures=(fig,), tables=(table,), csv_tables={"distance": summary})


def _resolve_blocks(inp: StudyInputs, names: Sequence[str | int]) -> list[int]:
    first, last = inp.first_block, inp.last_block
    out = []
    for n in names:
        b = {"first": first, "baseline": first, "last": last,
             "middle": (first + last) // 2}.get(str(n).lower())
        if b is None:
            try:
                b = int(n)
            except (TypeError, ValueError):
                raise DesignError(f"heatmaps: block {n!r} is not 'first', 'middle', 'last' or "
                                  "a block number") from None
        if b not in out:
            out.append(b)
    return out


def _pick_participant(inp: StudyInputs, group: str, opts: HeatmapsOptions) -> str | None:
    chosen = opts.participants.get(group)
    with_steps = [p.id for p in inp.study.participants
                  if p.group == group and "test" in inp.study.step_data.get(p.id, ())]
    if chosen:
        return chosen if chosen in with_steps else None
    if not with_steps:
        return None
    last = inp.blocks[(inp.blocks["block"] == inp.last_block)
                      & inp.blocks["participant"].isin(with_steps)]
    ranked = last.sort_values(["mean_score", "participant"], kind="stable")["participant"].tolist()
    return ranked[(len(ranked) - 1) // 2] if ranked else with_steps[0]


def _heatmap_teams(inp: StudyInputs, opts: HeatmapsOptions
                   ) -> tuple[list[tuple[str, pd.DataFrame]], dict[str, str], list[str]]:
    """The rows of the heatmap figure (label, test steps), the participant shown per group,
    and what is missing."""
    study = inp.study
    steps = study.steps[study.steps["phase"] == "test"]
    ref_steps = study.reference_steps[study.reference_steps["phase"] == "test"]
    rows: list[tuple[str, pd.DataFrame]] = []
    remarks = []
    for team in study.references:
        part = ref_steps[ref_steps["participant"] == team.id]
        if part.empty:
            remarks.append(f"Reference team {team.id}: no step data.")
        else:
            rows.append((f"{team.label or team.id} (reference)", part))
    chosen = {}
    for g in inp.groups:
        pid = _pick_participant(inp, g, opts)
        if pid is None:
            remarks.append(f"Group {g}: no participant with step data.")
            continue
        chosen[g] = pid
        rows.append((f"{g}: participant {pid}", steps[steps["participant"] == pid]))
    if opts.pooled:
        for g in inp.groups:
            part = steps[steps["group"] == g]
            if len(part):
                rows.append((f"{g}: pooled ({part['participant'].nunique()} participants)",
                             part))
    return rows, chosen, remarks


def _goal_band(inp: StudyInputs, rows: list[tuple[str, pd.DataFrame]], blocks: list[int],
               goal: tuple[float, float], cell: float) -> list[dict[str, object]]:
    """Per team and block, the share of steps at the goal's height and at its x."""
    band = []
    for label, part in rows:
        for b in blocks:
            p = part[part["block"] == b]
            if p.empty:
                continue
            at_y = (p["y"] - goal[1]).abs() <= cell
            at_x = (p["x"] - goal[0]).abs() <= cell
            band.append({"team": label, "block": b, "block_label": inp.label(b),
                         "steps": len(p), "share_y_at_goal": at_y.mean(),
                         "share_x_at_goal": at_x.mean(),
                         "share_y_at_goal_x_not": (at_y & ~at_x).mean()})
    return band


_HEATMAP_MARGINS_IN = {"left": 1.6, "right": 0.75, "top": 0.3, "bottom": 0.45,
                       "across": 0.08, "down": 0.12}
"""The heatmap figure's margins: the row labels on the left, the colour bars on the right, the
block names on top, the x axis below, and the gaps between panels."""


def _heatmap_panel(n_blocks: int, n_rows: int) -> float:
    """The side of the square panels (the workspace is about as high as wide): as large as a
    page allows in both directions."""
    m = _HEATMAP_MARGINS_IN
    return min((PAGE_WIDTH_IN - m["left"] - m["right"] - m["across"] * (n_blocks - 1))
               / n_blocks,
               (PAGE_HEIGHT_IN - m["top"] - m["bottom"] - m["down"] * (n_rows - 1)) / n_rows)


def _heatmap_size(n_blocks: int, n_rows: int) -> tuple[float, float]:
    m, panel = _HEATMAP_MARGINS_IN, _heatmap_panel(n_blocks, n_rows)
    return (m["left"] + m["right"] + n_blocks * panel + m["across"] * (n_blocks - 1),
            m["top"] + m["bottom"] + n_rows * panel + m["down"] * (n_rows - 1))


def _draw_heatmaps(fig: Figure, inp: StudyInputs, grids: list[tuple[str, pd.DataFrame]],
                   blocks: list[int], goal: tuple[float, float]) -> None:
    """One row per team (its label on the left, its colour bar on the right), one column per
    block (its name on top)."""
    m, panel = _HEATMAP_MARGINS_IN, _heatmap_panel(len(blocks), len(grids))
    width, height = fig.get_figwidth(), fig.get_figheight()
    axes = fig.subplots(len(grids), len(blocks), squeeze=False, sharex=True, sharey=True)
    fig.subplots_adjust(left=m["left"] / width, right=1 - m["right"] / width,
                        bottom=m["bottom"] / height, top=1 - m["top"] / height,
                        wspace=m["across"] / panel, hspace=m["down"] / panel)
    for r, (label, grid) in enumerate(grids):
        vmax = float(grid["fraction"].max()) if len(grid) else 1.0
        mesh = None
        for c, b in enumerate(blocks):
            ax = axes[r][c]
            if r == 0:
                name = inp.label(b)
                ax.set_title(name if not name.isdigit() else f"block {name}", fontsize=8)
            g = grid[grid["block"] == b]
            if g.empty:
                ax.set_axis_off()
                ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", fontsize=7)
                continue
            plots.occupancy_heatmap(g, vmax=vmax, goal=goal, ax=ax, cmap="magma")
            mesh = ax.images[-1]
            ax.xaxis.set_major_locator(MaxNLocator(3))
            ax.yaxis.set_major_locator(MaxNLocator(3))
            ax.set_xlabel("x (m)" if r == len(grids) - 1 else "")
            ax.set_ylabel("y (m)" if c == 0 else "")
            ax.tick_params(labelsize=7)
        top = 1 - (m["top"] + r * (panel + m["down"])) / height
        fig.text(0.06 / width, top - panel / 2 / height, textwrap.fill(label, 18), fontsize=8,
                 ha="left", va="center")
        if mesh is not None:
            cax = fig.add_axes((1 - (m["right"] - 0.08) / width, top - panel / height,
                                0.1 / width, panel / height))
            bar = fig.colorbar(mesh, cax=cax)
            bar.set_label("share of steps", fontsize=7)
            bar.ax.tick_params(labelsize=7)
            bar.ax.yaxis.set_major_locator(MaxNLocator(3))


def heatmaps(run: ReportRun, opts: HeatmapsOptions, title: str) -> Section:
    """Occupancy heatmaps of a participant per group, the reference teams and the pooled groups
    (thesis Figure 6.8), and the share of steps at the goal's height; the grid covers the
    study's workspace and the ring marks its goal (``[design] workspace`` and ``goal``)."""
    inp = run.inputs
    sid = "heatmaps"
    title = title or "Where the teams moved: occupancy heatmaps"
    study = inp.study
    if not (study.steps["phase"] == "test").any() and not (
            study.reference_steps["phase"] == "test").any():
        return Section(sid, title, note="No step data in this study (the logs record games only), "
                       "so there are no heatmaps.")
    blocks = _resolve_blocks(inp, opts.blocks)
    goal, cell = inp.design.goal, opts.cell_m
    (x_low, x_high), (y_low, y_high) = inp.design.workspace
    rows, chosen, remarks = _heatmap_teams(inp, opts)
    grids = [(label, occupancy(part[part["block"].isin(blocks)], by=("block",), cell_m=cell,
                               workspace={"x": (x_low, x_high), "y": (y_low, y_high)}))
             for label, part in rows]
    band_rows = _goal_band(inp, rows, blocks, goal, cell)
    fig = run.figures.make(
        "heatmaps",
        Markup("Share of the 200 ms steps that the end effector spent in each {} cm \u00d7 {} cm "
               "cell, in blocks {}; x is the agent's axis, y the human's. White ring: the goal. "
               "One colour scale per row (cf. thesis Figure 6.8).").format(
            fmt_num(cell * 100, 0), fmt_num(cell * 100, 0),
            ", ".join(inp.label(b) for b in blocks)),
        "Occupancy heatmaps per team and block",
        lambda fig: _draw_heatmaps(fig, inp, grids, blocks, goal),
        size=_heatmap_size(len(blocks), len(grids)), layout=None)
    paragraphs = [Markup(
        "Participants shown: {}. Unless the report kind names them, the participant of a group "
        "is the one with the median mean score in the last test block.").format(
        "; ".join(f"{g}: {pid}" for g, pid in chosen.items()) or "none")]
    tables, csv = [], {}
    if band_rows:
        csv["heatmap_goal_band"] = pd.DataFrame(band_rows)
        tables.append(TableView(
            "table-heatmap-band", "Share of steps at the goal's height and at the goal's x",
            ("Team", "Block", "Steps", Markup("<i>y</i> at goal"), Markup("<i>x</i> at goal"),
             Markup("<i>y</i> at goal, <i>x</i> not yet")),
            tuple((text(r["team"]), text(r["block_label"]), integer(r["steps"]),
                   Cell(r["share_y_at_goal"], "r", 2, "right"),
                   Cell(r["share_x_at_goal"], "r", 2, "right"),
                   Cell(r["share_y_at_goal_x_not"], "r", 2, "right")) for r in band_rows),
            csv="tables/heatmap_goal_band.csv",
            note=f"Within {fmt_num(cell * 100, 0)} cm of the goal {goal} on that "
                 "axis. A band at the goal's height (the human has y right while the agent "
                 "still searches x) shows as a large last column."))
    return Section(sid, title, paragraphs=tuple(paragraphs), figures=(fig,),
                   tables=tuple(tables), remarks=tuple(remarks), csv_tables=csv)
