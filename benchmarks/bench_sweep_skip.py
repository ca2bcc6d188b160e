"""Time of rerunning a finished sweep: how long a restart spends per study it skips.

Usage:  python benchmarks/bench_sweep_skip.py [--studies 20] [--out DIR] [--reruns 3]

Runs ``simstudy sweep --preset smoke --seeds 0-(N-1)`` (kinematic physics, a local cluster of
the machine's cores) into ``--out`` (default: a temporary folder; an existing sweep folder of
the same grid is reused, so the first run can be kept), then reruns the same command
``--reruns`` times as a user would (a new process each: the interpreter, the imports and the
sweep) and once in this process (:func:`simstudy.sweep.run_sweep` alone, the imports done).
It prints the wall time of every rerun, the time per skipped study, the rerun process's CPU
time (what the wall time is on an idle machine, whatever the load), the foreign load of each
(:class:`_load.ForeignLoad`: cores other processes kept busy) and whether every rerun wrote
the first run's ``results.csv`` byte for byte. Most of a rerun is the start of Python and its
imports (torch among them, through the presets); the skipping itself is the in-process
figure.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _load import ForeignLoad


def _children_cpu() -> float:
    """CPU seconds of the child processes waited for so far."""
    t = os.times()
    return t.children_user + t.children_system


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--studies", type=int, default=20)
    parser.add_argument("--out", type=Path, default=None,
                        help="the sweep's folder (default: a temporary one)")
    parser.add_argument("--reruns", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "sweep"
        os.environ.setdefault("SIMSTUDY_CACHE", str(Path(tmp) / "cache"))
        command = [sys.executable, "-m", "simstudy.cli", "sweep", "--preset", "smoke",
                   "--seeds", f"0-{args.studies - 1}", "--out", str(out)]
        with ForeignLoad() as first:
            subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        expected = (out / "results.csv").read_bytes()
        print(f"first run: {first.wall:.1f} s for {args.studies} smoke studies (foreign load "
              f"{first.foreign:.2f} cores; studies already in {out} are not simulated again)")
        same = True
        for k in range(args.reruns):
            cpu0 = _children_cpu()
            with ForeignLoad() as rerun:
                done = subprocess.run(command, check=True, capture_output=True, text=True)
            cpu = _children_cpu() - cpu0
            same &= (out / "results.csv").read_bytes() == expected
            skipped = f"{args.studies} already finished" in done.stdout
            print(f"rerun {k + 1} (a new process): {rerun.wall:.2f} s, "
                  f"{rerun.wall / args.studies:.3f} s per skipped study; the process's CPU "
                  f"time {cpu:.2f} s, {cpu / args.studies:.3f} s per study (foreign load "
                  f"{rerun.foreign:.2f} cores; all {args.studies} skipped: {skipped})")
        from simstudy.sweep import SweepGrid, run_sweep

        grid = SweepGrid(presets=("smoke",), seeds=tuple(range(args.studies)))
        with ForeignLoad() as inside:
            t = time.perf_counter()
            result = run_sweep(grid, out)
            seconds = time.perf_counter() - t
        same &= (out / "results.csv").read_bytes() == expected
        print(f"rerun in this process (run_sweep, imports done): {seconds:.3f} s, "
              f"{seconds / args.studies * 1000:.1f} ms per skipped study (foreign load "
              f"{inside.foreign:.2f} cores; statuses {sorted(set(result.tasks['status']))})")
        print(f"results.csv byte for byte the first run's after every rerun: {same}")


if __name__ == "__main__":
    main()
