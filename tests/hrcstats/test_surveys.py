# ruff: noqa: RUF001, RUF003
"""Survey exports: dialects, encodings, column matching, validation messages, the CLI, the
study integration, and scoring from an installed wheel."""

from __future__ import annotations

import dataclasses
import importlib.util
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _report_support import add_surveys
from typer.testing import CliRunner

from hrcstats import load_study
from hrcstats.cli import app
from hrcstats.errors import DataError, StudyError
from hrcstats.manifest import Manifest, Survey
from hrcstats.scoring import RESPONSE_COLUMNS, SCORE_COLUMNS, SurveyError, score_survey
from hrcstats.sources.surveys import read_survey

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data" / "surveys"
_spec = importlib.util.spec_from_file_location("make_fixtures", DATA / "make_fixtures.py")
assert _spec is not None and _spec.loader is not None
fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fixtures)

INSTRUMENTS = ["ipip50", "gaais", "pvq21"]
CASES = {
    "google_forms.csv": ("google-forms", {"columns": fixtures.mapping_google()}),
    "google_forms.xlsx": ("google-forms", {"columns": fixtures.mapping_google()}),
    "qualtrics_numeric.csv": ("qualtrics", {"columns": fixtures.mapping_qualtrics()}),
    "qualtrics_choice_text.csv": ("qualtrics", {"columns": fixtures.mapping_qualtrics()}),
    "limesurvey.csv": ("limesurvey", {"columns": fixtures.mapping_limesurvey(),
                                      "participant_column": "G01Q01"}),
    "sosci.tsv": ("sosci", {"columns": fixtures.mapping_sosci(), "participant_column": "PC01"}),
    "redcap.csv": ("redcap", {}),
    "wide_cp1253.csv": ("wide", {"columns": fixtures.mapping_google()}),
    "long.csv": ("long", {}),
}
runner = CliRunner()


def _score(name: str, **extra):
    _, kwargs = CASES[name]
    return score_survey(DATA / name, INSTRUMENTS, coding={"pvq21": "ess"}, **kwargs, **extra)


@pytest.fixture(scope="module")
def reference_scores() -> pd.DataFrame:
    return _score("google_forms.csv").wide()


@pytest.mark.parametrize("name", list(CASES))
def test_dialect_is_detected(name):
    table = read_survey(DATA / name)
    assert table.dialect == CASES[name][0]


@pytest.mark.parametrize("name", list(CASES))
def test_same_answers_give_identical_scores_in_every_dialect(name, reference_scores):
    result = _score(name)
    assert result.problems == ()
    pd.testing.assert_frame_equal(result.wide(), reference_scores)


def test_scores_are_the_hand_computed_ones(reference_scores):
    answers = np.loadtxt(DATA / "answers_ipip.txt", dtype=int)
    keys = np.array([1 if i % 2 == 0 else -1 for i in range(50)])  # E: + - + - ...
    e_items = np.arange(0, 50, 5)
    keyed = np.where(keys[e_items] < 0, 6 - answers[:, e_items], answers[:, e_items])
    assert reference_scores["ipip50_E"].tolist() == keyed.sum(axis=1).astype(float).tolist()
    assert reference_scores["participant"].tolist() == fixtures.IDS
    # PVQ in ESS coding is recoded 7 - x: SD = mean of items 1 and 11
    pvq_sd = (7 - fixtures.pvq_ess[:, [0, 10]]).mean(axis=1)
    np.testing.assert_allclose(reference_scores["pvq21_SD"], pvq_sd)


def test_tidy_tables_have_the_documented_columns():
    result = _score("qualtrics_numeric.csv")
    assert tuple(result.scores.columns) == SCORE_COLUMNS
    assert tuple(result.responses.columns) == RESPONSE_COLUMNS
    assert len(result.responses) == 8 * (50 + 21 + 21)
    r = result.responses.iloc[0]
    assert (r["participant"], r["item"], r["column"], r["row"]) == ("P01", "ipip01", "Q2_1", 4)


def test_broken_export_reports_each_problem_once():
    result = score_survey(DATA / "qualtrics_broken.csv", INSTRUMENTS, coding={"pvq21": "ess"},
                          columns=fixtures.mapping_qualtrics())
    kinds = [p.kind for p in result.problems]
    assert sorted(kinds) == sorted(["out_of_range", "missing_items", "attention_check",
                                    "duplicate_participant"])
    by = {p.kind: p for p in result.problems}
    assert (by["out_of_range"].row, by["out_of_range"].column) == (5, "Q2_3")
    assert "answered '7', outside the scale 1-5" in by["out_of_range"].message
    assert "Conscientiousness scored from 9 of 10 items" in by["out_of_range"].message
    assert (by["missing_items"].row, by["missing_items"].column) == (7, "Q2_14")
    assert "Emotional Stability scored from 9 of 10 items" in by["missing_items"].message
    assert (by["attention_check"].row, by["attention_check"].column) == (8, "Q3_13")
    assert "expected 5 (Strongly agree)" in by["attention_check"].message
    assert "rows 6, 12" in by["duplicate_participant"].message
    assert any("ignored 1 empty row(s) (row 13) at the end" in n for n in result.notes)
    w = result.wide().set_index("participant")
    assert len(w) == 8  # the duplicate is one participant
    assert not np.isnan(w.loc["P05", "gaais_positive"])  # flagged, not excluded
    excluded = score_survey(DATA / "qualtrics_broken.csv", INSTRUMENTS, coding={"pvq21": "ess"},
                            columns=fixtures.mapping_qualtrics(), exclude_failed_attention=True)
    assert excluded.wide().set_index("participant").loc[["P05"], ["gaais_positive",
                                                                  "gaais_negative"]].isna().all(
                                                                  ).all()
    with pytest.raises(SurveyError) as err:
        score_survey(DATA / "qualtrics_broken.csv", INSTRUMENTS, coding={"pvq21": "ess"},
                     columns=fixtures.mapping_qualtrics(), strict=True)
    assert len(err.value.problems) == 4


def _cli_args(name: str) -> list[str]:
    args = ["score", str(DATA / name), "-i", "ipip50", "-i", "gaais", "-i", "pvq21",
            "--coding", "pvq21=ess"]
    for col, target in fixtures.mapping_qualtrics().items():
        args += ["--map", f"{col}={target}"]
    return args


def test_cli_strict_exits_1_listing_every_problem():
    result = runner.invoke(app, [*_cli_args("qualtrics_broken.csv"), "--strict"])
    assert result.exit_code == 1
    assert result.output.count("problem: ") == 4
    assert "error: 4 problem(s) in qualtrics_broken.csv (--strict)" in result.output
    assert "Traceback" not in result.output


def test_cli_writes_scores_and_reliability(tmp_path):
    out, rel = tmp_path / "scores.csv", tmp_path / "rel.csv"
    result = runner.invoke(app, [*_cli_args("qualtrics_broken.csv"), "--out", str(out),
                                 "--reliability", str(rel), "--optional", "ipip50:N"])
    assert result.exit_code == 0, result.output
    assert result.output.count("problem: ") == 4
    table = pd.read_csv(out)
    assert len(table) == 8 and "ipip50_N" in table and "gaais_positive" in table
    np.testing.assert_allclose(table["ipip50_ES"] + table["ipip50_N"], 60)
    assert set(pd.read_csv(rel)["instrument"]) == {"ipip50", "gaais", "pvq21"}


def test_cli_bad_input_is_one_line(tmp_path):
    result = runner.invoke(app, ["score", str(tmp_path / "nope.csv"), "-i", "ipip50"])
    assert result.exit_code == 1
    assert result.output.strip().startswith("error:") and len(result.output.splitlines()) == 1
    maps = [a for c, t in fixtures.mapping_qualtrics().items() for a in ("--map", f"{c}={t}")]
    result = runner.invoke(app, ["score", str(DATA / "qualtrics_numeric.csv"), "-i", "pvq21",
                                 *maps])
    assert result.exit_code == 1 and "give the coding" in result.output


def test_pvq_numbers_need_a_coding_but_labels_do_not():
    with pytest.raises(DataError, match=r"bare numbers.*--coding pvq21=ess"):
        score_survey(DATA / "qualtrics_numeric.csv", ["pvq21"],
                     columns=fixtures.mapping_qualtrics())
    labels = score_survey(DATA / "qualtrics_choice_text.csv", ["pvq21"],
                          columns=fixtures.mapping_qualtrics())  # labels decide the direction
    numbers = score_survey(DATA / "qualtrics_numeric.csv", ["pvq21"], coding={"pvq21": "ess"},
                           columns=fixtures.mapping_qualtrics())
    pd.testing.assert_frame_equal(labels.wide(), numbers.wide())


def test_encodings_and_delimiters(tmp_path):
    text = "Participant;ipip01;ipip02\nP1;5;1\nP2;4;2\n"
    for enc, bom in (("utf-8", b""), ("utf-8", b"\xef\xbb\xbf"), ("cp1253", b"")):
        p = tmp_path / f"x_{enc}_{len(bom)}.csv"
        p.write_bytes(bom + text.encode(enc))
        t = read_survey(p)
        assert t.delimiter == ";" and list(t.data.columns) == ["Participant", "ipip01", "ipip02"]
    greek = tmp_path / "greek.csv"
    greek.write_bytes("Κωδικός Συμμετέχοντα;Φύλλο\nP1;Γυναίκα\n".encode("cp1253"))
    t = read_survey(greek)
    assert t.encoding == "cp1253" and t.data.iloc[0, 1] == "Γυναίκα"
    assert any("cp1253" in n for n in t.notes)
    utf16 = tmp_path / "u16.csv"
    utf16.write_bytes(text.replace(";", "\t").encode("utf-16"))
    assert read_survey(utf16).data.iloc[1, 0] == "P2"


def test_limesurvey_null_is_not_shown_and_empty_string_is_skipped(tmp_path):
    p = tmp_path / "ls.csv"
    p.write_bytes(b'\xef\xbb\xbf"id";"submitdate";"lastpage";"startlanguage";"participant";'
                  b'"ipip01";"ipip06"\r\n'
                  b'"1";"2024-01-01";"2";"el";"P1";;"AO02"\r\n'
                  b'"2";"2024-01-01";"2";"el";"P2";"";"AO03"\r\n\r\n')
    table = read_survey(p)
    assert table.dialect == "limesurvey"
    assert table.data["ipip01"].tolist() == [None, ""]
    result = score_survey(p, ["ipip50"])
    msgs = [m.message for m in result.problems if m.kind == "missing_items"]
    assert "not shown" in msgs[0] and "not shown" not in msgs[1]


def test_unmatched_and_ambiguous_columns_are_listed(tmp_path):
    p = tmp_path / "wide.csv"
    p.write_text("participant,Am the life of the party,ipip01,ipip02,comments\nP1,5,4,1,hello\n",
                 encoding="utf-8")
    result = score_survey(p, ["ipip50"])
    amb = [x for x in result.problems if x.kind == "ambiguous_column"]
    assert len(amb) == 1 and "'Am the life of the party', 'ipip01'" in amb[0].message
    assert any("'comments'" in n for n in result.notes)
    # an explicit mapping settles it
    ok = score_survey(p, ["ipip50"], columns={"ipip01": "ipip50:1"})
    assert not [x for x in ok.problems if x.kind == "ambiguous_column"]


def test_missing_participant_column_says_how_to_fix(tmp_path):
    p = tmp_path / "w.csv"
    p.write_text("who,ipip01\nP1,5\n", encoding="utf-8")
    with pytest.raises(DataError, match="participant_column"):
        score_survey(p, ["ipip50"])
    assert len(score_survey(p, ["ipip50"], participant_column="who").wide()) == 1


def test_repeated_measure_by_column_mapping(tmp_path):
    p = tmp_path / "joc.csv"
    p.write_text("participant,JoC 1,JoC 2\nP1,3,7\nP2,4,10\n", encoding="utf-8")
    result = score_survey(p, ["joc"], columns={"JoC 1": "joc:joc@Baseline", "JoC 2": "joc:joc@2"})
    s = result.scores.set_index(["participant", "occasion"])["score"]
    assert s[("P1", "Baseline")] == 3 and s[("P1", "2")] == 7 and np.isnan(s[("P2", "2")])
    (problem,) = result.problems
    assert problem.kind == "out_of_range" and "'10', outside the scale 1-9" in problem.message


def test_study_integration(tiny_study):
    ids = [p.id for p in load_study(tiny_study).participants]
    survey = tiny_study / "surveys" / "q2.csv"
    survey.parent.mkdir()
    lines = ["participant,block," + ",".join(f"q2_all{i}" for i in range(1, 5))]
    lines += [f"{pid},{b},5,4,2,1" for pid in ids[:-1] for b in ("Baseline", "2")]
    lines += ["X99,Baseline,3,3,3,3"]
    survey.write_text("\n".join(lines) + "\n", encoding="utf-8")
    entry = Survey("surveys/q2.csv", {"instruments": ["hrc_questionnaire2"],
                                      "occasion_column": "block"})
    add_surveys(tiny_study, entry)
    study = load_study(tiny_study)
    assert tuple(study.scores.columns) == SCORE_COLUMNS
    alliance = study.scores[study.scores["subscale"] == "alliance"]
    assert set(alliance["occasion"]) == {"Baseline", "2"}
    first = alliance[alliance["participant"] == ids[0]].iloc[0]
    assert first["score"] == pytest.approx((5 + 4 + 4 + 5) / 4)
    assert first["group"] == next(p.group for p in study.participants if p.id == ids[0])
    notes = "\n".join(study.notes)
    assert "'X99' (row 8) is not a participant of the study" in notes
    assert f"study participant {ids[-1]!r} has no response" in notes
    assert len(study.responses) == (2 * (len(ids) - 1) + 1) * 4
    # strict surveys turn findings into study problems
    manifest = Manifest.read(tiny_study)
    strict = Survey(entry.file, {**entry.options, "strict": True})
    dataclasses.replace(manifest, surveys=(*manifest.surveys[:-1], strict)).write(tiny_study)
    with pytest.raises(StudyError, match="X99"):
        load_study(tiny_study)


def test_study_without_surveys_has_empty_tables(tiny_study):
    study = load_study(tiny_study)
    assert study.scores.empty and tuple(study.scores.columns) == SCORE_COLUMNS
    assert study.responses.empty


def test_unreadable_survey_is_a_study_problem(tiny_study):
    (tiny_study / "q.csv").write_text("participant,foo\nP1,1\n", encoding="utf-8")
    add_surveys(tiny_study, Survey("q.csv", {"instruments": ["gaais"]}))
    with pytest.raises(StudyError, match="no column matches any item of gaais"):
        load_study(tiny_study)


@pytest.mark.slow
def test_installed_wheel_finds_its_instruments(tmp_path):
    build = tmp_path / "build"
    shutil.copytree(REPO, build, ignore=shutil.ignore_patterns(
        ".git", "__pycache__", ".pytest_cache", ".mypy_cache", ".ruff_cache", "*.egg-info",
        "build", "dist"))
    wheels = tmp_path / "wheels"
    isolation = [] if importlib.util.find_spec("hatchling") is None else ["--no-build-isolation"]
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", *isolation, "-q", "-w",
                    str(wheels), str(build)], check=True, capture_output=True)
    (wheel,) = wheels.glob("hrcstats-*.whl")
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    assert (target / "hrcstats" / "_data" / "questionnaires" / "ipip50.toml").is_file()
    work = tmp_path / "elsewhere"
    work.mkdir()
    shutil.copy(DATA / "redcap.csv", work / "answers.csv")
    code = (
        "import hrcstats, hrcstats.scoring as s\n"
        "r = s.score_survey('answers.csv', ['ipip50', 'gaais', 'pvq21'], coding={'pvq21': 'ess'})\n"
        "print(hrcstats.__file__)\n"
        "print(r.wide()['ipip50_E'].tolist())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(target)
    proc = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout.splitlines()
    assert out[0].startswith(str(target))
    expected = score_survey(DATA / "redcap.csv", ["ipip50"]).wide()["ipip50_E"].tolist()
    assert out[1] == str(expected)


def test_csv_output_is_byte_stable():
    a = _score("redcap.csv").to_csv()
    b = _score("long.csv").to_csv()
    assert a == b and a.startswith("participant,ipip50_E,")
    assert pd.read_csv(io.StringIO(a)).shape == (8, 1 + 5 + 2 + 29)  # ipip50, gaais, pvq21


def test_qualtrics_legacy_two_header_rows(tmp_path):
    p = tmp_path / "legacy.csv"
    p.write_bytes(b"\xef\xbb\xbf" + (
        b"V1,V2,V3,V4,V5,V6,V7,V8,V9,V10,Q1,Q2_1,Q2_2\n"
        b"ResponseID,ResponseSet,Name,ExternalDataReference,EmailAddress,IPAddress,Status,"
        b"StartDate,EndDate,Finished,Participant code,Rate: - Am the life of the party,"
        b"Rate: - Feel little concern for others\n"
        b"R_1,Default,Anonymous,,,1.2.3.4,0,2016-01-01,2016-01-01,1,P1,5,1\n"
        b"R_2,Default,Anonymous,,,1.2.3.4,1,2016-01-01,2016-01-01,1,PREVIEW,3,3\n"
    ))
    table = read_survey(p)
    assert table.dialect == "qualtrics-legacy"
    result = score_survey(p, ["ipip50"])
    answers = result.responses.set_index("item")["value"]
    assert answers.to_dict() == {"ipip01": 5.0, "ipip02": 1.0}
    assert any("preview" in n for n in result.notes)  # Status 1 = survey preview, left out


def test_sosci_missing_codes_and_redcap_events(tmp_path):
    p = tmp_path / "sosci.csv"
    p.write_text("CASE\tSERIAL\tREF\tQUESTNNR\tMODE\tSTARTED\tPC01\tJC01\n"
                 "1\t\t\tq\tinterview\t2024-01-01\tP1\t-9\n"
                 "2\t\t\tq\tinterview\t2024-01-01\tP2\t6\n", encoding="utf-8")
    result = score_survey(p, ["joc"], participant_column="PC01", columns={"JC01": "joc:1"})
    (problem,) = result.problems
    assert problem.kind == "missing_items" and problem.participant == "P1"
    r = tmp_path / "redcap.csv"
    r.write_text("record_id,redcap_event_name,joc,block_complete\n"
                 "P1,block_1_arm_1,3,2\nP1,block_2_arm_1,6,2\n", encoding="utf-8")
    scores = score_survey(r, ["joc"]).scores
    assert scores[["occasion", "score"]].values.tolist() == [["block_1_arm_1", 3.0],
                                                              ["block_2_arm_1", 6.0]]


def test_google_grid_rows_match_texts_from_an_extension_file(tmp_path):
    # the real form's GAAIS grid headers read 'text [Α:]'; texts come from the user's own file
    texts = tmp_path / "gaais_texts.toml"
    texts.write_text('extends = "gaais"\n[[items]]\nid = "gaais01"\nel = "Πρώτη δήλωση."\n'
                     '[[items]]\nid = "gaais03"\nel = "Τρίτη δήλωση."\n', encoding="utf-8")
    p = tmp_path / "gf.csv"
    p.write_text('"Χρονική σήμανση","Κωδικός Συμμετέχοντα ","Πρώτη δήλωση. [Α:]",'
                 '"Τρίτη δήλωση [Α:]"\n"2023/10/23 3:29:14 pm EEST","P1","4- Συμφωνώ",'
                 '"2- Διαφωνώ"\n', encoding="utf-8")
    result = score_survey(p, [texts])
    assert result.dialect == "google-forms"
    assert result.responses.set_index("item")["value"].to_dict() == {"gaais01": 4.0,
                                                                     "gaais03": 2.0}
