"""The statistical tests: ``normality``, ``mann_whitney``, ``robust_anova`` and ``mixed_model``.

Each section calls :mod:`hrcstats.stats` directly and reads the results by the column names of
:mod:`hrcstats.columns`. A design a test cannot handle (:class:`~hrcstats.errors.DesignError`,
the one error the statistics raise for their input) is shown as a remark that says why, and
what would work; any other error is a bug and is not caught.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from markupsafe import Markup

from hrcstats.errors import DesignError
from hrcstats.report.formatting import apa_p, apa_stat, fmt_df, fmt_num, fmt_r, is_missing
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.options import (
    MannWhitneyOptions,
    MixedModelOptions,
    NormalityOptions,
    RobustAnovaOptions,
)
from hrcstats.report.views import Cell, Section, TableView, integer, num, text
from hrcstats.stats import (
    linear_mixed_model,
    mann_whitney,
    normality,
    robust_mixed_anova,
    sppba,
    sppbb,
    sppbi,
)

__all__ = [
    "ANOVA_LABELS",
    "mann_whitney_rows",
    "mann_whitney_section",
    "mixed_model_section",
    "normality_section",
    "robust_anova_section",
    "robust_anova_table",
    "test_order",
]

TEST_DVS = (("mean_score", "Score"), ("wins", "Wins"))
"""The block measures of the two-group tests, with their names in the tables."""

ANOVA_LABELS = {"group": "Group", "block": "Block", "group:block": "Group \u00d7 block"}
"""How the effects of a mixed design are named."""

_SINGULAR_ADVICE = (
    "What would work: fewer within-subject levels (for example only the first and the last "
    "block), a smaller trimming proportion (tr = 0.1 or 0), more participants per group, or "
    "the bootstrap tests on M-estimators (WRS2's sppba, sppbb, sppbi), which need no "
    "inverse of the trimmed covariance matrix."
)

_BOOTSTRAP_TESTS = (("sppba", sppba), ("sppbb", sppbb), ("sppbi", sppbi))


def test_order(inp: StudyInputs, group_order: Sequence[str]) -> list[str]:
    """The two-group tests' order: ``group_order`` where the study has at least two of its
    groups; otherwise the study's own groups, the reference group (the design's first) last,
    so that U is the transfer group's as in the thesis."""
    order = [g for g in group_order if g in inp.groups]
    if len(order) >= 2:
        return order
    return [*inp.groups[1:], *inp.groups[:1]]


def _mw_data(inp: StudyInputs, block: int, dv: str, order: Sequence[str]) -> pd.DataFrame:
    d = inp.blocks[inp.blocks["block"] == block][["participant", "group", dv]].copy()
    d = d[d["group"].isin(order)]
    d["group"] = pd.Categorical(d["group"], categories=list(order))
    return d.sort_values(["group", "participant"], kind="stable").reset_index(drop=True)


def mann_whitney_rows(inp: StudyInputs, order: Sequence[str]) -> tuple[pd.DataFrame, list[str]]:
    """Mann-Whitney U of the first and the last block for each test measure, with the group
    sizes and medians; and the tests that could not be computed, with why."""
    records, problems = [], []
    for which, block in (("first", inp.first_block), ("last", inp.last_block)):
        for dv, name in TEST_DVS:
            data = _mw_data(inp, block, dv, order)
            base: dict[str, Any] = {"block": which, "block_label": inp.label(block),
                                    "variable": name, "dv": dv}
            try:
                frame = mann_whitney(data, dv=dv, between="group", order=order)
            except DesignError as e:
                problems.append(f"{name}, block {inp.label(block)}: {e}")
                continue
            for g in order:
                v = data.loc[data["group"] == g, dv]
                base[f"n_{g}"] = len(v)
                base[f"median_{g}"] = float(v.median()) if len(v) else np.nan
            records.append({**base, **frame.iloc[0].to_dict()})
    return pd.DataFrame(records), problems


def normality_section(run: ReportRun, opts: NormalityOptions, title: str) -> Section:
    """Shapiro-Wilk per group, first and last test block."""
    inp = run.inputs
    sid = "normality"
    title = title or "Normality checks"
    if inp.blocks.empty:
        return Section(sid, title, note="No test games in this study.")
    frames = []
    for which, block in (("first", inp.first_block), ("last", inp.last_block)):
        for dv, name in TEST_DVS:
            data = inp.blocks[inp.blocks["block"] == block]
            try:
                frame = normality(data, dv=dv, by=["group"])
            except DesignError as e:
                return Section(sid, title, note=f"Normality could not be tested: {e}")
            frames.append(frame.assign(block=which, block_label=inp.label(block), variable=name))
    table = pd.concat(frames, ignore_index=True)
    n_min = int(inp.blocks.groupby("group")["participant"].nunique().min())
    rows = []
    for _, r in table.iterrows():
        p = r["p_value"]
        rows.append((text(r["block_label"]), text(r["variable"]), text(r["group"]),
                     integer(r["n"]), num(r["statistic"], 3),
                     Cell(p, "p", 3, "right"),
                     text("no" if not is_missing(p) and float(p) < 0.05 else "yes")))
    view = TableView("table-normality", "Shapiro-Wilk tests per group, first and last test block",
                     ("Block", "Variable", "Group", Markup("<i>n</i>"), Markup("<i>W</i>"),
                      Markup("<i>p</i>"), "Normal at \u03b1 = .05?"), tuple(rows),
                     csv="tables/normality.csv",
                     note=f"Per-participant block values. With {n_min} participants in the "
                          "smallest group the test has little power to detect non-normality.")
    return Section(sid, title, tables=(view,), csv_tables={"normality": table})


def mann_whitney_section(run: ReportRun, opts: MannWhitneyOptions, title: str) -> Section:
    """Mann-Whitney U of the first and the last test block (thesis Table 6.3)."""
    inp = run.inputs
    sid = "mann_whitney"
    title = title or "Group differences in the first and last test block"
    if inp.blocks.empty:
        return Section(sid, title, note="No test games in this study.")
    order = test_order(inp, opts.group_order)
    if len(order) != 2:
        return Section(sid, title, note=f"The Mann-Whitney test compares two groups; this study "
                       f"has {len(order)} ({', '.join(order)}). Set group_order in the report "
                       "kind to the two groups to compare.")
    table, problems = mann_whitney_rows(inp, order)
    if table.empty:
        return Section(sid, title, note="No Mann-Whitney test could be computed: "
                       + "; ".join(problems))
    rows, sentences = [], []
    for _, r in table.iterrows():
        u, p, es = r["statistic"], r["p_value"], r["effect_size"]
        method = str(r["method"]).replace("+", " + ")
        rows.append((text(r["block_label"]), text(r["variable"]),
                     *[text(f"{fmt_num(r[f'median_{g}'], 1)} ({r[f'n_{g}']})") for g in order],
                     num(u, 1), Cell(p, "p", 3, "right"), Cell(es, "r", 2, "right"),
                     text(method or None)))
        sentences.append(Markup("{}, block {}: {}, {}, {}").format(
            r["variable"], r["block_label"], apa_stat("U", fmt_num(u, 1)), apa_p(p),
            apa_stat(Markup("r<sub>rb</sub>"), fmt_r(es))))
    first = table.iloc[0]
    kind = str(first["effect_size_kind"]).replace("_", "-").replace(
        "rank-biserial", "rank-biserial correlation")
    note = Markup(
        "Mann-Whitney U test, two-sided, of the per-participant block values (mean score of "
        "the block's games; number of wins of 10): the exact distribution of U without ties "
        "and small groups, else the normal approximation with tie and continuity correction "
        "(scipy's and R's rule). <i>U</i> is the statistic of group {}; effect size: the {}. "
        "<i>n</i> per group in parentheses.").format(str(first["u_group"]), kind)
    view = TableView(
        "table-mann-whitney", "Mann-Whitney U tests of the first and last test block "
        "(thesis Table 6.3)",
        ("Block", "Variable", *[Markup("{} <i>Mdn</i> (<i>n</i>)").format(g) for g in order],
         Markup("<i>U</i>"), Markup("<i>p</i>"), Markup("<i>r</i><sub>rb</sub>"), "Method"),
        tuple(rows), csv="tables/mann_whitney.csv", note=note)
    remarks = [f"Not computed: {p}" for p in problems]
    return Section(sid, title, paragraphs=(Markup("; ").join(sentences) + Markup("."),),
                   tables=(view,), remarks=tuple(remarks), csv_tables={"mann_whitney": table})


def _bootstrap_tests(data: pd.DataFrame, dv: str, opts: RobustAnovaOptions | Any
                     ) -> tuple[Any, pd.DataFrame]:
    """The bootstrap companions (sppba, sppbb, sppbi) when the Johansen test is singular."""
    frames = []
    rng = np.random.default_rng(opts.seed)
    for name, test in _BOOTSTRAP_TESTS:
        try:
            result = test(data, dv=dv, between="group", within="block", subject="participant",
                          nboot=opts.nboot, rng=rng)
        except DesignError as e:
            return (Markup("The bootstrap tests could not be run either: {}").format(str(e)),
                    pd.DataFrame())
        frames.append(result.to_frame().assign(test=name))
    table = pd.concat(frames, ignore_index=True)
    summary = Markup("Bootstrap tests instead ({}; {} resamples, seed {}): {}.").format(
        ", ".join(name for name, _ in _BOOTSTRAP_TESTS), opts.nboot, opts.seed,
        Markup("; ").join(Markup("{} ({}): {}").format(
            ANOVA_LABELS.get(str(r["source"]), r["source"]), r["test"], apa_p(r["p_value"]))
            for _, r in table.iterrows()))
    return summary, table


def robust_anova_table(inp: StudyInputs, data: pd.DataFrame, dv: str, name: str, key: str,
                       opts: RobustAnovaOptions | Any
                       ) -> tuple[TableView | None, pd.DataFrame, list[Any]]:
    """The robust mixed ANOVA (WRS2's bwtrim) of ``dv`` by group and block.

    Returns the table to show (None when the design is singular), the raw table (the
    bootstrap tests' when singular, empty when they failed too) and the remarks: the sentence
    of the results first, or why the test cannot be computed and what would work.
    ``opts`` has ``tr``, ``nboot`` and ``seed``.
    """
    remarks: list[Any] = []
    try:
        result = robust_mixed_anova(data, dv=dv, between="group", within="block",
                                    subject="participant", tr=opts.tr)
    except DesignError as e:
        why = str(e).strip()
        why = why if why.endswith((".", "!", "?", ")")) else why + "."
        advice = "" if "what to try" in why.lower() else " " + _SINGULAR_ADVICE
        remarks.append(Markup("<strong>The robust mixed ANOVA on {} cannot be computed.</strong> "
                              "Why: {}{}").format(name, why, advice))
        summary, boot = _bootstrap_tests(data, dv, opts)
        remarks.append(summary)
        return None, boot, remarks
    table = result.to_frame().copy()
    rows, sentences = [], []
    has_es = table["effect_size"].notna().any()
    for _, r in table.iterrows():
        source = str(r["source"])
        stat, df1, df2, p = r["statistic"], r["df1"], r["df2"], r["p_value"]
        cells = [text(ANOVA_LABELS.get(source, source)), num(stat, 3), Cell(df1, "df", 2, "right"),
                 Cell(df2, "df", 2, "right"), Cell(p, "p", 3, "right")]
        if has_es:
            cells += [num(r["effect_size"], 2),
                      text(str(r["effect_size_kind"]).replace("_", " "))]
        rows.append(tuple(cells))
        sentences.append(Markup("{}: <i>F</i>({}, {}) = {}, {}").format(
            ANOVA_LABELS.get(source, source), fmt_df(df1), fmt_df(df2), fmt_num(stat, 2),
            apa_p(p)))
    n = data["participant"].nunique()
    note = Markup(
        "Robust two-way mixed ANOVA on {}% trimmed means (Johansen-type test, as WRS2's "
        "bwtrim), between: group, within: block; {} participants with a unique id each "
        "({}). The statistic is the Johansen <i>F</i> (WRS2's Q); bwtrim itself reports no "
        "effect size, so one is shown only when the statistics engine provides it.").format(
        fmt_num(opts.tr * 100, 0), n, ", ".join(
            f"{g}: {data.loc[data['group'] == g, 'participant'].nunique()}" for g in inp.groups))
    header: tuple[Any, ...] = ("Effect", Markup("<i>F</i>"), Markup("<i>df</i><sub>1</sub>"),
                               Markup("<i>df</i><sub>2</sub>"), Markup("<i>p</i>"))
    if has_es:
        header += ("Effect size", "Kind")
    view = TableView(f"table-robust-anova-{key}", f"Robust mixed ANOVA on {name}", header,
                     tuple(rows), csv=f"tables/{key}.csv", note=note)
    remarks.insert(0, Markup("; ").join(sentences) + Markup("."))
    return view, table, remarks


def robust_anova_section(run: ReportRun, opts: RobustAnovaOptions, title: str) -> Section:
    """The robust mixed ANOVA on normalised distance (thesis Table 6.4, correctly specified)."""
    inp = run.inputs
    sid = "robust_anova"
    title = title or "Robust mixed ANOVA on normalised distance"
    if inp.blocks.empty:
        return Section(sid, title, note="No test games in this study.")
    complete = inp.blocks[inp.blocks["block"] <= inp.last_block]
    data = complete[["participant", "group", "block", "mean_normalized_distance"]]
    view, table, remarks = robust_anova_table(
        inp, data, "mean_normalized_distance", "normalised travelled distance", "robust_anova",
        opts)
    para = Markup("Per-participant block means of the normalised distance, blocks {} to {}; "
                  "a game's normalised distance is {}. Every subject id is unique across "
                  "groups (R's bwtrim silently swaps the factors when ids repeat).").format(
        inp.label(inp.first_block), inp.label(inp.last_block), inp.normalization_text)
    return Section(sid, title, paragraphs=(para,), tables=(view,) if view else (),
                   remarks=tuple(remarks),
                   csv_tables={"robust_anova" if view else "robust_anova_bootstrap": table})


_MIXED_DVS = (("mean_score", "score"), ("mean_normalized_distance", "normalised distance"))


def mixed_model_section(run: ReportRun, opts: MixedModelOptions, title: str) -> Section:
    """Linear mixed models of the block means by group and block (random participant
    intercept), beside the robust ANOVA: the model HRC reviewers ask for."""
    inp = run.inputs
    sid = "mixed_model"
    title = title or "Linear mixed models of score and normalised distance"
    if inp.blocks.empty:
        return Section(sid, title, note="No test games in this study.")
    data = inp.blocks[inp.blocks["block"] <= inp.last_block]
    tables, remarks, csv = [], [], {}
    for dv, name in _MIXED_DVS:
        try:
            result = linear_mixed_model(data, dv=dv, between="group", within="block",
                                        subject="participant", between_order=inp.groups)
        except DesignError as e:
            remarks.append(Markup("<strong>The mixed model of {} cannot be fitted.</strong> "
                                  "Why: {}").format(name, str(e)))
            continue
        key = f"mixed_model_{dv}"
        rows = [(text(ANOVA_LABELS.get(str(r["source"]), str(r["source"]))),
                 num(r["statistic"], 2), Cell(r["df1"], "df", 0, "right"),
                 Cell(r["p_value"], "p", 3, "right"))
                for _, r in result.effects.iterrows()]
        var = result.variance.set_index("component")["std"]
        note = Markup(
            "{} ~ group &times; block + (1 | participant), fitted by {} (statsmodels MixedLM, "
            "equal to R lme4 to 1e-6); type 3 Wald &chi;<sup>2</sup> tests. {} observations of "
            "{} participants; SD of the participant intercepts {}, residual SD {}{}.").format(
            name.capitalize(), "REML" if result.reml else "ML", len(data), result.n_subjects,
            fmt_num(float(var.iloc[0]), 2), fmt_num(float(var.iloc[-1]), 2),
            " (singular fit: the intercept variance is at its boundary)"
            if result.singular else "")
        tables.append(TableView(f"table-{key}", f"Linear mixed model of {name}",
                                ("Effect", Markup("Wald &chi;<sup>2</sup>"), Markup("<i>df</i>"),
                                 Markup("<i>p</i>")), tuple(rows), csv=f"tables/{key}.csv",
                                note=note))
        csv[key] = result.effects
        csv[f"{key}_coefficients"] = result.coefficients
    para = Markup(
        "Assumptions, unlike the robust ANOVA's: the block means are normal around the model "
        "with one residual variance in every group and block, and the participants differ only "
        "by a constant (compound symmetry); missing blocks are missing at random. With few "
        "participants the Wald tests are anti-conservative; read them beside the robust "
        "ANOVA, not instead of it. The coefficients (treatment coding, the first group and "
        "block as reference) are in the CSV tables.")
    return Section(sid, title, paragraphs=(para,), tables=tuple(tables),
                   remarks=tuple(remarks), csv_tables=csv)
