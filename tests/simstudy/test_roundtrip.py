"""A simulated study read back by hrcstats (the only test importing both packages)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("torch")

from hrcstats import load_study
from simstudy.config import Condition
from simstudy.protocol import preset, run_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    cfg = preset("smoke", backend="kinematic", participants=3)
    path = run_study(cfg, tmp_path_factory.mktemp("rt") / "study", seed=3)
    return load_study(path)


def test_games_and_blocks_come_back(study):
    g = study.games
    assert sorted(study.games["participant"].unique()) == ["S01", "S02", "S03"]
    per = g.groupby(["participant", "phase"], observed=True).size().unstack()
    assert (per["test"] == 6).all() and (per["train"] == 4).all()
    assert list(g[g.phase == "test"]["block_label"].unique()) == ["Baseline", "2", "3"]
    win = g["outcome"] == "win"
    np.testing.assert_array_equal(g.loc[win, "score"], 161 - g.loc[win, "steps"])
    assert (g.loc[~win, "steps"] == 150).all() and (g.loc[~win, "score"] == 0).all()


def test_familiarisation_games_are_one_note_for_all_participants(study):
    fam = [n for n in study.notes if "'familiarisation' games" in n]
    assert fam == ["S01, S02, S03, expert: 1 'familiarisation' games are not test or training "
                   "games and are left out"]


def test_steps_match_games(study):
    s, g = study.steps, study.games
    counts = s.groupby(["participant", "phase", "game"], observed=True).size()
    want = g.set_index(["participant", "phase", "game"])["steps"]
    np.testing.assert_array_equal(counts.sort_index().to_numpy(), want.sort_index().to_numpy())
    assert set(np.round(s["agent_acc"].unique(), 9)) <= {0.0, 0.2, -0.2}
    assert set(np.round(s["human_action"].unique(), 9)) <= {0.0, 0.1, -0.1}
    # the travelled distance is the sum of the steps' displacements
    one = s[(s.participant == "S01") & (s.phase == "test") & (s.game == 1)]
    d = np.hypot(one.x_next - one.x, one.y_next - one.y).sum()
    assert g[(g.participant == "S01") & (g.phase == "test")]["distance_m"].iloc[0] == \
        pytest.approx(d)


def test_hrcstats_cli_validates_the_folder(study):
    from typer.testing import CliRunner

    from hrcstats.cli import app

    result = CliRunner().invoke(app, ["validate", str(study.root)])
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(app, ["blocks", str(study.root)])
    assert result.exit_code == 0 and "Baseline" in result.output


def test_survey_answers_are_scored(study):
    scores = study.scores
    assert set(scores["instrument"]) >= {"ipip50", "pvq21", "gaais", "joc", "hrc_questionnaire2"}
    assert set(scores["participant"]) == {"S01", "S02", "S03"}
    ipip = scores[scores["instrument"] == "ipip50"]
    assert ipip["score"].between(10, 50).all() and (ipip["n_answered"] == 10).all()
    joc = scores[scores["instrument"] == "joc"]
    assert set(joc["occasion"]) == {"Baseline", "2", "3"}
    assert joc["score"].between(1, 9).all()


def test_questionnaire_answers_follow_the_latent_traits(tmp_path):
    # 12 participants: scores rise (or fall) with the traits that drive them
    cfg = preset("smoke", backend="kinematic", participants=12)
    cfg = replace(cfg, protocol=replace(cfg.protocol, batches=1, updates_per_session=2,
                                        games_per_block=1, familiarisation_games=0),
                  conditions=(Condition("NoTL"),), expert=None, initialised_agents=0)
    study = load_study(run_study(cfg, tmp_path / "s", seed=4))
    import json

    sim = json.loads((study.root / "simulation.json").read_text())
    traits = {p["id"]: p["profile"]["traits"] for p in sim["participants"]}

    def r(instrument, subscale, trait):
        rows = study.scores[(study.scores["instrument"] == instrument)
                            & (study.scores["subscale"] == subscale)]
        return np.corrcoef([traits[p][trait] for p in rows["participant"]], rows["score"])[0, 1]

    assert r("ipip50", "E", "extraversion") > 0.6
    assert r("ipip50", "ES", "neuroticism") < -0.6
    assert r("gaais", "positive", "ai_attitude") > 0.6
    assert r("gaais", "negative", "ai_attitude") > 0.6  # reverse-keyed: fewer concerns


def test_questionnaire1_is_a_google_sheets_workbook_matched_without_a_column_map(study):
    text = (study.root / "study.toml").read_text(encoding="utf-8")
    q1 = text.split("[[surveys]]")[1]
    assert 'file = "surveys/questionnaire1.xlsx"' in q1 and "columns" not in q1
    assert "questionnaire1.xlsx: read sheet 'Απαντήσεις φόρμας 1'" in study.notes
    answers = study.responses[study.responses["instrument"] == "demographics"]
    assert set(answers[answers["item"] == "dem_gender"]["answer"]) <= {"woman", "man"}


def test_the_manifest_declares_the_game_geometry_and_the_expert(study):
    from hrcstats.manifest import Manifest
    from simstudy.game import GameConfig

    game = GameConfig()
    assert study.design.goal == game.goal
    assert study.design.workspace == (game.x_range, game.y_range)
    manifest = Manifest.read(study.root)
    assert manifest.source == "mcap" and manifest.references[0].label == "expert (simulated)"
    assert [t.path for t in manifest.participants] == ["logs/S01.mcap", "logs/S02.mcap",
                                                       "logs/S03.mcap"]
    text = (study.root / "study.toml").read_text(encoding="utf-8")
    assert text.startswith("# written by simstudy ") and Manifest.parse(text) == manifest


def test_a_preset_with_another_geometry_writes_it():
    import tomllib

    from hrcstats.manifest import Manifest
    from simstudy.protocol import _design

    design = _design(preset("tsitos-ppr"))  # Tsitos's workspace and goal
    assert design.goal == (-0.264, 0.242)
    assert design.workspace == ((-0.359, -0.179), (0.160, 0.340))
    written = Manifest(design, ()).to_toml()
    assert "goal = [-0.264, 0.242]\n" in written
    assert Manifest.from_table(tomllib.loads(written))[0].design == design
