"""Each stage of scoring on its own: answer coding, the item matrix, every check, keyed
scores and reliability per occasion, and score_survey as their composition.

Expected values are written out from the published keys and scales (IPIP-50: ipip.ori.org,
items 1, 11, ..., 41 of Extraversion keyed +, 6, 16, ..., 46 keyed -, 1-5; PVQ-21: 1-6, the ESS
coding 1 = "very much like me"; GAAIS: the attention check wants 5), never from
questionnaires/*.toml.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from hrcstats.errors import DataError
from hrcstats.instruments import load_instrument
from hrcstats.scoring import (
    AnswerCoder,
    AnswerStatus,
    ItemMatrix,
    SurveyError,
    check_answers,
    check_attention,
    check_duplicates,
    check_identical,
    check_missing,
    check_participant_ids,
    check_study_participants,
    code_answers,
    keyed,
    reliability,
    score_items,
    score_survey,
    screening_rule,
)
from hrcstats.scoring.checks import Unit
from hrcstats.sources.surveys import get_dialect

S = AnswerStatus


@pytest.fixture(scope="module")
def ipip():
    return load_instrument("ipip50")


@pytest.fixture(scope="module")
def pvq():
    return load_instrument("pvq21")


@pytest.fixture(scope="module")
def gaais():
    return load_instrument("gaais")


# ---- answer coding ----------------------------------------------------------------------------


@pytest.mark.parametrize(("answer", "value", "status"), [
    ("4", 4.0, S.OK),
    ("Moderately Accurate", 4.0, S.OK),
    ("5 -Πολύ", 5.0, S.OK),            # the Greek label as the form wrote it
    ("5 - Πολύ", 5.0, S.OK),           # spaces around the dash do not matter
    ("Πολύ", 5.0, S.OK),               # the label without its number
    ("3,0", 3.0, S.OK),                # a decimal comma
    ("7", 7.0, S.OUT_OF_RANGE),
    ("2.5", 2.5, S.OUT_OF_RANGE),      # between two points of a labelled scale
    ("6 - Πάρα πολύ", np.nan, S.UNKNOWN),
    ("", np.nan, S.MISSING),
    ("   ", np.nan, S.MISSING),
    (None, np.nan, S.NOT_SHOWN),
    ("A4", np.nan, S.UNKNOWN),         # answer codes are LimeSurvey's, not every tool's
])
def test_an_ipip_answer_is_coded(ipip, answer, value, status):
    coder = AnswerCoder(ipip, ipip.item("ipip01"))
    got, category, st = coder.code(answer)
    assert st == status and category == ""
    if st in (S.OK, S.OUT_OF_RANGE):
        assert got == value


def test_the_dialect_brings_its_codes_and_missing_values(ipip):
    lime = AnswerCoder(ipip, ipip.item("ipip01"), dialect=get_dialect("limesurvey"))
    assert lime.code("AO04")[::2] == (4.0, S.CODE) and lime.code("A2")[::2] == (2.0, S.CODE)
    sosci = AnswerCoder(ipip, ipip.item("ipip01"), dialect=get_dialect("sosci"))
    assert sosci.code("-9")[2] == S.MISSING
    assert AnswerCoder(ipip, ipip.item("ipip01")).code("-9")[2] == S.OUT_OF_RANGE


def test_bare_pvq_numbers_need_the_coding_and_are_recoded_by_it(pvq):
    item = pvq.item("pvq01")
    assert AnswerCoder(pvq, item).code("1")[2] == S.NEEDS_CODING
    assert AnswerCoder(pvq, item, coding="ess").code("1")[::2] == (6.0, S.OK)   # 7 - x
    assert AnswerCoder(pvq, item, coding="schwartz").code("1")[::2] == (1.0, S.OK)
    # a label says the direction itself
    assert AnswerCoder(pvq, item).code("Very much like me")[::2] == (6.0, S.OK)


def test_categories_and_variants():
    demo = load_instrument("demographics")
    coder = AnswerCoder(demo, demo.item("dem_gender"))
    assert coder.code("Γυναίκα")[1:] == ("woman", S.OK)
    assert coder.code("F")[1:] == ("woman", S.OK)
    assert coder.code("prefer not to say")[1:] == ("", S.UNCODED)
    ipip = load_instrument("ipip50")
    coder = AnswerCoder(ipip, ipip.item("ipip01"))
    assert coder.code("Neither Accurate Nor Inaccurate")[::2] == (3.0, S.OK)
    assert coder.variants == {"Neither Accurate Nor Inaccurate":
                              (3.0, "Neither Inaccurate nor Accurate")}


# ---- the item matrix --------------------------------------------------------------------------


def test_the_item_matrix_is_frozen_and_knows_absent_items(ipip):
    m = code_answers(ipip, pd.DataFrame({"ipip01": ["5", ""], "ipip06": ["1", "9"]}),
                     participants=["P1", "P2"])
    assert m.items == tuple(it.id for it in ipip.items) and m.n == 2
    assert m.status[0, m.col("ipip01")] == S.OK and m.status[1, m.col("ipip01")] == S.MISSING
    assert m.status[1, m.col("ipip06")] == S.OUT_OF_RANGE
    assert np.isnan(m.values[1, m.col("ipip06")])  # unusable values are NaN
    assert (m.status[:, m.col("ipip02")] == S.ABSENT).all()
    with pytest.raises(ValueError):
        m.values[0, 0] = 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.participants = ("X", "Y")  # type: ignore[misc]
    with pytest.raises(ValueError, match="shape"):
        ItemMatrix(ipip, ("P1",), ("",), ("ipip01",), np.zeros((2, 1)), np.zeros((1, 1)),
                   np.zeros((1, 1), dtype=object), np.zeros((1, 1), dtype=object),
                   np.array([2]))


def test_bare_numbers_without_a_coding_are_an_error(pvq):
    with pytest.raises(DataError, match=r"bare numbers.*--coding pvq21=ess"):
        code_answers(pvq, pd.DataFrame({"pvq01": ["1"]}))


# ---- the checks -------------------------------------------------------------------------------


def _gaais_matrix(gaais, rows):
    ids = [it.id for it in gaais.items]
    frame = pd.DataFrame([dict(zip(ids, r, strict=True)) for r in rows])
    return code_answers(gaais, frame, participants=[f"P{i + 1}" for i in range(len(rows))])


def test_check_attention(gaais):
    ok = ["4"] * 21
    ok[12] = "5"
    wrong = list(ok)
    wrong[12] = "4"
    none = list(ok)
    none[12] = ""
    m = _gaais_matrix(gaais, [ok, wrong, none])
    problems, suppress = check_attention(m, "f.csv", exclude=False)
    assert [p.participant for p in problems] == ["P2", "P3"]
    assert "answered 4, expected 5 (Strongly agree)" in problems[0].message
    assert "answered no answer, expected 5" in problems[1].message
    assert not suppress.any()
    _, suppress = check_attention(m, "f.csv", exclude=True)
    assert suppress.tolist() == [False, True, True]


def test_check_answers_names_the_cell_and_its_effect(ipip):
    m = code_answers(ipip, pd.DataFrame({"ipip01": ["7"], "ipip02": ["Πάρα πολύ"],
                                         "ipip06": ["3"]}), participants=["P1"])
    over, _ = screening_rule(m)
    problems = check_answers(m, "f.csv", over)
    assert [p.kind for p in problems] == ["out_of_range", "unknown_answer"]
    assert problems[0].item == "ipip01" and "outside the scale 1-5" in problems[0].message
    # 2 of 10 Extraversion items answered (ipip06 only): below IPIP's 80 % rule
    assert "Extraversion not scored (1 of 10 answered, 8 needed)" in problems[0].message


def test_check_missing_and_the_screening_rule(pvq):
    answers = {f"pvq{n:02d}": str(1 + n % 6) for n in range(1, 22)}
    few = {**answers, "pvq01": "", "pvq11": ""}             # both items of SD
    many = {**answers, **{f"pvq{n:02d}": "" for n in range(1, 7)}}  # 6 > max_missing 5
    m = code_answers(pvq, pd.DataFrame([answers, few, many]), participants=["A", "B", "C"],
                     coding="schwartz")
    over, n_missing = screening_rule(m)
    assert over.tolist() == [False, False, True] and n_missing.tolist() == [0, 2, 6]
    problems = check_missing(m, "f.csv", over, n_missing)
    assert [p.participant for p in problems] == ["B", "C"]
    assert "Self-Direction not scored (0 of 2 answered, 2 needed)" in problems[0].message
    assert "6 of 21 items are unanswered, more than the 5 the instrument's screening rule " \
           "allows: no scores" in problems[1].message


def test_check_identical(pvq):
    same = {f"pvq{n:02d}": "3" for n in range(1, 22)}
    varied = {f"pvq{n:02d}": str(1 + n % 6) for n in range(1, 22)}
    m = code_answers(pvq, pd.DataFrame([same, varied]), participants=["A", "B"],
                     coding="schwartz")
    (problem,) = check_identical(m, "f.csv")
    assert problem.participant == "A" and problem.kind == "screening"
    assert "the same answer (3) to 21 of 21 pvq21 items (more than 15)" in problem.message


def test_check_participant_ids_and_duplicates():
    pid = np.array(["P1", "", "P1", "P2", "P1"], dtype=object)
    rows = np.array([2, 3, 4, 5, 6])
    keep, problems = check_participant_ids(pid, np.ones(5, dtype=bool), rows, "f.csv", "code")
    assert keep.tolist() == [True, False, True, True, True]
    assert problems[0].row == 3 and problems[0].kind == "missing_participant_id"
    units = [Unit(i, "", ("ipip50",), 0) for i in np.flatnonzero(keep)]
    chosen, problems = check_duplicates(units, pid, rows, "f.csv", "code", "last")
    assert [u.row for u in chosen] == [3, 4]
    assert "appears in rows 2, 4, 6" in problems[0].message and "row 6" in problems[0].message
    chosen, _ = check_duplicates(units, pid, rows, "f.csv", "code", "first")
    assert [u.row for u in chosen] == [0, 3]
    with pytest.raises(SurveyError, match="duplicates='error'"):
        check_duplicates(units, pid, rows, "f.csv", "code", "error")
    # another occasion is not a duplicate
    units = [Unit(0, "pre", ("joc",), 0), Unit(2, "post", ("joc",), 0)]
    assert check_duplicates(units, pid, rows, "f.csv", "code", "error")[1] == []


def test_check_study_participants():
    pid = np.array(["P1", "X9"], dtype=object)
    problems = check_study_participants(pid, np.array([True, True]), np.array([2, 3]),
                                        {"P1": "TL", "P2": "NoTL"}, "f.csv", "code")
    assert [(p.kind, p.participant) for p in problems] == [("not_in_study", "X9"),
                                                          ("not_in_survey", "P2")]


# ---- keyed scores and reliability -------------------------------------------------------------


def test_keyed_reverses_with_the_declared_ends():
    x = np.array([[1.0, 1.0], [5.0, np.nan]])
    np.testing.assert_array_equal(keyed(x, np.array([1.0, -1.0]), 1, 5),
                                  [[1.0, 5.0], [5.0, np.nan]])


def test_keyed_scores_of_a_matrix(ipip, rng):
    e_items = [f"ipip{n:02d}" for n in range(1, 50, 5)]
    answers = rng.integers(1, 6, size=(5, 10))
    m = code_answers(ipip, pd.DataFrame(answers.astype(str), columns=e_items))
    reversed_ = np.array([n % 10 == 6 for n in range(1, 50, 5)])
    expected = np.where(reversed_, 6 - answers, answers).sum(axis=1)
    np.testing.assert_array_equal(score_items(m.frame(), ipip)["E"], expected)


def test_reliability_per_occasion_of_a_matrix(ipip, rng):
    ids = [it.id for it in ipip.items]
    answers = pd.DataFrame(rng.integers(1, 6, size=(20, 50)).astype(str), columns=ids)
    occasions = ["pre"] * 10 + ["post"] * 10
    m = code_answers(ipip, answers, occasions=occasions)
    values = m.frame()
    pre = reliability(values[:10].reset_index(drop=True), ipip, occasion="pre")
    post = reliability(values[10:].reset_index(drop=True), ipip, occasion="post")
    assert set(pre["occasion"]) == {"pre"} and set(post["occasion"]) == {"post"}
    assert pre.set_index("subscale").loc["E", "n"] == 10


# ---- the pipeline is their composition --------------------------------------------------------


def test_score_survey_is_the_composition_of_the_stages(tmp_path, gaais):
    rows = []
    rng = np.random.default_rng(3)
    for i in range(8):
        r = [str(int(v)) for v in rng.integers(1, 6, size=21)]
        r[12] = "5" if i != 2 else "3"
        if i == 5:
            r[0] = ""
        rows.append(r)
    ids = [it.id for it in gaais.items]
    path = tmp_path / "gaais.csv"
    pd.DataFrame(rows, columns=ids).assign(participant=[f"P{i}" for i in range(8)])[
        ["participant", *ids]].to_csv(path, index=False)
    result = score_survey(path, ["gaais"])
    m = _gaais_matrix(gaais, rows)
    over, n_missing = screening_rule(m)
    attention, _ = check_attention(m, path.name, exclude=False)
    missing = check_missing(m, path.name, over, n_missing)
    # the matrix of code_answers names its responses P1.. (the file P0..) and rows 1..
    stages = [(p.kind, f"P{int(p.participant[1:]) - 1}", p.row + 1) for p in attention + missing]
    assert [(p.kind, p.participant, p.row) for p in result.problems] == stages == [
        ("attention_check", "P2", 4), ("missing_items", "P5", 7)]
    by_hand = score_items(m.frame(), gaais)
    got = result.scores.pivot(index="participant", columns="subscale", values="score")
    np.testing.assert_array_equal(got.loc[[f"P{i}" for i in range(8)], "positive"],
                                  by_hand["positive"])


def test_an_export_without_any_participant_code_gives_problems_not_a_traceback(tmp_path):
    # issue 14: this raised "ValueError: cannot insert group, already exists"
    path = tmp_path / "noid.csv"
    path.write_text("participant,ipip01,ipip02\n,3,4\n,2,1\n", encoding="utf-8")
    result = score_survey(path, ["ipip50"])
    assert result.scores.empty and tuple(result.scores.columns)[:2] == ("participant", "group")
    assert [p.kind for p in result.problems].count("missing_participant_id") == 2
