"""Issue 22, hrcstats's inputs and files: spreadsheet-safe CSV from every writer, safe ids, no
file content in errors, user text that cannot stop the figures, clean errors from ``score`` and
the table commands, and the cases that were silently accepted (each test failed on the code
before the fix)."""

from __future__ import annotations

import csv
import dataclasses
import errno
import json
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest
from _report_support import write_tiny_study
from typer.testing import CliRunner

from hrcstats import StudyError, load_study
from hrcstats.cli import app
from hrcstats.errors import DataError
from hrcstats.manifest import Manifest, Survey
from hrcstats.outputs import read_csv
from hrcstats.report import build_report

runner = CliRunner()
INJECTION = "=cmd|' /C calc'!A0"
"""The issue's payload: Excel runs it as a command when the cell is a live formula."""
OTHER = "@SUM(1+1)*cmd|' /C calc'!A0"
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def _live_formulas(path: Path) -> list[str]:
    """The cells of a CSV file that a spreadsheet would run (a number is no formula)."""
    live = []
    with path.open(newline="", encoding="utf-8") as f:
        for row in csv.reader(f):
            for cell in row:
                if cell.startswith(FORMULA_START):
                    try:
                        float(cell)
                    except ValueError:
                        live.append(cell)
    return live


@pytest.fixture(scope="module")
def injected_study(tmp_path_factory) -> Path:
    """A tiny study whose groups and block labels carry formulas (ids can no longer)."""
    root = write_tiny_study(tmp_path_factory.mktemp("inj") / "study", per_group=2, blocks=2,
                            reference=False)
    m = Manifest.read(root)
    rename = {"NoTL": INJECTION, "TL": OTHER}
    design = dataclasses.replace(m.design, groups=(INJECTION, OTHER),
                                 test_block_labels=("+Baseline", "-2"))
    participants = tuple(dataclasses.replace(p, group=rename[p.group]) for p in m.participants)
    dataclasses.replace(m, design=design, participants=participants).write(root)
    return root


@pytest.fixture
def study(tmp_path) -> Path:
    return write_tiny_study(tmp_path / "study", per_group=2, blocks=2, reference=False)


# ---- CSV formula injection ----------------------------------------------------------------------

@pytest.mark.parametrize("command", ["games", "blocks"])
def test_table_commands_write_spreadsheet_safe_csv(injected_study, tmp_path, command):
    """Before: the group's formula was written raw into the CSV."""
    out = tmp_path / f"{command}.csv"
    result = runner.invoke(app, [command, str(injected_study), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert _live_formulas(out) == []
    assert f"'{INJECTION}" in out.read_text()
    table = read_csv(out)
    assert set(table["group"]) == {INJECTION, OTHER}
    assert set(table["block_label"]) == {"+Baseline", "-2"}
    stdout = runner.invoke(app, [command, str(injected_study)])
    assert stdout.exit_code == 0 and stdout.stdout == out.read_text()


def test_report_tables_are_spreadsheet_safe_and_read_back(injected_study, tmp_path):
    out = build_report(injected_study, out_dir=tmp_path / "r", kind="summary").parent
    tables = sorted((out / "tables").glob("*.csv"))
    assert len(tables) >= 4
    for table in tables:
        assert _live_formulas(table) == [], table.name
    carrying = [t for t in tables if INJECTION in set(read_csv(t).astype(str).stack())]
    assert carrying, "no table holds the group names"
    interaction = read_csv(out / "tables" / "interaction_time.csv")
    assert set(interaction["group"]) == {INJECTION, OTHER}


def test_score_outputs_are_spreadsheet_safe(tmp_path):
    from hrcstats.instruments import load_instrument

    items = [it.id for it in load_instrument("gaais").items]
    export = tmp_path / "q.csv"
    rows = [{"participant": pid, **{i: 1 + (k + n) % 5 for k, i in enumerate(items)}}
            for n, pid in enumerate([INJECTION, OTHER, "-P3", "P4"])]
    pd.DataFrame(rows).to_csv(export, index=False)
    scores, reliability = tmp_path / "scores.csv", tmp_path / "rel.csv"
    result = runner.invoke(app, ["score", str(export), "-i", "gaais", "--occasion", "+pre",
                                 "--out", str(scores), "--reliability", str(reliability)])
    assert result.exit_code == 0, result.output
    assert _live_formulas(scores) == [] and _live_formulas(reliability) == []
    assert read_csv(scores)["participant"].tolist() == [INJECTION, OTHER, "-P3", "P4"]
    assert set(read_csv(reliability)["occasion"]) == {"+pre"}
    stdout = runner.invoke(app, ["score", str(export), "-i", "gaais"])
    assert stdout.exit_code == 0 and f"'{INJECTION}" in stdout.stdout


# ---- ids ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("pid", ["../../pol/nan", "a/b", "a\\b", "$x^$", "two words", ".hidden",
                                 "x" * 65, INJECTION, "tab\there"])
def test_unsafe_ids_are_refused_naming_manifest_and_id(study, pid):
    """Before: '../../pol/nan' and 'a/b' were accepted and became paths."""
    path = study / "study.toml"
    path.write_text(path.read_text().replace('id = "N1"', f"id = {json.dumps(pid)}"))
    with pytest.raises(StudyError) as info:
        load_study(study)
    assert f"{path} [[participants]] entry 1: id {pid!r} is not a safe file name" in \
        str(info.value)


def test_reference_ids_are_restricted_too(tmp_path):
    root = write_tiny_study(tmp_path / "s", per_group=2, blocks=2)
    path = root / "study.toml"
    path.write_text(path.read_text().replace('id = "expert"', 'id = "ex/pert"'))
    with pytest.raises(StudyError, match=r"\[\[reference\]\] entry 1: id 'ex/pert' is not a safe"):
        load_study(root)


@pytest.mark.parametrize("pid", ["P01", "AXAXG", "agent10", "Γιώργος_3", "p-1.v2", "7"])
def test_safe_ids_pass(study, pid):
    path = study / "study.toml"
    path.write_text(path.read_text().replace('id = "N1"', f'id = "{pid}"'))
    assert pid in [p.id for p in load_study(study, surveys="lazy").participants]


def test_real_study_ids_are_safe(shared_data):
    from hrcstats.manifest import _ID

    with (shared_data / "studies.csv").open(newline="") as f:
        ids = {r["participant"] for r in csv.DictReader(f)}
    assert len(ids) > 20 and all(_ID.fullmatch(i) for i in ids)


def test_survey_file_pointing_at_a_system_file_shows_none_of_it(tmp_path):
    """Before: the error quoted /etc/passwd's first line as the export's columns."""
    from hrcstats.datasets import make_example_study

    root = make_example_study(tmp_path / "s", seed=3, games_per_block=2, training_sessions=1,
                              participants_per_group=2)
    path = root / "study.toml"
    path.write_text(path.read_text().replace('file = "surveys/joc.csv"', 'file = "/etc/passwd"'))
    first_line = Path("/etc/passwd").read_text().splitlines()[0]
    result = runner.invoke(app, ["validate", str(root)])
    assert result.exit_code == 1
    assert "passwd: its header row is a single column" in result.output
    assert first_line not in result.output and "root:" not in result.output
    forced = Manifest.read(root)
    entries = tuple(dataclasses.replace(s, options={**s.options, "delimiter": ":"})
                    if s.file == "/etc/passwd" else s for s in forced.surveys)
    dataclasses.replace(forced, surveys=entries).write(root)
    result = runner.invoke(app, ["validate", str(root)])
    assert result.exit_code == 1 and "root:" not in result.output
    assert "delimiter ':' is not a separator of survey exports" in result.output


# ---- figures with user text ---------------------------------------------------------------------

def test_dollar_signs_in_group_names_and_labels_do_not_stop_the_report(study, tmp_path):
    """Before: matplotlib parsed '$x^$' as mathtext and the report died with a ValueError."""
    m = Manifest.read(study)
    rename = {"NoTL": "$x^$", "TL": "$\\frac{"}
    design = dataclasses.replace(m.design, groups=tuple(rename.values()),
                                 test_block_labels=("$Base", "2$"))
    dataclasses.replace(m, design=design, title="$$ study", participants=tuple(
        dataclasses.replace(p, group=rename[p.group]) for p in m.participants)).write(study)
    out = build_report(study, out_dir=tmp_path / "r", kind="summary").parent
    svgs = list((out / "figures").glob("*.svg"))
    assert svgs and all(p.stat().st_size > 0 for p in svgs)
    html = (out / "index.html").read_text()
    assert "$x^$" in html


# ---- score and the table commands: clean errors -------------------------------------------------

@pytest.fixture
def export(tmp_path) -> Path:
    path = tmp_path / "joc.csv"
    path.write_text("participant,joc_1\nP1,4\nP2,5\n")
    return path


def _score(export: Path, *args: str):
    return runner.invoke(app, ["score", str(export), "-i", "joc", "--map", "joc_1=joc:joc",
                               *args])


@pytest.mark.parametrize(("args", "message"), [
    (["--out", "{tmp}"], "is a folder, not a file; give a file name such as"),
    (["--reliability", "{tmp}"], "is a folder, not a file"),
    (["--delimiter", "ab"], "delimiter 'ab' is not a separator of survey exports"),
    (["--delimiter", ""], "delimiter '' is not a separator"),
    (["--out", "{export}"], "is an input of the command; writing it would replace the input"),
    (["--out", "{tmp}/a.csv", "--reliability", "{tmp}/a.csv"],
     "--out and --reliability name the same file"),
])
def test_score_option_mistakes_are_one_line_errors(export, tmp_path, args, message):
    """Before: --out DIR was an IsADirectoryError traceback, --delimiter ab a TypeError."""
    before = export.read_bytes()
    result = _score(export, *[a.format(tmp=tmp_path, export=export) for a in args])
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and message in errors[0], result.output
    assert export.read_bytes() == before


def test_score_reliability_in_a_missing_folder_is_written(export, tmp_path):
    """Before: a FileNotFoundError traceback; like --out of games, missing folders are made."""
    target = tmp_path / "missing" / "dir" / "x.csv"
    result = _score(export, "--reliability", str(target))
    assert result.exit_code == 0, result.output
    assert "instrument" in read_csv(target).columns


@pytest.mark.parametrize(("code", "words"), [(errno.EROFS, "the disk is read-only"),
                                             (errno.ENOSPC, "the disk is full")])
@pytest.mark.parametrize("command", ["score", "games"])
def test_read_only_and_full_disks_are_one_line_errors(export, study, tmp_path, monkeypatch,
                                                      code, words, command):
    def refuse(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr("hrcstats.outputs.os.replace", refuse)
    out = tmp_path / "out.csv"
    result = (_score(export, "--out", str(out)) if command == "score"
              else runner.invoke(app, ["games", str(study), "--out", str(out)]))
    assert result.exit_code == 1
    assert f"error: cannot write {out}: {words}" in result.output
    assert not out.exists() and not [p for p in tmp_path.iterdir() if "hrcstats-tmp" in p.name]


def test_games_out_a_folder_is_a_one_line_error(study, tmp_path):
    result = runner.invoke(app, ["games", str(study), "--out", str(tmp_path)])
    assert result.exit_code == 1
    assert result.output.strip().startswith(f"error: the output file {tmp_path} is a folder")


# ---- silently accepted before -------------------------------------------------------------------

def test_empty_groups_are_refused(study):
    path = study / "study.toml"
    path.write_text(path.read_text().replace('groups = ["NoTL", "TL"]', "groups = []"))
    with pytest.raises(StudyError, match=r"groups = \[\] lists no group"):
        load_study(study)


@pytest.mark.parametrize("name", ["participant", "block", "score", "phase", "x", "wins"])
def test_between_may_not_be_a_column_of_the_tables(study, name):
    path = study / "study.toml"
    path.write_text(path.read_text().replace('between = "group"', f'between = "{name}"'))
    with pytest.raises(StudyError, match=rf"between = '{name}' is a column hrcstats's tables "
                                         r"already have"):
        load_study(study)


def test_between_may_name_the_factor(study):
    path = study / "study.toml"
    path.write_text(path.read_text().replace('between = "group"', 'between = "condition"'))
    assert load_study(study, surveys="lazy").design.between == "condition"


def test_two_participant_id_columns_are_ambiguous(tmp_path):
    export = tmp_path / "q.csv"
    export.write_text("Participant,Participant code,joc_1\nA,P1,4\nB,P2,5\n")
    result = runner.invoke(app, ["score", str(export), "-i", "joc", "--map", "joc_1=joc:joc"])
    assert result.exit_code == 1
    assert ("error: q.csv: columns 'Participant' and 'Participant code' both look like the "
            "participant code; name the one to use with participant_column = \"Participant\" "
            "in [[surveys]] (--participant-column on the command line)") in result.output
    chosen = runner.invoke(app, ["score", str(export), "-i", "joc", "--map", "joc_1=joc:joc",
                                 "--participant-column", "Participant code"])
    assert chosen.exit_code == 0, chosen.output
    assert "P1" in chosen.stdout and "A," not in chosen.stdout


def test_two_participant_id_columns_in_a_study_survey(tmp_path):
    from hrcstats.datasets import make_example_study

    root = make_example_study(tmp_path / "s", seed=3, games_per_block=2, training_sessions=1,
                              participants_per_group=2, surveys=False)
    (root / "q.csv").write_text("participant,subject,joc_1\nP01,1,4\nP02,2,5\n")
    m = Manifest.read(root)
    dataclasses.replace(m, surveys=(Survey("q.csv", {"instruments": ["joc"],
                                                     "columns": {"joc_1": "joc:joc"}}),)
                        ).write(root)
    with pytest.raises(StudyError, match=r"columns 'participant' and 'subject' both look like"):
        load_study(root)
    shutil.rmtree(root)


def test_flipped_byte_in_the_mcap_summary_is_an_error_naming_the_file(tmp_path):
    """Before: a byte flipped in the summary section (its CRC unchecked) was read silently."""
    from test_sources_mcap import GAMES, STEP, _write

    from hrcstats.sources.mcap import read_mcap_log

    path = tmp_path / "p.mcap"
    _write(path, STEP, GAMES)
    data = bytearray(path.read_bytes())
    summary_start = int.from_bytes(data[-8 - 20:-8 - 12], "little")
    accepted = []
    for offset in range(summary_start, len(data) - 8 - 4, 7):
        damaged = bytearray(data)
        damaged[offset] ^= 0x10
        path.write_bytes(bytes(damaged))
        try:
            read_mcap_log(path)
            accepted.append(offset)
        except DataError as e:
            assert str(e).startswith(f"{path}: ") and "\n" not in str(e)
    assert accepted == []
    path.write_bytes(bytes(data))
    assert len(read_mcap_log(path).phases["test"].games) == 2


@pytest.mark.parametrize(("dialect", "lost"), [("qualtrics", 2), ("qualtrics-legacy", 1)])
def test_forcing_a_dialect_with_more_header_rows_loses_no_participant(export, dialect, lost):
    """Found by test_fuzz_cli: --dialect qualtrics on a one-header export took the first two
    participants for header rows and scored the rest (exit 0)."""
    result = _score(export, "--dialect", dialect)
    assert result.exit_code == 1
    assert (f"error: joc.csv does not look like a {dialect} export: read as one, its first "
            f"{lost} data row(s) would be taken for the") in result.output


@pytest.mark.parametrize("target", ["study.toml", "games_info/{run}/data/test_data.csv"])
def test_table_commands_do_not_overwrite_their_inputs(study, target):
    run = Manifest.read(study).participants[0].path.removeprefix("games_info/")
    path = study / target.format(run=run)
    before = path.read_bytes()
    result = runner.invoke(app, ["games", str(study), "--out", str(path)])
    assert result.exit_code == 1
    assert "of the command; writing it would replace the input" in result.output
    assert path.read_bytes() == before
