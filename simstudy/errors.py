"""The exception simstudy raises for bad options or inputs (its own root, apart from hrcstats'),
and the two checks that turn a failure of the machine into one: an output folder that may not be
written (:func:`output_errors`) and a size that cannot fit in memory (:func:`check_memory`)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from hrcstats.machine import available_memory, format_size

__all__ = ["SimStudyError", "check_memory", "disk_error", "output_errors"]


class SimStudyError(ValueError):
    """An option, preset or output folder is not usable; the message says how to fix it."""


@contextmanager
def output_errors() -> Iterator[None]:
    """Raise the :class:`hrcstats.errors.OutputError` of :mod:`hrcstats.outputs` (a folder
    simstudy may not write, one being written by another command) as a :class:`SimStudyError`
    with the same one-line message."""
    from hrcstats.errors import OutputError

    try:
        yield
    except OutputError as e:
        raise SimStudyError(str(e)) from None


def disk_error(path: str | os.PathLike[str], error: OSError) -> SimStudyError:
    """An :class:`OSError` met while writing ``path`` as one line that says what to do
    (:func:`hrcstats.outputs.disk_error_text`)."""
    from hrcstats.outputs import disk_error_text

    return SimStudyError(disk_error_text(path, error))


def check_memory(what: str, needed: float, fix: str) -> None:
    """Refuse, before any work, ``what`` when its estimated ``needed`` bytes exceed the memory
    available (nothing is refused when the available memory is unknown)."""
    have = available_memory()
    if have and needed > have:
        raise SimStudyError(f"{what} needs about {format_size(needed)} of memory, more than the "
                            f"{format_size(have)} available on this machine; {fix}")
