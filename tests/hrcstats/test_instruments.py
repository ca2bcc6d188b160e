"""Instrument definitions: every file loads and validates; keys follow the published ones."""
# ruff: noqa: RUF001

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hrcstats.errors import DataError
from hrcstats.instruments import (
    available_instruments,
    load_instrument,
    normalize_label,
    normalize_text,
    validate_instrument_file,
)
from hrcstats.resources import questionnaires_dir
from hrcstats.scoring import score_items

EXPECTED = {"ipip50", "pvq21", "gaais", "hoffman_fluency", "hrc_questionnaire2", "joc",
            "demographics", "nasa_tlx", "godspeed", "sus"}
FILES = sorted(questionnaires_dir().glob("*.toml"))


def test_all_instruments_are_shipped():
    assert set(available_instruments()) == EXPECTED
    assert (questionnaires_dir() / "README.md").is_file()


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_every_file_loads_and_validates(path):
    assert validate_instrument_file(path) == []
    inst = load_instrument(path.stem)
    assert inst.id == path.stem and inst.citation and inst.license and inst.sources
    # licence rule: texts only where the file says they are included
    has_text = any(it.texts for it in inst.items)
    assert has_text == (inst.item_text == "included")


def test_ipip50_key_matches_the_official_one():
    ipip = load_instrument("ipip50")
    reversed_items = sorted(it.number for it in ipip.items if it.key == -1)
    # R-IPIP50's rev_items (factor 4 scored as Emotional Stability): 24 items
    assert reversed_items == [2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 29, 30, 32,
                              34, 36, 38, 39, 44, 46, 49]
    for code, first in (("E", 1), ("A", 2), ("C", 3), ("ES", 4), ("I", 5)):
        assert [ipip.item(i).number for i in ipip.subscale(code).items] == list(
            range(first, 51, 5))
    assert ipip.subscale("ES").name == "Emotional Stability"
    assert ipip.item("ipip04").key == -1 and ipip.item("ipip09").key == 1  # stressed / relaxed
    n = ipip.subscale("N")
    assert n.reverse_of == "ES" and n.optional
    assert ipip.item("ipip01").texts["el"] == "Είμαι η ζωή σε ένα πάρτι."


def test_neuroticism_is_the_reverse_of_emotional_stability(rng):
    ipip = load_instrument("ipip50")
    x = pd.DataFrame(rng.integers(1, 6, size=(30, 50)).astype(float),
                     columns=[it.id for it in ipip.items])
    s = score_items(x, ipip, optional=["N"])
    np.testing.assert_allclose(s["ES"] + s["N"], 60.0)
    m = score_items(x, ipip, method="mean", optional=["N"])
    np.testing.assert_allclose(m["ES"] + m["N"], 6.0)
    assert "N" not in score_items(x, ipip).columns  # only on request
    # a calm person (agrees with "relaxed", disagrees with "stressed") is emotionally stable
    calm = pd.DataFrame([{i: (5.0 if ipip.item(i).key == 1 else 1.0)
                          for i in ipip.subscale("ES").items}])
    assert score_items(calm, ipip, optional=["N"]).loc[0, ["ES", "N"]].tolist() == [50.0, 10.0]


def test_pvq21_values_and_higher_order_values():
    pvq = load_instrument("pvq21")
    table = {"CF": [7, 16], "TR": [9, 20], "BE": [12, 18], "UN": [3, 8, 19], "SD": [1, 11],
             "ST": [6, 15], "HE": [10, 21], "AC": [4, 13], "PO": [2, 17], "SE": [5, 14]}
    for value, numbers in table.items():
        assert sorted(pvq.item(i).number for i in pvq.subscale(value).items) == numbers
    assert sorted(pvq.item(i).number for i in pvq.subscale("OC").items) == [1, 6, 10, 11, 15, 21]
    assert sorted(pvq.item(i).number for i in pvq.subscale("CO").items) == [5, 7, 9, 14, 16, 20]
    assert sorted(pvq.item(i).number for i in pvq.subscale("SEN").items) == [2, 4, 13, 17]
    assert sorted(pvq.item(i).number for i in pvq.subscale("STR").items) == [3, 8, 12, 18, 19]
    assert all(it.key == 1 for it in pvq.items)
    assert pvq.scale.require_coding and pvq.scale.codings == {"schwartz": "as_is",
                                                              "ess": "reverse"}
    assert pvq.item("pvq01").aliases[0] == "ipcrtiv"  # the ESS variable name, then the female text
    assert pvq.max_missing == 5


def test_pvq21_centring():
    pvq = load_instrument("pvq21")
    row = {it.id: float(1 + it.number % 6) for it in pvq.items}
    s = score_items(pd.DataFrame([row]), pvq).iloc[0]
    mrat = np.mean(list(row.values()))
    assert s["MRAT"] == pytest.approx(mrat)
    sd = np.mean([row["pvq01"], row["pvq11"]])
    assert s["SD"] == pytest.approx(sd) and s["SD_c"] == pytest.approx(sd - mrat)
    oc = np.mean([row[f"pvq{n:02d}"] for n in (1, 6, 10, 11, 15, 21)])
    assert s["OC_c"] == pytest.approx(oc - mrat)


def test_gaais_subscales_attention_check_and_thesis_score():
    g = load_instrument("gaais")
    assert [g.item(i).number for i in g.subscale("positive").items] == [
        1, 2, 4, 5, 7, 11, 12, 14, 15, 17, 18, 19]  # form positions (item 13 is at 14)
    assert len(g.subscale("negative").items) == 8
    assert all(g.item(i).key == -1 for i in g.subscale("negative").items)
    (ac,) = g.attention_checks
    assert ac.number == 13 and ac.attention_correct == (5.0,) and ac.key == 0
    diff = g.subscale("thesis_difference")
    assert diff.optional and diff.nonstandard
    x = pd.DataFrame([{it.id: 4.0 for it in g.items}])
    s = score_items(x, g, optional=["thesis_difference"]).iloc[0]
    assert s["positive"] == 4.0 and s["negative"] == 2.0  # agreeing with concerns
    assert s["thesis_difference"] == pytest.approx(2.0)


def test_questionnaire2_does_not_repeat_the_thesis_bugs():
    q2 = load_instrument("hrc_questionnaire2")
    assert [q2.item(i).key for i in q2.subscale("alliance").items] == [1, 1, -1, -1]
    assert q2.subscale("improvement").items == ("q2_imp1", "q2_imp2", "q2_imp3")
    assert q2.subscale("improvement_thesis").nonstandard
    minus = sorted(it.number for it in q2.items if it.key == -1)
    assert minus == [4, 19, 20]  # the thesis's minus_keyed
    x = pd.DataFrame([{"q2_all1": 5.0, "q2_all2": 5.0, "q2_all3": 1.0, "q2_all4": 1.0}])
    assert score_items(x, q2).loc[0, "alliance"] == 5.0  # not (0 + 0 + 5 + 5) / 4


def test_sus_scoring():
    sus = load_instrument("sus")
    ids = [it.id for it in sus.items]
    best = pd.DataFrame([{i: (5.0 if n % 2 == 0 else 1.0) for n, i in enumerate(ids)}])
    neutral = pd.DataFrame([{i: 3.0 for i in ids}])
    worst = pd.DataFrame([{i: (1.0 if n % 2 == 0 else 5.0) for n, i in enumerate(ids)}])
    assert [score_items(d, sus).loc[0, "sus"] for d in (best, neutral, worst)] == [100.0, 50.0,
                                                                                   0.0]


def test_reversal_uses_the_declared_scale_not_the_observed_range():
    # psych's pitfall: reversing with the observed min/max when nobody used the end points
    g = load_instrument("gaais")
    x = pd.DataFrame([{i: v for i in g.subscale("negative").items} for v in (2.0, 3.0, 4.0)])
    assert score_items(x, g)["negative"].tolist() == [4.0, 3.0, 2.0]


def test_minimum_answered_rule_and_prorated_sum():
    ipip = load_instrument("ipip50")
    e = list(ipip.subscale("E").items)
    row = {i: (5.0 if ipip.item(i).key == 1 else 1.0) for i in e}
    row8 = dict(row, **{e[0]: np.nan, e[1]: np.nan})
    row7 = dict(row8, **{e[2]: np.nan})
    s = score_items(pd.DataFrame([row8, row7]), ipip)
    assert s.loc[0, "E"] == 50.0 and s.loc[0, "E__n_answered"] == 8  # prorated
    assert np.isnan(s.loc[1, "E"])  # 7 of 10 < 8 required


def test_labels_normalise():
    ipip = load_instrument("ipip50")
    labels = ipip.scale.label_values()
    for text, value in (("5 -Πολύ", 5), ("5 - Πολύ", 5), ("2- Λίγο", 2), ("very accurate", 5),
                        ("  Moderately   Inaccurate ", 2)):
        assert labels[normalize_label(text)] == value
    assert normalize_text("Δίνω προσοχή στις λεπτομέρειες .") == normalize_text(
        "δίνω προσοχή στις λεπτομέρειες")
    assert normalize_text("Τι εμπειρία έχεις με παιχνίδια (gaming)\u037e ") == normalize_text(
        "Τι εμπειρία έχεις με παιχνίδια (gaming);")


def test_unknown_instrument_lists_the_built_in_ones():
    with pytest.raises(DataError, match=r"unknown instrument 'bigfive'.*ipip50"):
        load_instrument("bigfive")


def test_invalid_file_lists_every_problem(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("""format = "hrcstats-instrument/1"
id = "bad"
title = "Bad"
citation = "x"
license = "x"
item_text = "omitted"
sources = ["x"]
colour = "red"
[scale]
min = 1
max = 5
[[subscales]]
id = "s"
items = ["a", "zz"]
[[items]]
id = "a"
key = 2
""", encoding="utf-8")
    problems = validate_instrument_file(bad)
    text = "\n".join(problems)
    assert "unknown top-level key 'colour'" in text
    assert "key must be 1, -1 or 0" in text
    assert "lists item 'zz', which is not defined" in text
    with pytest.raises(DataError, match="not a valid instrument definition"):
        load_instrument(bad)


def test_extending_a_built_in_instrument_adds_texts(tmp_path):
    # Questionnaire 2's Greek wording is not public: a lab adds it in its own file
    user = tmp_path / "q2_greek.toml"
    user.write_text('extends = "hrc_questionnaire2"\n[[items]]\nid = "q2_flu1"\n'
                    'el = "Πρώτη δήλωση"\n', encoding="utf-8")
    inst = load_instrument(user)
    assert inst.id == "hrc_questionnaire2"
    assert inst.item("q2_flu1").texts == {
        "en": "The human-robot team worked together seamlessly", "el": "Πρώτη δήλωση"}
    assert inst.item_text == "included"
    user.write_text('extends = "gaais"\n[[items]]\nid = "gaais01"\nkey = -1\n', encoding="utf-8")
    with pytest.raises(DataError, match="changes 'key'"):
        load_instrument(user)


_VALID_HEAD = """format = "hrcstats-instrument/1"
id = "mine"
title = "Mine"
citation = "x"
license = "x"
item_text = "omitted"
sources = ["x"]
"""
_VALID_BODY = """[scale]
min = 1
max = 5
[[items]]
id = "a"
key = 1
[[items]]
id = "b"
key = -1
[[subscales]]
id = "s"
items = ["a", "b"]
"""


@pytest.mark.parametrize(("change", "message"), [
    ('languages = 5\n', "languages must be a list of strings"),
    ('notes = "one note"\n', "notes must be a list of strings"),
    ('items = 3\n', "items must be a list of tables, got 3"),
    ('subscales = 0\n', "subscales must be a list of tables, got 0"),
    ('published = true\n', "[[published]] must be a list of tables, got True"),
])
def test_a_field_of_the_wrong_type_is_a_problem_not_a_traceback(tmp_path, change, message):
    # issue 14: these raised TypeError (iterating a number) or were taken silently
    path = tmp_path / "mine.toml"
    body = _VALID_BODY
    if change.startswith(("items", "subscales")):  # replace the tables by the bad value
        body = "[scale]\nmin = 1\nmax = 5\n"
    path.write_text(_VALID_HEAD + change + body, encoding="utf-8")
    problems = validate_instrument_file(path)
    assert message in problems, problems
    with pytest.raises(DataError, match="not a valid instrument definition"):
        load_instrument(path)
    path.write_text(_VALID_HEAD + _VALID_BODY, encoding="utf-8")
    assert validate_instrument_file(path) == []


def test_anchors_and_categories_of_the_wrong_type(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(_VALID_HEAD + '[scale]\nmin = 1\nmax = 5\nanchors = "1 = no"\n'
                    '[[items]]\nid = "a"\nkey = 0\ntype = "categorical"\ncategories = 1.5\n',
                    encoding="utf-8")
    problems = validate_instrument_file(path)
    assert "[scale] anchors must be a list of tables, got '1 = no'" in problems
    assert "item 'a': categories must be a list of tables, got 1.5" in problems


def test_an_instrument_file_with_a_bom_loads_as_without(tmp_path):
    source = questionnaires_dir() / "sus.toml"
    copy = tmp_path / "sus.toml"
    copy.write_bytes(b"\xef\xbb\xbf" + source.read_bytes())
    assert validate_instrument_file(copy) == []
    from dataclasses import replace

    assert replace(load_instrument(str(copy)), path=None) == replace(load_instrument("sus"),
                                                                      path=None)
    copy.write_bytes(b"\xff\xfe" + source.read_bytes())
    with pytest.raises(DataError, match=r"sus\.toml: not UTF-8 text \(at byte offset 0\)"):
        load_instrument(str(copy))
