"""The command line: exit codes, messages, CSV output, help on every command."""

from __future__ import annotations

import io

import pandas as pd
import pytest
import typer
from _report_support import add_surveys
from typer.testing import CliRunner

from hrcstats.cli import app
from hrcstats.columns import BLOCK_COLUMNS, GAME_COLUMNS
from hrcstats.manifest import Survey

runner = CliRunner()


def test_validate_ok(tiny_study):
    result = runner.invoke(app, ["validate", str(tiny_study)])
    assert result.exit_code == 0, result.output
    assert "4 participants" in result.output and "valid" in result.output


def test_validate_lists_every_problem(tiny_study):
    path = tiny_study / "study.toml"
    text = path.read_text().replace('id = "P02"', 'id = "P01"').replace('group = "TL"',
                                                                          'group = "X"', 1)
    path.write_text(text)
    result = runner.invoke(app, ["validate", str(tiny_study)])
    assert result.exit_code == 1
    assert "2 problem(s) found" in result.output
    assert "appears more than once" in result.output and "'X'" in result.output
    assert "Traceback" not in result.output


def test_games_csv_to_stdout(tiny_study):
    result = runner.invoke(app, ["games", str(tiny_study), "--phase", "all"])
    assert result.exit_code == 0, result.output
    table = pd.read_csv(io.StringIO(result.stdout))
    # the library's columns, with the normalisation of the distance right after it
    want = list(GAME_COLUMNS)
    want.insert(want.index("normalized_distance") + 1, "distance_normalization")
    assert list(table.columns) == want
    assert table["distance_normalization"].eq("max_game").all()  # the study's default
    assert len(table) == 4 * (6 + 4)


def test_blocks_to_file(tiny_study, tmp_path):
    out = tmp_path / "sub" / "blocks.csv"
    result = runner.invoke(app, ["blocks", str(tiny_study), "--out", str(out)])
    assert result.exit_code == 0, result.output
    table = pd.read_csv(out)
    want = list(BLOCK_COLUMNS)
    want.insert(want.index("mean_normalized_distance") + 1, "distance_normalization")
    assert list(table.columns) == want
    assert table["n_games"].eq(2).all() and table["phase"].eq("test").all()
    again = runner.invoke(app, ["blocks", str(tiny_study), "--normalize", "block_max"])
    assert pd.read_csv(io.StringIO(again.stdout))["distance_normalization"].eq(
        "block_max").all()
    assert len(table) == 4 * 3


def test_bad_input_is_one_line_exit_1(tmp_path):
    result = runner.invoke(app, ["blocks", str(tmp_path / "missing")])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert lines[0].startswith("error:") and len(lines) == 1


@pytest.mark.parametrize("command", sorted(c.name or c.callback.__name__
                                           for c in app.registered_commands))
def test_commands_have_help(command):
    result = runner.invoke(app, [command, "--help"])
    assert result.exit_code == 0
    assert "Usage" in result.output


def test_app_is_typer():
    assert isinstance(app, typer.Typer)


def test_normalize_option_reproduces_the_original_scripts(tiny_study):
    result = runner.invoke(app, ["games", str(tiny_study), "--normalize", "block_max"])
    assert result.exit_code == 0, result.output
    games = pd.read_csv(io.StringIO(result.stdout))
    longest = games.groupby(["participant", "block"])["duration_s"].transform("max")
    expected = games["distance_m"] * games["duration_s"] / longest
    assert (games["normalized_distance"] - expected).abs().max() < 1e-9


def _add_bad_survey(study) -> None:
    (study / "q.csv").write_text("participant,foo\nP01,1\n", encoding="utf-8")
    add_surveys(study, Survey("q.csv", {"instruments": ["gaais"]}),
                Survey("surveys/missing.csv", {"instruments": ["joc"]}))


@pytest.mark.parametrize("command", [["games"], ["blocks"], ["validate", "--games"]])
def test_a_bad_survey_export_does_not_stop_the_game_commands(tiny_study, command):
    _add_bad_survey(tiny_study)
    result = runner.invoke(app, [command[0], str(tiny_study), *command[1:]])
    assert result.exit_code == 0, result.output
    assert "gaais" not in result.output


def test_a_bad_survey_export_is_a_problem_of_validate(tiny_study):
    _add_bad_survey(tiny_study)
    result = runner.invoke(app, ["validate", str(tiny_study)])
    assert result.exit_code == 1
    problems = [ln for ln in result.output.splitlines() if ln.startswith("  - ")]
    assert len(problems) == 2
    assert "no column matches any item of gaais" in problems[1]
    assert problems[0].startswith(f"  - {tiny_study / 'study.toml'} [[surveys]] entry 2: file "
                                  "'surveys/missing.csv' does not exist")


def test_survey_problems_are_values_of_a_lazily_loaded_study(tiny_study):
    from hrcstats import StudyError, load_study

    _add_bad_survey(tiny_study)
    study = load_study(tiny_study, surveys="lazy")
    assert len(study.games) and study.notes == load_study(tiny_study, surveys="lazy").notes
    problems = study.survey_results.problems
    assert len(problems) == 2 and "does not exist" in problems[0]
    with pytest.raises(StudyError, match="no column matches any item of gaais"):
        study.scores  # noqa: B018
    with pytest.raises(StudyError, match="does not exist"):
        load_study(tiny_study)
