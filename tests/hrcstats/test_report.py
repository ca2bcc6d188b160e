"""The HTML report (hrcstats.report) on a tiny synthetic study: sections, files, determinism,
self-containment, atomic replacement, report kinds, the comparison and the command line.

Every report here runs the real statistics engine (hrcstats.stats), bootstrap tests included."""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent))
from _report_support import write_tiny_study, write_tiny_surveys

from hrcstats import load_study
from hrcstats.cli import app
from hrcstats.manifest import Manifest
from hrcstats.outputs import OutputError
from hrcstats.report import KindError, ReportError, available_kinds, build_report, load_kind
from hrcstats.report.formatting import fmt_ci, fmt_num, fmt_r
from hrcstats.stats import robust_between_effects, robust_mixed_anova

THESIS_SECTIONS = [s.id for s in load_kind("thesis").sections]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return write_tiny_study(tmp_path_factory.mktemp("tiny") / "study", per_group=2, blocks=4)


@pytest.fixture(scope="module")
def tiny_other(tmp_path_factory) -> Path:
    return write_tiny_study(tmp_path_factory.mktemp("other") / "study", seed=11, blocks=4,
                            title="Other tiny study")


@pytest.fixture(scope="module")
def plain_report(tiny, tmp_path_factory) -> Path:
    """The thesis report of the tiny study (2 + 2 participants, 4 blocks, no questionnaires)."""
    return build_report(tiny, out_dir=tmp_path_factory.mktemp("plain") / "r")


@pytest.fixture(scope="module")
def full_report(tmp_path_factory) -> tuple[Path, object]:
    """The thesis report of a tiny study with questionnaires (3 + 3 participants, 4 blocks),
    with the statistics engine."""
    root = write_tiny_study(tmp_path_factory.mktemp("full") / "study", per_group=3, blocks=4)
    write_tiny_surveys(root, blocks=4)
    study = load_study(root)
    return build_report(study, out_dir=root / "report"), study


def sections_of(html: str) -> list[str]:
    return re.findall(r'<section id="section-([a-z_]+)"', html)


def notes_of(html: str) -> dict[str, str]:
    found = re.findall(r'<section id="section-([a-z_]+)".*?</h2>\n(<p class="note">(.*?)</p>)?',
                       html, flags=re.S)
    return {sid: note for sid, _, note in found if note}


def test_kinds_are_listed_and_valid():
    assert set(available_kinds()) >= {"thesis", "summary"}
    for name in available_kinds():
        kind = load_kind(name)
        assert kind.sections and kind.template


def test_thesis_kind_lists_every_section_of_the_issue():
    assert set(THESIS_SECTIONS) >= {
        "participants", "personality", "attitudes", "interaction_time", "learning_curves",
        "distance", "heatmaps", "normality", "mann_whitney", "robust_anova", "mixed_model",
        "judgement_of_control", "collaboration"}


def test_report_of_a_study_without_questionnaires(plain_report):
    html = plain_report.read_text(encoding="utf-8")
    tmp_path = plain_report.parent.parent
    assert sections_of(html) == THESIS_SECTIONS
    notes = notes_of(html)
    # sections whose data are absent, or whose test the design cannot take, show one line
    assert set(notes) == {"personality", "attitudes", "normality", "judgement_of_control",
                          "collaboration", "data_notes"}
    assert "no ipip50 scores" in notes["personality"]
    # 2 participants per group: Shapiro-Wilk needs 3 (the engine's DesignError, shown)
    assert "at least 3 values per cell" in notes["normality"]
    figures = sorted(p.name for p in (tmp_path / "r" / "figures").iterdir())
    assert "heatmaps.svg" in figures and "heatmaps.png" in figures
    assert "learning_mean_score.svg" in figures and "participants_wins.png" in figures
    tables = {p.stem for p in (tmp_path / "r" / "tables").iterdir()}
    assert {"participants", "interaction_time", "learning_curves", "blocks", "distance",
            "heatmap_goal_band", "mann_whitney", "robust_anova_bootstrap"} <= tables
    assert "robust_anova" not in tables  # singular: the bootstrap tests instead


def test_default_output_folder_is_study_report(tmp_path):
    study = write_tiny_study(tmp_path / "s", per_group=2, blocks=2, reference=False)
    index = build_report(study, kind="summary")
    assert index == study.resolve() / "report" / "index.html"


def test_rerun_is_byte_identical(tiny, plain_report, tmp_path):
    # the real engine, the seeded bootstrap tests of the singular robust ANOVA included
    a = plain_report.parent
    b = build_report(tiny, out_dir=tmp_path / "b").parent
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert files_a == files_b
    assert Path("tables/robust_anova_bootstrap.csv") in files_a
    for rel in files_a:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_html_is_self_contained(full_report):
    html = full_report[0].read_text(encoding="utf-8")
    assert not re.search(r'(src|href)\s*=\s*"(https?:)?//', html)
    assert "<link" not in html and "<script" not in html
    images = re.findall(r'<img src="([^"]+)"', html)
    assert images and all(src.startswith("data:image/svg+xml;base64,") for src in images)
    assert html.count("<figure") == len(images)


def test_existing_report_is_replaced_only_when_complete(tiny, tmp_path, monkeypatch):
    out = tmp_path / "r"
    build_report(tiny, out_dir=out, kind="summary")
    (out / "index.html").write_text("old")
    import hrcstats.report.render as render

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(render, "_write_csv", broken)
    with pytest.raises(RuntimeError):
        build_report(tiny, out_dir=out, kind="summary")
    assert (out / "index.html").read_text() == "old"  # the old report is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["r"]  # no partial folder left behind
    monkeypatch.undo()
    build_report(tiny, out_dir=out, kind="summary")
    assert (out / "index.html").read_text() != "old"
    assert [p.name for p in tmp_path.iterdir()] == ["r"]


def test_refuses_to_replace_a_folder_that_is_not_a_report(tiny, tmp_path):
    out = tmp_path / "data"
    out.mkdir()
    (out / "precious.csv").write_text("1,2\n")
    with pytest.raises(OutputError, match=r"holds entries hrcstats report did not write "
                       r"\(precious.csv\) without a marker; refusing to replace it"):
        build_report(tiny, out_dir=out)
    assert (out / "precious.csv").read_text() == "1,2\n"


def test_a_file_added_to_a_report_stops_its_replacement(tiny, tmp_path):
    out = tmp_path / "r"
    build_report(tiny, out_dir=out, kind="summary")
    (out / "my_notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"did not write \(my_notes.txt\)"):
        build_report(tiny, out_dir=out, kind="summary")
    assert (out / "my_notes.txt").read_text() == "mine"


def test_summary_kind_and_a_custom_kind_folder(tiny, tmp_path):
    html = build_report(tiny, out_dir=tmp_path / "s", kind="summary").read_text()
    assert sections_of(html) == [s.id for s in load_kind("summary").sections]
    kind = tmp_path / "lab_kind"
    (kind / "sections").mkdir(parents=True)
    (kind / "report.toml").write_text(
        'title = "Lab report"\ntemplate = "page.html.j2"\n[options]\nsd = "population"\n'
        '[[sections]]\nid = "interaction_time"\ntitle = "Time on task"\n'
        '[[sections]]\nid = "distance"\n')
    (kind / "page.html.j2").write_text(
        '{% extends "_shared/base.html.j2" %}{% block preface %}<p>Our lab</p>{% endblock %}')
    (kind / "sections" / "distance.html.j2").write_text(
        '<section id="{{ section.anchor }}"><h2>{{ section.title }}</h2>'
        '<p class="custom">{{ section.tables[0].rows[0][2] | fmt_cell }}</p></section>\n')
    html = build_report(tiny, out_dir=tmp_path / "c", kind=kind).read_text()
    assert sections_of(html) == ["interaction_time", "distance"]
    assert "<p>Our lab</p>" in html and "Time on task" in html
    assert re.search(r'<p class="custom">\d+</p>', html)
    assert "population standard deviation" not in html  # interaction time shows both SDs


def test_kind_errors_are_clear(tiny, tmp_path):
    with pytest.raises(KindError, match="not found"):
        build_report(tiny, out_dir=tmp_path / "x", kind="nonexistent")
    kind = tmp_path / "bad"
    kind.mkdir()
    (kind / "report.toml").write_text('template = "p.html.j2"\n[[sections]]\nid = "anova"\n')
    (kind / "p.html.j2").write_text("x")
    with pytest.raises(KindError, match="unknown section id 'anova'"):
        build_report(tiny, out_dir=tmp_path / "x", kind=kind)


def test_undefined_template_variable_is_an_error(tiny, tmp_path):
    kind = tmp_path / "k"
    kind.mkdir()
    (kind / "report.toml").write_text('template = "p.html.j2"\n[[sections]]\nid = "overview"\n')
    (kind / "p.html.j2").write_text("{{ report.no_such_field }}")
    with pytest.raises(ReportError, match="no_such_field"):
        build_report(tiny, out_dir=tmp_path / "x", kind=kind)
    assert not (tmp_path / "x").exists()


def test_text_from_the_study_is_escaped(tmp_path):
    study = write_tiny_study(tmp_path / "s", per_group=2, blocks=2, title="<script>x</script>")
    html = build_report(study, out_dir=tmp_path / "r", kind="summary").read_text()
    assert "<script>" not in html and "&lt;script&gt;x&lt;/script&gt;" in html


def test_statistics_sections_with_the_stats_module(full_report):
    out = full_report[0].parent
    html = full_report[0].read_text()
    notes = notes_of(html)
    assert "mann_whitney" not in notes and "normality" not in notes
    mw = pd.read_csv(out / "tables" / "mann_whitney.csv")
    assert list(mw[["block", "variable"]].itertuples(index=False, name=None)) == [
        ("first", "Score"), ("first", "Wins"), ("last", "Score"), ("last", "Wins")]
    assert set(mw["u_group"]) == {"TL"}  # the thesis kind reports U of TL (group_order)
    # the rank-biserial r's interval (effectsize's, checked in tests/hrcstats/stats/)
    assert (mw["ci_low"] < mw["effect_size"]).all() and (mw["effect_size"] < mw["ci_high"]).all()
    last = mw.iloc[2]
    section = html.split('id="section-mann_whitney"')[1].split("</section>")[0]
    assert (f"<i>r<sub>rb</sub></i> = {fmt_r(last['effect_size'])}, 95% CI "
            f"{fmt_ci(last['ci_low'], last['ci_high'], bounded=True)}") in section
    assert {"n_TL", "n_NoTL", "median_TL", "median_NoTL"} <= set(mw.columns)
    assert "<i>U</i> is the statistic of group TL" in html
    normality = pd.read_csv(out / "tables" / "normality.csv")
    assert len(normality) == 8  # 2 blocks x 2 variables x 2 groups
    assert (out / "tables" / "robust_anova.csv").exists()


def test_singular_design_says_why_and_what_would_work(tiny, tmp_path):
    out = tmp_path / "r"
    html = build_report(tiny, out_dir=out, kind="summary").read_text()
    # 2 participants per group, 4 blocks: the Johansen test is singular; the report says why
    # and what would work instead of failing
    section = html.split('id="section-robust_anova"')[1].split("</section>")[0]
    assert "cannot be computed" in section and "singular" in section
    assert re.search(r"what (to try|would work)", section, flags=re.I)
    assert "fewer within" in section
    assert not (out / "tables" / "robust_anova.csv").exists()
    assert "Bootstrap tests instead (sppba, sppbb, sppbi; 500 resamples, seed 2024)" in section
    boot = pd.read_csv(out / "tables" / "robust_anova_bootstrap.csv")
    assert list(boot["test"]) == ["sppba", "sppbb", "sppbi"]
    assert boot["p_value"].between(0, 1).all()
    assert (boot["nboot"] == 500).all()


def test_robust_anova_table_when_the_design_allows_it(tmp_path):
    # the section's table is the library's robust_mixed_anova (checked against WRS2 in
    # tests/hrcstats/stats/) on the report's block table, with the kind's tr = 0.2
    study = write_tiny_study(tmp_path / "s", per_group=8, blocks=2, reference=False)
    out = tmp_path / "r"
    html = build_report(study, out_dir=out, kind="summary").read_text()
    table = pd.read_csv(out / "tables" / "robust_anova.csv")
    assert list(table["source"]) == ["group", "block", "group:block"]
    blocks = pd.read_csv(out / "tables" / "blocks.csv")
    want = robust_mixed_anova(blocks[blocks["phase"] == "test"], dv="mean_normalized_distance",
                              between="group", within="block", subject="participant",
                              tr=0.2).table
    np.testing.assert_allclose(table["statistic"], want["statistic"], rtol=1e-6)  # CSV: 10 digits
    row = want.iloc[0]
    assert (f"Group: <i>F</i>(1, {row['df2']:.2f}) = {row['statistic']:.2f}, <i>p</i> ") in html
    assert "16 participants with a unique id each (NoTL: 8, TL: 8)" in html
    # the group row carries the AKP robust d of TL - NoTL on the participants' means
    # (robust_between_effects, checked against WRS2's steps in tests/hrcstats/stats/) with the
    # kind's bootstrap settings (500 resamples, seed 2024)
    effects = robust_between_effects(blocks[blocks["phase"] == "test"],
                                     dv="mean_normalized_distance", between="group",
                                     within="block", subject="participant", tr=0.2, nboot=500,
                                     rng=2024, between_order=["TL", "NoTL"])
    group = table.set_index("source").loc["group"]
    assert group["effect_size_kind"] == "akp_robust_d"
    for column in ("effect_size", "ci_low", "ci_high"):
        assert group[column] == pytest.approx(effects.iloc[0][column], rel=1e-6)  # CSV
    assert table.loc[1:, "effect_size"].isna().all()
    section = html.split('id="section-robust_anova"')[1].split("</section>")[0]
    d = effects.iloc[0]
    assert (f"<i>d<sub>AKP</sub></i> = {fmt_num(d['effect_size'])}, 95% CI "
            f"{fmt_ci(d['ci_low'], d['ci_high'])}") in section
    assert "<i>d</i><sub>AKP</sub></th>" in section and "of group TL minus group NoTL" in section


def test_questionnaire_sections_with_scores(full_report):
    index, study = full_report
    out = index.parent
    html = index.read_text()
    notes = notes_of(html)
    for sid in ("personality", "attitudes", "collaboration", "judgement_of_control"):
        assert sid not in notes, sid
    # one figure per instrument, both groups side by side, every participant a point
    assert (out / "figures" / "personality_ipip50.svg").exists()
    assert not (out / "figures" / "personality_ipip50_tl.svg").exists()
    svg = (out / "figures" / "personality_ipip50.svg").read_text()
    assert "<text" in svg and "Extraversion" in svg
    assert (out / "figures" / "judgement_of_control.png").exists()
    summary = pd.read_csv(out / "tables" / "attitudes_gaais.csv")
    scores = study.scores
    want = scores[(scores.instrument == "gaais") & (scores.group == "TL")
                  & (scores.subscale == "positive")]["score"]
    got = summary[(summary.group == "TL") & (summary.subscale == "positive")]
    assert got["mean"].iloc[0] == pytest.approx(want.mean())
    assert got["sd"].iloc[0] == pytest.approx(want.std(ddof=1))
    assert "thesis_difference" in set(summary["subscale"])  # the thesis-style extra
    assert "no pvq21 scores" in html  # the part without data says so
    demographics = pd.read_csv(out / "tables" / "demographics.csv")
    assert list(demographics["item"]) == ["dem_gender", "dem_age", "dem_hand", "game_exp",
                                          "game_platform"]
    assert (demographics["n"] == 6).all()
    rel = pd.read_csv(out / "tables" / "collaboration_hrc_questionnaire2_reliability.csv")
    assert {"fluency", "alliance"} <= set(rel["subscale"]) and "alpha" in rel
    assert (out / "tables" / "robust_anova_joc.csv").exists()
    joc = pd.read_csv(out / "tables" / "judgement_of_control.csv")
    assert sorted(joc["block"].unique()) == [1, 2, 3, 4]


def test_compare_puts_two_studies_side_by_side(tiny, tiny_other, tmp_path):
    out = tmp_path / "r"
    html = build_report(tiny, out_dir=out, compare=tiny_other, kind="summary").read_text()
    assert sections_of(html)[-1] == "comparison"
    section = html.split('id="section-comparison"')[1]
    assert "Other tiny study" in section
    assert (out / "figures" / "comparison_mean_score.svg").exists()
    times = pd.read_csv(out / "tables" / "comparison_interaction_time.csv")
    assert list(times["study"].unique()) == ["Tiny study", "Other tiny study"]
    assert (out / "tables" / "comparison_mann_whitney.csv").exists()
    assert "Robust mixed ANOVA" in section and "cannot be computed" in section


def test_progress_is_reported(tiny, tmp_path):
    seen: list[str] = []
    build_report(tiny, out_dir=tmp_path / "r", kind="summary", progress=seen.append)
    assert seen[0] == "reading the study" and seen[-1] == "writing the report"


def test_cli_report(tiny, tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["report", str(tiny), "--out", str(tmp_path / "r"),
                                 "--kind", "summary"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "r" / "index.html").is_file()
    result = runner.invoke(app, ["report", str(tmp_path / "missing")])
    assert result.exit_code == 1
    assert "error:" in result.output and "does not exist" in result.output
    result = runner.invoke(app, ["report", str(tiny), "--kind", "nope", "--out",
                                 str(tmp_path / "x")])
    assert result.exit_code == 1 and "not found" in result.output
    help_text = runner.invoke(app, ["report", "--help"]).output
    assert "--compare" in help_text and "--kind" in help_text


def test_mixed_model_section_reports_the_models_of_score_and_distance(tmp_path):
    # The section's table is the library's linear_mixed_model (checked against lme4 in
    # tests/hrcstats/stats/) on the report's block table, for both outcomes.
    from hrcstats import load_study
    from hrcstats.datasets import example_study_path
    from hrcstats.measures import block_measures, normalized_distance
    from hrcstats.report.render import build_report
    from hrcstats.stats import linear_mixed_model

    study = load_study(example_study_path())
    out = build_report(study, out_dir=tmp_path / "r", kind="summary").parent
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "Linear mixed model of score" in html and "compound symmetry" in html
    games = study.games[study.games["phase"] == "test"]
    # the summary kind normalises distances by the block's longest game, as the thesis's stats
    blocks = block_measures(games.assign(normalized_distance=normalized_distance(
        games, by="block_max")))
    for dv in ("mean_score", "mean_normalized_distance"):
        table = pd.read_csv(out / "tables" / f"mixed_model_{dv}.csv")
        want = linear_mixed_model(blocks, dv=dv, between="group", within="block",
                                  subject="participant", between_order=study.groups).effects
        np.testing.assert_allclose(table["statistic"], want["statistic"], rtol=1e-9)
        np.testing.assert_allclose(table["p_value"], want["p_value"], rtol=1e-9)
        # R^2 and the coefficients' Wald intervals (checked against R in tests/hrcstats/stats/)
        model = linear_mixed_model(blocks, dv=dv, between="group", within="block",
                                   subject="participant", between_order=study.groups)
        fit = pd.read_csv(out / "tables" / f"mixed_model_{dv}_fit.csv").iloc[0]
        assert fit["r2_marginal"] == pytest.approx(model.r2_marginal, rel=1e-6)  # CSV
        assert fit["r2_conditional"] == pytest.approx(model.r2_conditional, rel=1e-6)
        assert (f"marginal <i>R</i><sup>2</sup> = {fmt_r(model.r2_marginal)}, conditional "
                f"<i>R</i><sup>2</sup> = {fmt_r(model.r2_conditional)}") in html
        coefficients = pd.read_csv(out / "tables" / f"mixed_model_{dv}_coefficients.csv")
        np.testing.assert_allclose(coefficients[["ci_low", "ci_high"]],
                                   model.coefficients[["ci_low", "ci_high"]], rtol=1e-6)
    assert "Fixed effects of the linear mixed model of score" in html
    assert ">Intercept (NoTL, block Baseline)</td>" in html and "TL \u00d7 block 6" in html


def test_figures_drawn_in_parallel_are_the_bytes_drawn_one_by_one(tiny, tmp_path, monkeypatch):
    # the figures are drawn by forked workers where the machine has several CPUs; each figure
    # is drawn start to end by one process, so the files do not depend on the number of workers
    import hrcstats.report.figures as figures

    monkeypatch.setattr(figures, "available_cpus", lambda: 1)
    serial = build_report(tiny, out_dir=tmp_path / "serial", kind="summary").parent
    monkeypatch.setattr(figures, "available_cpus", lambda: 3)
    parallel = build_report(tiny, out_dir=tmp_path / "parallel", kind="summary").parent
    names = sorted(p.relative_to(serial) for p in serial.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(parallel) for p in parallel.rglob("*") if p.is_file())
    assert len([n for n in names if n.suffix == ".png"]) == 4
    for rel in names:
        assert (serial / rel).read_bytes() == (parallel / rel).read_bytes(), rel


def test_heatmaps_take_the_goal_and_the_workspace_from_the_study(tmp_path, monkeypatch):
    import hrcstats.report.sections.games as games
    from hrcstats.measures import occupancy

    study = write_tiny_study(tmp_path / "s", per_group=2, blocks=2, reference=False)
    manifest = Manifest.read(study)
    dataclasses.replace(manifest, design=dataclasses.replace(
        manifest.design, goal=(-0.3, 0.2), workspace=((-0.4, -0.15), (0.15, 0.35)))).write(study)
    workspaces = []

    def spy(steps, **kwargs):
        workspaces.append(kwargs["workspace"])
        return occupancy(steps, **kwargs)

    monkeypatch.setattr(games, "occupancy", spy)
    out = build_report(study, out_dir=tmp_path / "r").parent
    assert workspaces and all(w == {"x": (-0.4, -0.15), "y": (0.15, 0.35)} for w in workspaces)
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "of the goal (-0.3, 0.2) on that axis" in html
    band = pd.read_csv(out / "tables" / "heatmap_goal_band.csv")
    steps = load_study(study).steps
    first = steps[(steps["phase"] == "test") & (steps["block"] == 1)
                  & (steps["group"] == "TL")]
    row = band[(band["team"] == "TL: pooled (2 participants)") & (band["block"] == 1)].iloc[0]
    assert row["share_y_at_goal"] == pytest.approx(((first["y"] - 0.2).abs() <= 0.01).mean())


def test_agents_section_gives_each_groups_agent_measures(tiny, plain_report):
    """The section's table is the group mean and SD of hrcstats.measures.agent_behaviour over
    the participants, per test block."""
    from hrcstats.measures import agent_behaviour

    study = load_study(tiny)
    per = agent_behaviour(study.steps[study.steps["phase"] == "test"], study.design.workspace[0])
    want = per.groupby(["group", "block"])[["agent_repeat", "agent_entropy",
                                           "agent_at_wall"]].agg(["mean", "std"])
    got = pd.read_csv(plain_report.parent / "tables" / "agents.csv").set_index(["group",
                                                                                 "block"])
    for dv in ("agent_repeat", "agent_entropy", "agent_at_wall"):
        for (g, b), row in want.iterrows():
            assert got.loc[(g, b), f"{dv}_mean"] == pytest.approx(row[(dv, "mean")])
            assert got.loc[(g, b), f"{dv}_sd"] == pytest.approx(row[(dv, "std")])
    figures = {p.name for p in (plain_report.parent / "figures").iterdir()}
    assert {"agents.svg", "agents.png"} <= figures


def test_the_block_table_names_its_distance_normalisation(plain_report):
    """The thesis kind normalises by the block's longest game (its statistics' choice); the
    report's blocks.csv says so in every row, where `hrcstats blocks` says the study's."""
    blocks = pd.read_csv(plain_report.parent / "tables" / "blocks.csv")
    assert blocks["distance_normalization"].eq("block_max").all()
    columns = list(blocks.columns)
    assert columns.index("distance_normalization") == columns.index(
        "mean_normalized_distance") + 1


def test_figures_for_papers_keep_their_text_and_print_at_300_dpi(tiny, tmp_path):
    """--figures pdf,svg,png: SVG text is <text> (no glyphs drawn as paths), the PDF embeds
    TrueType fonts (no Type 3), the PNG says 300 dpi (11,811 pixels per metre in its pHYs
    chunk); the same study gives the same bytes."""
    import struct

    a = build_report(tiny, out_dir=tmp_path / "a", figures=["pdf", "svg", "png"]).parent
    b = build_report(tiny, out_dir=tmp_path / "b", figures=["pdf", "svg", "png"]).parent
    names = sorted(p.name for p in (a / "figures").iterdir())
    stems = {Path(n).stem for n in names}
    assert names == sorted(f"{s}.{x}" for s in stems for x in ("pdf", "png", "svg"))
    for stem in stems:
        svg = (a / "figures" / f"{stem}.svg").read_text()
        assert "<text" in svg and "DejaVuSans-" not in svg, stem
        pdf = (a / "figures" / f"{stem}.pdf").read_bytes()
        assert b"/FontFile2" in pdf and b"/Type3" not in pdf, stem
        png = (a / "figures" / f"{stem}.png").read_bytes()
        at = png.index(b"pHYs")
        assert struct.unpack(">IIB", png[at + 4: at + 13]) == (11811, 11811, 1), stem
    for name in names:
        assert (a / "figures" / name).read_bytes() == (b / "figures" / name).read_bytes(), name
    only_png = build_report(tiny, out_dir=tmp_path / "c", figures=["png"]).parent
    assert {p.suffix for p in (only_png / "figures").iterdir()} == {".png"}
    with pytest.raises(ReportError, match="choose from svg, png, pdf"):
        build_report(tiny, out_dir=tmp_path / "d", figures=["eps"])
