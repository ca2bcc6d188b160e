"""Answer coding: the text or number a survey tool wrote, to a point of the item's scale (or a
category), with the :class:`~hrcstats.scoring.matrix.AnswerStatus` of every cell.

The instrument decides what an answer means (its labels in English and Greek, its coding of
bare numbers, its ranges); the survey tool's dialect adds only its own conventions (missing
codes, answer codes such as LimeSurvey's ``A1``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from hrcstats.errors import DataError
from hrcstats.instruments import Instrument, Item, normalize_label
from hrcstats.scoring.matrix import AnswerStatus, ItemMatrix
from hrcstats.scoring.problems import col, fmt
from hrcstats.sources.surveys import Dialect, get_dialect

__all__ = ["AnswerCoder", "CodedColumn", "code_answers", "require_coding"]

_NUMBER = re.compile(r"^[+-]?\d+(?:[.,]\d+)?$")
_NUMBERED_LABEL = re.compile(r"^(-?\d+)-(.+)$")

Coded = tuple[float, str, AnswerStatus]
"""(value, category code or "", status) of one answer."""


@dataclass
class AnswerCoder:
    """Codes the answers of one item.

    Parameters
    ----------
    instrument, item
        What is answered.
    coding
        The instrument's coding of bare numbers (``"ess"``), when its scale needs one.
    dialect
        The survey tool: its missing codes and answer codes.
    """

    instrument: Instrument
    item: Item
    coding: str | None = None
    dialect: Dialect = field(default_factory=lambda: get_dialect("wide"))
    variants: dict[str, tuple[float, str]] = field(default_factory=dict)
    """Answers read through a known wording variant of a label: answer -> (value, the label
    it is a variant of)."""

    def __post_init__(self) -> None:
        self._labels = self.instrument.scale.label_index()
        self._categories = [
            ({normalize_label(x) for x in (c.code, c.en, c.el, *c.aliases) if x}, c.code)
            for c in self.item.categories]

    def code(self, answer: str | None, missing_codes: frozenset[str] = frozenset()) -> Coded:
        """One answer (``None``: a cell the tool did not show)."""
        if answer is None:
            return math.nan, "", AnswerStatus.NOT_SHOWN
        text = str(answer).strip()
        if text == "" or text in missing_codes or text in self.dialect.missing_codes:
            return math.nan, "", AnswerStatus.MISSING
        if self.item.type == "text":
            return math.nan, "", AnswerStatus.OK
        if self.item.type == "categorical":
            return self._category(text)
        value, status = self._number(str(answer), text)
        if value is None:
            return math.nan, "", AnswerStatus.UNKNOWN
        if status == AnswerStatus.NEEDS_CODING:
            return value, "", status
        return value, "", self._in_range(value, status)

    def _category(self, text: str) -> Coded:
        norm = normalize_label(text)
        for names, code in self._categories:
            if norm in names:
                return math.nan, code, AnswerStatus.OK
        return math.nan, "", AnswerStatus.UNCODED if self.item.categories else AnswerStatus.OK

    def _number(self, answer: str, text: str) -> tuple[float | None, AnswerStatus]:
        """A bare number (recoded when the coding says so), a label, or an answer code."""
        scale = self.instrument.scale
        if _NUMBER.match(text):
            value = float(text.replace(",", "."))
            if self.item.type == "likert" and scale.require_coding:
                if self.coding is None:
                    return value, AnswerStatus.NEEDS_CODING
                if scale.codings.get(self.coding) == "reverse":
                    value = scale.min + scale.max - value
            return value, AnswerStatus.OK
        if self.item.type != "likert":
            return None, AnswerStatus.UNKNOWN
        hit = self._label(normalize_label(text))
        if hit is not None:
            if hit[1]:
                self.variants[answer] = hit
            return hit[0], AnswerStatus.OK
        code = self.dialect.code_value(text)
        return (code, AnswerStatus.CODE) if code is not None else (None, AnswerStatus.UNKNOWN)

    def _label(self, norm: str) -> tuple[float, str] | None:
        hit = self._labels.get(norm)
        m = _NUMBERED_LABEL.match(norm)
        if hit is None and m and m.group(2) in self._labels and (
                self._labels[m.group(2)][0] == float(m.group(1))):
            hit = self._labels[m.group(2)]
        return hit

    def _in_range(self, value: float, status: AnswerStatus) -> AnswerStatus:
        it, scale = self.item, self.instrument.scale
        lo, hi = it.range if it.range is not None else (scale.min, scale.max)
        if it.type == "likert" and (value != round(value) and all(
                a.value == round(a.value) for a in scale.anchors)):
            return AnswerStatus.OUT_OF_RANGE
        if not lo <= value <= hi:
            return AnswerStatus.OUT_OF_RANGE
        return status


@dataclass(frozen=True, eq=False)
class CodedColumn:
    """The answers of one export column, coded.

    Attributes
    ----------
    values, codes, status
        Per data row: the number (NaN for none), the category code (``""`` for none) and the
        :class:`AnswerStatus` (``uint8``).
    variants
        Answers read through a wording variant of a label: answer -> (value, the label).
    """

    values: np.ndarray
    codes: np.ndarray
    status: np.ndarray
    variants: Mapping[str, tuple[float, str]]

    @classmethod
    def of(cls, raw: np.ndarray, coder: AnswerCoder,
           missing_codes: frozenset[str] = frozenset()) -> CodedColumn:
        """Code a column (each distinct answer once)."""
        cache: dict[str | None, Coded] = {}
        n = len(raw)
        values = np.full(n, np.nan)
        codes = np.empty(n, dtype=object)
        status = np.empty(n, dtype=np.uint8)
        for j, a in enumerate(raw):
            key = a if a is None else str(a)
            if key not in cache:
                cache[key] = coder.code(key, missing_codes)
            values[j], codes[j], status[j] = cache[key]
        return cls(values, codes, status, dict(coder.variants))

    def has(self, *statuses: AnswerStatus) -> np.ndarray:
        return np.isin(self.status, np.array(statuses, dtype=np.uint8))


def require_coding(name: str, inst: Instrument, column: str) -> DataError:
    """The error for bare numbers of a scale whose direction the export does not show."""
    sc = inst.scale
    first = sorted(sc.codings)[0]
    return DataError(
        f"{name}: {inst.id} answers are bare numbers (column {col(column)}) and the export "
        f"does not say which end of the {fmt(sc.min)}-{fmt(sc.max)} scale is which; give the "
        f"coding ({' or '.join(sorted(sc.codings))}), e.g. coding = {{ {inst.id} = \"{first}\" "
        f"}} in study.toml or --coding {inst.id}={first}")


def code_answers(
    instrument: Instrument,
    answers: pd.DataFrame,
    *,
    participants: Sequence[str] | None = None,
    occasions: Sequence[str] | None = None,
    coding: str | None = None,
    dialect: str | Dialect = "wide",
) -> ItemMatrix:
    """Code a table of raw answers (one column per item id, one row per response) into an
    :class:`~hrcstats.scoring.matrix.ItemMatrix`; items without a column are absent.

    Parameters
    ----------
    instrument
        The instrument answered.
    answers
        Cells as an export writes them (strings; ``None`` = not shown).
    participants, occasions
        Per row (default: the index as text, and no occasion).
    coding
        The coding of bare numbers, for scales that need one.
    dialect
        The survey tool whose conventions apply.

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.instruments import load_instrument
    >>> from hrcstats.scoring import AnswerStatus, code_answers
    >>> m = code_answers(load_instrument("joc"), pd.DataFrame({"joc": ["3", "12", ""]}))
    >>> [AnswerStatus(s).name for s in m.status[:, 0]]
    ['OK', 'OUT_OF_RANGE', 'MISSING']
    >>> m.values[:, 0].tolist()[:1]
    [3.0]
    """
    spec = get_dialect(dialect)
    n = len(answers)
    pids = tuple(participants) if participants is not None else tuple(map(str, answers.index))
    occs = tuple(occasions) if occasions is not None else ("",) * n
    builder = ItemMatrix.empty(instrument, pids, occs, np.arange(1, n + 1))
    units = np.arange(n)
    for item_id in answers.columns:
        raw = answers[item_id].to_numpy(dtype=object)
        coded = CodedColumn.of(raw, AnswerCoder(instrument, instrument.item(item_id), coding,
                                                spec))
        if coded.has(AnswerStatus.NEEDS_CODING).any():
            raise require_coding("answers", instrument, str(item_id))
        builder.put(units, str(item_id), str(item_id), coded.values, coded.status, raw)
    return builder.freeze()
