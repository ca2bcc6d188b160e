"""The exception simstudy raises for bad options or inputs (its own root, apart from hrcstats'),
and the two checks that turn a failure of the machine into one: an output folder that may not be
written (:func:`output_errors`) and a size that cannot fit in memory (:func:`check_memory`)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["SimStudyError", "available_memory", "check_memory", "disk_error", "output_errors"]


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


def available_memory() -> int:
    """Bytes of memory this process may still take: the smaller of the system's available
    memory (``MemAvailable``) and the room left under a cgroup limit; 0 when unknown."""
    found: list[int] = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = Path("/sys/fs/cgroup/memory.current").read_text().strip()
        if limit.isdigit() and used.isdigit():
            found.append(max(0, int(limit) - int(used)))
    except OSError:
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (OSError, ValueError, AttributeError):
            return 0
    return min(found)


def check_memory(what: str, needed: float, fix: str) -> None:
    """Refuse, before any work, ``what`` when its estimated ``needed`` bytes exceed the memory
    available (nothing is refused when the available memory is unknown)."""
    have = available_memory()
    if have and needed > have:
        raise SimStudyError(f"{what} needs about {_size(needed)} of memory, more than the "
                            f"{_size(have)} available on this machine; {fix}")


def _size(n: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= scale:
            return f"{n / scale:,.1f} {unit}"
    return f"{n / 2**10:,.1f} KiB"
