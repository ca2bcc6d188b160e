"""``simstudy power --preset``: simulate a pool of participants, then run hrcstats's power
analysis of study folders (:mod:`hrcstats.power`, where the method and its assumptions are
described) on it.

The pool is a sweep (:func:`simstudy.sweep.run_sweep`) inside the analysis's folder
(``out/pool``), so that it can be simulated on a cluster, resumed, and kept when the analysis
is written again.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from hrcstats.outputs import MARKER, replace_output
from hrcstats.power import FILES, PowerResult, check_power_folder, write_power
from simstudy.errors import output_errors

__all__ = ["POOL", "WRITER", "check_simulated_power_folder", "own_power_folder",
           "write_simulated_power"]

WRITER = "simstudy power"
"""The writer of a simulated power analysis's folder, as :mod:`hrcstats.outputs` names it."""

POOL = "pool"
"""The folder inside a power analysis's folder where ``simstudy power --preset`` sweeps its
pool (a sweep's folder of its own, kept when the analysis is written again)."""

_POOL_LOCK = f".{POOL}.hrcstats-lock"
"""The lock of the pool's sweep (:func:`hrcstats.outputs.output_lock`), inside the analysis's
folder; one left by a killed run must not make the folder look foreign."""


def check_simulated_power_folder(out: str | os.PathLike[str],
                                 inputs: Sequence[str | os.PathLike[str]] = ()) -> Path:
    """Refuse, before any work, an output folder that ``simstudy power`` may not write
    (:func:`hrcstats.power.check_power_folder`); return its absolute path."""
    with output_errors():
        return check_power_folder(out, inputs, writer=WRITER)


def own_power_folder(out: str | os.PathLike[str]) -> Path:
    """Mark a new or empty power folder as the analysis's before its pool is swept into it
    (a folder it owns already is left as it is); return its absolute path."""
    path = check_simulated_power_folder(out)
    if not (path / MARKER).is_file():
        with output_errors(), replace_output(path, writer=WRITER,
                                             entries_hint=(*FILES, _POOL_LOCK)):
            pass
    return path


def write_simulated_power(result: PowerResult, out: str | os.PathLike[str], *,
                          inputs: Sequence[str | os.PathLike[str]] = ()) -> list[Path]:
    """Write the analysis (:func:`hrcstats.power.write_power`) as ``simstudy power``; a pool
    swept into ``out/pool`` is kept."""
    with output_errors():
        return write_power(result, out, inputs=inputs, writer=WRITER, entries_hint=(_POOL_LOCK,))
