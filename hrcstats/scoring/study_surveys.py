"""The surveys of a whole study (``[[surveys]]`` of ``study.toml``), scored once and shared by
the study loader and the report."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from hrcstats.errors import HrcStatsError
from hrcstats.scoring.results import SurveyScores
from hrcstats.scoring.survey import score_survey
from hrcstats.scoring.tables import empty_responses, empty_scores

__all__ = ["StudySurveys", "score_study_surveys"]


@dataclass(frozen=True)
class StudySurveys:
    """Survey results of a whole study (``[[surveys]]`` of ``study.toml``).

    Attributes
    ----------
    responses, scores
        The tidy tables of all surveys together (:data:`RESPONSE_COLUMNS`,
        :data:`SCORE_COLUMNS`).
    reliability
        The reliability tables together, with a ``file`` column.
    problems
        Fatal problems (a file that cannot be read or matched), one sentence each.
    notes
        Validation findings and reader notes, one sentence each.
    results
        The :class:`SurveyScores` of each survey.
    """

    responses: pd.DataFrame
    scores: pd.DataFrame
    reliability: pd.DataFrame
    problems: tuple[str, ...]
    notes: tuple[str, ...]
    results: tuple[SurveyScores, ...] = ()


_SURVEY_KEYS = {
    "file", "instruments", "form", "participant_column", "columns", "occasion", "occasion_column",
    "dialect", "encoding", "delimiter", "sheet", "coding", "optional", "method", "duplicates",
    "exclude_failed_attention", "strict",
}


def score_study_surveys(
    surveys: Sequence[Mapping[str, Any]], participants: Mapping[str, str], *,
    root: Path | None = None,
) -> StudySurveys:
    """Score every ``[[surveys]]`` entry of a study.

    Parameters
    ----------
    surveys
        The entries as :func:`hrcstats.load_study` resolves them (``file`` is a path); keys
        are the keyword arguments of :func:`score_survey` plus ``instruments`` and ``form``
        (a shipped form id or a form file relative to the study folder). An entry needs one of
        the two, or an export whose headers are a shipped form's.
    participants
        ``{participant: group}`` of the study.
    root
        The study folder: instrument paths in ``instruments`` are relative to it.

    Returns
    -------
    StudySurveys
        Unreadable or unmatchable files, and strict surveys with problems, are ``problems``;
        every other finding is a ``note`` prefixed with the file name.

    :attr:`hrcstats.Study.survey_results` keeps the result of a study's surveys, so that the
    loader and the report share one scoring.
    """
    problems: list[str] = []
    notes: list[str] = []
    results: list[SurveyScores] = []
    for n, entry in enumerate(surveys, start=1):
        where = f"study.toml [[surveys]] entry {n}"
        kwargs = _entry_arguments(entry, where, root, notes, problems)
        if kwargs is None:
            continue
        strict = bool(kwargs.pop("strict", False))
        try:
            res = score_survey(entry["file"], participants=participants, **kwargs)
        except HrcStatsError as e:
            problems.append(f"{where} ({Path(entry['file']).name}): {e}")
            continue
        except TypeError as e:
            problems.append(f"{where}: invalid option ({e})")
            continue
        results.append(res)
        notes.extend(res.notes)
        (problems if strict else notes).extend(p.message for p in res.problems)
    responses = (pd.concat([r.responses for r in results], ignore_index=True) if results
                 else empty_responses())
    scores = (pd.concat([r.scores for r in results], ignore_index=True) if results
              else empty_scores())
    rel = [r.reliability.assign(file=r.source.name if r.source else "") for r in results
           if not r.reliability.empty]
    reliability_table = pd.concat(rel, ignore_index=True) if rel else pd.DataFrame()
    return StudySurveys(responses, scores, reliability_table, tuple(problems), tuple(notes),
                        tuple(results))


def _entry_arguments(entry: Mapping[str, Any], where: str, root: Path | None,
                     notes: list[str], problems: list[str]) -> dict[str, Any] | None:
    """The keyword arguments of :func:`score_survey` for one entry (``None``: a problem)."""
    for k in sorted(set(entry) - _SURVEY_KEYS):
        notes.append(f"{where}: unknown key {k!r} is ignored")
    instruments = entry.get("instruments", [])
    if not isinstance(instruments, list) or not all(isinstance(i, str) for i in instruments):
        problems.append(f"{where}: instruments must be a list such as [\"ipip50\", ...] "
                        "(ids or files)")
        return None
    form = entry.get("form")
    if form is not None and not isinstance(form, str):
        problems.append(f"{where}: form must be the id of a shipped form (\"thesis-q1\") or "
                        "a form file")
        return None
    if isinstance(form, str) and form.endswith(".toml") and root is not None and not Path(
            form).is_absolute():
        form = str(root / form)
    refs = [str(root / i) if root is not None and i.endswith(".toml")
            and not Path(i).is_absolute() else i for i in instruments]
    kwargs = {k: entry[k] for k in entry if k in _SURVEY_KEYS - {"file", "instruments", "form"}}
    if "optional" in kwargs and not isinstance(kwargs["optional"], list):
        problems.append(f"{where}: optional must be a list")
        kwargs.pop("optional")
    return {"instruments": refs, "form": form, **kwargs}
