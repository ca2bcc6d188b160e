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
from hrcstats.report.formatting import (
    apa_p,
    apa_stat,
    fmt_ci,
    fmt_df,
    fmt_num,
    fmt_r,
    is_missing,
)
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.options import (
    MannWhitneyOptions,
    MixedModelOptions,
    NormalityOptions,
    RobustAnovaOptions,
)
from hrcstats.report.views import Cell, Section, TableView, integer, num, text
from hrcstats.stats import (
    MixedModelResult,
    linear_mixed_model,
    mann_whitney,
    normality,
    robust_between_effects,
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


def _percent(confidence: Any) -> str:
    """A confidence level as a percentage: 0.95 -> "95%"."""
    return f"{fmt_num(float(confidence) * 100, 0)}%"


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
        interval = fmt_ci(r["ci_low"], r["ci_high"], bounded=True)
        method = str(r["method"]).replace("+", " + ")
        rows.append((text(r["block_label"]), text(r["variable"]),
                     *[text(f"{fmt_num(r[f'median_{g}'], 1)} ({r[f'n_{g}']})") for g in order],
                     num(u, 1), Cell(p, "p", 3, "right"), Cell(es, "r", 2, "right"),
                     Cell(interval, "text", 2, "right"), text(method or None)))
        sentences.append(Markup("{}, block {}: {}, {}, {}, {} CI {}").format(
            r["variable"], r["block_label"], apa_stat("U", fmt_num(u, 1)), apa_p(p),
            apa_stat(Markup("r<sub>rb</sub>"), fmt_r(es)), _percent(r["confidence"]),
            interval))
    first = table.iloc[0]
    kind = str(first["effect_size_kind"]).replace("_", "-").replace(
        "rank-biserial", "rank-biserial correlation")
    note = Markup(
        "Mann-Whitney U test, two-sided, of the per-participant block values (mean score of "
        "the block's games; number of wins of 10): the exact distribution of U without ties "
        "and small groups, else the normal approximation with tie and continuity correction "
        "(scipy's and R's rule). <i>U</i> is the statistic of group {}; effect size: the {} "
        "(positive when group {} tends to be higher), with its {} confidence interval "
        "(normal on Fisher's <i>z</i> of <i>r</i>, standard error sqrt((<i>n</i><sub>1</sub> + "
        "<i>n</i><sub>2</sub> + 1) / (3 <i>n</i><sub>1</sub> <i>n</i><sub>2</sub>)), as R's "
        "effectsize::rank_biserial). <i>n</i> per group in parentheses.").format(
        str(first["u_group"]), kind, str(first["u_group"]), _percent(first["confidence"]))
    view = TableView(
        "table-mann-whitney", "Mann-Whitney U tests of the first and last test block "
        "(thesis Table 6.3)",
        ("Block", "Variable", *[Markup("{} <i>Mdn</i> (<i>n</i>)").format(g) for g in order],
         Markup("<i>U</i>"), Markup("<i>p</i>"), Markup("<i>r</i><sub>rb</sub>"),
         f"{_percent(first['confidence'])} CI", "Method"),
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
    effects, effect_remark = _between_effect_sizes(inp, data, dv, opts)
    if effects is not None:
        between_row = effects.iloc[0]
        for column in ("effect_size", "effect_size_kind", "ci_low", "ci_high"):
            table.loc[table["source"] == "group", column] = between_row[column]
    rows, sentences = [], []
    for _, r in table.iterrows():
        source = str(r["source"])
        stat, df1, df2, p = r["statistic"], r["df1"], r["df2"], r["p_value"]
        d, low, high = r["effect_size"], r["ci_low"], r["ci_high"]
        interval = fmt_ci(low, high) if not is_missing(d) else None
        rows.append((text(ANOVA_LABELS.get(source, source)), num(stat, 3),
                     Cell(df1, "df", 2, "right"), Cell(df2, "df", 2, "right"),
                     Cell(p, "p", 3, "right"), num(d, 2), Cell(interval, "text", 2, "right")))
        sentence = Markup("{}: <i>F</i>({}, {}) = {}, {}").format(
            ANOVA_LABELS.get(source, source), fmt_df(df1), fmt_df(df2), fmt_num(stat, 2),
            apa_p(p))
        if interval is not None:
            sentence += Markup(", {}, {} CI {}").format(
                apa_stat(Markup("d<sub>AKP</sub>"), fmt_num(d, 2)),
                _percent(_confidence(effects)), interval)
        sentences.append(sentence)
    n = data["participant"].nunique()
    note = Markup(
        "Robust two-way mixed ANOVA on {}% trimmed means (Johansen-type test, as WRS2's "
        "bwtrim), between: group, within: block; {} participants with a unique id each "
        "({}). The statistic is the Johansen <i>F</i> (WRS2's Q).").format(
        fmt_num(opts.tr * 100, 0), n, ", ".join(
            f"{g}: {data.loc[data['group'] == g, 'participant'].nunique()}" for g in inp.groups))
    if effects is not None:
        first = effects.iloc[0]
        note += Markup(
            " bwtrim reports no effect size; <i>d</i><sub>AKP</sub> is the robust Cohen's "
            "<i>d</i> of Algina, Keselman and Penfield (WRS2's akp.effect: the difference of "
            "the {}% trimmed means over the pooled winsorized standard deviation, scaled to "
            "estimate Cohen's <i>d</i> under normality) of group {} minus group {}, on each "
            "participant's mean over the blocks, the comparison the group effect tests; its "
            "{} percentile bootstrap interval resamples the participants within each group "
            "({} resamples, seed {}).").format(
            fmt_num(opts.tr * 100, 0), str(first["first"]), str(first["second"]),
            _percent(first["confidence"]), int(first["nboot"]), opts.seed)
    header: tuple[Any, ...] = ("Effect", Markup("<i>F</i>"), Markup("<i>df</i><sub>1</sub>"),
                               Markup("<i>df</i><sub>2</sub>"), Markup("<i>p</i>"),
                               Markup("<i>d</i><sub>AKP</sub>"),
                               f"{_percent(_confidence(effects))} CI")
    view = TableView(f"table-robust-anova-{key}", f"Robust mixed ANOVA on {name}", header,
                     tuple(rows), csv=f"tables/{key}.csv", note=note)
    summary = Markup("; ").join(sentences) + Markup(".")
    if effect_remark:
        summary += Markup(" ") + effect_remark
    remarks.insert(0, summary)
    return view, table, remarks


_CONFIDENCE = 0.95
"""Confidence level of the effect sizes' intervals in the tests' tables."""


def _confidence(effects: pd.DataFrame | None) -> float:
    return _CONFIDENCE if effects is None else float(effects["confidence"].iloc[0])


def _between_effect_sizes(inp: StudyInputs, data: pd.DataFrame, dv: str,
                          opts: RobustAnovaOptions | Any) -> tuple[pd.DataFrame | None, Markup]:
    """The AKP robust d of the two groups (the transfer group first, as the Mann-Whitney
    tests), on the participants' means and per block; and the sentence that gives the first
    and the last block's, or why there is none."""
    present = set(data["group"])
    order = [g for g in test_order(inp, ()) if g in present]
    if len(order) != 2 or len(present) != 2:
        return None, Markup("The robust effect size (AKP <i>d</i>) compares two groups; this "
                            "table has {}.").format(len(present))
    try:
        effects = robust_between_effects(
            data, dv=dv, between="group", within="block", subject="participant", tr=opts.tr,
            nboot=opts.nboot, confidence=_CONFIDENCE, rng=opts.seed, between_order=order)
    except DesignError as e:
        return None, Markup("No robust effect size (AKP <i>d</i>): {}").format(str(e))
    blocks = effects.iloc[1:]
    ends = [blocks.iloc[0], blocks.iloc[-1]] if len(blocks) > 1 else [blocks.iloc[0]]
    parts = [Markup("block {}: {} {}").format(
        inp.label(int(r["within_level"])), fmt_num(r["effect_size"], 2),
        fmt_ci(r["ci_low"], r["ci_high"])) for r in ends]
    return effects, Markup("<i>d</i><sub>AKP</sub> of {} minus {} in the first and the last "
                           "block, {} CI: {}.").format(
        order[0], order[1], _percent(_CONFIDENCE), Markup("; ").join(parts))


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


def _r2_text(result: MixedModelResult) -> Markup:
    return Markup("Nakagawa's marginal <i>R</i><sup>2</sup> = {}, conditional "
                  "<i>R</i><sup>2</sup> = {}").format(fmt_r(result.r2_marginal),
                                                      fmt_r(result.r2_conditional))


def _coefficient_label(inp: StudyInputs, source: str) -> str:
    """``"group[TL]:block[2]"`` -> ``"TL \u00d7 block 2"`` (block labels as the study's)."""
    if source == "Intercept":
        return f"Intercept ({inp.groups[0]}, block {inp.label(inp.first_block)})"
    parts = []
    for term in source.split(":"):
        factor, level = term[:-1].split("[", 1)
        parts.append(level if factor == "group" else f"block {inp.label(int(level))}")
    label = " \u00d7 ".join(parts)
    return label[0].upper() + label[1:]


def _coefficient_table(inp: StudyInputs, result: MixedModelResult, key: str, name: str,
                       digits: int) -> TableView:
    """The fixed-effect coefficients with their Wald intervals."""
    rows = []
    for _, r in result.coefficients.iterrows():
        rows.append((text(_coefficient_label(inp, str(r["source"]))),
                     num(r["estimate"], digits), num(r["std_error"], digits),
                     Cell(fmt_ci(r["ci_low"], r["ci_high"], digits), "text", digits, "right"),
                     num(r["statistic"], 2), Cell(r["p_value"], "p", 3, "right")))
    level = _percent(result.confidence)
    note = Markup(
        "Fixed effects of the model of {} (treatment coding: {} and block {} are the "
        "reference; a group's and a block's coefficient is its difference from them, an "
        "interaction the difference of differences). {} Wald confidence intervals and Wald "
        "<i>z</i> tests, as lme4's confint(method = \"Wald\"); {}.").format(
        name, inp.groups[0], inp.label(inp.first_block), level, _r2_text(result))
    return TableView(f"table-{key}-coefficients", f"Fixed effects of the linear mixed model of "
                     f"{name}", ("Coefficient", Markup("<i>b</i>"), Markup("<i>SE</i>"),
                                 f"{level} CI", Markup("<i>z</i>"), Markup("<i>p</i>")),
                     tuple(rows), csv=f"tables/{key}_coefficients.csv", note=note)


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
            "{} participants; SD of the participant intercepts {}, residual SD {}{}. {}.").format(
            name.capitalize(), "REML" if result.reml else "ML", len(data), result.n_subjects,
            fmt_num(float(var.iloc[0]), 2), fmt_num(float(var.iloc[-1]), 2),
            " (singular fit: the intercept variance is at its boundary)"
            if result.singular else "", _r2_text(result))
        tables.append(TableView(f"table-{key}", f"Linear mixed model of {name}",
                                ("Effect", Markup("Wald &chi;<sup>2</sup>"), Markup("<i>df</i>"),
                                 Markup("<i>p</i>")), tuple(rows), csv=f"tables/{key}.csv",
                                note=note))
        tables.append(_coefficient_table(inp, result, key, name, 3 if "distance" in dv else 2))
        csv[key] = result.effects
        csv[f"{key}_coefficients"] = result.coefficients
        csv[f"{key}_fit"] = pd.DataFrame([{
            "dv": dv, "fit": "REML" if result.reml else "ML", "n": len(data),
            "n_subjects": result.n_subjects, "log_likelihood": result.log_likelihood,
            "intercept_sd": float(var.iloc[0]), "residual_sd": float(var.iloc[-1]),
            "singular": result.singular, "r2_marginal": result.r2_marginal,
            "r2_conditional": result.r2_conditional}])
    para = Markup(
        "Assumptions, unlike the robust ANOVA's: the block means are normal around the model "
        "with one residual variance in every group and block, and the participants differ only "
        "by a constant (compound symmetry); missing blocks are missing at random. With few "
        "participants the Wald tests are anti-conservative; read them beside the robust "
        "ANOVA, not instead of it; so are the coefficients' Wald intervals (estimate &plusmn; "
        "1.96 standard errors, as lme4's confint(method = \"Wald\")). The coefficients use "
        "treatment coding: the first group and the first block are the reference. Nakagawa's "
        "<i>R</i><sup>2</sup> (as R's performance::r2_nakagawa) is the share of the variance "
        "explained by group and block (marginal) and by them and the participants together "
        "(conditional).")
    return Section(sid, title, paragraphs=(para,), tables=tuple(tables),
                   remarks=tuple(remarks), csv_tables=csv)
