"""The ``comparison`` section: a second study (``--compare``) beside this one."""

from __future__ import annotations

from typing import Any

import pandas as pd
from markupsafe import Markup
from matplotlib.figure import Figure

from hrcstats import plots
from hrcstats.measures import group_summary
from hrcstats.report.figures import PAGE_WIDTH_IN
from hrcstats.report.formatting import apa_p, apa_stat, fmt_mean_sd, fmt_num, fmt_r
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.options import ComparisonOptions
from hrcstats.report.sections.games import dv_label
from hrcstats.report.sections.tests import mann_whitney_rows, robust_anova_table, test_order
from hrcstats.report.views import FigureView, Section, TableView, html, integer, text

__all__ = ["comparison"]


def _names(studies: list[StudyInputs]) -> list[str]:
    names = [s.study.title or s.study.root.name for s in studies]
    if names[0] == names[1]:
        names = [f"{n} ({s.study.root.name})" for n, s in zip(names, studies, strict=True)]
    return names


def _curves(run: ReportRun, studies: list[StudyInputs], names: list[str]) -> list[FigureView]:
    figures = []
    for dv in ("mean_score", "wins"):
        def draw(fig: Figure, dv: str = dv) -> None:
            axes = fig.subplots(1, 2, sharey=True)
            for ax, s, n in zip(axes, studies, names, strict=True):
                if s.blocks.empty:
                    ax.set_axis_off()
                    continue
                plots.learning_curve(s.blocks, dv=dv, hue_order=s.groups, reference=s.ref_blocks,
                                     colors=s.colors, ax=ax)
                if ax is not axes[0]:
                    ax.get_legend().remove()  # same groups and colours as the first panel
                ax.set_title(n)
                ax.set_ylabel(dv_label(dv) if ax is axes[0] else "")
        figures.append(run.figures.make(
            f"comparison_{dv}", f"{dv_label(dv)} per test block in the two studies, group mean "
            "± SD, with their reference teams", f"{dv_label(dv)} in both studies", draw,
            size=(PAGE_WIDTH_IN, 3.2)))
    return figures


def _interaction_table(studies: list[StudyInputs], names: list[str]
                       ) -> tuple[TableView, pd.DataFrame]:
    rows, raw = [], []
    for s, n in zip(studies, names, strict=True):
        if s.test_games.empty:
            continue
        per = s.interaction
        present = [g for g in s.groups if g in set(per["group"])]
        if not present:
            continue
        sample = group_summary(per, dv="interaction_min", order=present, ddof=1)
        population = group_summary(per, dv="interaction_min", order=present, ddof=0)
        for a, b in zip(sample.itertuples(index=False), population.itertuples(index=False),
                        strict=True):
            rows.append((text(n), text(a.group), integer(a.n), text(fmt_mean_sd(a.mean, a.sd)),
                         text(fmt_mean_sd(b.mean, b.sd))))
            raw.append({"study": n, "group": a.group, "n": a.n, "mean_min": a.mean,
                        "sd_sample": a.sd, "sd_population": b.sd})
    view = TableView("table-comparison-interaction", "Interaction time in the test games "
                     "(minutes)", ("Study", "Group", Markup("<i>n</i>"),
                                   Markup("<i>M</i> ± <i>SD</i> (<i>n</i> \u2212 1)"),
                                   Markup("<i>M</i> ± <i>SD</i> (<i>n</i>)")),
                     tuple(rows), csv="tables/comparison_interaction_time.csv")
    return view, pd.DataFrame(raw)


def comparison(run: ReportRun, opts: ComparisonOptions, title: str) -> Section:
    """Learning curves, interaction times and the main tests of both studies."""
    sid = "comparison"
    title = title or "Comparison with another study"
    if run.compare is None:
        return Section(sid, title, note="No study to compare with (use --compare OTHER_STUDY).")
    studies = [run.inputs, run.compare]
    names = _names(studies)
    figures = _curves(run, studies, names)
    interaction, raw = _interaction_table(studies, names)
    tables = [interaction]
    csv: dict[str, pd.DataFrame] = {"comparison_interaction_time": raw}
    remarks: list[Any] = []
    test_rows, mw_frames, anova_frames = [], [], []
    for s, n in zip(studies, names, strict=True):
        if s.blocks.empty:
            continue
        order = test_order(s, opts.group_order)
        if len(order) == 2:
            t, problems = mann_whitney_rows(s, order)
            remarks.extend(f"{n}: {p}" for p in problems)
            for _, r in t.iterrows():
                test_rows.append((text(n), text(f"Mann-Whitney, {r['variable']}, block "
                                                f"{r['block_label']}"),
                                  html(Markup("{}, {}, {}").format(
                                      apa_stat("U", fmt_num(r["statistic"], 1)),
                                      apa_p(r["p_value"]),
                                      apa_stat(Markup("r<sub>rb</sub>"),
                                               fmt_r(r["effect_size"]))))))
            mw_frames.append(t.assign(study=n))
        data = s.blocks[s.blocks["block"] <= s.last_block][
            ["participant", "group", "block", "mean_normalized_distance"]]
        view, table, rem = robust_anova_table(
            s, data, "mean_normalized_distance", "normalised distance", "x", opts)
        result = Markup("<br>").join(rem) if view is None else rem[0]
        test_rows.append((text(n), text("Robust mixed ANOVA, normalised distance"),
                          html(result)))
        if len(table):
            anova_frames.append(table.assign(study=n))
    if test_rows:
        tables.append(TableView("table-comparison-tests", "The main tests in both studies",
                                ("Study", "Test", "Result"), tuple(test_rows)))
    if mw_frames:
        csv["comparison_mann_whitney"] = pd.concat(mw_frames, ignore_index=True)
    if anova_frames:
        csv["comparison_robust_anova"] = pd.concat(anova_frames, ignore_index=True)
    para = Markup("This study ({}) beside {} (folder <code>{}</code>).").format(
        names[0], names[1], run.compare.study.root.name)
    return Section(sid, title, paragraphs=(para,), figures=tuple(figures), tables=tuple(tables),
                   remarks=tuple(remarks), csv_tables=csv)
