# ruff: noqa: RUF001
"""Issue 11: questionnaires as labs export them.

The exports here are built from the header texts and answer labels of the original study's
Questionnaire 1 exactly as its public Google Forms export has them
(``tests/data/surveys/thesis_q1_texts.json``, made from ``reference/greek-items.md`` by
``tests/data/surveys/make_thesis_q1.py``; checked against the reference when it is present).
The answers are drawn here with a fixed seed. Expected scores are computed by hand with pandas
from those answers and the published keys written out below (IPIP: ipip.ori.org key; PVQ-21:
Schwartz's value-to-item table and ESS EduNet's higher-order item lists; GAAIS: Schepman &
Rodway's appendix), never with hrcstats' own definitions.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np
import openpyxl
import pandas as pd
import pytest
from typer.testing import CliRunner

from hrcstats.cli import app
from hrcstats.errors import DataError
from hrcstats.instruments import load_form
from hrcstats.scoring import SurveyError, score_survey

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data" / "surveys"
TEXTS = json.loads((DATA / "thesis_q1_texts.json").read_text(encoding="utf-8"))
SHARED = Path(os.environ.get("HRCSTATS_SHARED_DATA", REPO.parent / "shared" / "data")).parent
runner = CliRunner()

# ---- the published keys, written out independently of questionnaires/*.toml ---------------
IPIP_REVERSED = {2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 29, 30, 32, 34, 36, 38, 39,
                 44, 46, 49}  # ipip.ori.org key with factor 4 as Emotional Stability
IPIP_TRAITS = {"E": 1, "A": 2, "C": 3, "ES": 4, "I": 5}  # trait k = items k, k+5, ..., k+45
PVQ_VALUES = {"SD": (1, 11), "ST": (6, 15), "HE": (10, 21), "AC": (4, 13), "PO": (2, 17),
              "SE": (5, 14), "CF": (7, 16), "TR": (9, 20), "BE": (12, 18), "UN": (3, 8, 19)}
PVQ_HIGHER = {"OC": (1, 6, 10, 11, 15, 21), "CO": (5, 7, 9, 14, 16, 20),
              "STR": (3, 8, 12, 18, 19), "SEN": (2, 4, 13, 17)}
GAAIS_POSITIVE = (1, 2, 4, 5, 7, 11, 12, 13, 14, 16, 17, 18)
GAAIS_NEGATIVE = (3, 6, 8, 9, 10, 15, 19, 20)
GAAIS_FORM = [*range(1, 13), "AC", *range(13, 21)]  # the attention check is the 13th row

IPIP_EN_LABELS = ["Very Inaccurate", "Moderately Inaccurate", "Neither Accurate Nor Inaccurate",
                  "Moderately Accurate", "Very Accurate"]  # the IPIP sample form's midpoint
PVQ_EN_LABELS = ["Not like me at all", "Not like me", "A little like me", "Somewhat like me",
                 "Like me", "Very much like me"]  # Schwartz's order: 6 = very much like me
GAAIS_EN_LABELS = ["Strongly disagree", "Disagree", "Neutral", "Agree", "Strongly agree"]
IDS = ["AXF", "GXL", "KXI", "MXT", "NXB", "SXB", "TXK", "LXG", "DXM", "PXG"]
MISSING_IPIP = ("GXL", 7)      # GXL leaves IPIP item 7 unanswered
FAILS_CHECK = "KXI"            # KXI answers the attention check with 4


@pytest.fixture(scope="module")
def answers() -> pd.DataFrame:
    """Numbers as answered: ipip1..50 (1-5), pvq1..21 (1-6, 6 = very much like me),
    gaais1..20 and gaaisAC (1-5)."""
    rng = np.random.default_rng(11)
    rows = []
    for p in IDS:
        row: dict[str, float] = {"participant": p}  # type: ignore[dict-item]
        row.update({f"ipip{n}": float(rng.integers(1, 6)) for n in range(1, 51)})
        row.update({f"pvq{n}": float(rng.integers(1, 7)) for n in range(1, 22)})
        row.update({f"gaais{n}": float(rng.integers(1, 6)) for n in range(1, 21)})
        row["gaaisAC"] = 4.0 if p == FAILS_CHECK else 5.0
        rows.append(row)
    frame = pd.DataFrame(rows).set_index("participant")
    frame.loc[MISSING_IPIP[0], f"ipip{MISSING_IPIP[1]}"] = np.nan
    return frame


@pytest.fixture(scope="module")
def expected(answers) -> pd.DataFrame:
    """The scores computed by hand from the answers and the keys above."""
    a = answers
    out = pd.DataFrame(index=a.index)
    for trait, first in IPIP_TRAITS.items():
        items = range(first, 51, 5)
        keyed = pd.DataFrame({n: (6 - a[f"ipip{n}"]) if n in IPIP_REVERSED else a[f"ipip{n}"]
                              for n in items})
        out[f"ipip50_{trait}"] = 10 * keyed.mean(axis=1)  # IPIP sum, prorated when one is missing
    pvq = a[[f"pvq{n}" for n in range(1, 22)]]
    mrat = pvq.mean(axis=1)
    out["pvq21_MRAT"] = mrat
    for value, items in {**PVQ_VALUES, **PVQ_HIGHER}.items():
        score = a[[f"pvq{n}" for n in items]].mean(axis=1)
        out[f"pvq21_{value}"] = score
        out[f"pvq21_{value}_c"] = score - mrat
    pos = a[[f"gaais{n}" for n in GAAIS_POSITIVE]].mean(axis=1)
    neg = (6 - a[[f"gaais{n}" for n in GAAIS_NEGATIVE]]).mean(axis=1)
    out["gaais_positive"], out["gaais_negative"] = pos, neg
    out["gaais_thesis_difference"] = pos - neg
    return out


def _label(labels: list[str], v: float) -> str:
    return "" if np.isnan(v) else labels[int(v) - 1]


def _q1_greek_rows(a: pd.DataFrame, *, bare_pvq: bool = True) -> tuple[list[str], list[list]]:
    header = ["Timestamp", TEXTS["participant_header"], *TEXTS["demographics"],
              *[f" [{t}]" for t in TEXTS["ipip"]], *TEXTS["pvq"], *TEXTS["ai"],
              *[f"{t} [Α:]" for t in TEXTS["gaais"]]]
    rows = []
    for i, (p, r) in enumerate(a.iterrows()):
        demo = ["Γυναίκα" if i % 2 else "Άνδρας", str(20 + i), "Δεξί", "Όχι", "Ναι", "0-1 έτος",
                "Laptop"]
        ai = ["Θετική", "Ναι", "Διαδίκτυο"]
        rows.append([f"2023/10/{10 + i} 3:29:14 pm EEST", p, *demo,
                     *[_label(TEXTS["ipip_labels"], r[f"ipip{n}"]) for n in range(1, 51)],
                     *[str(int(r[f"pvq{n}"])) for n in range(1, 22)], *ai,
                     *[_label(TEXTS["gaais_labels"], r[f"gaais{n}"]) for n in GAAIS_FORM]])
    return header, rows


def _write_csv(path: Path, header: list[str], rows: list[list]) -> Path:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n")  # Google Forms' CSV download: UTF-8, CRLF
    w.writerow(header)
    w.writerows(rows)
    path.write_bytes(buf.getvalue().encode("utf-8"))
    return path


def _write_xlsx(path: Path, header: list[str], rows: list[list]) -> Path:
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = "Απαντήσεις φόρμας 1"
    ws.append(header)
    for row in rows:
        ws.append([int(c) if isinstance(c, str) and c.isdigit() else c for c in row])
    wb.save(path)
    return path


def _english_rows(a: pd.DataFrame) -> tuple[list[str], list[list]]:
    header = ["Timestamp", "Participant code",
              *[f"Personality [{t}]" for t in TEXTS["en"]["ipip"]],
              *TEXTS["en"]["pvq"], *[f"Attitudes towards AI [{t}]" for t in TEXTS["en"]["gaais"]]]
    rows = []
    for p, r in a.iterrows():
        rows.append(["2023/10/23 3:29:14 pm EEST", p,
                     *[_label(IPIP_EN_LABELS, r[f"ipip{n}"]) for n in range(1, 51)],
                     *[_label(PVQ_EN_LABELS, r[f"pvq{n}"]) for n in range(1, 22)],
                     *[_label(GAAIS_EN_LABELS, r[f"gaais{n}"]) for n in GAAIS_FORM]])
    return header, rows


def _qualtrics(path: Path, a: pd.DataFrame, *, numeric: bool, english: bool) -> Path:
    texts = TEXTS["en"] if english else TEXTS
    qids = ["StartDate", "EndDate", "Status", "ResponseId", "Q1",
            *[f"Q2_{n}" for n in range(1, 51)], *[f"Q{n + 2}" for n in range(1, 22)],
            *[f"Q24_{n}" for n in range(1, 22)]]
    labels = ["Start Date", "End Date", "Response Type", "Response ID",
              "Participant code" if english else "Κωδικός Συμμετέχοντα",
              *[f"Personality - {t}" for t in texts["ipip"]], *texts["pvq"],
              *[f"AI - {t}" for t in texts["gaais"]]]
    imports = [json.dumps({"ImportId": q}) for q in qids]
    rows = [qids, labels, imports]
    for i, (p, r) in enumerate(a.iterrows()):
        def cell(v: float, labs: list[str]) -> str:
            return "" if np.isnan(v) else (str(int(v)) if numeric else labs[int(v) - 1])
        rows.append(["2023-10-23 15:00:00", "2023-10-23 15:20:00", "0", f"R_{i}", p,
                     *[cell(r[f"ipip{n}"], IPIP_EN_LABELS if english else TEXTS["ipip_labels"])
                       for n in range(1, 51)],
                     *[cell(r[f"pvq{n}"], PVQ_EN_LABELS) for n in range(1, 22)],
                     *[cell(r[f"gaais{n}"], GAAIS_EN_LABELS if english else TEXTS["gaais_labels"])
                       for n in GAAIS_FORM]])
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def _scores(result) -> pd.DataFrame:
    return result.wide().set_index("participant")


def _assert_scores(got: pd.DataFrame, expected: pd.DataFrame, tol: float = 1e-12) -> None:
    cols = list(expected.columns)
    assert set(cols) <= set(got.columns), sorted(set(cols) - set(got.columns))
    pd.testing.assert_frame_equal(got.loc[expected.index, cols].astype(float), expected,
                                  rtol=tol, atol=tol, check_names=False)


# ---- the fixture texts are the reference's ----------------------------------------------------


def test_texts_fixture_is_the_reference():
    ref = SHARED / "reference"
    if not (ref / "greek-items.md").is_file():
        pytest.skip("the shared reference folder is not present")
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_thesis_q1", DATA / "make_thesis_q1.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.build(ref) == TEXTS
    assert TEXTS["participant_header"].endswith(" ") and TEXTS["demographics"][1] == "Ηλικία "


# ---- the real export scores in one step -----------------------------------------------------


def test_greek_export_scores_all_four_instruments_without_a_map(tmp_path, answers, expected):
    path = _write_csv(tmp_path / "q1.csv", *_q1_greek_rows(answers))
    out = tmp_path / "scores.csv"
    res = runner.invoke(app, ["score", str(path), "--out", str(out)])  # no -i, no --form
    assert res.exit_code == 0, res.output
    got = pd.read_csv(out).set_index("participant")
    _assert_scores(got, expected, tol=1e-9)  # the CSV has 10 significant digits
    result = score_survey(path)
    assert any("read as form 'thesis-q1'" in n for n in result.notes)
    assert set(result.scores["instrument"]) == {"ipip50", "pvq21", "gaais"}
    demo = result.responses[result.responses["instrument"] == "demographics"]
    assert set(demo["item"]) == {"dem_gender", "dem_age", "dem_hand", "dem_neuro", "dem_myopia",
                                 "game_exp", "game_platform", "ai_relation", "ai_contact",
                                 "ai_source"}
    gender = demo[demo["item"] == "dem_gender"].set_index("participant")["answer"]
    assert gender["AXF"] == "man" and gender["GXL"] == "woman"
    kinds = {(p.kind, p.participant) for p in result.problems}
    assert kinds == {("missing_items", "GXL"), ("attention_check", FAILS_CHECK)}
    miss = next(p for p in result.problems if p.kind == "missing_items")
    assert "item 7 (ipip07)" in miss.message and "row 3" in miss.message
    assert "Agreeableness scored from 9 of 10 items (sum prorated)" in miss.message
    check = next(p for p in result.problems if p.kind == "attention_check")
    assert check.row == 4 and "answered 4, expected 5 (Strongly agree)" in check.message
    # no column of the export is left over
    assert not any("match no item" in n for n in result.notes), result.notes


def test_form_option_and_xlsx_give_the_same_scores(tmp_path, answers, expected):
    header, rows = _q1_greek_rows(answers)
    xlsx = _write_xlsx(tmp_path / "q1.xlsx", header, rows)
    res = runner.invoke(app, ["score", str(xlsx), "--form", "thesis-q1", "--out",
                              str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    _assert_scores(pd.read_csv(tmp_path / "s.csv").set_index("participant"), expected, 1e-9)


@pytest.mark.parametrize("variant", ["greek_csv", "greek_xlsx", "english_csv",
                                     "qualtrics_numeric_greek", "qualtrics_text_english",
                                     "qualtrics_numeric_english"])
def test_same_answers_same_scores_in_every_export(tmp_path, answers, expected, variant):
    if variant == "greek_csv":
        path = _write_csv(tmp_path / "q1.csv", *_q1_greek_rows(answers))
    elif variant == "greek_xlsx":
        path = _write_xlsx(tmp_path / "q1.xlsx", *_q1_greek_rows(answers))
    elif variant == "english_csv":
        path = _write_csv(tmp_path / "q1_en.csv", *_english_rows(answers))
    else:
        path = _qualtrics(tmp_path / "q.csv", answers, numeric="numeric" in variant,
                          english="english" in variant)
    kwargs = {"coding": {"pvq21": "schwartz"}} if "numeric" in variant or "greek" in variant \
        else {}
    result = score_survey(path, ["ipip50", "pvq21", "gaais"], optional=["gaais:thesis_difference"],
                          **kwargs)
    _assert_scores(_scores(result), expected)
    assert {p.kind for p in result.problems} == {"missing_items", "attention_check"}


def test_english_export_with_ipips_own_midpoint_wording_scores_every_answer(tmp_path, answers):
    path = _write_csv(tmp_path / "q1_en.csv", *_english_rows(answers))
    result = score_survey(path, ["ipip50"])
    assert not [p for p in result.problems if p.kind == "unknown_answer"]
    n_mid = int((answers[[f"ipip{n}" for n in range(1, 51)]] == 3).to_numpy().sum())
    assert n_mid > 0
    ipip = result.responses[result.responses["instrument"] == "ipip50"]
    assert int(ipip["value"].notna().sum()) == 10 * 50 - 1  # everything but GXL's item 7
    note = next(n for n in result.notes if "Neither Accurate Nor Inaccurate" in n)
    assert f"read as 3, a known wording variant of the label 'Neither Inaccurate nor Accurate' " \
           f"({n_mid} answer(s)" in note


def test_answer_matching_no_label_names_row_column_and_labels(tmp_path, answers):
    header, rows = _q1_greek_rows(answers)
    col = header.index(f" [{TEXTS['ipip'][0]}]")
    rows[1][col] = "6 - Πάρα πολύ"
    result = score_survey(_write_csv(tmp_path / "q1.csv", header, rows), form="thesis-q1")
    (bad,) = [p for p in result.problems if p.kind == "unknown_answer"]
    assert bad.row == 3 and bad.column == header[col]
    assert "answered '6 - Πάρα πολύ', which is not an answer of this item (1-5 (1 = Very " \
           "Inaccurate, 5 = Very Accurate))" in bad.message


def test_headers_as_real_exports_mangle_them(tmp_path, answers, expected):
    header, rows = _q1_greek_rows(answers)
    i = header.index(f" [{TEXTS['ipip'][12]}]")  # 'Δίνω προσοχή στις λεπτομέρειες .'
    header[i] = " [ΔΙΝΩ  προσοχή στις\nλεπτομέρειες]"  # capitals without accents, line break
    j = header.index(TEXTS["pvq"][1])
    header[j] = header[j].replace("’", "'") + "  "
    result = score_survey(_write_csv(tmp_path / "q1.csv", header, rows))
    _assert_scores(_scores(result), expected)


def test_a_column_whose_question_was_reworded_is_placed_by_the_forms_order(tmp_path, answers,
                                                                            expected):
    header, rows = _q1_greek_rows(answers)
    i = header.index(TEXTS["pvq"][4])
    header[i] = "Ερώτηση 5 (αναδιατυπωμένη)"
    result = score_survey(_write_csv(tmp_path / "q1.csv", header, rows), form="thesis-q1")
    _assert_scores(_scores(result), expected)
    assert any("placed by their position" in n and "pvq21:pvq05" in n for n in result.notes)


def test_forms_load_and_name_their_instruments():
    q1 = load_form("thesis-q1")
    assert q1.instruments == ("demographics", "ipip50", "pvq21", "gaais")
    assert [c for c in q1.columns if c.startswith("gaais")][12] == "gaais:gaais_ac"
    assert load_form("thesis-joc").occasion_column == "Block"
    assert load_form("thesis-q2").occasion == "post"
    with pytest.raises(DataError, match="unknown form 'q9'; shipped forms are thesis-joc"):
        load_form("q9")


def test_bad_form_file_lists_every_problem(tmp_path):
    f = tmp_path / "f.toml"
    f.write_text('format = "hrcstats-form/1"\nid = "mine"\ntitle = "x"\n'
                 'participant_column = "Code"\ninstruments = ["ipip50"]\n'
                 'columns = ["participant", "ipip50:ipip99", "gaais:gaais01", "when"]\n'
                 'colour = 1\n', encoding="utf-8")
    with pytest.raises(DataError) as e:
        load_form(f)
    text = str(e.value)
    assert "unknown key 'colour'" in text and "ipip50 has no item 'ipip99'" in text
    assert "'gaais' is not one of the form's instruments" in text
    assert "columns entry 4 ('when') is neither 'instrument:item' nor one of" in text


def test_no_instruments_and_no_matching_form_is_one_clear_error(tmp_path):
    path = _write_csv(tmp_path / "x.csv", ["participant", "q1"], [["P1", "3"]])
    res = runner.invoke(app, ["score", str(path)])
    assert res.exit_code == 1
    assert "give the instruments to score (--instrument ipip50 ...) or the form" in res.output
    assert "Traceback" not in res.output


# ---- issue 14: bytes and row widths (these raised or shifted answers before) ------------------


def test_a_stray_latin1_byte_is_a_problem_naming_row_column_and_offset(tmp_path, answers,
                                                                        expected):
    header, rows = _q1_greek_rows(answers)
    ai = header.index(TEXTS["ai"][2])
    rows[4][ai] = "CAFE_MARK"
    raw = _write_csv(tmp_path / "q1.csv", header, rows).read_bytes()
    offset = raw.index(b"CAFE_MARK") + 3
    path = tmp_path / "q1.csv"
    path.write_bytes(raw.replace(b"CAFE_MARK", b"Caf\xe9 (Latin-1)"))  # one Latin-1 byte
    result = score_survey(path)  # was: UnicodeDecodeError from the cp1253 fallback
    (enc,) = [p for p in result.problems if p.kind == "encoding"]
    assert enc.row == 6 and enc.column == TEXTS["ai"][2]
    assert f"byte 0xE9 at byte offset {offset} is not UTF-8" in enc.message
    assert "Caf\ufffd (Latin-1)" in enc.message
    _assert_scores(_scores(result), expected)  # every other cell read as UTF-8
    res = runner.invoke(app, ["score", str(path), "--strict"])
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert "byte 0xE9" in res.output


def test_a_file_in_no_known_encoding_is_refused_with_the_byte_offset(tmp_path):
    path = tmp_path / "x.csv"
    path.write_bytes(b"participant,ipip01\r\nP1,\x81\x8d\r\n")  # undefined in cp1253, not UTF-8
    with pytest.raises(DataError, match=r"byte 0x81 at offset 23 \(line 2\) is neither UTF-8 "
                                        r"nor Windows-1253"):
        score_survey(path, ["ipip50"])


@pytest.mark.parametrize("change", [+1, -1])
def test_a_row_with_a_field_too_many_or_too_few_is_a_problem_not_a_shift(tmp_path, answers,
                                                                          expected, change):
    header, rows = _q1_greek_rows(answers)
    if change > 0:
        rows[2].insert(10, "Πολύ")  # a stray field in row 4 would shift its answers
    else:
        del rows[2][10]
    path = _write_csv(tmp_path / "q1.csv", header, rows)
    result = score_survey(path, form="thesis-q1")
    (width,) = [p for p in result.problems if p.kind == "row_width"]
    n = len(header) + change
    assert width.row == 4
    assert (f"row 4 has {n} fields, 1 {'more' if change > 0 else 'fewer'} than the "
            f"{len(header)} columns of the header") in width.message
    assert "the row is left out" in width.message
    left = expected.drop(index=IDS[2])
    _assert_scores(_scores(result).drop(index=IDS[2], errors="ignore"), left)
    assert IDS[2] not in set(result.scores["participant"])
    with pytest.raises(SurveyError, match="row 4 has"):
        score_survey(path, form="thesis-q1", strict=True)


def test_a_forms_header_row_is_the_real_exports():
    q1 = load_form("thesis-q1")
    header = q1.header_row()
    assert list(header) == ["Timestamp", TEXTS["participant_header"], *TEXTS["demographics"],
                            *[f" [{t}]" for t in TEXTS["ipip"]], *TEXTS["pvq"], *TEXTS["ai"],
                            *[f"{t} [Α:]" for t in TEXTS["gaais"]]]


def test_a_labs_own_form_with_its_own_instrument_texts(tmp_path):
    # Questionnaire 2's Greek wording is not shipped: a lab adds it (extends) and names the
    # columns of its form; the form file's instrument path is relative to the form
    el = {"q2_flu1": "Η ομάδα ανθρώπου-ρομπότ συνεργάστηκε αρμονικά",
          "q2_flu2": "Η συνεργασία έγινε πιο ομαλή με τον καιρό",
          "q2_con1": "Εγώ είχα την κύρια ευθύνη για την επίδοση",
          "q2_con2": "Το ρομπότ είχε την κύρια ευθύνη για την επίδοση"}
    (tmp_path / "q2_el.toml").write_text('extends = "hrc_questionnaire2"\n' + "".join(
        f'[[items]]\nid = "{k}"\nel = "{v}"\n' for k, v in el.items()), encoding="utf-8")
    items = ["q2_flu1", "q2_flu2", "q2_flu3", "q2_con1", "q2_con2"]
    cols = ", ".join(f'"hrc_questionnaire2:{i}"' for i in items)
    (tmp_path / "my-q2.toml").write_text(
        'format = "hrcstats-form/1"\nid = "my-q2"\ntitle = "Our Q2"\ntool = "google-forms"\n'
        'instruments = ["q2_el.toml"]\nparticipant_column = "Κωδικός"\noccasion = "post"\n'
        f'columns = ["timestamp", "participant", {cols}]\n', encoding="utf-8")
    header = ["Timestamp", "Κωδικός", el["q2_flu1"] + ".", el["q2_flu2"], "Ερώτηση 3",
              el["q2_con1"], el["q2_con2"]]
    path = _write_csv(tmp_path / "q2.csv", header, [
        ["t", "P1", "Συμφωνώ", "Συμφωνώ απόλυτα", "Διαφωνώ", "Συμφωνώ", "Διαφωνώ"],
        ["t", "P2", "Διαφωνώ", "Ούτε συμφωνώ/Ούτε διαφωνώ", "Συμφωνώ", "Διαφωνώ απόλυτα",
         "Συμφωνώ απόλυτα"]])
    out = tmp_path / "s.csv"
    res = runner.invoke(app, ["score", str(path), "--form", str(tmp_path / "my-q2.toml"),
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    got = pd.read_csv(out).set_index("participant")
    # labels 1-5 of the Q2 scale; fluency = mean of the three items; contribution reverses
    # item 4 ("I had the main responsibility"): (6 - con1 + con2) / 2
    assert got.loc["P1", "hrc_questionnaire2_fluency"] == pytest.approx((4 + 5 + 2) / 3)
    assert got.loc["P2", "hrc_questionnaire2_fluency"] == pytest.approx(3.0)
    assert got.loc["P1", "hrc_questionnaire2_contribution"] == pytest.approx((2 + 2) / 2)
    assert got.loc["P2", "hrc_questionnaire2_contribution"] == pytest.approx((5 + 5) / 2)
    assert set(got["occasion"]) == {"post"}
    assert "placed by their position" in res.output and "'Ερώτηση 3'" in res.output


def test_damaged_exports_give_a_clean_error_or_a_result_with_problems(tmp_path, answers,
                                                                       expected):
    """Generated mutants of the real-format export (a byte changed, removed or a delimiter or
    quote inserted, at 24 seeded places): each one is read without a traceback; when the file
    can still be read, every row that is not reported as a problem scores as before."""
    from hrcstats.errors import HrcStatsError

    good = _write_csv(tmp_path / "good.csv", *_q1_greek_rows(answers)).read_bytes()
    rng = np.random.default_rng(14)
    for k in range(24):
        pos = int(rng.integers(0, len(good)))
        how = k % 4
        if how == 0:
            bad = good[:pos] + bytes([int(rng.integers(128, 256))]) + good[pos + 1:]
        elif how == 1:
            bad = good[:pos] + good[pos + 1:]
        elif how == 2:
            bad = good[:pos] + b"," + good[pos:]
        else:
            bad = good[:pos] + b'"' + good[pos:]
        path = tmp_path / f"m{k}.csv"
        path.write_bytes(bad)
        try:
            result = score_survey(path, form="thesis-q1")
        except HrcStatsError:
            continue  # a clean, one-line error
        flagged = {p.participant for p in result.problems if p.participant} | {
            IDS[p.row - 2] for p in result.problems
            if p.row is not None and 2 <= p.row < 2 + len(IDS)}
        if any(p.row is None and p.kind in ("encoding", "row_width", "unmatched_items")
               for p in result.problems) or any("match no item" in n for n in result.notes):
            continue  # a damaged header: reported, and the columns it names are not scored
        got = _scores(result)
        clean = [p for p in IDS if p not in flagged and p in got.index]
        _assert_scores(got.loc[clean], expected.loc[clean])


def test_scores_equal_r_psych_score_items(tmp_path, answers):
    # R 4.2.2, psych 2.2.9: tests/reference/scoring/thesis_q1_scores.R (scoreItems with
    # totals = FALSE, impute = "none", declared min and max) on thesis_q1_answers.csv, which
    # holds exactly the answers of the `answers` fixture
    ref_dir = REPO / "tests" / "reference" / "scoring"
    saved = pd.read_csv(ref_dir / "thesis_q1_answers.csv", index_col=0).astype(float)
    pd.testing.assert_frame_equal(saved, answers, check_names=False)
    ref = pd.read_csv(ref_dir / "thesis_q1_scores.csv", comment="#", index_col=0,
                      skipinitialspace=True).astype(float)
    result = score_survey(_write_csv(tmp_path / "q1.csv", *_q1_greek_rows(answers)))
    _assert_scores(_scores(result), ref.loc[IDS], tol=1e-12)


def test_an_export_in_another_language_is_not_taken_for_the_greek_form(tmp_path, answers):
    # thesis-q1 declares the coding of its bare PVQ numbers; an English export of the same
    # instruments is another form, so it must be named, not detected
    path = _write_csv(tmp_path / "en.csv", *_english_rows(answers))
    with pytest.raises(DataError, match=r"no shipped form matches its headers \(none of the "
                                        r"item texts of thesis-joc, thesis-q1, thesis-q2 is a "
                                        r"header\)"):
        score_survey(path)
    header, rows = _q1_greek_rows(answers)
    few = header[:40]  # the demographics and 31 IPIP items: 38 of 102
    with pytest.raises(DataError, match=r"\(closest: 'thesis-q1', 38 of 102 item columns\)"):
        score_survey(_write_csv(tmp_path / "few.csv", few, [r[:40] for r in rows]))
    result = score_survey(_write_csv(tmp_path / "el.csv", *_q1_greek_rows(answers)))
    assert any("the form declares the coding pvq21 = schwartz" in n for n in result.notes)


def test_a_surveys_entry_names_a_form_file_relative_to_the_study(tmp_path):
    from hrcstats.scoring import score_study_surveys

    (tmp_path / "forms").mkdir()
    (tmp_path / "forms" / "joc-en.toml").write_text(
        'format = "hrcstats-form/1"\nid = "joc-en"\ntitle = "JoC"\ninstruments = ["joc"]\n'
        'participant_column = "Code"\noccasion_column = "Block"\n'
        'columns = ["participant", "occasion", "joc:joc"]\n', encoding="utf-8")
    # the question as the shipped JoC form heads it
    question = load_form("thesis-joc").header_row()[-1]
    path = _write_csv(tmp_path / "joc.csv", ["Code", "Block", question],
                      [["P1", "Baseline", "3"], ["P1", "2", "5"], ["P2", "Baseline", "4"]])
    res = score_study_surveys([{"file": path, "form": "forms/joc-en.toml"}],
                              {"P1": "A", "P2": "B"}, root=tmp_path)
    assert res.problems == ()
    s = res.scores.set_index(["participant", "occasion"])["score"]
    assert s.to_dict() == {("P1", "Baseline"): 3.0, ("P1", "2"): 5.0, ("P2", "Baseline"): 4.0}
    assert set(res.scores["group"]) == {"A", "B"}


def test_xlsx_cells_right_of_the_last_header_are_reported_not_read(tmp_path):
    path = _write_xlsx(tmp_path / "x.xlsx", ["Participant", "ipip01", "ipip02"],
                       [["P1", "4", "2"], ["P2", "5", "1", "stray"]])
    result = score_survey(path, ["ipip50"])
    (width,) = [p for p in result.problems if p.kind == "row_width"]
    assert width.row == 3 and "cells to the right of the last headed column" in width.message
    got = result.responses.set_index(["participant", "item"])["value"]
    assert got[("P2", "ipip01")] == 5.0 and got[("P2", "ipip02")] == 1.0


def test_the_forms_own_greek_answers_are_declared_categories(tmp_path, answers):
    """The real export's answers '< 1 έτους', '> 5 ετών' (gaming) and 'Αμφίχειρας' (hand) are
    the form's categories lt1, gt5 and both, not undeclared answers kept in Greek."""
    header, rows = _q1_greek_rows(answers)
    hand, games = 2 + 2, 2 + 5  # after Timestamp and the participant code
    rows[0][hand], rows[0][games] = "Αμφίχειρας", "< 1 έτους"
    rows[1][games] = "> 5 ετών"
    result = score_survey(_write_csv(tmp_path / "q1.csv", header, rows))
    demo = result.responses[result.responses["instrument"] == "demographics"]
    coded = demo.set_index(["participant", "item"])["answer"]
    first, second = rows[0][1], rows[1][1]
    assert coded[(first, "dem_hand")] == "both" and coded[(first, "game_exp")] == "lt1"
    assert coded[(second, "game_exp")] == "gt5"
    assert not any("not a declared category" in n or "not declared" in n
                   for n in result.notes), result.notes


def test_demographics_export_as_columns(tmp_path, answers):
    """`-i demographics` (unscored) writes its answers as columns, the category codes and the
    numbers of numeric items, beside the scores of the scored instruments."""
    header, rows = _q1_greek_rows(answers)
    path = _write_csv(tmp_path / "q1.csv", header, rows)
    out = tmp_path / "demo.csv"
    res = runner.invoke(app, ["score", str(path), "--form", "thesis-q1", "-i", "demographics",
                              "-i", "ipip50", "--out", str(out)])
    assert res.exit_code == 0, res.output
    got = pd.read_csv(out).set_index("participant")
    ids = [r[1] for r in rows]
    assert list(got.index) == ids
    assert got["demographics_dem_age"].tolist() == [20 + i for i in range(len(ids))]
    assert got["demographics_dem_gender"].tolist() == [
        "woman" if i % 2 else "man" for i in range(len(ids))]
    assert (got["demographics_game_exp"] == "lt1").all()
    assert "ipip50_E" in got.columns


def test_score_shows_the_reliability_of_every_subscale(tmp_path, answers):
    """`hrcstats score` prints one reliability line per item-based subscale (the alpha of the
    reliability table, with its interval and the published value) without --reliability."""
    path = _write_csv(tmp_path / "q1.csv", *_q1_greek_rows(answers))
    res = runner.invoke(app, ["score", str(path), "--out", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    lines = [x for x in res.output.splitlines() if x.startswith("reliability: ")]
    table = score_survey(path).reliability
    assert len(lines) == len(table)
    first = table.iloc[0]
    occasion = f" ({first['occasion']})" if first["occasion"] else ""
    assert lines[0].startswith(f"reliability: {first['instrument']} {first['subscale']}"
                               f"{occasion}: alpha {first['alpha']:.2f} [")
    assert any("published" in x for x in lines)
