"""Exports of a known :class:`~hrcstats.instruments.Form`: placing columns by the form's order,
and recognising the form from the headers."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from hrcstats.instruments import Form, Instrument, normalize_text
from hrcstats.sources.surveys.matching import header_candidates
from hrcstats.sources.surveys.table import SurveyTable

__all__ = ["FormMatch", "detect_form", "match_form"]



@dataclass(frozen=True)
class FormMatch:
    """How an export lines up with a :class:`~hrcstats.instruments.Form`.

    Attributes
    ----------
    form
        The form.
    columns
        Export header -> ``"instrument:item"`` for the columns the form places (an explicit
        mapping for :func:`match_columns`).
    participant_column, occasion_column
        The export's headers of these roles (``None`` when not found at their place).
    found, expected
        Item columns whose header is the item's text at the form's place, and item columns of
        the form.
    notes
        What the matching did that a user should know (columns placed by position only).
    """

    form: Form
    columns: dict[str, str]
    participant_column: str | None
    occasion_column: str | None
    found: int
    expected: int
    notes: tuple[str, ...] = ()


def _item_names(inst: Instrument) -> dict[str, set[str]]:
    return {it.id: {normalize_text(t) for t in (*it.texts.values(), *it.aliases, it.id,
                                                 f"{inst.id}:{it.id}")}
            for it in inst.items}


def match_form(table: SurveyTable, form: Form, instruments: Mapping[str, Instrument]
               ) -> FormMatch:
    """Line the columns of an export up with a form's column order.

    A column is placed when its header (as a whole, as a grid row ``Title [Row]`` or through
    the label row) is the text of the item the form has at that position. When the export has
    exactly the form's number of columns and at least 80 % of the item columns are placed by
    their text, the remaining columns are placed by position, and each of them is listed in
    ``notes`` (its header differs from the item's text: an edited question).

    Parameters
    ----------
    table
        The export.
    form
        The form it should be an export of.
    instruments
        Instrument id -> instrument, for every instrument of the form.
    """
    headers = list(table.data.columns)
    names = {inst_id: _item_names(inst) for inst_id, inst in instruments.items()}
    mapping: dict[str, str] = {}
    unplaced: list[tuple[int, str, str]] = []
    roles: dict[str, str] = {}
    found = 0
    for pos, spec in enumerate(form.columns):
        if pos >= len(headers):
            if ":" in spec:
                unplaced.append((pos, spec, ""))
            continue
        header = headers[pos]
        if ":" not in spec:
            roles.setdefault(spec, header)
            continue
        inst_id, item_id = spec.split(":", 1)
        if set(header_candidates(header, table.labels.get(header))) & names[inst_id][item_id]:
            mapping[header] = spec
            found += 1
        else:
            unplaced.append((pos, spec, header))
    expected = len(form.item_columns)
    notes: list[str] = []
    positional = len(headers) == len(form.columns) and found >= 0.8 * expected
    if positional and unplaced:
        for _, spec, header in unplaced:
            mapping[header] = spec
        shown = "; ".join(f"column {pos + 1} {header!r} as {spec}"
                          for pos, spec, header in unplaced[:6])
        notes.append(f"{table.name}: {len(unplaced)} column(s) of form {form.id!r} placed by "
                     f"their position because their headers are not the items' texts: {shown}"
                     f"{' ...' if len(unplaced) > 6 else ''}; check that the questions are "
                     "the ones the form defines")
    participant = roles.get("participant")
    if participant is not None and not (
            positional or normalize_text(participant) == normalize_text(form.participant_column)):
        participant = None
    occasion = roles.get("occasion") if form.occasion_column else None
    if occasion is not None and not (
            positional or normalize_text(occasion) == normalize_text(form.occasion_column)):
        occasion = None
    return FormMatch(form, mapping, participant, occasion, found, expected, tuple(notes))


def detect_form(table: SurveyTable, forms: Sequence[tuple[Form, Mapping[str, Instrument]]]
                ) -> tuple[Form | None, str]:
    """The form whose item texts are the export's headers, and a sentence saying why.

    A form is taken when at least 80 % of its item columns are found among the headers with
    their texts in the form's own language (in any order; as whole headers, grid rows or
    labels) and no other form matches as well: an export of other forms of the same
    instruments (another language, other wordings) is not taken for it, since a form also
    declares things the headers cannot show (the coding of bare numbers). Returns
    ``(None, reason)`` otherwise.
    """
    candidates: set[str] = set()
    for h in table.data.columns:
        candidates.update(header_candidates(h, table.labels.get(h)))
    scored = []
    for form, instruments in forms:
        hits = 0
        for _, inst_id, item_id in form.item_columns:
            text = instruments[inst_id].item(item_id).texts.get(form.language, "")
            hits += bool(text) and normalize_text(text) in candidates
        scored.append((hits / max(1, len(form.item_columns)), hits, form))
    scored.sort(key=lambda x: (-x[0], x[2].id))
    if not scored:
        return None, "no form definitions are installed"
    best_ratio, best_hits, best = scored[0]
    total = len(best.item_columns)
    if best_hits == 0:
        return None, ("no shipped form matches its headers (none of the item texts of "
                      f"{', '.join(f.id for _, _, f in sorted(scored, key=lambda x: x[2].id))} "
                      "is a header)")
    if best_ratio < 0.8:
        return None, (f"no shipped form matches its headers (closest: {best.id!r}, {best_hits} "
                      f"of {total} item columns)")
    if len(scored) > 1 and scored[1][0] == best_ratio:
        return None, (f"its headers match the forms {best.id!r} and {scored[1][2].id!r} equally "
                      "well")
    return best, f"its headers are those of form {best.id!r} ({best_hits} of {total} items)"
