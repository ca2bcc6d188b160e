"""``read_survey``: an export file to a :class:`SurveyTable`, through its tool's dialect.

The reader does what every export needs (decoding, parsing, row widths, empty rows, unique
headers); what differs between tools (header rows, metadata columns, missing codes) it asks
the :class:`~hrcstats.sources.surveys.dialects.Dialect`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from hrcstats.errors import DataError
from hrcstats.sources.surveys.decoding import decode, report_stray_bytes
from hrcstats.sources.surveys.dialects import (
    Dialect,
    HeaderRows,
    Preview,
    detect_dialect,
    get_dialect,
)
from hrcstats.sources.surveys.parsing import (
    XLSX_SUFFIXES,
    parse_csv,
    parse_csv_keep_null,
    read_xlsx,
    sniff_delimiter,
)
from hrcstats.sources.surveys.table import ReadProblem, SurveyTable

__all__ = ["read_survey"]

Rows = list[list[str | None]]


@dataclass
class _Raw:
    """The rows of a file and how they were read."""

    rows: Rows
    encoding: str
    delimiter: str
    is_xlsx: bool
    notes: list[str]
    problems: list[ReadProblem]


def _header_texts(row: Sequence[str | None]) -> list[str]:
    return [str(h or "").strip("\ufeff") for h in row]


def _requested(dialect: str | Dialect) -> Dialect | None:
    return None if isinstance(dialect, str) and dialect == "auto" else get_dialect(dialect)


def _read_text_rows(path: Path, requested: Dialect | None, encoding: str | None,
                    delimiter: str | None) -> _Raw:
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise DataError(f"cannot read {path}: {e}") from None
    text, used_encoding, bad_offsets = decode(raw, encoding, path.name)
    used_delim = delimiter or sniff_delimiter(text)
    notes = ([] if used_encoding in ("utf-8", "utf-8-sig")
             else [f"{path.name}: not UTF-8; decoded as {used_encoding}"])
    spec = requested
    if spec is None:  # the tool from the rows a Preview looks at
        head = parse_csv(text, used_delim, path.name, limit=3)
        spec = detect_dialect(Preview.of(_header_texts(head[0]) if head else [], head))
    rows = (parse_csv_keep_null(text, used_delim) if spec.empty_is_not_shown
            else parse_csv(text, used_delim, path.name))
    problems: list[ReadProblem] = []
    if bad_offsets and rows:
        rows = report_stray_bytes(rows, bad_offsets, path.name, problems)
    return _Raw(rows, used_encoding, used_delim, False, notes, problems)


def _read_rows(path: Path, requested: Dialect | None, encoding: str | None,
               delimiter: str | None, sheet: str | None) -> _Raw:
    if path.suffix.lower() in XLSX_SUFFIXES:
        rows, sheet_used = read_xlsx(path, sheet)
        return _Raw(rows, "xlsx", "", True, [f"{path.name}: read sheet {sheet_used!r}"], [])
    return _read_text_rows(path, requested, encoding, delimiter)


def _choose(found: Dialect, requested: Dialect | None, name: str, notes: list[str]) -> Dialect:
    if requested is None:
        return found
    if found.name not in (requested.name, "wide"):
        notes.append(f"{name}: looks like {found.name} but was read as {requested.name}, as "
                     "requested")
    return requested


def _unique_headers(headers: Sequence[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for h in headers:
        h = "" if h is None else str(h)
        if h in seen:
            seen[h] += 1
            out.append(f"{h} ({seen[h]})")
        else:
            seen[h] = 1
            out.append(h)
    return out


_TAB_NAMES = ("\\t", "tab", "TAB")
"""How a tab may be given on a command line, where typing the character itself is awkward."""
_DELIMITERS = (",", ";", "\t", "|")
"""The separators a survey export may be forced to (a system file such as a password file,
split at ``:``, would otherwise read as a table whose headers an error message shows)."""


def _delimiter(delimiter: str | None) -> str | None:
    """The separator requested, checked: one of :data:`_DELIMITERS`."""
    if delimiter is None:
        return None
    if delimiter in _TAB_NAMES:
        return "\t"
    if delimiter not in _DELIMITERS:
        raise DataError(f"delimiter {delimiter!r} is not a separator of survey exports; use "
                        "',', ';', '|' or a tab ('\\t' or 'tab')")
    return delimiter


def _delim_name(delimiter: str) -> str:
    return {",": "comma", ";": "semicolon", "\t": "tab"}.get(delimiter, repr(delimiter))


def _is_blank(cells: Sequence[str | None]) -> bool:
    return all(c is None or str(c).strip() == "" for c in cells)


def _width_problem(row: Sequence[str | None], line: int, width: int, raw: _Raw,
                   name: str) -> ReadProblem | None:
    """A row with more or fewer fields than the header (CSV: left out; XLSX: cells to the
    right of the last headed column, ignored), or ``None``."""
    extra = [c for c in row[width:] if c is not None and str(c).strip() != ""]
    if not extra and (raw.is_xlsx or len(row) >= width):
        return None
    if raw.is_xlsx:
        return ReadProblem(
            "row_width", f"{name}: row {line} has cells to the right of the last headed column "
            f"({len(extra)} non-empty); they are ignored. Give them a header or delete them",
            row=line)
    what = (f"{len(row)} fields, {len(row) - width} more than the {width} columns of the header"
            if len(row) > width else
            f"{len(row)} fields, {width - len(row)} fewer than the {width} columns of the header")
    return ReadProblem(
        "row_width", f"{name}: row {line} has {what}, so its answers cannot be assigned to "
        "their columns; the row is left out. Fix the row (a stray or missing "
        f"{_delim_name(raw.delimiter)}, or an unquoted line break) and read the file again",
        row=line)


def _rows_text(rows: Sequence[int]) -> str:
    shown = ", ".join(str(r) for r in rows[:8])
    return ("row " if len(rows) == 1 else "rows ") + shown + (" ..." if len(rows) > 8 else "")


def _body(raw: _Raw, header_count: int, width: int, name: str
          ) -> tuple[list[list[str | None]], list[int]]:
    """The data rows of the right width and their line numbers; every other row is a problem
    (or, when empty, a note)."""
    body = raw.rows[header_count:]
    line_numbers = list(range(header_count + 1, header_count + 1 + len(body)))
    kept, kept_rows, empty_rows = [], [], []
    for r, line in zip(body, line_numbers, strict=True):
        cells = list(r[:width]) + [""] * (width - len(r))
        if _is_blank(cells) and _is_blank(r[width:]):
            empty_rows.append(line)
            continue
        problem = _width_problem(r, line, width, raw, name)
        if problem is not None:
            raw.problems.append(problem)
            if not raw.is_xlsx:
                continue
        kept.append(cells)
        kept_rows.append(line)
    if empty_rows:
        trailing = empty_rows[-1] == line_numbers[-1]
        raw.notes.append(f"{name}: ignored {len(empty_rows)} empty row(s) "
                         f"({_rows_text(empty_rows)}){' at the end' if trailing else ''}")
    if not kept:
        raise DataError(f"{name} has a header but no data rows")
    return kept, kept_rows


def _labels(columns: Sequence[str], header: HeaderRows) -> dict[str, str]:
    labels = {}
    padded = [*header.labels, *[None] * len(columns)][:len(columns)]
    for c, lab in zip(columns, padded, strict=True):
        if lab and str(lab).strip() and not str(lab).startswith('{"ImportId"'):
            labels[c] = str(lab)
    return labels


def read_survey(
    path: str | os.PathLike[str],
    *,
    dialect: str | Dialect = "auto",
    encoding: str | None = None,
    delimiter: str | None = None,
    sheet: str | None = None,
) -> SurveyTable:
    """Read a survey export (CSV, TSV or XLSX) into a :class:`SurveyTable`.

    Parameters
    ----------
    path
        The export file.
    dialect
        ``"auto"`` (default) detects it from the headers; otherwise the name of a registered
        dialect (:func:`~hrcstats.sources.surveys.dialect_names`) or a
        :class:`~hrcstats.sources.surveys.Dialect`.
    encoding
        Force an encoding (default: UTF-8 with or without BOM, UTF-16 with BOM, else cp1253).
    delimiter
        Force the field separator: ``,``, ``;``, ``|`` or a tab (also ``"\\t"`` or ``"tab"``;
        default: sniffed among ``,``, ``;`` and tab).
    sheet
        XLSX only: the sheet (default ``Form responses 1`` when present, else the first).

    Returns
    -------
    SurveyTable
        Rows whose every cell is empty are dropped (and counted in ``notes``).

    Raises
    ------
    DataError
        The file does not exist, cannot be decoded or parsed, has a single column (it is no
        export; its content is not shown), or has no data rows; ``delimiter`` is not a
        separator of exports.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"survey file {path} does not exist")
    requested = _requested(dialect)
    raw = _read_rows(path, requested, encoding, _delimiter(delimiter), sheet)
    if not raw.rows or not any(c for c in raw.rows[0]):
        raise DataError(f"{path.name} is empty: it has no header row")
    if len(raw.rows[0]) < 2:
        # a file that is no table at all (a text file, a system file): its content is not shown
        how = "in its sheet" if raw.is_xlsx else f"with the separator {_delim_name(raw.delimiter)}"
        raise DataError(f"{path.name}: its header row is a single column {how}, so it is no "
                        "survey export (which has a participant column and item columns, "
                        "separated by a comma, a semicolon or a tab); check the file")
    headers = _header_texts(raw.rows[0])
    while raw.is_xlsx and headers and headers[-1].strip() == "":
        headers.pop()  # a sheet's used range can extend past the last headed column
    preview = Preview.of(headers, raw.rows)
    found = detect_dialect(preview)
    spec = _choose(found, requested, path.name, raw.notes)
    header = spec.headers(headers, raw.rows)
    extra = header.count - found.headers(headers, raw.rows).count
    if spec is not found and extra > 0 and not spec.detect(preview):
        raise DataError(
            f"{path.name} does not look like a {spec.name} export: read as one, its first "
            f"{extra} data row(s) would be taken for the {header.count} header rows of "
            f"{spec.name} and lost; leave the dialect to detection (auto) or choose the tool "
            "the file comes from"
        )
    columns = _unique_headers(header.names)
    kept, kept_rows = _body(raw, header.count, len(columns), path.name)
    return SurveyTable(
        path=path, dialect=spec.name, data=pd.DataFrame(kept, columns=columns, dtype=object),
        rows=tuple(kept_rows), labels=_labels(columns, header), encoding=raw.encoding,
        delimiter=raw.delimiter, meta_columns=spec.meta_columns(columns),
        notes=tuple(raw.notes), missing_codes=spec.missing_codes,
        problems=tuple(raw.problems),
    )
