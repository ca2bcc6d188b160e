"""What this machine offers a computation: the memory a process may still take, and sizes in
bytes written for people. A command that would need more memory than there is refuses before
any work, with the sizes in its message, rather than failing half-way with a MemoryError."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["available_memory", "format_size"]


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


def format_size(n_bytes: float) -> str:
    """``"512 bytes"``, ``"1.5 KiB"`` ... ``"2.0 TiB"`` (powers of 1,024).

    >>> format_size(3 * 2**30)
    '3.0 GiB'
    """
    units = ("bytes", "KiB", "MiB", "GiB", "TiB")
    i = 0
    while n_bytes >= 1024 and i < len(units) - 1:
        n_bytes /= 1024
        i += 1
    return f"{n_bytes:,.0f} bytes" if i == 0 else f"{n_bytes:,.1f} {units[i]}"
