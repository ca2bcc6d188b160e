"""The checks of an export, one function each; every finding is a
:class:`~hrcstats.scoring.problems.SurveyProblem` that names its row and column.

Checks of responses (who answered): :func:`check_participant_ids`, :func:`check_duplicates`,
:func:`check_study_participants`. Checks of one instrument's :class:`ItemMatrix`:
:func:`screening_rule` (too many items unanswered), :func:`check_attention`,
:func:`check_answers` (out of range, not an answer of the item), :func:`check_missing`,
:func:`check_identical` (the same answer to nearly every item).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hrcstats.instruments import Instrument
from hrcstats.scoring.matrix import EMPTY, UNUSABLE, AnswerStatus, ItemMatrix
from hrcstats.scoring.problems import SurveyError, SurveyProblem, col, fmt

__all__ = [
    "Unit",
    "check_answers",
    "check_attention",
    "check_duplicates",
    "check_identical",
    "check_missing",
    "check_participant_ids",
    "check_study_participants",
    "missing_effects",
    "screening_rule",
]

Duplicates = Literal["last", "first", "error"]

_UNANSWERED = np.array([*EMPTY, *UNUSABLE, AnswerStatus.ABSENT], dtype=np.uint8)
"""Statuses of a scored item that count as not answered (the screening and missing rules)."""


@dataclass(frozen=True, slots=True)
class Unit:
    """One response: a data row read for one occasion through some of its columns.

    Attributes
    ----------
    row
        Index of the data row (0-based, into the table's data).
    occasion
        The occasion of the answers.
    instruments
        The instruments its columns belong to (sorted).
    group
        Which set of columns it reads (units of one group share their columns).
    """

    row: int
    occasion: str
    instruments: tuple[str, ...]
    group: int


# --------------------------------------------------------------------------- who answered


def check_participant_ids(pid: np.ndarray, keep: np.ndarray, rows: np.ndarray, name: str,
                          pcol: str) -> tuple[np.ndarray, list[SurveyProblem]]:
    """Rows without a participant code are left out, each one a problem."""
    problems = [SurveyProblem(
        "missing_participant_id",
        f"{name}: row {rows[i]} has answers but no participant code in column {col(pcol)}; "
        "the row is left out", row=int(rows[i]), column=pcol)
        for i in np.flatnonzero(keep & (pid == "")).tolist()]
    return keep & (pid != ""), problems


def check_duplicates(units: Sequence[Unit], pid: np.ndarray, rows: np.ndarray, name: str,
                     pcol: str, duplicates: Duplicates) -> tuple[list[Unit], list[SurveyProblem]]:
    """A participant answering the same instruments twice on one occasion: the ``last`` or
    ``first`` response is kept (told once per participant and occasion), or it is an error."""
    by_key: dict[tuple[str, str, tuple[str, ...]], list[Unit]] = {}
    for u in units:
        by_key.setdefault((pid[u.row], u.occasion, u.instruments), []).append(u)
    chosen: set[Unit] = set()
    problems: list[SurveyProblem] = []
    reported: set[tuple[str, str]] = set()
    for (p, occ, _), same in by_key.items():
        keep = same[-1] if duplicates == "last" else same[0]
        chosen.add(keep)
        if len(same) < 2 or (p, occ) in reported:
            continue
        reported.add((p, occ))
        row_list = ", ".join(str(rows[u.row]) for u in same)
        what = ("this is an error (duplicates='error')" if duplicates == "error" else
                f"scores use the {duplicates} one (row {rows[keep.row]}) and ignore the "
                "other" + ("s" if len(same) > 2 else ""))
        problems.append(SurveyProblem(
            "duplicate_participant",
            f"{name}: participant {p!r}{' (occasion ' + repr(occ) + ')' if occ else ''} appears "
            f"in rows {row_list} (column {col(pcol)}); {what}", participant=p,
            row=int(rows[same[1].row]), column=pcol))
    if duplicates == "error" and problems:
        raise SurveyError(name, problems)
    return [u for u in units if u in chosen], problems


def check_study_participants(pid: np.ndarray, keep: np.ndarray, rows: np.ndarray,
                             study: Mapping[str, str], name: str, pcol: str
                             ) -> list[SurveyProblem]:
    """Codes that are not participants of the study, and participants with no response."""
    seen = set(pid[keep])
    problems = []
    for p in sorted(seen - set(study)):
        r = int(rows[np.flatnonzero(pid == p)[0]])
        problems.append(SurveyProblem(
            "not_in_study",
            f"{name}: participant {p!r} (row {r}) is not a participant of the study; their "
            "answers are scored but belong to no group (fix the code or add them to "
            "study.toml)", participant=p, row=r, column=pcol))
    problems += [SurveyProblem("not_in_survey", f"{name}: study participant {p!r} has no "
                               "response in this file", participant=p)
                 for p in study if p not in seen]
    return problems


# --------------------------------------------------------------------------- one instrument


def screening_rule(m: ItemMatrix) -> tuple[np.ndarray, np.ndarray]:
    """Per response: whether more scored items are unanswered (empty, unusable or absent) than
    the instrument's ``max_missing`` allows (then it has no scores), and how many are."""
    st = m.status[:, m.scored]
    count = np.isin(st, _UNANSWERED).sum(axis=1)
    limit = m.instrument.max_missing
    over = np.zeros(m.n, dtype=bool) if limit is None else count > limit
    return over, count


def check_attention(m: ItemMatrix, name: str, exclude: bool
                    ) -> tuple[list[SurveyProblem], np.ndarray]:
    """Responses that fail an attention check (an answer that is not one of the correct ones,
    or none); with ``exclude`` their scores of the instrument are to be left empty."""
    inst = m.instrument
    problems: list[SurveyProblem] = []
    suppress = np.zeros(m.n, dtype=bool)
    action = (f"their {inst.id} scores are left empty (exclude_failed_attention)" if exclude
              else "flagged only; exclude them explicitly if your protocol says so")
    for ac in inst.attention_checks:
        j = m.col(ac.id)
        correct = ac.attention_correct or ()
        expected = " or ".join(
            fmt(c) + next((f" ({a.en})" for a in inst.scale.anchors if a.value == c and a.en),
                          "") for c in correct)
        failed = (m.status[:, j] != AnswerStatus.ABSENT) & ~np.isin(m.values[:, j], correct)
        for u in np.flatnonzero(failed).tolist():
            v = m.values[u, j]
            got = "no answer" if np.isnan(v) else fmt(v)
            row, column = int(m.rows[u]), str(m.columns[u, j])
            problems.append(SurveyProblem(
                "attention_check",
                f"{name}: row {row}, column {col(column)}: {m.who(u)} failed the {inst.id} "
                f"attention check ({ac.label()}): answered {got}, expected {expected}; "
                f"{action}", participant=m.participants[u], row=row, column=column,
                instrument=inst.id, item=ac.id))
            suppress[u] |= exclude
    return problems, suppress


def missing_effects(inst: Instrument, missing: set[str], optional: Sequence[str],
                    only: set[str] | None = None) -> str:
    """What unanswered items (``missing``) do to the subscales (those using ``only``)."""
    parts = []
    for sub in inst.subscales:
        if not sub.items or (sub.optional and sub.id not in optional):
            continue
        lost = [i for i in sub.items if i in missing]
        if not lost or (only is not None and not only & set(sub.items)):
            continue
        k = len(sub.items)
        have = k - len(lost)
        need = inst.required_answers(sub)
        if have >= need:
            how = " (sum prorated)" if (sub.method or inst.method) == "sum" else ""
            parts.append(f"{sub.name} scored from {have} of {k} items{how}")
        else:
            parts.append(f"{sub.name} not scored ({have} of {k} answered, {need} needed)")
    return "; ".join(parts) if parts else "no subscale is affected"


def _unanswered(m: ItemMatrix, u: int) -> set[str]:
    """The scored items of response ``u`` that count as unanswered."""
    bad = np.isin(m.status[u, m.scored], _UNANSWERED)
    return {m.items[m.scored[k]] for k in np.flatnonzero(bad)}


def _answer_problem(m: ItemMatrix, u: int, j: int, name: str, effects: str) -> SurveyProblem:
    inst, item = m.instrument, m.instrument.items[j]
    p, row, column, answer = m.participants[u], int(m.rows[u]), str(m.columns[u, j]), \
        m.answers[u, j]
    where = f"{name}: row {row}, column {col(column)} ({inst.id} {item.label()}): participant {p!r}"
    if m.status[u, j] == AnswerStatus.OUT_OF_RANGE:
        lo, hi = item.range if item.range is not None else (inst.scale.min, inst.scale.max)
        return SurveyProblem(
            "out_of_range",
            f"{where} answered {answer!r}, outside the "
            f"{'accepted range' if item.type == 'numeric' else 'scale'} {fmt(lo)}-{fmt(hi)}; "
            f"treated as unanswered: {effects}",
            participant=p, row=row, column=column, instrument=inst.id, item=item.id)
    labels = (", ".join(repr(c.en or c.code) for c in item.categories)
              if item.type == "categorical" else inst.scale.describe())
    return SurveyProblem(
        "unknown_answer",
        f"{where} answered {answer!r}, which is not an answer of this item ({labels}); "
        f"treated as unanswered: {effects}",
        participant=p, row=row, column=column, instrument=inst.id, item=item.id)


def check_answers(m: ItemMatrix, name: str, over: np.ndarray, optional: Sequence[str] = ()
                  ) -> list[SurveyProblem]:
    """Answers that were given but cannot be scored (outside the scale or range, or not an
    answer of the item), each with what it does to the scores."""
    inst = m.instrument
    scored = {it.id for it in inst.scored_items}
    bad = m.has(*UNUSABLE)
    problems = []
    for u in np.flatnonzero(bad.any(axis=1)).tolist():
        missing = _unanswered(m, u)
        for j in np.flatnonzero(bad[u]).tolist():
            it = inst.items[j]
            if over[u]:
                effects = "with this, too many items are unanswered for any score"
            elif it.is_attention_check:
                effects = "see the attention check"
            elif it.id not in scored:
                effects = "the item is not scored"
            else:
                effects = missing_effects(inst, missing, optional, only={it.id})
            problems.append(_answer_problem(m, u, j, name, effects))
    return problems


def check_missing(m: ItemMatrix, name: str, over: np.ndarray, n_missing: np.ndarray,
                  optional: Sequence[str] = ()) -> list[SurveyProblem]:
    """Scored items left unanswered, per response, with what that does to the scores."""
    inst = m.instrument
    scored = m.scored
    st = m.status[:, scored]
    empty_m = np.isin(st, np.array(EMPTY, dtype=np.uint8))
    present = (st != AnswerStatus.ABSENT).sum(axis=1)
    problems = []
    for u in np.flatnonzero(empty_m.any(axis=1)).tolist():
        p, row = m.participants[u], int(m.rows[u])
        empty = [m.items[scored[k]] for k in np.flatnonzero(empty_m[u])]
        if len(empty) == present[u]:
            problems.append(SurveyProblem(
                "missing_items", f"{name}: row {row}: {m.who(u)} answered none of the "
                f"{len(empty)} {inst.id} items; no scores", participant=p, row=row,
                instrument=inst.id))
            continue
        shown = ", ".join(
            f"{inst.item(i).label()} (column {col(str(m.columns[u, m.col(i)]))}"
            f"{', not shown' if m.status[u, m.col(i)] == AnswerStatus.NOT_SHOWN else ''})"
            for i in empty[:6])
        more = f" and {len(empty) - 6} more" if len(empty) > 6 else ""
        effects = (f"{int(n_missing[u])} of {len(scored)} items are unanswered, more than the "
                   f"{inst.max_missing} the instrument's screening rule allows: no scores"
                   if over[u] else missing_effects(inst, _unanswered(m, u), optional))
        problems.append(SurveyProblem(
            "missing_items",
            f"{name}: row {row}: {m.who(u)} left {len(empty)} {inst.id} item(s) "
            f"unanswered: {shown}{more}; {effects}", participant=p, row=row,
            column=str(m.columns[u, m.col(empty[0])]), instrument=inst.id, item=empty[0]))
    return problems


def check_identical(m: ItemMatrix, name: str) -> list[SurveyProblem]:
    """Responses giving the same answer to more items than the instrument's
    ``max_identical`` (non-differentiation; flagged, as ESS EduNet advises)."""
    inst = m.instrument
    if inst.max_identical is None:
        return []
    values = m.values[:, m.scored]
    points = np.unique(values[~np.isnan(values)])
    if not len(points):
        return []
    counts = (values[:, :, None] == points[None, None, :]).sum(axis=1)
    top = counts.max(axis=1)
    problems = []
    for u in np.flatnonzero(top > inst.max_identical).tolist():
        row = int(m.rows[u])
        value = points[int(counts[u].argmax())]
        n_ans = int((~np.isnan(values[u])).sum())
        problems.append(SurveyProblem(
            "screening",
            f"{name}: row {row}: {m.who(u)} gave the same answer ({fmt(value)}) to "
            f"{int(top[u])} of {n_ans} {inst.id} items (more than {inst.max_identical}); the "
            "answers may not discriminate (flagged; ESS EduNet advises dropping such "
            "respondents)", participant=m.participants[u], row=row, instrument=inst.id))
    return problems
