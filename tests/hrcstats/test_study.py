"""load_study on synthetic study folders: the tables, the design, and every broken manifest."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hrcstats import StudyError, load_study
from hrcstats.columns import GAME_COLUMNS, STEP_COLUMNS


def _edit_toml(study: Path, old: str, new: str, count: int = 1) -> None:
    path = study / "study.toml"
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def test_tables_have_the_design_columns(tiny_study):
    study = load_study(tiny_study)
    assert list(study.games.columns) == list(GAME_COLUMNS)
    assert list(study.steps.columns)[: len(STEP_COLUMNS)] == list(STEP_COLUMNS)
    assert study.design.groups == ("NoTL", "TL")
    assert [p.id for p in study.participants] == ["P01", "P02", "P03", "P04"]
    assert [p.id for p in study.references] == ["expert"]
    assert set(study.games["participant"]) == {"P01", "P02", "P03", "P04"}
    assert set(study.reference_games["group"]) == {"expert"}


def test_blocks_games_and_labels(tiny_study):
    study = load_study(tiny_study)
    g = study.games[study.games["participant"] == "P01"]
    test = g[g["phase"] == "test"]
    assert test["game"].tolist() == [1, 2, 3, 4, 5, 6]
    assert test["block"].tolist() == [1, 1, 2, 2, 3, 3]
    assert test["block_label"].tolist() == ["Baseline", "Baseline", "2", "2", "3", "3"]
    train = g[g["phase"] == "train"]
    assert train["block"].tolist() == [1, 1, 2, 2]


def test_score_outcome_and_normalized_distance(tiny_study):
    games = load_study(tiny_study).games
    np.testing.assert_array_equal(games["score"], games["reward_sum"] + 150)
    assert (games["outcome"] == "loss").eq(games["reward_sum"] == -150).all()
    won = games[games["outcome"] == "win"]
    np.testing.assert_array_equal(won["reward_sum"], 11 - won["steps"])
    np.testing.assert_allclose(games["normalized_distance"],
                               games["distance_m"] * games["duration_s"] / 30.0)


def test_normalization_option_in_manifest(tiny_study):
    _edit_toml(tiny_study, "step_s = 0.2", 'step_s = 0.2\nnormalize_distance_by = "block_max"')
    games = load_study(tiny_study).games
    longest = games.groupby(["participant", "phase", "block"], observed=True)[
        "duration_s"].transform("max")
    np.testing.assert_allclose(games["normalized_distance"],
                               games["distance_m"] * games["duration_s"] / longest)


def test_steps_match_game_lengths(tiny_study):
    study = load_study(tiny_study)
    per_game = study.steps.groupby(["participant", "phase", "game"], observed=True).size()
    lengths = study.games.set_index(["participant", "phase", "game"])["steps"]
    pd.testing.assert_series_equal(per_game.sort_index(), lengths.sort_index(),
                                   check_names=False)
    assert study.step_data["P01"] == ("test", "train")


def test_absolute_paths_and_manifest_file(tiny_study):
    run = next((tiny_study / "games_info").glob("*_P01_*"))
    _edit_toml(tiny_study, f'run = "games_info/{run.name}"', f'run = "{run.resolve()}"')
    study = load_study(tiny_study / "study.toml")
    assert study.participants[0].source == run.resolve()


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('format = "hrcstats-study/1"', 'format = "hrcstats-study/9"',
         r"format = 'hrcstats-study/9' is not understood; .* reads 'hrcstats-study/1'"),
        ('id = "P02"', 'id = "P01"', r"participant id 'P01' appears more than once"),
        ('group = "TL"', 'group = "Transfer"',
         r"'P03' is in group 'Transfer', which \[design\] groups does not declare"),
        ("run = \"games_info/70K_every10_uniform_200ms_P02", "run = \"games_info/missing",
         r"\[\[participants\]\] 'P02': run 'games_info/missing.*' does not exist"),
        ('kind = "ros1-csv"', 'kind = "rosbag"', r"\[source\] kind = 'rosbag' is not supported"),
        ("games_per_block = 2", "games_per_block = 0", r"games_per_block must be a whole number"),
        ('groups = ["NoTL", "TL"]', "", r"\[design\] has no 'groups'"),
    ],
)
def test_broken_manifests(tiny_study, old, new, message):
    _edit_toml(tiny_study, old, new)
    with pytest.raises(StudyError, match=message):
        load_study(tiny_study)


def test_every_problem_is_listed(tiny_study):
    _edit_toml(tiny_study, 'id = "P02"', 'id = "P01"')
    _edit_toml(tiny_study, 'group = "TL"', 'group = "Transfer"')
    with pytest.raises(StudyError) as info:
        load_study(tiny_study)
    assert len(info.value.problems) == 2


def test_broken_log_is_a_study_problem_naming_participant(tiny_study):
    path = next((tiny_study / "games_info").glob("*_P03_*")) / "data" / "rl_data.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:10]))
    with pytest.raises(StudyError, match=r"P03: .*rl_data\.csv: game 1"):
        load_study(tiny_study)


def test_missing_and_invalid_manifest(tmp_path):
    with pytest.raises(StudyError, match="does not exist"):
        load_study(tmp_path / "nothing")
    with pytest.raises(StudyError, match=r"has no study\.toml"):
        load_study(tmp_path)
    (tmp_path / "study.toml").write_text("format = \n")
    with pytest.raises(StudyError, match="not valid TOML"):
        load_study(tmp_path)


def test_unknown_keys_are_errors_with_the_closest_key(tiny_study):
    # a misspelt key would otherwise leave its default in force silently
    _edit_toml(tiny_study, "step_s = 0.2", "step_s = 0.2\ngames_per_blok = 5\ncolour = \"b\"")
    with pytest.raises(StudyError) as info:
        load_study(tiny_study)
    problems = [p.replace(str(tiny_study / "study.toml"), "study.toml")
                for p in info.value.problems]
    assert ("study.toml [design]: unknown key 'games_per_blok'; did you mean "
            "'games_per_block'?") in problems
    assert any(p.startswith("study.toml [design]: unknown key 'colour'; the known keys are "
                            "between, ") for p in problems)


def test_summary_mentions_groups(tiny_study):
    text = load_study(tiny_study).summary()
    assert "NoTL: 2 (P01, P02)" in text and "reference teams: expert" in text


# ---- issue 14: study.toml checked against the data and sane ranges (these were accepted, or
# raised a traceback, before) ----

@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("max_game_s = 30.0", "max_game_s = 60.0",
         r"P01: .*test_data\.csv, line \d+: reward sum -150 at 150 steps breaks the game's rules "
         r".*a lost one -300 at the time-out of 300 steps.*set \[design\] max_game_s and step_s"),
        ("max_game_s = 30.0\nstep_s = 0.2", "max_game_s = 15.0\nstep_s = 0.1",
         r"P01: .*test_data\.csv, line 2: duration [\d.]+ s does not fit \d+ steps of step_s = "
         r"0.1 s"),
        ("games_per_block = 2", "games_per_block = 100000000000000000000",
         r"games_per_block must be a whole number from 1 to 10000, got 100000000000000000000"),
        ("max_game_s = 30.0", "max_game_s = inf", r"max_game_s must be a positive number of s "
                                                  r"up to 86400, got inf"),
        ("max_game_s = 30.0", "max_game_s = nan", r"max_game_s must be a positive number"),
        ("step_s = 0.2", "step_s = 1e-300", r"max_game_s / step_s = 3e\+301 steps per game is "
                                            r"more than 100000"),
        ("step_s = 0.2", "step_s = 40.0", r"max_game_s / step_s = 0.75 is not a whole number"),
        ("step_s = 0.2", 'step_s = 0.2\nposition_tolerance_m = -1',
         r"position_tolerance_m must be a positive number of m"),
        ('test_block_labels = ["Baseline", "2", "3"]',
         'test_block_labels = ["Baseline", "2", "3", "4"]',
         r"test_block_labels names 4 blocks but the longest test log holds 3 blocks of "
         r"games_per_block = 2 games"),
        ('test_block_labels = ["Baseline", "2", "3"]', 'test_block_labels = ["B", "2", "2"]',
         r"test_block_labels lists a label twice"),
    ],
)
def test_design_values_checked_against_data_and_ranges(tiny_study, old, new, message):
    _edit_toml(tiny_study, old, new)
    with pytest.raises(StudyError, match=message):
        load_study(tiny_study)


def test_a_wider_duration_tolerance_is_a_design_key(tiny_study):
    path = next((tiny_study / "games_info").glob("*_P01_*")) / "data" / "test_data.csv"
    lines = path.read_text().splitlines(keepends=True)
    cells = lines[1].split(",")
    cells[1] = f"{float(cells[1]) + 1.5:.18e}"  # a game that took 1.5 s longer than its steps
    lines[1] = ",".join(cells)
    path.write_text("".join(lines))
    with pytest.raises(StudyError, match=r"widen \[design\] duration_tolerance_s"):
        load_study(tiny_study)
    _edit_toml(tiny_study, "step_s = 0.2", "step_s = 0.2\nduration_tolerance_s = 2.0")
    assert load_study(tiny_study).design.duration_tolerance_s == 2.0


def test_fewer_labels_than_blocks_is_a_note(tiny_study):
    _edit_toml(tiny_study, 'test_block_labels = ["Baseline", "2", "3"]',
               'test_block_labels = ["Baseline"]')
    study = load_study(tiny_study)
    assert "test blocks 2 to 3 have no label in [design] test_block_labels" in "".join(
        study.notes)
    test = study.games[study.games["phase"] == "test"]
    assert test["block_label"].unique().tolist() == ["Baseline", "2", "3"]


def test_a_participant_without_test_games_is_an_error(tiny_study):
    data = next((tiny_study / "games_info").glob("*_P02_*")) / "data"
    for name in ("test_data.csv", "rl_test_data.csv"):
        path = data / name
        path.write_text(path.read_text().splitlines(keepends=True)[0])
    with pytest.raises(StudyError, match=r"P02: .*test_data\.csv: holds no test games"):
        load_study(tiny_study)


def _run_entry(study: Path, pid: str) -> str:
    return f'run = "games_info/{next((study / "games_info").glob(f"*_{pid}_*")).name}"'


@pytest.mark.parametrize("how", ["same path", "data folder", "symlink"])
def test_one_run_under_two_ids_is_an_error(tiny_study, how):
    p01 = next((tiny_study / "games_info").glob("*_P01_*")).name
    target = {"same path": f"games_info/{p01}", "data folder": f"games_info/{p01}/data",
              "symlink": "games_info/link"}[how]
    if how == "symlink":
        (tiny_study / "games_info" / "link").symlink_to(tiny_study / "games_info" / p01)
    _edit_toml(tiny_study, _run_entry(tiny_study, "P02"), f'run = "{target}"')
    with pytest.raises(StudyError, match=r"'P01' and 'P02' point at the same run folder"):
        load_study(tiny_study)


def test_a_copied_run_under_another_id_is_an_error(tiny_study):
    import shutil

    p01 = next((tiny_study / "games_info").glob("*_P01_*"))
    shutil.copytree(p01, tiny_study / "games_info" / "copy")
    _edit_toml(tiny_study, _run_entry(tiny_study, "P02"), 'run = "games_info/copy"')
    with pytest.raises(StudyError, match=r"'P01' and 'P02' have identical test games"):
        load_study(tiny_study)


def test_a_bom_in_study_toml_is_accepted(tiny_study):
    before = load_study(tiny_study)
    path = tiny_study / "study.toml"
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    after = load_study(tiny_study)
    pd.testing.assert_frame_equal(after.games, before.games)
    assert after.notes == before.notes


def test_a_bom_in_every_csv_of_the_study_is_accepted(tiny_study):
    before = load_study(tiny_study)
    for path in (tiny_study / "games_info").rglob("*.csv"):
        path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    after = load_study(tiny_study)
    pd.testing.assert_frame_equal(after.games, before.games)
    pd.testing.assert_frame_equal(after.steps, before.steps)


@pytest.fixture(scope="module")
def template_games(tiny_study_template) -> pd.DataFrame:
    """The tiny study's games, in the columns no [design] key may change."""
    return load_study(tiny_study_template).games[
        ["participant", "phase", "game", "outcome", "reward_sum", "score", "steps",
         "duration_s", "distance_m"]]


_DESIGN_VALUES = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=5),
    st.lists(st.integers(0, 3), max_size=3),
)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(repr(value), repr(value))
    if isinstance(value, str):  # JSON escapes are TOML escapes; TOML also escapes DEL
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list):
        return "[" + ", ".join(str(v) for v in value) + "]"
    return str(value)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["games_per_block", "max_game_s", "step_s", "position_tolerance_m",
                            "duration_tolerance_s", "test_block_labels", "groups",
                            "normalize_distance_by", "between"]),
       value=_DESIGN_VALUES)
def test_fuzz_design_values_give_a_clean_error_or_the_same_games(
        tiny_study_template, template_games, tmp_path_factory, key, value):
    """Any value of a [design] key: a StudyError, or a study whose games are today's games."""
    import tomllib

    # a manifest of its own beside the template's (read-only) runs, referenced by absolute path
    text = (tiny_study_template / "study.toml").read_text()
    runs = f"{tiny_study_template.as_posix()}/games_info/"
    text = text.replace('run = "games_info/', f'run = "{runs}')
    lines = [ln for ln in text.splitlines() if not ln.startswith(f"{key} =")]
    lines.insert(lines.index("[design]") + 1, f"{key} = {_toml_value(value)}")
    manifest = tmp_path_factory.mktemp("fuzz") / "study.toml"
    manifest.write_text("\n".join(lines) + "\n")
    tomllib.loads(manifest.read_text())  # the mutant is valid TOML
    try:
        loaded = load_study(manifest)
    except StudyError as e:
        assert str(e).strip() and "Traceback" not in str(e)
    else:
        pd.testing.assert_frame_equal(loaded.games[list(template_games.columns)],
                                      template_games)
    manifest.unlink()


def test_notes_that_say_the_same_of_many_participants_collapse(shared_data, real_study_path):
    """The real follow-up: one timing-jitter note per participant and log file (8 x 2) read as
    two lines, each naming the 8 participants; other notes are kept as they are."""
    from hrcstats.study import collapse_notes

    study = load_study(real_study_path("followup"), surveys="lazy")
    ids = [p.id for p in study.participants]
    assert len(study.notes) == 16
    lines = collapse_notes(study.notes, ids)
    assert len(lines) == 2
    for line, name in zip(lines, ("rl_test_data.csv", "rl_data.csv"), strict=True):
        assert line.startswith("8 notes of this kind (participants " + ", ".join(ids) + ")")
        assert f": {name}: " in line and "timing jitter" in line
    assert collapse_notes(["x: a 1", "y: a 2"], ["x", "y"]) == ["x: a 1", "y: a 2"]


def test_a_study_prints_as_one_line(tiny_study):
    study = load_study(tiny_study)
    text = repr(study)
    assert text.startswith("<Study ") and "\n" not in text and len(text) < 300
    assert f"{len(study.participants)} participants" in text
