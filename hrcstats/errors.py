"""The exceptions that hrcstats raises for bad input.

Every error a user can cause derives from :class:`HrcStatsError`, so a caller (and the command
line) can catch one class. Messages say what was expected, what was found and how to fix it.
"""

from __future__ import annotations

__all__ = ["DataError", "DesignError", "HrcStatsError", "OutputError", "StudyError"]


class HrcStatsError(Exception):
    """Root of all errors caused by the input (a study folder, a table, an option)."""


class StudyError(HrcStatsError, ValueError):
    """A study folder or its ``study.toml`` is invalid.

    ``problems`` lists every problem found, one sentence each, so that a user can fix them all
    in one go.
    """

    def __init__(self, problems: list[str] | str) -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        if len(self.problems) == 1:
            message = self.problems[0]
        else:
            message = f"{len(self.problems)} problems:\n" + "\n".join(
                f"  - {p}" for p in self.problems
            )
        super().__init__(message)


class DataError(HrcStatsError, ValueError):
    """A data file (a game log, a survey export) cannot be read as it is."""


class DesignError(HrcStatsError, ValueError):
    """The arguments do not describe an analysable design (columns, factors, subjects)."""


class OutputError(HrcStatsError, ValueError):
    """An output folder or file cannot be written: it holds what the command did not write, it is
    an input, another command is writing it, or the disk refuses (read-only, full, no
    permission). See :mod:`hrcstats.outputs`."""
