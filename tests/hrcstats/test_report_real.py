"""The report of the real main study (skipped when ../shared/data/roboskel-hrc is absent).

The reference team is the expert's 70K run with target entropy 0.98 (the main study's setting;
its test scores average 68, the "around 70" that thesis section 6.1.3 describes).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from conftest import write_real_study_toml

from hrcstats.report import build_report

pytestmark = pytest.mark.realdata

EXPERT_RUN = "games_info/70K_every10_uniform_200ms_expert0.98we_LfD_TL_1"


@pytest.fixture(scope="module")
def real_report(shared_data, tmp_path_factory) -> Path:
    study = write_real_study_toml(tmp_path_factory.mktemp("main"), "main", shared_data,
                                  reference={"expert": EXPERT_RUN})
    return build_report(study, out_dir=study / "report")


def test_table_6_3_mann_whitney(real_report):
    mw = pd.read_csv(real_report.parent / "tables" / "mann_whitney.csv")
    got = list(mw[["block", "variable", "statistic"]].itertuples(index=False, name=None))
    assert got == [("first", "Score", 45.5), ("first", "Wins", 47.0), ("last", "Score", 52.0),
                   ("last", "Wins", 51.5)]
    assert mw["p_value"].round(3).tolist() == [0.165, 0.119, 0.038, 0.043]
    assert (mw["n_TL"] == 8).all() and (mw["n_NoTL"] == 8).all()


def test_table_6_4_correct_design(real_report):
    table = pd.read_csv(real_report.parent / "tables" / "robust_anova.csv").set_index("source")
    # WRS2 1.1-7 bwtrim with 16 unique ids (../shared/reference/original-study.md section 6.3)
    assert table.loc["group", "statistic"] == pytest.approx(24.414620, rel=1e-6)
    assert table.loc["group", "df2"] == pytest.approx(9.135107, rel=1e-6)
    assert table.loc["block", "statistic"] == pytest.approx(8.333690, rel=1e-6)
    assert table.loc["group:block", "p_value"] == pytest.approx(0.341279, rel=1e-5)
    # the AKP robust d of TL - NoTL on the participants' mean distance over the blocks: R code
    # following WRS2's akp.effect (tests/reference/stats/effect_sizes.R, NoTL - TL there)
    assert table.loc["group", "effect_size"] == pytest.approx(-2.655103227611964, rel=1e-6)
    assert table.loc["group", "ci_high"] < 0  # the 95% bootstrap interval excludes 0


def test_interaction_times_as_printed(real_report):
    t = pd.read_csv(real_report.parent / "tables" / "interaction_time.csv").set_index("group")
    # thesis 6.1.1: TL 21.4 +- 2.7 min, No TL 26.0 +- 1.4 min (population SD)
    assert t.loc["TL", "mean_min"] == pytest.approx(21.4, abs=0.05)
    assert t.loc["TL", "sd_population"] == pytest.approx(2.7, abs=0.05)
    assert t.loc["NoTL", "mean_min"] == pytest.approx(26.0, abs=0.05)
    assert t.loc["NoTL", "sd_population"] == pytest.approx(1.4, abs=0.05)


def test_tl_last_block_band_at_the_goal_height(real_report):
    band = pd.read_csv(real_report.parent / "tables" / "heatmap_goal_band.csv")
    last = band[band["block"] == 6].set_index("team")
    tl = last.loc["TL: pooled (8 participants)"]
    notl = last.loc["NoTL: pooled (8 participants)"]
    # Figure 6.8: most of the time y is already at the goal while x is still being found
    assert tl["share_y_at_goal_x_not"] > 0.4
    assert tl["share_y_at_goal"] > 10 * tl["share_x_at_goal"]
    assert tl["share_y_at_goal_x_not"] > notl["share_y_at_goal_x_not"] + 0.15
    first = band[band["block"] == 1].set_index("team").loc["TL: pooled (8 participants)"]
    assert tl["share_y_at_goal_x_not"] > first["share_y_at_goal_x_not"] + 0.15


def test_overview_names_the_reference_run(real_report):
    html = real_report.read_text(encoding="utf-8")
    assert "70K_every10_uniform_200ms_expert0.98we_LfD_TL_1" in html
    teams = pd.read_csv(real_report.parent / "tables" / "participants.csv")
    assert teams["n"].tolist() == [8, 8, 1]
    assert teams["test_games"].tolist() == [480, 480, 60]


def test_agents_section_shows_near_uniform_agents_in_both_groups(real_report):
    """The main study's agents (target entropy 0.98 ln 3) repeat their previous action with a
    probability near 1/3 in every test block, in both groups (the groups' means per block; the
    per-participant values are hrcstats.measures.agent_behaviour's, tested against the raw
    logs in test_measures.py)."""
    t = pd.read_csv(real_report.parent / "tables" / "agents.csv")
    groups = t[t["team"] == "group"]
    assert sorted(groups["group"].unique()) == ["NoTL", "TL"]
    assert len(groups) == 2 * 6
    assert groups["agent_repeat_mean"].between(0.30, 0.37).all()
    assert groups["agent_entropy_mean"].between(1.05, 1.0987).all()
    ref = t[t["team"] == "reference"]
    assert len(ref) == 6  # the expert's run
    html = real_report.read_text(encoding="utf-8")
    assert 'id="section-agents"' in html and "P(repeat)" in html


def test_agents_section_without_step_data(real_study_path, tmp_path):
    """The 15 initialisation runs logged no steps: the section says so in one line."""
    out = build_report(real_study_path("initialization"), out_dir=tmp_path / "r")
    html = out.read_text(encoding="utf-8")
    section = html[html.index('id="section-agents"'):]
    assert "No step data for the test games" in section[:2000]


def test_the_real_reports_latex_tables_compile(real_report, tmp_path):
    """The real main study's tables.tex through Debian's pdflatex (skipped without it)."""
    import shutil
    import subprocess

    if shutil.which("pdflatex") is None:
        pytest.skip("pdflatex not installed (apt-get install texlive-latex-recommended)")
    shutil.copy(real_report.parent / "tables" / "tables.tex", tmp_path / "tables.tex")
    run = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error",
                          "tables.tex"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stdout[-3000:]
    assert "Missing character" not in (tmp_path / "tables.log").read_text(errors="replace")
