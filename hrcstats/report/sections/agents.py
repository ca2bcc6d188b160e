"""The ``agents`` section: what the agents did, per group and block, from the step logs
(:func:`hrcstats.measures.agent_behaviour`)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from markupsafe import Markup
from matplotlib.figure import Figure

from hrcstats import plots
from hrcstats.measures import agent_behaviour
from hrcstats.report.figures import PAGE_WIDTH_IN
from hrcstats.report.formatting import fmt_num, sd_note
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.options import AgentsOptions
from hrcstats.report.sections.games import curve_table
from hrcstats.report.views import Section, TableView

__all__ = ["AGENT_LABELS", "agents"]

AGENT_LABELS = {
    "agent_repeat": "P(repeat previous action)",
    "agent_entropy": "Entropy of action frequencies (nats)",
    "agent_at_wall": "Share of steps at a wall",
}
"""How the agent measures are named on axes and in headers."""

_UNIFORM = {"agent_repeat": 1 / 3, "agent_entropy": math.log(3)}
"""What a uniformly random agent gives (drawn as a dotted line)."""


def _measures(inp: StudyInputs, phase: str, wall_margin_m: float
              ) -> tuple[pd.DataFrame, pd.DataFrame, list[str]]:
    """The participants' and the reference teams' agent measures of ``phase`` (with block
    labels), and the participants without step rows in that phase."""
    x_range = inp.design.workspace[0]
    labels = (inp.blocks[["block", "block_label"]].drop_duplicates("block")
              if phase == "test" else None)

    def table(steps: pd.DataFrame) -> pd.DataFrame:
        steps = steps[steps["phase"] == phase]
        t = agent_behaviour(steps, x_range, wall_margin_m=wall_margin_m)
        if labels is not None:
            return t.merge(labels, on="block", how="left")
        return t.assign(block_label=t["block"].map(lambda b: f"training {b}"))

    study = inp.study
    mine = table(study.steps)
    refs = table(study.reference_steps)
    without = [p for p in inp.participant_ids if p not in set(mine["participant"])]
    return mine, refs, without


def _last_block_sentence(inp: StudyInputs, mine: pd.DataFrame) -> Markup:
    last = mine[mine["block"] == mine["block"].max()]
    parts = []
    for g in inp.groups:
        part = last[last["group"] == g]
        if part.empty:
            continue
        parts.append(Markup("{}: P(repeat) {}, at a wall {} %").format(
            g, fmt_num(float(part["agent_repeat"].mean()), 2),
            fmt_num(100 * float(part["agent_at_wall"].mean()), 1)))
    label = str(last["block_label"].iloc[0]) if len(last) else ""
    return Markup("In block {} (group means): {}.").format(label, Markup("; ").join(parts))


def agents(run: ReportRun, opts: AgentsOptions, title: str) -> Section:
    """The agent's action entropy, P(repeat previous action) and share of steps at a wall per
    group and block (from the step logs; ROS and MCAP alike)."""
    inp = run.inputs
    sid = "agents"
    heading = title or "What the agents did"
    if inp.blocks.empty and opts.phase == "test":
        return Section(sid, heading, note="No test games in this study.")
    mine, refs, without = _measures(inp, opts.phase, opts.wall_margin_mm / 1000)
    if mine.empty:
        return Section(sid, heading, note=f"No step data for the {opts.phase} games, so what "
                       "the agents did cannot be shown (the logs hold the games' scores only).")
    dvs = list(AGENT_LABELS)

    def draw(fig: Figure) -> None:
        axes = np.atleast_1d(fig.subplots(1, len(dvs)))
        for ax, dv in zip(axes, dvs, strict=True):
            plots.learning_curve(mine, dv=dv, hue_order=inp.groups,
                                 reference=refs if len(refs) else None, colors=inp.colors,
                                 ax=ax)
            if dv in _UNIFORM:
                ax.axhline(_UNIFORM[dv], color="0.5", linestyle=":", linewidth=1)
            ax.set_ylabel(AGENT_LABELS[dv])
            if ax is not axes[0] and ax.get_legend() is not None:
                ax.get_legend().remove()

    games = "test" if opts.phase == "test" else "training"
    fig = run.figures.make(
        "agents", f"What the agents did in the {games} games per block, group mean ± SD "
        "(band), with the reference team; dotted: a uniformly random agent",
        "Agent action repeat, entropy and share of steps at a wall per block and group", draw,
        size=(PAGE_WIDTH_IN, 2.9))
    header, rows, summary = curve_table(inp, dvs, opts.ddof, data=mine, reference=refs,
                                        label=AGENT_LABELS.__getitem__)
    table = TableView("table-agents", f"What the agents did in the {games} games, per block",
                      header, rows, csv="tables/agents.csv", note=sd_note(opts.ddof))
    para = Markup(
        "From the step logs, per participant and block: how often the agent repeated its "
        "previous action within a game (1/3 for a uniformly random agent), the entropy of the "
        "frequencies of its three actions (ln 3 = 1.10 nats when all are used equally often) "
        "and the share of steps with the end effector within {} mm of a wall of the agent's "
        "axis (an agent that keeps accelerating into a wall holds it there). The frequencies "
        "describe the actions taken, not the policy: an agent that chooses by state can still "
        "use all three actions equally often. {}").format(
            fmt_num(opts.wall_margin_mm, 0), _last_block_sentence(inp, mine))
    remarks: tuple[str, ...] = ()
    if without:
        remarks = (f"No step data for {len(without)} participant(s) ({', '.join(without)}); "
                   "they are not in this section.",)
    return Section(sid, heading, paragraphs=(para,), figures=(fig,), tables=(table,),
                   remarks=remarks, csv_tables={"agents": summary})
