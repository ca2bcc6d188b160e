"""Forms: a questionnaire as a lab administered it (its instruments and column order)."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from hrcstats.errors import DataError
from hrcstats.instruments.loading import load_instrument, read_toml
from hrcstats.instruments.model import Instrument
from hrcstats.instruments.validation import str_list
from hrcstats.resources import questionnaires_dir

__all__ = ["FORM_FORMATS", "FORM_ROLES", "Form", "available_forms", "forms_dir", "load_form"]

FORM_FORMATS: tuple[str, ...] = ("hrcstats-form/1",)
"""The ``format`` values of form files (``questionnaires/forms/*.toml``) understood."""

FORM_ROLES: tuple[str, ...] = ("timestamp", "participant", "occasion", "ignore")
"""Column roles of a form besides ``instrument:item``."""

_FORM_KEYS = {
    "format", "id", "title", "description", "tool", "instruments", "participant_column",
    "occasion", "occasion_column", "coding", "optional", "columns", "sources", "notes",
    "language", "headers", "timestamp_header",
}


@dataclass(frozen=True)
class Form:
    """A questionnaire form as a lab administered it: its instruments and its column order.

    A form file (``questionnaires/forms/<id>.toml``, or a file of your own) says which
    instruments the export holds, in which order its columns come, how the participant code
    column is headed, the occasion of its answers and the numeric coding of scales whose
    direction the export does not show. ``hrcstats score FILE --form ID`` (or ``form = "ID"``
    in a ``[[surveys]]`` entry of ``study.toml``) then reads an export of the form in one step.

    Attributes
    ----------
    id, title, description
        Identity (the id is the file name without ``.toml``).
    tool
        The survey tool's export dialect (``google-forms``, ``qualtrics``, ...).
    instruments
        Instrument ids, or absolute paths of instrument files of your own, in form order.
    participant_column
        Header of the participant codes as the export writes it.
    occasion
        Occasion of every answer of the form (``"pre"``, ``"post"``), or ``""``.
    occasion_column
        Header of the column that holds each row's occasion (a form filled in once per block).
    coding
        ``{instrument: coding}`` for scales exported as bare numbers.
    optional
        Optional subscales the form's study reports (``"gaais:thesis_difference"``).
    columns
        The export's columns in order: ``"instrument:item"`` or a role of :data:`FORM_ROLES`.
    language
        The language of the item texts on the form (``"el"``, ``"en"``).
    headers
        Instrument -> how the export heads an item's column, with ``{text}`` for the item text
        (Google Forms grids: ``" [{text}]"`` under an empty title); default ``"{text}"``.
    timestamp_header
        The header of the timestamp column as the tool's locale writes it.
    sources, notes
        Where the form's facts come from; remarks for users.
    path
        The file it was loaded from.
    loaded
        Instrument id -> the instrument, for every instrument of the form (loaded with it).
    """

    id: str
    title: str
    description: str
    tool: str
    instruments: tuple[str, ...]
    participant_column: str
    occasion: str
    occasion_column: str
    coding: dict[str, str]
    optional: tuple[str, ...]
    columns: tuple[str, ...]
    sources: tuple[str, ...]
    notes: tuple[str, ...]
    language: str = "en"
    headers: dict[str, str] = field(default_factory=dict)
    timestamp_header: str = "Timestamp"
    path: Path | None = None
    loaded: dict[str, Instrument] = field(default_factory=dict, compare=False, repr=False)

    def header_row(self) -> tuple[str, ...]:
        """The header row an export of this form has (what a simulated export writes)."""
        instruments = self.loaded
        out = []
        for col in self.columns:
            if col == "timestamp":
                out.append(self.timestamp_header)
            elif col == "participant":
                out.append(self.participant_column)
            elif col == "occasion":
                out.append(self.occasion_column)
            elif col == "ignore":
                out.append("")
            else:
                inst_id, item_id = col.split(":", 1)
                item = instruments[inst_id].item(item_id)
                text = item.texts.get(self.language) or next(iter(item.texts.values()), item.id)
                out.append(self.headers.get(inst_id, "{text}").replace("{text}", text))
        return tuple(out)

    @property
    def item_columns(self) -> tuple[tuple[int, str, str], ...]:
        """``(position, instrument, item)`` of every column that holds an item (0-based)."""
        out = []
        for pos, col in enumerate(self.columns):
            if ":" in col:
                inst, item = col.split(":", 1)
                out.append((pos, inst, item))
        return tuple(out)


def forms_dir() -> Path:
    """The folder of the shipped form definitions."""
    return questionnaires_dir() / "forms"


def available_forms() -> tuple[str, ...]:
    """Ids of the shipped forms (the files of ``questionnaires/forms/``)."""
    folder = forms_dir()
    return tuple(sorted(p.stem for p in folder.glob("*.toml"))) if folder.is_dir() else ()


def load_form(name: str | os.PathLike[str]) -> Form:
    """Load a shipped form by id, or a form file by path.

    Parameters
    ----------
    name
        A shipped id (``"thesis-q1"``; see :func:`available_forms`) or the path of a TOML file.

    Returns
    -------
    Form

    Raises
    ------
    DataError
        Unknown id, unreadable file, or a definition that does not validate (every problem is
        listed): unknown keys, an instrument or item that does not exist, a column that is
        neither an item nor a role, an item listed twice.

    Examples
    --------
    >>> from hrcstats.instruments import load_form
    >>> q1 = load_form("thesis-q1")
    >>> q1.instruments
    ('demographics', 'ipip50', 'pvq21', 'gaais')
    >>> len(q1.item_columns)
    102
    """
    text = os.fspath(name)
    path = Path(text)
    if not (path.suffix.lower() == ".toml" or os.sep in text or "/" in text):
        path = forms_dir() / f"{text}.toml"
        if not path.is_file():
            raise DataError(f"unknown form {text!r}; shipped forms are "
                            f"{', '.join(available_forms()) or 'none'} (or give the path of "
                            "your own form .toml file)")
    elif not path.is_file():
        raise DataError(f"form file {text!r} does not exist")
    return _load_form_path(path.resolve(), path.stat().st_mtime_ns)


Problems = list[str]
_STRING_KEYS = ("title", "description", "tool", "participant_column", "occasion",
                "occasion_column", "language", "timestamp_header")


def _form_id(raw: Mapping[str, Any], path: Path, problems: Problems) -> str:
    if raw.get("format") not in FORM_FORMATS:
        problems.append(f"format = {raw.get('format')!r} is not understood; use "
                        f"{FORM_FORMATS[0]!r}")
    for k in sorted(set(raw) - _FORM_KEYS):
        problems.append(f"unknown key {k!r}")
    fid = raw.get("id")
    if not isinstance(fid, str) or not re.fullmatch(r"[a-z][a-z0-9_-]*", fid):
        problems.append(f"id must be a lower-case identifier, got {fid!r}")
        return path.stem
    if path.parent.resolve() == forms_dir().resolve() and fid != path.stem:
        problems.append(f"id {fid!r} differs from the file name {path.name!r}")
    return fid


def _form_strings(raw: Mapping[str, Any], problems: Problems) -> dict[str, str]:
    strings = {k: raw.get(k, "") for k in _STRING_KEYS}
    for k, v in strings.items():
        if not isinstance(v, str):
            problems.append(f"{k} must be a string, got {v!r}")
    if not strings["title"]:
        problems.append("title is missing")
    if not strings["participant_column"]:
        problems.append("participant_column is missing (the header of the participant codes)")
    return strings


def _form_instruments(raw: Mapping[str, Any], path: Path, problems: Problems
                      ) -> tuple[list[str], dict[str, Instrument], list[str]]:
    """The form's instrument references as written, the instruments loaded, and the
    references resolved (files relative to the form)."""
    instruments = raw.get("instruments")
    insts: dict[str, Instrument] = {}
    refs: list[str] = []
    if not str_list(instruments) or not instruments:
        problems.append('instruments must be a non-empty list, e.g. ["ipip50", "gaais"]')
        return [], insts, refs
    for ref in instruments:
        target = (str(path.parent / ref) if ref.endswith(".toml") and not Path(ref).is_absolute()
                  else ref)
        try:
            inst = load_instrument(target)
        except DataError as e:
            problems.append(f"instrument {ref!r}: {e}")
            continue
        insts[inst.id] = inst
        refs.append(target)
    return list(instruments), insts, refs


def _form_coding(raw: Mapping[str, Any], insts: Mapping[str, Instrument], problems: Problems
                 ) -> dict[str, str]:
    coding = raw.get("coding", {})
    if not isinstance(coding, dict) or not all(isinstance(v, str) for v in coding.values()):
        problems.append("coding must be a table of instrument = coding")
        return {}
    for inst_id, c in coding.items():
        if inst_id in insts and c not in insts[inst_id].scale.codings:
            problems.append(f"coding {c!r} of {inst_id} is not one of "
                            f"{sorted(insts[inst_id].scale.codings)}")
        elif inst_id not in insts and not problems:
            problems.append(f"coding names {inst_id!r}, which is not one of the instruments")
    return dict(coding)


def _form_optional(raw: Mapping[str, Any], insts: Mapping[str, Instrument], problems: Problems
                   ) -> list[str]:
    optional = raw.get("optional", [])
    if not str_list(optional):
        problems.append('optional must be a list such as ["gaais:thesis_difference"]')
        return []
    for spec in optional:
        inst_id, _, sub = spec.partition(":")
        if inst_id in insts and sub not in {s.id for s in insts[inst_id].subscales}:
            problems.append(f"optional {spec!r}: {inst_id} has no subscale {sub!r}")
    return list(optional)


def _form_column(col: str, pos: int, insts: Mapping[str, Instrument], instruments: list[str],
                 seen: set[str], problems: Problems) -> str | None:
    """Entry ``pos`` of ``columns``: a role, or ``instrument:item`` with the item's id."""
    where = f"columns entry {pos} ({col!r})"
    if col in FORM_ROLES:
        if col != "ignore" and col in seen:
            problems.append(f"{where}: the role {col!r} is given twice")
        seen.add(col)
        return col
    inst_id, found, item_ref = col.partition(":")
    if not found:
        problems.append(f"{where} is neither 'instrument:item' nor one of {list(FORM_ROLES)}")
        return None
    if inst_id not in insts:
        if instruments and inst_id not in instruments:
            problems.append(f"{where}: {inst_id!r} is not one of the form's instruments")
        return None
    try:
        item_id = insts[inst_id].item(item_ref).id
    except KeyError:
        problems.append(f"{where}: {inst_id} has no item {item_ref!r}")
        return None
    key = f"{inst_id}:{item_id}"
    if key in seen:
        problems.append(f"{where}: the item is listed twice")
    seen.add(key)
    return key


def _form_columns(raw: Mapping[str, Any], insts: Mapping[str, Instrument],
                  instruments: list[str], problems: Problems) -> list[str]:
    columns = raw.get("columns")
    if not str_list(columns) or not columns:
        problems.append('columns must list the export\'s columns in order ("timestamp", '
                        '"participant", "ipip50:ipip01", ...)')
        return []
    seen: set[str] = set()
    resolved = [_form_column(c, pos, insts, instruments, seen, problems)
                for pos, c in enumerate(columns, start=1)]
    if "participant" not in seen:
        problems.append('columns must include "participant" (the participant code column)')
    return [c for c in resolved if c is not None]


def _form_headers(raw: Mapping[str, Any], insts: Mapping[str, Instrument], problems: Problems
                  ) -> dict[str, str]:
    headers = raw.get("headers", {})
    if not isinstance(headers, dict) or not all(
            isinstance(v, str) and "{text}" in v for v in headers.values()):
        problems.append('headers must map instruments to templates with {text}, e.g. '
                        '{ ipip50 = " [{text}]" }')
        return {}
    for inst_id in headers:
        if insts and inst_id not in insts:
            problems.append(f"headers names {inst_id!r}, which is not one of the instruments")
    return dict(headers)


@lru_cache(maxsize=32)
def _load_form_path(path: Path, _mtime: int) -> Form:
    raw = read_toml(path)
    problems: Problems = []
    fid = _form_id(raw, path, problems)
    strings = _form_strings(raw, problems)
    instruments, insts, refs = _form_instruments(raw, path, problems)
    coding = _form_coding(raw, insts, problems)
    optional = _form_optional(raw, insts, problems)
    columns = _form_columns(raw, insts, instruments, problems)
    headers = _form_headers(raw, insts, problems)
    if problems:
        raise DataError(f"{path.name} is not a valid form definition:\n"
                        + "\n".join(f"  - {p}" for p in problems))
    return Form(
        id=fid, title=strings["title"], description=strings["description"],
        tool=strings["tool"] or "wide", instruments=tuple(refs),
        participant_column=strings["participant_column"], occasion=strings["occasion"],
        occasion_column=strings["occasion_column"], coding=coding,
        optional=tuple(optional), columns=tuple(columns),
        sources=tuple(raw.get("sources", ())), notes=tuple(raw.get("notes", ())),
        language=strings["language"] or "en", headers=headers,
        timestamp_header=strings["timestamp_header"] or "Timestamp", path=path,
        loaded=insts,
    )
