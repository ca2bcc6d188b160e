"""The survey-tool registry: a new tool is one Dialect, registered here, and nothing else.

The two tools below are not built in. Their exports are written the way the tools write them
(Microsoft Forms' Excel download: ``ID, Start time, Completion time, Email, Name`` and then one
column per question, headed by its text; a SoSci-like TSV with a label row and answer codes),
and the expected scores are computed by hand from the answers and the published IPIP key
(ipip.ori.org: items 1, 11, 21, 31, 41 of Extraversion keyed +, 6, 16, 26, 36, 46 keyed -).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import openpyxl
import pytest

from hrcstats.errors import DataError
from hrcstats.instruments import load_instrument
from hrcstats.scoring import score_survey
from hrcstats.sources.surveys import (
    DIALECTS,
    Dialect,
    HeaderRows,
    Preview,
    dialect_names,
    get_dialect,
    read_survey,
    register_dialect,
    unregister_dialect,
)

E_ITEMS = [1, 6, 11, 16, 21, 26, 31, 36, 41, 46]
E_REVERSED = {6, 16, 26, 36, 46}
MS_META = ("ID", "Start time", "Completion time", "Email", "Name")
LABELS = ["Very Inaccurate", "Moderately Inaccurate", "Neither Accurate Nor Inaccurate",
          "Moderately Accurate", "Very Accurate"]


@pytest.fixture
def microsoft_forms() -> Iterator[Dialect]:
    dialect = register_dialect(Dialect(
        name="microsoft-forms", title="Microsoft Forms Excel download",
        detect=lambda p: {"id", "start time", "completion time"} <= p.names,
        meta_headers=frozenset(h.lower() for h in MS_META) | {"last modified time"},
    ))
    yield dialect
    unregister_dialect("microsoft-forms")


def _answers(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.integers(1, 6, size=(n, len(E_ITEMS)))


def _expected_e(answers: np.ndarray) -> list[float]:
    keyed = np.where([n in E_REVERSED for n in E_ITEMS], 6 - answers, answers)
    return keyed.sum(axis=1).astype(float).tolist()  # IPIP-50 scores are sums


def _write_ms_forms(path, answers: np.ndarray) -> None:
    ipip = load_instrument("ipip50")
    texts = [ipip.item(f"ipip{n:02d}").texts["en"] for n in E_ITEMS]
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = "Sheet1"
    ws.append([*MS_META, "Participant code", *texts])
    for i, row in enumerate(answers):
        ws.append([i + 1, "10/23/23 15:00:00", "10/23/23 15:09:11", "anonymous", "",
                   f"P{i + 1:02d}", *[LABELS[int(v) - 1] for v in row]])
    wb.save(path)


def test_a_registered_tool_is_detected_and_scored(tmp_path, microsoft_forms, rng):
    answers = _answers(rng, 6)
    path = tmp_path / "Questionnaire(1-6).xlsx"
    _write_ms_forms(path, answers)
    table = read_survey(path)
    assert table.dialect == "microsoft-forms" and get_dialect(table.dialect) is microsoft_forms
    assert table.meta_columns == frozenset(MS_META)
    result = score_survey(path, ["ipip50"])
    assert result.dialect == "microsoft-forms"
    wide = result.wide()
    assert wide["participant"].tolist() == [f"P{i:02d}" for i in range(1, 7)]
    assert wide["ipip50_E"].tolist() == _expected_e(answers)
    # the tool's metadata are not offered as unmatched questions
    assert not any("match no item" in n for n in result.notes), result.notes
    assert "microsoft-forms" in dialect_names() and "microsoft-forms" not in DIALECTS


def test_registration_is_checked_and_undone(microsoft_forms):
    with pytest.raises(DataError, match="already registered"):
        register_dialect(microsoft_forms)
    with pytest.raises(DataError, match="must be lower-case"):
        Dialect(name="My Tool", title="x", detect=lambda p: False)
    unregister_dialect("microsoft-forms")
    with pytest.raises(DataError, match="dialect 'microsoft-forms' is not known"):
        get_dialect("microsoft-forms")
    register_dialect(microsoft_forms)  # the fixture removes it again
    with pytest.raises(DataError, match="not a dialect added with register_dialect"):
        unregister_dialect("qualtrics")


def test_a_tool_with_a_label_row_missing_codes_and_answer_codes(tmp_path, rng):
    """A SoSci-like tool of our own: variable names over question texts, ``-99`` for "not
    answered", answers written as codes ``C1``..``C5``, and its own participant column."""

    def two_header_rows(headers, rows) -> HeaderRows:
        return HeaderRows(tuple(headers), tuple(rows[1]), 2)

    dialect = Dialect(
        name="labtool", title="our lab's survey tool (TSV)",
        detect=lambda p: p.first == "resp_no" and "lt_version" in p.names,
        headers=two_header_rows, meta_headers=frozenset({"resp_no", "lt_version"}),
        missing_codes=frozenset({"-99"}), answer_code=r"^C(\d)$",
        answer_code_note="labtool answer codes read as scale points in {n} column(s)",
        id_headers=("who",),
    )
    ipip = load_instrument("ipip50")
    answers = _answers(rng, 4)
    names = [f"V{n}" for n in E_ITEMS]
    texts = [ipip.item(f"ipip{n:02d}").texts["en"] for n in E_ITEMS]
    lines = ["\t".join(["resp_no", "lt_version", "who", *names]),
             "\t".join(["Response", "Version", "Participant", *texts])]
    for i, row in enumerate(answers):
        cells = [f"C{v}" for v in row]
        if i == 3:
            cells[0] = "-99"  # item 1 not answered by the fourth participant
        lines.append("\t".join([str(i + 1), "2.1", f"S{i + 1}", *cells]))
    path = tmp_path / "export.tsv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(DataError):  # not registered: read as a wide table, nothing matches
        score_survey(path, ["ipip50"])
    register_dialect(dialect)
    try:
        assert isinstance(dialect.detect(Preview.of(lines[0].split("\t"), [])), bool)
        result = score_survey(path, ["ipip50"])
    finally:
        unregister_dialect("labtool")
    assert result.dialect == "labtool"
    wide = result.wide().set_index("participant")
    expected = _expected_e(answers)
    assert wide.loc[["S1", "S2", "S3"], "ipip50_E"].tolist() == expected[:3]
    # 9 of 10 answered: the sum is prorated (10 x the mean of the answered, keyed items)
    keyed = [6 - v if n in E_REVERSED else v for n, v in zip(E_ITEMS, answers[3], strict=True)]
    assert wide.loc["S4", "ipip50_E"] == pytest.approx(10 * np.mean(keyed[1:]))
    (missing,) = [p for p in result.problems if p.kind == "missing_items"]
    assert missing.participant == "S4" and missing.column == "V1"
    assert any("labtool answer codes read as scale points in 10 column(s)" in n
               for n in result.notes)
