"""The built-in example study is deterministic and valid."""

from __future__ import annotations

import filecmp

import pandas as pd
import pytest

from hrcstats import load_study
from hrcstats.datasets import make_example_study
from hrcstats.outputs import OutputError


def _same_tree(a, b) -> bool:
    cmp = filecmp.dircmp(a, b)
    if cmp.left_only or cmp.right_only or cmp.diff_files or cmp.funny_files:
        return False
    _match, mismatch, errors = filecmp.cmpfiles(a, b, cmp.common_files, shallow=False)
    return not mismatch and not errors and all(_same_tree(a / d, b / d) for d in cmp.common_dirs)


def test_same_seed_same_bytes(tmp_path):
    a = make_example_study(tmp_path / "a", seed=11, games_per_block=2, training_sessions=1)
    b = make_example_study(tmp_path / "b", seed=11, games_per_block=2, training_sessions=1)
    assert len(load_study(a).participants) == 16
    assert _same_tree(a, b)
    c = make_example_study(tmp_path / "c", seed=12, games_per_block=2, training_sessions=1)
    assert not _same_tree(a, c)


def test_example_study_loads_with_the_thesis_protocol(tmp_path):
    study = load_study(make_example_study(tmp_path / "ex"))
    counts = study.games.groupby(["participant", "phase"], observed=True).size()
    assert set(counts.xs("test", level="phase")) == {60}
    assert set(counts.xs("train", level="phase")) == {50}
    assert study.games["block"].max() == 6
    assert len(study.reference_games) == 110


def test_rewrite_replaces_folder(tmp_path):
    out = make_example_study(tmp_path / "ex", games_per_block=1, training_sessions=1)
    (out / "study.toml").write_text("edited")
    make_example_study(out, games_per_block=1, training_sessions=1)
    assert (out / "study.toml").read_text().startswith('format = "hrcstats-study/1"')
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_rewrite_keeps_what_it_did_not_write(tmp_path):
    """Issue 22: a file added to the folder stops the rewrite (it was deleted before)."""
    out = make_example_study(tmp_path / "ex", games_per_block=1, training_sessions=1)
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"did not write \(notes.txt\)"):
        make_example_study(out, games_per_block=1, training_sessions=1)
    assert (out / "notes.txt").read_text() == "mine"


def test_example_study_questionnaires_score_cleanly(tmp_path):
    study = load_study(make_example_study(tmp_path / "ex", games_per_block=2, training_sessions=2,
                                          participants_per_group=2))
    assert study.notes == ()
    counts = study.scores.groupby("instrument").size().to_dict()
    assert set(counts) == {"ipip50", "pvq21", "gaais", "joc", "hrc_questionnaire2"}
    joc = study.scores[study.scores["instrument"] == "joc"]
    assert sorted(joc["occasion"].unique()) == ["2", "3", "Baseline"]
    assert joc["score"].between(1, 9).all()
    ipip = study.scores[study.scores["instrument"] == "ipip50"]
    assert ipip["score"].between(10, 50).all() and len(ipip) == 4 * 5


def test_the_generator_draws_learning_curves_that_obey_the_rules(tmp_path):
    from hrcstats.measures import block_measures

    study = load_study(make_example_study(tmp_path / "ex", surveys=False))  # rules checked
    test = study.games[study.games["phase"] == "test"]
    won = test[test["outcome"] == "win"]
    assert (won["reward_sum"] == 11 - won["steps"]).all() and won["steps"].max() < 150
    blocks = block_measures(test)
    medians = blocks.groupby(["group", "block"])["mean_score"].median().unstack()
    # both groups improve from the baseline to the last block, TL more than No TL
    assert (medians[6] > medians[1] + 30).all()
    assert medians.loc["TL", 6] - medians.loc["TL", 1] > medians.loc["NoTL", 6] - medians.loc[
        "NoTL", 1]
    # won games end within 1 cm of the design's goal, and every step stays in the workspace
    steps = study.steps
    last = steps.groupby(["participant", "phase", "game"], observed=True).tail(1)
    ends = last.merge(study.games, on=["participant", "phase", "game"])
    ends = ends[ends["outcome"] == "win"]
    goal = study.design.goal
    assert (((ends["x_next"] - goal[0]) ** 2 + (ends["y_next"] - goal[1]) ** 2) ** 0.5
            <= 0.01).all()
    (x0, x1), (y0, y1) = study.design.workspace
    assert steps["x"].between(x0, x1).all() and steps["y"].between(y0, y1).all()


def test_participant_codes_name_the_teams_without_changing_the_games(tmp_path):
    small = {"games_per_block": 2, "training_sessions": 1, "participants_per_group": 2,
             "surveys": False}
    default = load_study(make_example_study(tmp_path / "p", **small))
    named = load_study(make_example_study(tmp_path / "n", participant_ids=["N1", "N2", "T1",
                                                                           "T2"], **small))
    assert [(p.id, p.group) for p in named.participants] == [
        ("N1", "NoTL"), ("N2", "NoTL"), ("T1", "TL"), ("T2", "TL")]
    assert [p.id for p in default.participants] == ["P01", "P02", "P03", "P04"]
    renamed = dict(zip(["P01", "P02", "P03", "P04"], ["N1", "N2", "T1", "T2"], strict=True))
    want = default.games.assign(participant=default.games["participant"].astype(str)
                                .map(renamed))
    pd.testing.assert_frame_equal(named.games.drop(columns="participant"),
                                  want.drop(columns="participant"))
    assert named.games["participant"].astype(str).tolist() == want["participant"].tolist()
    with pytest.raises(ValueError, match="lists 3 codes; participants_per_group = 2 needs 4"):
        make_example_study(tmp_path / "x", participant_ids=["A", "B", "C"], **small)
    with pytest.raises(ValueError, match="other than expert"):
        make_example_study(tmp_path / "x", participant_ids=["A", "B", "C", "expert"], **small)
    with pytest.raises(ValueError, match="unique non-empty codes"):
        make_example_study(tmp_path / "x", participant_ids=["A", "A", "C", "D"], **small)
    assert not (tmp_path / "x").exists()


def test_example_study_of_an_earlier_version_is_replaced_only_when_identical(tmp_path):
    """An example study written before the marker existed: rewritten when its files are those
    written now (README's first command on a checkout that ran it before), else refused."""
    from hrcstats.outputs import MARKER

    out = make_example_study(tmp_path / "ex", games_per_block=1, training_sessions=1)
    (out / MARKER).unlink()
    make_example_study(out, games_per_block=1, training_sessions=1)
    assert (out / MARKER).is_file()
    (out / MARKER).unlink()
    before = (out / "study.toml").read_bytes()
    with pytest.raises(OutputError, match=r"without a marker; refusing to replace it"):
        make_example_study(out, seed=8, games_per_block=1, training_sessions=1)
    assert (out / "study.toml").read_bytes() == before
