"""Which export column holds which item, and which column holds the participant codes."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from hrcstats.errors import DataError
from hrcstats.instruments import Instrument, normalize_text
from hrcstats.sources.surveys.dialects import dialect_names, get_dialect
from hrcstats.sources.surveys.table import SurveyTable

__all__ = ["ColumnMatch", "MatchedColumn", "find_participant_column", "match_columns"]

_PARTICIPANT_HEADERS: tuple[str, ...] = tuple(normalize_text(h) for h in (
    "participant", "participant code", "participant id", "participant_id", "participantid",
    "participant_code", "subject", "subject id", "subject_id", "pid", "code", "record_id",
    "κωδικός συμμετέχοντα", "κωδικός συμμετέχοντος", "κωδικός", "συμμετέχων",
))

ItemKey = tuple[str, str]
"""``(instrument id, item id)``."""


@dataclass(frozen=True, slots=True)
class MatchedColumn:
    """One export column matched to one item.

    Attributes
    ----------
    column
        The column header in the export.
    instrument, item
        The instrument id and item id.
    occasion
        The occasion given by the mapping (``"item@occasion"``), else ``""``.
    how
        ``mapping``, ``id`` or ``text`` (how the match was made).
    """

    column: str
    instrument: str
    item: str
    occasion: str = ""
    how: str = ""


@dataclass(frozen=True)
class ColumnMatch:
    """The result of matching a table's columns to the items of some instruments.

    Attributes
    ----------
    matched
        Matched columns, in table order.
    unmatched
        Columns (not metadata, not the participant or occasion column) that match no item.
    ambiguous
        One sentence per column that matches several items, or item matched by several columns.
    missing
        Instrument id -> items that no column matches.
    """

    matched: tuple[MatchedColumn, ...]
    unmatched: tuple[str, ...]
    ambiguous: tuple[str, ...]
    missing: dict[str, tuple[str, ...]]


def header_candidates(header: str, label: str | None) -> list[str]:
    """The normalised texts a header (and its label) may be an item's text as: the whole,
    a grid's row and title (``Title [Row]``), a matrix's statement and question (``Q - S``)."""
    out = []
    for text in (header, label):
        if not text:
            continue
        text = re.sub(r" \(\d+\)$", "", text)
        out.append(text)
        m = re.match(r"^(.*)\[(.+)\]\s*$", text, flags=re.S)
        if m:
            out.extend([m.group(2), m.group(1)])
        if " - " in text:
            out.append(text.rsplit(" - ", 1)[1])
            out.append(text.split(" - ", 1)[0])
    return [normalize_text(t) for t in out if normalize_text(t)]


def _resolve_target(target: str, instruments: Mapping[str, Instrument], where: str
                    ) -> tuple[str, str, str]:
    text = str(target).strip()
    occasion = ""
    if "@" in text:
        text, occasion = text.split("@", 1)
    if ":" not in text:
        owners = [i for i in instruments.values() if any(it.id == text for it in i.items)]
        if len(owners) != 1:
            raise DataError(f"{where}: {target!r} must be 'instrument:item' (for example "
                            f"'ipip50:ipip01' or 'ipip50:1')")
        return owners[0].id, text, occasion
    inst_id, item_ref = text.split(":", 1)
    if inst_id not in instruments:
        raise DataError(f"{where}: {target!r} names instrument {inst_id!r}, which is not one of "
                        f"the instruments being scored ({', '.join(instruments)})")
    inst = instruments[inst_id]
    for it in inst.items:
        if it.id == item_ref:
            return inst_id, it.id, occasion
    if item_ref.isdigit():
        for it in inst.items:
            if it.number == int(item_ref):
                return inst_id, it.id, occasion
    raise DataError(f"{where}: {target!r}: {inst_id} has no item {item_ref!r}")


def _explicit(table: SurveyTable, columns: Mapping[str, str] | None,
              by_id: Mapping[str, Instrument]) -> dict[str, tuple[str, str, str]]:
    """Header -> (instrument, item, occasion) of the explicit ``columns`` mapping."""
    explicit: dict[str, tuple[str, str, str]] = {}
    headers = list(table.data.columns)
    norm_headers = {normalize_text(h): h for h in headers}
    for key, target in (columns or {}).items():
        where = f"column mapping {key!r}"
        header = key if key in headers else norm_headers.get(normalize_text(key))
        if header is None:
            lab = [h for h, t in table.labels.items() if normalize_text(t) == normalize_text(key)]
            header = lab[0] if len(lab) == 1 else None
        if header is None:
            raise DataError(f"{where}: {table.name} has no column {key!r}")
        explicit[header] = _resolve_target(target, by_id, where)
    return explicit


def _indexes(instruments: Sequence[Instrument]
             ) -> tuple[dict[str, list[ItemKey]], dict[str, list[ItemKey]]]:
    """Normalised item ids and aliases, and normalised item texts -> the items they name."""
    id_index: dict[str, list[ItemKey]] = {}
    text_index: dict[str, list[ItemKey]] = {}
    for inst in instruments:
        for it in inst.items:
            for name in (it.id, f"{inst.id}:{it.id}", f"{inst.id}:{it.number}",
                         f"{inst.id}_{it.id}", *it.aliases):
                id_index.setdefault(normalize_text(name), []).append((inst.id, it.id))
            for t in (*it.texts.values(), *it.aliases):
                text_index.setdefault(normalize_text(t), []).append((inst.id, it.id))
    return id_index, text_index


def _contested(matched: Sequence[MatchedColumn], ambiguous: list[str]) -> set[str]:
    """Columns to drop because they match an item another column matches too (same occasion),
    unless one of them is mapped explicitly; each such item is told in ``ambiguous``."""
    owners: dict[tuple[str, str, str], list[MatchedColumn]] = {}
    for m in matched:
        owners.setdefault((m.instrument, m.item, m.occasion), []).append(m)
    drop: set[str] = set()
    for (inst_id, item_id, occ), ms in owners.items():
        if len(ms) < 2:
            continue
        explicit_ms = [m for m in ms if m.how == "mapping"]
        if len(explicit_ms) == 1:
            drop |= {m.column for m in ms if m.how != "mapping"}
            continue
        cols = ", ".join(repr(m.column) for m in ms)
        ambiguous.append(f"columns {cols} all match {inst_id} item {item_id!r}"
                         f"{' @' + occ if occ else ''}; map the right one explicitly")
        drop |= {m.column for m in ms}
    return drop


def match_columns(
    table: SurveyTable,
    instruments: Sequence[Instrument],
    *,
    columns: Mapping[str, str] | None = None,
    exclude: Sequence[str] = (),
) -> ColumnMatch:
    """Match the columns of an export to the items of some instruments.

    A column matches an item, in this order: through ``columns`` (explicit ``{header:
    "instrument:item"}``, the item as id or number, optionally ``@occasion``); by the item's id
    or an alias as the header (``ipip01``, ``ipcrtiv``, ``ipip50:ipip01``); or by the item's
    text in any language, compared after :func:`~hrcstats.instruments.normalize_text`, either
    as the whole header, as the row of a grid (``Title [Row]``), as a Qualtrics matrix label
    (``Question - Statement``) or through the export's label row. Nothing is guessed: a column
    matching several items, or an item matched by several columns, is reported in
    ``ambiguous`` and left unmatched.
    """
    explicit = _explicit(table, columns, {inst.id: inst for inst in instruments})
    id_index, text_index = _indexes(instruments)
    skip = set(table.meta_columns) | set(exclude)
    matched: list[MatchedColumn] = []
    unmatched: list[str] = []
    ambiguous: list[str] = []
    for h in table.data.columns:
        if h in explicit:
            matched.append(MatchedColumn(h, *explicit[h], "mapping"))
            continue
        if h in skip:
            continue
        hits = set(id_index.get(normalize_text(h), ()))
        how = "id"
        if not hits:
            how = "text"
            for cand in header_candidates(h, table.labels.get(h)):
                hits |= set(text_index.get(cand, ()))
        if len(hits) == 1:
            matched.append(MatchedColumn(h, *next(iter(hits)), "", how))
        elif len(hits) > 1:
            names = ", ".join(f"{i}:{t}" for i, t in sorted(hits))
            ambiguous.append(f"column {h!r} matches several items ({names}); map it explicitly "
                             f"with columns = {{ {json.dumps(h, ensure_ascii=False)} = "
                             '"instrument:item" }')
        else:
            unmatched.append(h)
    drop = _contested(matched, ambiguous)
    matched = [m for m in matched if m.column not in drop]
    found = {(m.instrument, m.item) for m in matched}
    missing = {
        inst.id: tuple(it.id for it in inst.items if (inst.id, it.id) not in found)
        for inst in instruments
    }
    return ColumnMatch(tuple(matched), tuple(unmatched), tuple(ambiguous),
                       {k: v for k, v in missing.items() if v})


def find_participant_column(table: SurveyTable, requested: str | None) -> str:
    """The column holding participant codes: ``requested`` (a header or label), else the one
    header (or label) that reads like a participant code (the dialect's own id headers, then
    the usual ones in English and Greek); two such columns are ambiguous, an error naming
    both."""
    headers = list(table.data.columns)
    if requested:
        if requested in headers:
            return requested
        norm = normalize_text(requested)
        for h in headers:
            if normalize_text(h) == norm or normalize_text(table.labels.get(h, "")) == norm:
                return h
        raise DataError(f"{table.name} has no participant column {requested!r}; columns are "
                        f"{headers[:12]}{' ...' if len(headers) > 12 else ''}")
    own = (tuple(normalize_text(h) for h in get_dialect(table.dialect).id_headers)
           if table.dialect in dialect_names() else ())
    found: list[str] = []
    for wanted in (*own, *_PARTICIPANT_HEADERS):
        for h in headers:
            if h in table.meta_columns and wanted != "record_id" and wanted not in own:
                continue
            if h not in found and (normalize_text(h) == wanted
                                   or normalize_text(table.labels.get(h, "")) == wanted):
                found.append(h)
    if len(found) > 1:
        names = " and ".join(repr(h) for h in found[:2]) + (
            f" (and {len(found) - 2} more)" if len(found) > 2 else "")
        raise DataError(
            f"{table.name}: columns {names} both look like the participant code; name the one "
            f"to use with participant_column = {json.dumps(found[0], ensure_ascii=False)} in "
            "[[surveys]] (--participant-column on the command line)"
        )
    if found:
        return found[0]
    raise DataError(
        f"{table.name}: no column looks like the participant code (tried headers such as "
        "'Participant', 'Participant code', 'Κωδικός συμμετέχοντα', 'record_id'); name it "
        "with participant_column (--participant-column on the command line)"
    )
