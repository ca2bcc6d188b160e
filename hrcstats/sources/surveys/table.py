"""What reading a survey export gives: the table of answers and the defects of the file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

__all__ = ["ReadProblem", "SurveyTable"]


@dataclass(frozen=True, slots=True)
class ReadProblem:
    """A defect of the file itself, found while reading it.

    Attributes
    ----------
    kind
        ``"encoding"`` (a byte that is not valid in the file's encoding) or ``"row_width"`` (a
        row with more or fewer fields than the header).
    message
        One sentence: where (row, column, byte offset), what was done, how to fix it.
    row
        The spreadsheet row number (header rows counted).
    column
        The column header, when the problem is in one cell.
    """

    kind: str
    message: str
    row: int | None = None
    column: str = ""


@dataclass(frozen=True)
class SurveyTable:
    """A survey export as read, before any item matching.

    Attributes
    ----------
    path
        The file read (``None`` for a table built in memory).
    dialect
        The name of the detected or requested dialect (its description:
        :func:`~hrcstats.sources.surveys.get_dialect`).
    data
        One row per response; one column per export column (headers made unique by suffixing
        `` (2)``...). Cells are strings, ``""`` for an empty answer and ``None`` for a cell that
        the tool marks as not shown (LimeSurvey's unquoted empty).
    rows
        The spreadsheet row number of each data row (header rows counted), for messages.
    labels
        Column -> second header text (Qualtrics and SoSci label rows), when the export has one.
    encoding, delimiter
        What the reader used.
    meta_columns
        Known metadata columns of the dialect (timestamps, tool ids), never matched to items.
    notes
        What the reader did that a user should know (encoding chosen, rows skipped).
    missing_codes
        Cell values that mean "not answered" in this dialect.
    problems
        Defects of the file (undecodable bytes, rows of the wrong width), one
        :class:`ReadProblem` each.
    """

    path: Path | None
    dialect: str
    data: pd.DataFrame
    rows: tuple[int, ...]
    labels: dict[str, str] = field(default_factory=dict)
    encoding: str = ""
    delimiter: str = ""
    meta_columns: frozenset[str] = frozenset()
    notes: tuple[str, ...] = ()
    missing_codes: frozenset[str] = frozenset()
    problems: tuple[ReadProblem, ...] = ()

    @property
    def name(self) -> str:
        return self.path.name if self.path is not None else "<table>"
