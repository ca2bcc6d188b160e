"""Text and workbooks to rows of cells: CSV (with LimeSurvey's not-shown cells) and XLSX."""

from __future__ import annotations

import csv
import io
import itertools
from datetime import date, datetime, time
from pathlib import Path

from hrcstats.errors import DataError

__all__ = ["parse_csv", "parse_csv_keep_null", "read_xlsx", "sniff_delimiter"]

Rows = list[list[str | None]]

XLSX_SUFFIXES = (".xlsx", ".xlsm")
_RESPONSE_SHEETS = ("Form responses 1", "Form Responses 1", "Απαντήσεις φόρμας 1")


def sniff_delimiter(text: str) -> str:
    """The most frequent of ``,``, ``;`` and tab outside quotes in the first line."""
    first = text.split("\n", 1)[0]
    counts = {d: 0 for d in (",", ";", "\t")}
    quoted = False
    for ch in first:
        if ch == '"':
            quoted = not quoted
        elif not quoted and ch in counts:
            counts[ch] += 1
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] else ","


def parse_csv(text: str, delimiter: str, name: str, limit: int | None = None) -> Rows:
    """Rows of a CSV text (every cell a string); only the first ``limit`` rows if given."""
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
    try:
        return [list(r) for r in itertools.islice(reader, limit)]
    except csv.Error as e:
        raise DataError(f"{name}: not a readable CSV file ({e}); check that it is a "
                        "text export of the survey tool") from None


def _quoted_field(text: str, i: int, delimiter: str) -> tuple[str, int]:
    """The field that starts with a quote at ``i``, and the position after it."""
    n = len(text)
    j, buf = i + 1, []
    while j < n:
        if text[j] == '"':
            if j + 1 < n and text[j + 1] == '"':
                buf.append('"')
                j += 2
                continue
            break
        buf.append(text[j])
        j += 1
    value = "".join(buf)
    i = j + 1
    while i < n and text[i] not in (delimiter, "\n", "\r"):
        value += text[i]
        i += 1
    return value, i


def parse_csv_keep_null(text: str, delimiter: str) -> Rows:
    """CSV parser that returns ``None`` for an unquoted empty field and ``""`` for ``""``."""
    rows: Rows = []
    row: list[str | None] = []
    i, n = 0, len(text)
    while i < n:
        value: str | None
        if text[i] == '"':
            value, i = _quoted_field(text, i, delimiter)
        else:
            j = i
            while j < n and text[j] not in (delimiter, "\n", "\r"):
                j += 1
            value = text[i:j] if j > i else None
            i = j
        row.append(value)
        if i < n and text[i] == delimiter:
            i += 1
            if i >= n or text[i] in "\r\n":
                row.append(None)
            continue
        if i < n and text[i] == "\r":
            i += 1
        if i < n and text[i] == "\n":
            i += 1
        rows.append(row)
        row = []
    if row:
        rows.append(row)
    return rows


def _cell(value: object) -> str | None:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "TRUE" if value else "FALSE"
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    if isinstance(value, (datetime, date, time)):
        return value.isoformat(sep=" ") if isinstance(value, datetime) else value.isoformat()
    return str(value)


def read_xlsx(path: Path, sheet: str | None) -> tuple[Rows, str]:
    """The rows of a sheet (default: the form-responses sheet when present, else the first)
    and the sheet's name."""
    try:
        import openpyxl
    except ImportError:  # pragma: no cover - openpyxl is a dependency
        raise DataError("reading .xlsx files needs openpyxl (pip install openpyxl)") from None
    try:
        wb = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except Exception as e:  # openpyxl raises many kinds
        raise DataError(f"{path.name} is not a readable .xlsx workbook ({e})") from None
    try:
        names = wb.sheetnames
        if sheet is None:
            sheet = next((s for s in _RESPONSE_SHEETS if s in names), names[0])
        if sheet not in names:
            raise DataError(f"{path.name} has no sheet {sheet!r}; sheets are {names}")
        rows = [[_cell(v) for v in r] for r in wb[sheet].iter_rows(values_only=True)]
    finally:
        wb.close()
    return rows, sheet
