"""One :class:`Dialect` per survey tool, in a registry: what the tool's export looks like.

A dialect says how to recognise the tool's export, how its header rows are laid out, which
columns are the tool's metadata, which cell values mean "not answered", and the tool's quirks
that scoring must respect (answer codes, an occasion column, rows that are not participants,
a long layout). Everything that differs between survey tools is here; the reader and the
scoring only ask the table's dialect. Adding a tool is one :func:`register_dialect` call::

    register_dialect(Dialect(
        name="formr", title="formr.org CSV",
        detect=lambda p: {"session", "created"} <= p.names,
        meta_headers=frozenset({"session", "created", "modified", "ended"}),
    ))

Detection tries the dialects registered by users first (in the order registered), then the
built-in ones in the order of :data:`DIALECTS`; ``wide`` takes whatever no other dialect
recognises.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hrcstats.errors import DataError
from hrcstats.instruments import normalize_text
from hrcstats.sources.surveys.table import SurveyTable

__all__ = [
    "DIALECTS",
    "Dialect",
    "HeaderRows",
    "Preview",
    "dialect_names",
    "get_dialect",
    "long_to_wide",
    "register_dialect",
    "unregister_dialect",
]

Rows = Sequence[Sequence[str | None]]


@dataclass(frozen=True)
class Preview:
    """The start of an export, as detection sees it.

    Attributes
    ----------
    headers
        The first row (BOM removed).
    normalized
        The same through :func:`~hrcstats.instruments.normalize_text`.
    rows
        The first three rows as read (header rows included).
    """

    headers: tuple[str, ...]
    normalized: tuple[str, ...]
    rows: tuple[tuple[str | None, ...], ...]

    @classmethod
    def of(cls, headers: Sequence[str], rows: Rows) -> Preview:
        return cls(tuple(headers), tuple(normalize_text(h) for h in headers),
                   tuple(tuple(r) for r in rows[:3]))

    @property
    def names(self) -> frozenset[str]:
        """The normalised headers as a set."""
        return frozenset(self.normalized)

    @property
    def first(self) -> str:
        """The normalised first header (``""`` for an empty header row)."""
        return self.normalized[0] if self.normalized else ""

    def row(self, n: int) -> tuple[str | None, ...]:
        """Row ``n`` (0 = the header row) of the preview, empty when the file is shorter."""
        return self.rows[n] if n < len(self.rows) else ()


@dataclass(frozen=True)
class HeaderRows:
    """How a dialect reads the rows above the answers.

    Attributes
    ----------
    names
        The header of each column as the export heads it.
    labels
        A second header text per column (a label row, Qualtrics' import ids), ``""`` for none.
    count
        How many rows come before the first answer.
    """

    names: tuple[str, ...]
    labels: tuple[str | None, ...] = ()
    count: int = 1


def one_header_row(headers: Sequence[str], rows: Rows) -> HeaderRows:
    """One header row and no labels (most tools)."""
    return HeaderRows(tuple(headers))


@dataclass(frozen=True)
class Dialect:
    """What one survey tool's export looks like, and its quirks.

    Attributes
    ----------
    name
        The registry key (``"qualtrics"``); also :attr:`SurveyTable.dialect`.
    title
        The tool and its export, for messages and help.
    detect
        True when a :class:`Preview` of a file is this tool's export.
    headers
        Reads the header rows: ``(first row, first rows) -> HeaderRows``.
    meta_headers
        Normalised headers of the tool's metadata columns (never matched to items).
    meta_pattern
        A regular expression; headers that match it whole are metadata too.
    first_column_is_meta
        The first column is the tool's (Google Forms' localised timestamp).
    missing_codes
        Cell values that mean "not answered" (SoSci's ``-9``).
    empty_is_not_shown
        An unquoted empty cell means the question was not shown, ``""`` that it was shown and
        skipped (LimeSurvey); the CSV is then parsed keeping the difference.
    answer_code
        A regular expression whose group 1 is the scale point of an answer code (LimeSurvey's
        ``A1``/``AO01``), tried for answers that are neither numbers nor labels.
    answer_code_note
        The note scoring adds when it read answers through ``answer_code``.
    occasion_column
        The column that holds each row's occasion when none is given (REDCap events).
    excluded_rows
        ``table -> (mask, reason)``: rows that are not participants' responses (Qualtrics
        previews); scoring leaves them out and says so: ``reason`` names what they are, with
        ``{rows}`` where their row numbers go.
    to_wide
        For a long layout (one answer per row): ``table -> (wide table, occasion column)``.
    id_headers
        Headers of the participant code that this tool uses, tried before the usual ones.
    """

    name: str
    title: str
    detect: Callable[[Preview], bool]
    headers: Callable[[Sequence[str], Rows], HeaderRows] = one_header_row
    meta_headers: frozenset[str] = frozenset()
    meta_pattern: str = ""
    first_column_is_meta: bool = False
    missing_codes: frozenset[str] = frozenset()
    empty_is_not_shown: bool = False
    answer_code: str = ""
    answer_code_note: str = ""
    occasion_column: str = ""
    excluded_rows: Callable[[SurveyTable], tuple[np.ndarray, str]] | None = None
    to_wide: Callable[[SurveyTable], tuple[SurveyTable, str | None]] | None = None
    id_headers: tuple[str, ...] = ()
    _meta: frozenset[str] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[a-z0-9][a-z0-9_-]*", self.name):
            raise DataError(f"dialect name {self.name!r} must be lower-case letters, digits, "
                            "'-' or '_'")
        object.__setattr__(self, "_meta", frozenset(normalize_text(h)
                                                    for h in self.meta_headers))

    def meta_columns(self, columns: Sequence[str]) -> frozenset[str]:
        """The columns (of a read table) that are this tool's metadata."""
        meta = {c for c in columns if normalize_text(c) in self._meta}
        if self.first_column_is_meta and columns:
            meta.add(columns[0])
        if self.meta_pattern:
            meta |= {c for c in columns if re.fullmatch(self.meta_pattern, c)}
        return frozenset(meta)

    def code_value(self, answer: str) -> float | None:
        """The scale point an answer code stands for, ``None`` when it is not one."""
        if not self.answer_code:
            return None
        m = re.match(self.answer_code, answer)
        return float(m.group(1)) if m else None


# --------------------------------------------------------------------------- the registry


_BUILTIN: dict[str, Dialect] = {}
_USER: dict[str, Dialect] = {}


def register_dialect(dialect: Dialect, *, replace: bool = False) -> Dialect:
    """Add a survey tool: its exports are then detected and read like the built-in ones.

    Parameters
    ----------
    dialect
        The tool's description.
    replace
        Replace a dialect of the same name (a built-in one too); otherwise that is an error.

    Returns
    -------
    Dialect
        ``dialect``, so the call can be used as an expression.
    """
    if not isinstance(dialect, Dialect):
        raise DataError(f"register_dialect needs a Dialect, got {type(dialect).__name__}")
    if not replace and (dialect.name in _USER or dialect.name in _BUILTIN):
        raise DataError(f"a dialect named {dialect.name!r} is already registered; pass "
                        "replace=True to replace it")
    _USER[dialect.name] = dialect
    return dialect


def unregister_dialect(name: str) -> None:
    """Remove a dialect added by :func:`register_dialect` (built-in ones stay)."""
    if name not in _USER:
        raise DataError(f"{name!r} is not a dialect added with register_dialect")
    del _USER[name]


def _registered() -> list[Dialect]:
    """Every dialect in detection order: users' first, then the built-in ones."""
    return [*_USER.values(), *(d for n, d in _BUILTIN.items() if n not in _USER)]


def dialect_names() -> tuple[str, ...]:
    """The names of every registered dialect, in detection order."""
    return tuple(d.name for d in _registered())


def get_dialect(name: str | Dialect) -> Dialect:
    """The registered dialect of this name (a :class:`Dialect` is returned as it is)."""
    if isinstance(name, Dialect):
        return name
    found = _USER.get(name) or _BUILTIN.get(name)
    if found is None:
        raise DataError(f"dialect {name!r} is not known; use one of "
                        f"{', '.join(dialect_names())}")
    return found


def detect_dialect(preview: Preview) -> Dialect:
    """The first registered dialect that recognises the preview (``wide`` at the latest)."""
    return next(d for d in _registered() if d.detect(preview))


# --------------------------------------------------------------------------- the built-in tools


def _qualtrics_headers(headers: Sequence[str], rows: Rows) -> HeaderRows:
    """Export tags, then the question texts, then ``{"ImportId": ...}`` of every column."""
    labels = list(rows[1]) if len(rows) > 1 else []
    imports = list(rows[2]) if len(rows) > 2 else []
    out: list[str | None] = []
    for pos in range(len(headers)):
        label = labels[pos] if pos < len(labels) else None
        if label and str(label).strip() and not str(label).startswith('{"ImportId"'):
            out.append(label)
            continue
        imp = imports[pos] if pos < len(imports) else None
        try:
            import_id = json.loads(imp).get("ImportId", "") if imp else ""
        except (ValueError, AttributeError):
            import_id = ""
        out.append(str(import_id) if import_id else None)
    return HeaderRows(tuple(headers), tuple(out), 3)


def _qualtrics_legacy_headers(headers: Sequence[str], rows: Rows) -> HeaderRows:
    """``V1 ...`` over ``ResponseID ...`` and the question texts: the second row names the
    columns the first only numbers."""
    labels = tuple(rows[1]) if len(rows) > 1 else ()
    names = tuple(headers)
    if labels and normalize_text(headers[0]) == "v1":
        padded = [*labels, *[""] * len(headers)]
        names = tuple(str(lab or h) if re.fullmatch(r"V\d+", h) else h
                      for h, lab in zip(headers, padded, strict=False))
    return HeaderRows(names, labels, 2)


def _sosci_headers(headers: Sequence[str], rows: Rows) -> HeaderRows:
    """Variable names, and a row of question labels when the second row's CASE is no number."""
    low = [normalize_text(h) for h in headers]
    case = low.index("case") if "case" in low else 0
    if len(rows) > 1:
        first = rows[1][case] if case < len(rows[1]) else ""
        if first and not str(first).strip().lstrip("-").isdigit():
            return HeaderRows(tuple(headers), tuple(rows[1]), 2)
    return HeaderRows(tuple(headers))


def _qualtrics_previews(table: SurveyTable) -> tuple[np.ndarray, str]:
    """Survey previews and spam (``Status`` 1 or 8) are not participants."""
    data = table.data
    status = next((c for c in data.columns if c.lower() == "status"), None)
    if status is None:
        return np.zeros(len(data), dtype=bool), ""
    preview = data[status].astype(str).str.strip().str.lower().isin(
        ["1", "survey preview", "8", "spam"]).to_numpy()
    return preview, "preview/spam response(s) (Status column; {rows})"


_TIMESTAMP_HEADERS = frozenset(normalize_text(h) for h in (
    "timestamp", "χρονική σήμανση", "χρονοσήμανση", "marca temporal", "zeitstempel",
    "horodateur", "informazioni cronologiche", "tijdstempel", "carimbo de data/hora",
    "sygnatura czasowa", "zaman damgas\u0131", "отметка времени", "tidsstempel", "tidstämpel",
))


def _is_qualtrics(p: Preview) -> bool:
    return {"startdate", "enddate"} <= p.names and any(
        str(c or "").startswith('{"ImportId"') for c in p.row(2))


def _is_qualtrics_legacy(p: Preview) -> bool:
    two_rows = p.first == "v1" and any(normalize_text(c or "") == "responseid"
                                       for c in p.row(1))
    return two_rows or {"responseid", "responseset"} <= p.names


def _is_redcap(p: Preview) -> bool:
    return ("redcap_event_name" in p.names or "redcap_survey_identifier" in p.names
            or p.first == "record_id" or any(h.endswith("_complete") for h in p.normalized))


def _is_long(p: Preview) -> bool:
    return {"participant", "item"} <= p.names and bool({"value", "answer", "response"} & p.names)


def long_to_wide(table: SurveyTable) -> tuple[SurveyTable, str | None]:
    """Turn a long table (participant, item, value[, occasion, instrument]) into a wide one."""
    cols = {normalize_text(c): c for c in table.data.columns}
    value_col = next(cols[c] for c in ("value", "answer", "response") if c in cols)
    pcol, icol = cols["participant"], cols["item"]
    ocol = cols.get("occasion")
    instcol = cols.get("instrument")
    d = table.data.copy()
    d["_row"] = table.rows
    item = d[icol].astype(str)
    if instcol is not None:
        item = d[instcol].astype(str) + ":" + item
    d["_item"] = item
    keys = [pcol] + ([ocol] if ocol else [])
    dup = d.duplicated([*keys, "_item"], keep=False)
    if dup.any():
        first = d[dup].iloc[0]
        raise DataError(
            f"{table.name}: row {first['_row']} repeats participant {first[pcol]!r}"
            f"{' occasion ' + repr(first[ocol]) if ocol else ''} item {first['_item']!r}; "
            "each answer must appear once"
        )
    wide = d.pivot(index=keys, columns="_item", values=value_col)
    rows = d.groupby(keys, sort=False)["_row"].min()
    wide = wide.loc[rows.index]
    wide.columns = [str(c) for c in wide.columns]
    wide = wide.reset_index()
    wide = wide.astype(object).where(wide.notna(), "")
    return (
        SurveyTable(path=table.path, dialect="long", data=wide, rows=tuple(int(r) for r in rows),
                    encoding=table.encoding, delimiter=table.delimiter, notes=table.notes),
        ocol,
    )


_QUALTRICS_META = frozenset({
    "startdate", "enddate", "status", "ipaddress", "progress", "duration (in seconds)",
    "finished", "recordeddate", "responseid", "recipientlastname", "recipientfirstname",
    "recipientemail", "externalreference", "locationlatitude", "locationlongitude",
    "distributionchannel", "userlanguage", "q_recaptchascore", "q_relevantidduplicate",
})

_BUILTIN_LIST = (
    Dialect(
        "qualtrics", "Qualtrics CSV (numeric values or choice text; three header rows)",
        detect=_is_qualtrics, headers=_qualtrics_headers, meta_headers=_QUALTRICS_META,
        excluded_rows=_qualtrics_previews),
    Dialect(
        "qualtrics-legacy", "Qualtrics CSV before 2017 (two header rows, V1 ... over "
        "ResponseID ...)", detect=_is_qualtrics_legacy, headers=_qualtrics_legacy_headers,
        meta_headers=frozenset({
            "responseid", "responseset", "name", "externaldatareference", "emailaddress",
            "ipaddress", "status", "startdate", "enddate", "finished", "locationlatitude",
            "locationlongitude", "locationaccuracy"}),
        excluded_rows=_qualtrics_previews),
    Dialect(
        "limesurvey", "LimeSurvey CSV of responses (an unquoted empty cell = not shown, \"\" = "
        "shown but not answered)",
        detect=lambda p: {"id", "submitdate", "lastpage", "startlanguage"} <= p.names,
        meta_headers=frozenset({
            "id", "submitdate", "lastpage", "startlanguage", "seed", "token", "startdate",
            "datestamp", "ipaddr", "refurl", "interviewtime"}),
        meta_pattern=r"(?i)(grouptime\d+|.+Time)", empty_is_not_shown=True,
        answer_code=r"(?i)^A[O]?0*(\d+)$",
        answer_code_note="LimeSurvey answer codes (A1/AO01 ...) read as the scale point with "
        "that number in {n} column(s); check the label set starts at the scale's first point"),
    Dialect(
        "sosci", "SoSci Survey CSV/TSV (CASE, SERIAL, QUESTNNR ...; -9 and -1 are missing)",
        detect=lambda p: {"case", "questnnr"} <= p.names, headers=_sosci_headers,
        meta_headers=frozenset({
            "case", "serial", "ref", "questnnr", "mode", "started", "time_sum", "mailsent",
            "lastdata", "finished", "q_viewer", "lastpage", "maxpage", "missing", "missrel",
            "time_rsi", "deg_time"}),
        meta_pattern=r"TIME\d+", missing_codes=frozenset({"-9", "-1"})),
    Dialect(
        "redcap", "REDCap raw CSV (record_id, redcap_event_name as the occasion, *_complete)",
        detect=_is_redcap, meta_headers=frozenset({
            "redcap_survey_identifier", "redcap_repeat_instrument", "redcap_repeat_instance",
            "redcap_data_access_group"}),
        meta_pattern=r"(?s).*(_timestamp|_complete)", occasion_column="redcap_event_name"),
    Dialect(
        "google-forms", "Google Forms / Sheets CSV or XLSX (a localised Timestamp first, grids "
        "as 'Title [Row]')", detect=lambda p: p.first in _TIMESTAMP_HEADERS,
        meta_headers=frozenset({"email address", "score",
                                "διεύθυνση ηλεκτρονικού ταχυδρομείου", "βαθμολογία"}),
        first_column_is_meta=True),
    Dialect(
        "long", "a long table: participant, item, value (optional occasion, instrument)",
        detect=_is_long, to_wide=long_to_wide),
    Dialect(
        "wide", "any table with one row per participant (and occasion), one column per item",
        detect=lambda p: True),
)
_BUILTIN.update((d.name, d) for d in _BUILTIN_LIST)

DIALECTS: tuple[str, ...] = tuple(_BUILTIN)
"""The names of the built-in dialects (:func:`dialect_names` adds the registered ones)."""
