"""The questionnaire sections: ``personality``, ``attitudes``, ``collaboration`` (profiles of
subscale scores per group, with the scoring's reliabilities) and ``judgement_of_control``.

Scores, reliabilities, instruments and survey problems are the scoring's own
(:mod:`hrcstats.scoring`, through :class:`~hrcstats.report.inputs.StudyInputs`); nothing is
scored a second time here.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd
from markupsafe import Markup
from matplotlib.figure import Figure

from hrcstats import plots
from hrcstats.report.figures import ONE_AND_HALF_WIDTH_IN, PAGE_HEIGHT_IN
from hrcstats.report.formatting import MISSING, fmt_mean_sd, fmt_r, is_missing, sd_note
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.options import (
    AttitudesOptions,
    CollaborationOptions,
    JudgementOfControlOptions,
    PersonalityOptions,
)
from hrcstats.report.sections.tests import robust_anova_table
from hrcstats.report.views import Cell, FigureView, Section, TableView, integer, text

__all__ = ["attitudes", "collaboration", "judgement_of_control", "personality"]


def _pretty(name: str) -> str:
    return str(name).replace("_", " ").strip().capitalize()


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label).strip("_").lower() or "group"


def _subscale_names(inp: StudyInputs, instrument: str, present: Sequence[str]
                    ) -> dict[str, str]:
    inst = inp.instruments.get(instrument)
    names = {sub.id: sub.name for sub in inst.subscales} if inst is not None else {}
    ordered = [s for s in names if s in present] + [s for s in present if s not in names]
    return {s: names.get(s) or _pretty(s) for s in ordered}


def _reliability_table(inp: StudyInputs, instrument: str, sid: str, subscales: Mapping[str, str]
                       ) -> tuple[TableView | None, pd.DataFrame | None, str]:
    """The scoring's reliabilities of the shown subscales (per survey file and occasion)."""
    rel = inp.reliability(instrument)
    if rel.empty:
        return None, None, f"Reliabilities of {instrument}: no item answers in this study."
    # a centred score (PVQ value - MRAT) has the reliability of its raw items (Schwartz)
    raw_ids = [k.removesuffix("_c") for k in subscales]
    subscales = {**_subscale_names(inp, instrument, raw_ids), **subscales}
    rel = rel[rel["subscale"].isin(raw_ids)].reset_index(drop=True)
    if rel.empty:
        return None, None, f"Reliabilities of {instrument}: no subscale with several items."
    occasions = rel[["file", "occasion"]].drop_duplicates()
    several = len(occasions) > 1
    rows = []
    for _, r in rel.iterrows():
        lo, hi = r["alpha_ci_low"], r["alpha_ci_high"]
        ci = MISSING if is_missing(lo) or is_missing(hi) else f"[{fmt_r(lo)}, {fmt_r(hi)}]"
        where = [text(f"{r['occasion'] or MISSING} ({r['file']})")] if several else []
        rows.append((text(subscales.get(r["subscale"], r["subscale"])), *where,
                     integer(r["k"]), integer(r["n"]), Cell(r["alpha"], "r", 2, "right"),
                     text(ci), Cell(r["omega"], "r", 2, "right"),
                     Cell(r["published_alpha"], "r", 2, "right"), text(r["note"] or "")))
    header = ("Subscale", *(("Occasion (file)",) if several else ()), "Items",
              Markup("<i>n</i>"), "Cronbach's \u03b1", "95% CI", "McDonald's \u03c9",
              "Published \u03b1", "Note")
    view = TableView(f"table-{sid}-{instrument}-reliability",
                     f"Reliability of the {instrument} subscales in this sample", header,
                     tuple(rows), csv=f"tables/{sid}_{instrument}_reliability.csv",
                     note="The scoring's reliabilities (hrcstats.scoring.reliability): per "
                          "survey file and occasion, from every response in the file, "
                          "reverse-keyed items reversed.")
    return view, rel, ""


def _participation(inp: StudyInputs, instrument: str, name: str, scores: pd.DataFrame
                   ) -> list[str]:
    """Who is missing on either side of one instrument's scores, and what was done about it:
    study participants without answers, answers of people who are not study participants, and
    people who answered twice (the thesis's KXP and AXG)."""
    lines = []
    study = inp.study
    answered = set(scores["participant"])
    missing = [p for p in study.participants if p.id not in answered]
    if missing:
        members = {g: [p.id for p in study.participants if p.group == g] for g in inp.groups}
        by_group = ", ".join(f"{g} {len(set(ids) & answered)} of {len(ids)}"
                             for g, ids in members.items())
        who = ", ".join(f"{p.id} ({p.group})" for p in missing)
        lines.append(f"{name}: {len(answered)} of {len(inp.participant_ids)} participants "
                     f"answered ({by_group}). No answers from {who}: left out of this "
                     "section's tables and figures, whose n counts only those who answered.")
    results = [r for r in (inp.surveys.results if inp.surveys is not None else ())
               if instrument in r.instruments]
    for res in results:
        outsiders = sorted(set(res.scores.loc[res.scores["instrument"] == instrument,
                                              "participant"]) - set(inp.participant_ids))
        if outsiders:
            file = res.source.name if res.source else "the export"
            lines.append(f"{name}: {file} also holds {', '.join(outsiders)}, who "
                         f"{'is' if len(outsiders) == 1 else 'are'} not a participant of the "
                         "study (no group): left out.")
    for res in results:
        file = res.source.name if res.source else ""
        for p in res.problems:
            if (p.kind == "duplicate_participant" and p.instrument in ("", instrument)
                    and p.participant in inp.participant_ids):
                lines.append(f"{name}: {p.message.split(': ', 1)[1]} ({file}).")
    return lines


def _attention_checks(inp: StudyInputs, instrument: str, name: str) -> str:
    """How many participants failed the instrument's attention check, who, and what was done."""
    inst = inp.instruments.get(instrument)
    if inst is None or not inst.attention_checks:
        return ""
    responses = inp.study.responses
    checks = {ac.id: ac for ac in inst.attention_checks}
    r = responses[(responses["instrument"] == instrument) & responses["item"].isin(list(checks))
                  & responses["participant"].isin(inp.participant_ids)]
    if r.empty:
        return ""
    failed = [(row.participant, row.value, checks[row.item]) for row in r.itertuples()
              if row.value not in (checks[row.item].attention_correct or ())]
    n = r["participant"].nunique()
    if not failed:
        return f"{name}: all {n} participants passed the attention check."
    scores = inp.instrument_scores(instrument)
    excluded = {p for p, _, _ in failed if scores is not None
                and scores.loc[scores["participant"] == p, "score"].isna().all()}
    who = ", ".join(f"{p} (answered {'nothing' if pd.isna(v) else f'{v:g}'})"
                    for p, v, _ in failed)
    correct = " or ".join(f"{c:g}" for c in failed[0][2].attention_correct or ())
    action = ("their scores are left empty (exclude_failed_attention)" if excluded ==
              {p for p, _, _ in failed} else
              "they are kept in the scores, as the thesis kept them; set "
              "exclude_failed_attention = true in the [[surveys]] entry to leave them out")
    return (f"{name}: {len(failed)} of {n} participants failed the attention check (expected "
            f"{correct}): {who}; {action}.")


def _profile_table(inp: StudyInputs, instrument: str, name: str, sid: str, caption: str,
                   scores: pd.DataFrame, names: dict[str, str], ddof: int
                   ) -> tuple[TableView, pd.DataFrame]:
    """Mean ± SD (n) of each subscale per group."""
    summary = (scores.groupby(["group", "subscale"], sort=False)["score"]
               .agg(n="count", mean="mean", sd=lambda s: s.std(ddof=ddof)).reset_index())
    summary["subscale_name"] = summary["subscale"].map(names)
    groups = [g for g in inp.groups if g in set(summary["group"])]
    header = ("Subscale", *[Markup("{} <i>M</i> \u00b1 <i>SD</i> (<i>n</i>)").format(g)
                            for g in groups])
    inst = inp.instruments.get(instrument)
    flagged = {s.id for s in inst.subscales if s.nonstandard} if inst is not None else set()
    rows = []
    for sub, label in names.items():
        if sub in flagged and "non-standard" not in label.lower():
            label += " (non-standard)"
        cells = [text(label)]
        for g in groups:
            hit = summary[(summary["group"] == g) & (summary["subscale"] == sub)]
            cells.append(text(f"{fmt_mean_sd(hit['mean'].iloc[0], hit['sd'].iloc[0])} "
                              f"({int(hit['n'].iloc[0])})") if len(hit) else text(None))
        rows.append(tuple(cells))
    note = sd_note(ddof)
    if flagged & set(names):
        note += ("; rows marked non-standard are not endorsed by the instrument's authors "
                 "and are shown only to compare with the thesis")
    view = TableView(f"table-{sid}-{instrument}", caption, header, tuple(rows),
                     csv=f"tables/{sid}_{instrument}.csv", note=note)
    return view, summary


def _profile_figures(run: ReportRun, instrument: str, name: str, sid: str,
                     scores: pd.DataFrame, names: dict[str, str], per_group: bool
                     ) -> list[FigureView]:
    """Every participant's subscale scores, points over a box per group: the groups side by side
    in one panel, or one panel per group (as the thesis's Figures 6.1-6.4, which drew bars)."""
    inp = run.inputs

    short = {k: textwrap.fill(v.split(":")[0].split(" (")[0], 14) for k, v in names.items()}
    horizontal = len(short) > 5  # as profile_points decides: the labels down the side

    def draw(fig: Figure, scores: pd.DataFrame, groups: Sequence[str]) -> None:
        ax = fig.subplots()
        plots.profile_points(scores.assign(subscale=scores["subscale"].map(short)),
                             order=list(short.values()), hue_order=groups, colors=inp.colors,
                             horizontal=horizontal, ax=ax)
        (ax.set_xlabel if horizontal else ax.set_ylabel)("Score")
        ax.set_title(name if len(groups) > 1 else f"{name}: {groups[0]}")

    def size(groups: int) -> tuple[float, float]:
        if horizontal:
            return ONE_AND_HALF_WIDTH_IN, min(PAGE_HEIGHT_IN,
                                              0.9 + 0.2 * len(short) * (groups + 1))
        return ONE_AND_HALF_WIDTH_IN, 3.4

    if not per_group:
        return [run.figures.make(f"{sid}_{instrument}", f"{name}: every participant's subscale "
                                 "scores per group; boxes: median and quartiles, whiskers to "
                                 "1.5 IQR", f"{name} subscale scores per participant and group",
                                 lambda fig: draw(fig, scores, inp.groups),
                                 size=size(len(inp.groups)))]
    figures = []
    for g in [g for g in inp.groups if g in set(scores["group"])]:
        part = scores[scores["group"] == g]

        def draw_group(fig: Figure, part: pd.DataFrame = part, g: str = g) -> None:
            draw(fig, part, (g,))

        figures.append(run.figures.make(
            f"{sid}_{instrument}_{_slug(g)}",
            f"{name} profile of group {g} (n = {part['participant'].nunique()}): "
            "every participant's subscale scores; boxes: median and quartiles, whiskers to "
            "1.5 IQR", f"{name} subscale scores of the participants of group {g}", draw_group,
            size=size(1)))
    return figures


def _profile_section(run: ReportRun, opts: Any, title: str, *, sid: str, default_title: str,
                     instruments: Sequence[tuple[str, str, tuple[str, ...]]],
                     per_group: bool = False, table_title: Mapping[str, str] | None = None
                     ) -> Section:
    """Profiles of the instruments' subscale scores per group. ``instruments`` holds
    ``(instrument id, name, subscales to show)``; ``opts`` has ``sd`` and ``reliability``."""
    inp = run.inputs
    figures: list[FigureView] = []
    tables: list[TableView] = []
    remarks: list[Any] = []
    csv: dict[str, pd.DataFrame] = {}
    for instrument, name, wanted in instruments:
        scores = inp.instrument_scores(instrument)
        if scores is None:
            remarks.append(f"{name}: no {instrument} scores in this study.")
            continue
        remarks.extend(_participation(inp, instrument, name, scores))
        attention = _attention_checks(inp, instrument, name)
        if attention:
            remarks.append(attention)
        present = list(dict.fromkeys(scores["subscale"]))
        keep = list(wanted or present)
        names = {k: v for k, v in _subscale_names(inp, instrument, present).items() if k in keep}
        scores = scores[scores["subscale"].isin(list(names))]
        view, summary = _profile_table(
            inp, instrument, name, sid, (table_title or {}).get(instrument, f"{name} per group"),
            scores, names, opts.ddof)
        tables.append(view)
        csv[f"{sid}_{instrument}"] = summary
        if opts.reliability:
            rel_view, rel, why = _reliability_table(inp, instrument, sid, names)
            if rel_view is not None and rel is not None:
                tables.append(rel_view)
                csv[f"{sid}_{instrument}_reliability"] = rel
            elif why:
                remarks.append(why)
        figures.extend(_profile_figures(run, instrument, name, sid, scores, names, per_group))
    if not figures:
        return Section(sid, title or default_title,
                       note="No questionnaire data in this study: " + " ".join(remarks))
    return Section(sid, title or default_title, figures=tuple(figures), tables=tuple(tables),
                   remarks=tuple(remarks), csv_tables=csv)


def personality(run: ReportRun, opts: PersonalityOptions, title: str) -> Section:
    """Big Five (IPIP-50) and basic human values (PVQ-21) per group."""
    return _profile_section(run, opts, title, sid="personality",
                            default_title="Personality and values",
                            instruments=(("ipip50", "Big Five (IPIP-50)", opts.ipip50_subscales),
                                         ("pvq21", "Basic human values (PVQ-21)",
                                          opts.pvq21_subscales)),
                            per_group=opts.per_group_figures)


def attitudes(run: ReportRun, opts: AttitudesOptions, title: str) -> Section:
    """General attitudes towards AI (GAAIS) per group."""
    section = _profile_section(
        run, opts, title, sid="attitudes", default_title="Attitudes towards AI",
        instruments=(("gaais", "General attitudes towards AI (GAAIS)", opts.gaais_subscales),),
        table_title={"gaais": "General attitudes towards AI per group (cf. thesis Table 6.2)"})
    if section.note:
        return section
    extra = (Markup("The authors of the GAAIS score its positive and negative subscales "
                    "separately; the thesis's single score (the difference of the two) is "
                    "shown only as a non-standard extra."),)
    return Section(section.id, section.title, paragraphs=extra, figures=section.figures,
                   tables=section.tables, remarks=section.remarks,
                   csv_tables=section.csv_tables)


def collaboration(run: ReportRun, opts: CollaborationOptions, title: str) -> Section:
    """The subscales of the questionnaire after the game (thesis Figure 6.10)."""
    return _profile_section(run, opts, title, sid="collaboration",
                            default_title="Collaboration (Questionnaire 2)",
                            instruments=((opts.instrument, "Collaboration metrics",
                                          opts.subscales),))


def _joc_blocks(inp: StudyInputs, scores: pd.DataFrame) -> pd.DataFrame:
    """The ratings placed on the block axis: an occasion names a block by its label or ends in
    its number."""
    labels = {v: k for k, v in inp.block_labels.items()}
    occ = scores["occasion"].astype(str)
    block = pd.to_numeric(occ.str.extract(r"(\d+)$")[0], errors="coerce")
    block = occ.map(labels).fillna(block)
    return scores.assign(block=block).dropna(subset=["block"]).assign(
        block=lambda d: d["block"].astype(int),
        block_label=lambda d: d["block"].map(inp.label))


def judgement_of_control(run: ReportRun, opts: JudgementOfControlOptions, title: str
                         ) -> Section:
    """Judgement of control after each test block and its robust mixed ANOVA (Figure 6.9)."""
    inp = run.inputs
    sid = "judgement_of_control"
    title = title or "Judgement of control"
    scores = inp.instrument_scores(opts.instrument)
    if scores is None:
        return Section(sid, title, note="No judgement-of-control ratings in this study.")
    data = _joc_blocks(inp, scores)
    if data.empty:
        return Section(sid, title, note="The judgement-of-control ratings have no occasion that "
                       "names a test block, so they cannot be placed on the block axis.")
    data = data.groupby(["participant", "group", "block", "block_label"], as_index=False)[
        "score"].mean()

    def draw(fig: Figure) -> None:
        ax = fig.subplots()
        plots.learning_curve(data, dv="score", hue_order=inp.groups, colors=inp.colors, ax=ax)
        ax.set_ylabel("Judgement of control (1\u20139)")

    fig = run.figures.make("judgement_of_control", "Judgement of control after each test block, "
                           "group mean ± SD (cf. thesis Figure 6.9)",
                           "Judgement of control per block", draw)
    view, table, remarks = robust_anova_table(
        inp, data[["participant", "group", "block", "score"]], "score", "judgement of control",
        "robust_anova_joc", opts)
    csv = {"judgement_of_control": data,
           "robust_anova_joc" if view else "robust_anova_joc_bootstrap": table}
    return Section(sid, title, figures=(fig,), tables=(view,) if view else (),
                   remarks=tuple(remarks), csv_tables=csv)
