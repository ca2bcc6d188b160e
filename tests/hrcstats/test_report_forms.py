"""The report's questionnaire sections from a real-format export (issue 11): a study whose
``[[surveys]]`` entry is the original study's Questionnaire 1 as its Google Form exports it
(``form = "thesis-q1"``, no column map) fills Table 6.1, one Big Five and one PVQ-21 figure
with both groups (the thesis's Figures 6.1-6.4 drew one per group) and Table 6.2, and says who
failed the attention check and who is missing on either side (as the thesis's KXP, answering
twice, and AXG, not at all).

Expected values are computed by hand from the answers with the published keys of
``test_forms.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from _report_support import add_surveys, write_tiny_study
from test_forms import (
    GAAIS_FORM,
    GAAIS_NEGATIVE,
    GAAIS_POSITIVE,
    TEXTS,
    _q1_greek_rows,
    _write_csv,
)

from hrcstats import load_study
from hrcstats.manifest import Survey
from hrcstats.report import build_report

STUDY_IDS = ["N1", "N2", "N3", "N4", "T1", "T2", "T3", "T4"]
MISSING = "N2"       # no response at all (the thesis's AXG)
TWICE = "T3"         # answered twice (the thesis's KXP); the last response is scored
OUTSIDER = "X9"      # in the export, not in the study
FAILS = "N3"         # answers the attention check with 3


def _answers(rng: np.random.Generator, ids: list[str]) -> pd.DataFrame:
    rows = []
    for p in ids:
        row: dict = {"participant": p}
        row.update({f"ipip{n}": float(rng.integers(1, 6)) for n in range(1, 51)})
        row.update({f"pvq{n}": float(rng.integers(1, 7)) for n in range(1, 22)})
        row.update({f"gaais{n}": float(rng.integers(1, 6)) for n in range(1, 21)})
        row["gaaisAC"] = 3.0 if p == FAILS else 5.0
        rows.append(row)
    return pd.DataFrame(rows).set_index("participant")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = write_tiny_study(tmp_path_factory.mktemp("forms") / "study", per_group=4, blocks=3)
    rng = np.random.default_rng(21)
    in_export = [p for p in STUDY_IDS if p != MISSING] + [OUTSIDER]
    first = _answers(rng, [TWICE])                  # T3's first response, replaced later
    scored = _answers(rng, in_export)               # what is scored
    header, rows_first = _q1_greek_rows(first)
    _, rows = _q1_greek_rows(scored)
    rows = rows_first + rows  # T3 answers first in row 2, again in row 8
    (root / "surveys").mkdir()
    _write_csv(root / "surveys" / "q1.csv", header, rows)
    add_surveys(root, Survey("surveys/q1.csv", {"form": "thesis-q1"}))
    study = load_study(root)
    index = build_report(study, out_dir=root / "report")
    return index, study, scored


def test_table_6_1_from_the_greek_export(built):
    index, _, _ = built
    demo = pd.read_csv(index.parent / "tables" / "demographics.csv").set_index("item")
    assert list(demo.index) == ["dem_gender", "dem_age", "dem_hand", "game_exp",
                                "game_platform"]
    assert (demo["n"] == 7).all()  # 8 study participants, N2 missing, T3 counted once
    # _q1_greek_rows: the i-th row of the export answers 'Άνδρας' when i is even
    assert demo.loc["dem_gender", "summary"] == "4 Man, 3 Woman"
    # and is 20 + i years old: the 7 study participants scored are rows 0-6 (X9, row 7, is
    # not in the study), so 20-26: M 23.0, SD 2.16 (n - 1)
    assert demo.loc["dem_age", "summary"] == "M = 23.0 \u00b1 2.2 years (range 20\u201326)"


def test_table_6_2_has_the_authors_subscales_and_the_labelled_thesis_score(built):
    index, _, scored = built
    table = pd.read_csv(index.parent / "tables" / "attitudes_gaais.csv")
    a = scored.drop(index=OUTSIDER)
    pos = a[[f"gaais{n}" for n in GAAIS_POSITIVE]].mean(axis=1)
    neg = (6 - a[[f"gaais{n}" for n in GAAIS_NEGATIVE]]).mean(axis=1)
    group = pd.Series({p: "NoTL" if p.startswith("N") else "TL" for p in a.index})
    for sub, values in (("positive", pos), ("negative", neg), ("thesis_difference", pos - neg)):
        for g in ("NoTL", "TL"):
            v = values[group == g]
            row = table[(table.group == g) & (table.subscale == sub)].iloc[0]
            assert row["n"] == len(v)
            assert row["mean"] == pytest.approx(v.mean(), abs=1e-9)  # CSV: 10 digits
            assert row["sd"] == pytest.approx(v.std(ddof=1), abs=1e-9)
    html = index.read_text(encoding="utf-8")
    section = html.split('id="section-attitudes"')[1].split("<section")[0]
    assert "cf. thesis Table 6.2" in section and "NON-STANDARD" in section
    assert "not endorsed by the instrument&#39;s authors" in section


def test_one_figure_with_both_groups_for_big_five_and_values(built):
    index, _, _ = built
    figures = index.parent / "figures"
    for name in ("personality_ipip50", "personality_pvq21"):
        assert (figures / f"{name}.svg").is_file(), name
    assert not (figures / "personality_ipip50_notl.svg").exists()
    html = index.read_text(encoding="utf-8")
    assert ("Big Five (IPIP-50): every participant&#39;s subscale scores per group" in html
            or "Big Five (IPIP-50): every participant's subscale scores per group" in html)


def test_attention_check_failures_and_missing_participants_are_reported(built):
    index, _, _ = built
    html = index.read_text(encoding="utf-8")
    att = html.split('id="section-attitudes"')[1].split("<section")[0]
    assert ("1 of 7 participants failed the attention check (expected 5): N3 (answered 3); "
            "they are kept in the scores, as the thesis kept them") in att
    per = html.split('id="section-personality"')[1].split("<section")[0]
    assert "7 of 8 participants answered (NoTL 3 of 4, TL 4 of 4). No answers from N2 (NoTL)" \
        in per
    assert "q1.csv also holds X9, who is not a participant of the study (no group): left out" \
        in per
    assert "participant &#39;T3&#39; (occasion &#39;pre&#39;) appears in rows 2, 8" in per
    assert "scores use the last one (row 8)" in per
    rel = pd.read_csv(index.parent / "tables" / "personality_pvq21_reliability.csv")
    assert list(rel["subscale"]) == ["SD", "ST", "HE", "AC", "PO", "SE", "CF", "TR", "BE", "UN"]


def test_the_export_is_read_without_a_column_map(built):
    _, study, _ = built
    assert not [n for n in study.notes if "match no item" in n]
    assert set(study.scores["instrument"]) == {"ipip50", "pvq21", "gaais"}
    assert TEXTS["participant_header"] == "Κωδικός Συμμετέχοντα "
    assert len(GAAIS_FORM) == 21
