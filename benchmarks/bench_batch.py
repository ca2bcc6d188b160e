"""Wall time of several small studies one by one against the same studies as one batch.

Usage:  python benchmarks/bench_batch.py [--preset smoke] [--participants N] [--updates U]
                                         [--studies 4]

Runs ``--studies`` studies of one preset (kinematic physics, seeds 0, 1, ...) first one by one
with :func:`simstudy.protocol.run_study`, then as one batch with
:func:`simstudy.batch.run_studies` (what ``simstudy sweep --studies-per-task`` does on a
worker), and prints both wall times, their ratio and the foreign load of each run
(:class:`_load.ForeignLoad`: cores other processes kept busy). ``--updates`` sets the offline
session's gradient updates so that training dominates. The expert's kits (its session, the
initialised agents, LfD's pre-training: one per study, not batched) are computed before the
timing into a temporary cache, so both runs time the participants' protocol only. The two runs'
study folders are compared byte for byte as well.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _load import ForeignLoad


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--preset", default="smoke")
    parser.add_argument("--participants", type=int, default=None,
                        help="participants per study (default: the preset's)")
    parser.add_argument("--updates", type=int, default=400,
                        help="gradient updates per offline session")
    parser.add_argument("--studies", type=int, default=4)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["SIMSTUDY_CACHE"] = str(Path(tmp) / "cache")
        from simstudy.batch import BatchStudy, run_studies
        from simstudy.protocol import preset, run_study, start_torch
        from simstudy.transfer import prepare_transfer

        cfg = preset(args.preset, participants=args.participants, backend="kinematic")
        cfg = replace(cfg, protocol=replace(cfg.protocol, updates_per_session=args.updates))
        seeds = range(args.studies)
        t = time.perf_counter()
        for s in seeds:
            start_torch(cfg, s)
            prepare_transfer(cfg, s)
        kits = time.perf_counter() - t
        root = Path(tmp)
        with ForeignLoad() as alone:
            for s in seeds:
                run_study(cfg, root / "alone" / f"s{s}", seed=s)
        with ForeignLoad() as batch:
            run_studies([BatchStudy(cfg, root / "batch" / f"s{s}", s) for s in seeds])
        same = all(p.read_bytes() == (root / "batch" / p.relative_to(root / "alone"))
                   .read_bytes() for p in (root / "alone").rglob("*") if p.is_file())
    agents = args.studies * cfg.participants
    print(f"{args.studies} studies of {args.preset!r} ({cfg.participants} participants each, "
          f"{cfg.protocol.batches} offline sessions of {args.updates} updates, kinematic; the "
          f"expert's kits computed beforehand in {kits:.1f} s, not timed)")
    print(f"one by one:    {alone.wall:7.2f} s   (foreign load {alone.foreign:.2f} cores)")
    print(f"one batch:     {batch.wall:7.2f} s   (foreign load {batch.foreign:.2f} cores; "
          f"{agents} agents in one model)")
    print(f"ratio one by one / batch: {alone.wall / batch.wall:.2f}x; "
          f"folders byte-identical: {same}")


if __name__ == "__main__":
    main()
