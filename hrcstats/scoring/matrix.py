"""The item matrix every scoring stage works on: one instrument's answers, one row per
response (participant and occasion), one column per item, with the status of every cell."""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd

from hrcstats.instruments import Instrument

__all__ = ["EMPTY", "UNUSABLE", "USABLE", "AnswerStatus", "ItemMatrix", "ItemMatrixBuilder"]


class AnswerStatus(enum.IntEnum):
    """What became of one cell of an export (stored as ``uint8`` in :class:`ItemMatrix`)."""

    OK = 0
    """A usable answer (a number on the scale, a declared category, a text)."""
    CODE = 1
    """A usable answer read through the survey tool's answer codes (LimeSurvey ``A1``)."""
    MISSING = 2
    """Shown but not answered (an empty cell or one of the tool's missing codes)."""
    NOT_SHOWN = 3
    """The tool did not show the question (LimeSurvey's unquoted empty cell)."""
    UNKNOWN = 4
    """Not an answer of the item (a label the scale does not have)."""
    UNCODED = 5
    """A categorical answer that is not one of the declared categories (kept as given)."""
    OUT_OF_RANGE = 6
    """A number outside the scale or the item's accepted range, or between scale points."""
    NEEDS_CODING = 7
    """A bare number of a scale whose direction the export does not show."""
    ABSENT = 8
    """No column of the export holds the item."""


USABLE = (AnswerStatus.OK, AnswerStatus.CODE)
"""Statuses whose value counts."""
EMPTY = (AnswerStatus.MISSING, AnswerStatus.NOT_SHOWN)
"""Statuses of an item left unanswered."""
UNUSABLE = (AnswerStatus.OUT_OF_RANGE, AnswerStatus.UNKNOWN)
"""Statuses of an answer that was given but cannot be scored."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ItemMatrix:
    """One instrument's answers, a row per response and a column per item (read-only).

    Attributes
    ----------
    instrument
        The instrument.
    participants, occasions
        The participant code and occasion of each row (a row = one response).
    items
        The instrument's item ids, in its order (every item, answered or not).
    values
        ``float (n, k)``: the number on the scale as answered (before reversal); NaN where the
        status is not usable.
    status
        ``uint8 (n, k)``: the :class:`AnswerStatus` of each cell.
    answers
        ``object (n, k)``: the cell as the export wrote it (``None``: not shown or absent).
    columns
        ``object (n, k)``: the export column of each cell (``""`` when absent).
    rows
        ``int (n,)``: the spreadsheet row of each response.
    """

    instrument: Instrument
    participants: tuple[str, ...]
    occasions: tuple[str, ...]
    items: tuple[str, ...]
    values: np.ndarray
    status: np.ndarray
    answers: np.ndarray
    columns: np.ndarray
    rows: np.ndarray

    def __post_init__(self) -> None:
        n, k = len(self.participants), len(self.items)
        if len(self.occasions) != n or len(self.rows) != n:
            raise ValueError("participants, occasions and rows must have one entry per row")
        for name in ("values", "status", "answers", "columns"):
            if getattr(self, name).shape != (n, k):
                raise ValueError(f"{name} must have shape {(n, k)}")
        for name in ("values", "status", "answers", "columns", "rows"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @classmethod
    def empty(cls, instrument: Instrument, participants: Sequence[str],
              occasions: Sequence[str], rows: Sequence[int] | np.ndarray) -> ItemMatrixBuilder:
        """A builder of a matrix whose every cell is :attr:`AnswerStatus.ABSENT`."""
        return ItemMatrixBuilder(instrument, tuple(participants), tuple(occasions),
                                 np.asarray(rows))

    @property
    def n(self) -> int:
        return len(self.participants)

    def col(self, item_id: str) -> int:
        """The column index of an item."""
        return self.items.index(item_id)

    @cached_property
    def scored(self) -> list[int]:
        """Column indices of the items some item-based subscale uses (computed once)."""
        used = {it.id for it in self.instrument.scored_items}
        return [j for j, i in enumerate(self.items) if i in used]

    def has(self, *statuses: AnswerStatus) -> np.ndarray:
        """Boolean ``(n, k)``: the cells with one of these statuses."""
        return np.isin(self.status, np.array(statuses, dtype=np.uint8))

    def frame(self) -> pd.DataFrame:
        """The values as a DataFrame with the item ids as columns (for :func:`score_items`)."""
        return pd.DataFrame(self.values, columns=list(self.items))

    def who(self, u: int) -> str:
        """``participant 'P01' (occasion 'pre')`` of row ``u``."""
        p, occ = self.participants[u], self.occasions[u]
        return f"participant {p!r}{' (occasion ' + repr(occ) + ')' if occ else ''}"


@dataclass
class ItemMatrixBuilder:
    """Fills a matrix item by item (:meth:`put`), then freezes it (:meth:`freeze`)."""

    instrument: Instrument
    participants: tuple[str, ...]
    occasions: tuple[str, ...]
    rows: np.ndarray

    def __post_init__(self) -> None:
        self.items = tuple(it.id for it in self.instrument.items)
        shape = (len(self.participants), len(self.items))
        self.values = np.full(shape, np.nan)
        self.status = np.full(shape, AnswerStatus.ABSENT, dtype=np.uint8)
        self.answers = np.full(shape, None, dtype=object)
        self.columns = np.full(shape, "", dtype=object)

    def put(self, units: np.ndarray, item_id: str, column: str, values: np.ndarray,
            status: np.ndarray, answers: np.ndarray) -> None:
        """Set the cells of one item for the rows ``units``."""
        j = self.items.index(item_id)
        usable = np.isin(status, np.array(USABLE, dtype=np.uint8))
        self.values[units, j] = np.where(usable, values, np.nan)
        self.status[units, j] = status
        self.columns[units, j] = column
        self.answers[units, j] = answers

    def freeze(self) -> ItemMatrix:
        return ItemMatrix(self.instrument, self.participants, self.occasions, self.items,
                          self.values, self.status, self.answers, self.columns, self.rows)
