"""What scoring finds in an export: one :class:`SurveyProblem` per finding, and the error of
strict mode."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from hrcstats.errors import DataError

__all__ = ["ProblemKind", "SurveyError", "SurveyProblem"]

ProblemKind = Literal[
    "duplicate_participant", "missing_participant_id", "out_of_range", "unknown_answer",
    "missing_items", "attention_check", "screening", "ambiguous_column", "unmatched_items",
    "not_in_study", "not_in_survey", "encoding", "row_width",
]


@dataclass(frozen=True, slots=True)
class SurveyProblem:
    """One problem found in a survey export, told in one sentence.

    Attributes
    ----------
    kind
        What went wrong (a :data:`ProblemKind`).
    message
        The sentence shown to the researcher: who, where (row and column), what was done.
    participant, row, column, instrument, item
        Where it happened (empty / ``None`` when not applicable).
    """

    kind: str
    message: str
    participant: str = ""
    row: int | None = None
    column: str = ""
    instrument: str = ""
    item: str = ""


class SurveyError(DataError):
    """A survey export has problems and ``strict=True`` was asked for.

    ``problems`` holds every :class:`SurveyProblem`.
    """

    def __init__(self, name: str, problems: Sequence[SurveyProblem]) -> None:
        self.problems = tuple(problems)
        super().__init__(f"{name}: {len(self.problems)} problem(s) found and strict mode is on:\n"
                         + "\n".join(f"  - {p.message}" for p in self.problems))


def fmt(x: float) -> str:
    """A number as messages show it (``5``, ``2.5``)."""
    return f"{x:g}"


def col(c: str) -> str:
    """A column header as messages show it (quoted, long ones shortened)."""
    return repr(c if len(c) <= 60 else c[:57] + "...")

