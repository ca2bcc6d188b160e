"""Run and time the predictive check (:mod:`simstudy.check`) of the real follow-up and main
studies against simulated study folders.

Run (from the repository root)::

    PYTHONPATH=$PWD python benchmarks/predictive_check.py \\
        --followup SWEEP_OR_STUDIES... [--main SWEEP_OR_STUDIES...] \\
        [--draws 2000] [--seed 0] [--level 0.9] [--scheme study|pooled] [--groups NoTL=NoTL,LfD=TL]
        [--out DIR] [--data DIR]

``--followup`` and ``--main`` take simulated study folders or folders of them (a ``simstudy
sweep`` folder, its ``studies/``), of ``thesis-followup`` and ``thesis-main`` respectively; the
real studies are built from ``studies.csv`` of the real logs (DIR defaults to
../shared/data/roboskel-hrc; the script says so and stops when they are absent). The simulated
groups (NoTL, LfD) meet the real ones (NoTL, TL) in the designs' order.

For each real study it prints the time to read the study folders (each once: the real one and
every simulated one), to draw, and to write the check's folder (``DIR/followup``,
``DIR/main``; a temporary folder without ``--out``), each with the foreign load (cores other
processes kept busy meanwhile: a time taken under load says little about the idle machine), and
then the check's summary sentences and notes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

from _load import ForeignLoad  # noqa: E402
from conftest import SHARED_DATA, write_real_study_toml  # noqa: E402

from simstudy.check import (  # noqa: E402
    check_scores,
    parse_group_pairs,
    simulated_folders,
    study_scores,
    write_check,
)
from simstudy.errors import SimStudyError  # noqa: E402


def run(name: str, simulated: list[Path], args: argparse.Namespace, out: Path,
        tmp: Path) -> None:
    """Check one real study (its study.toml written in ``tmp``) against its simulated folders,
    writing ``out/name`` and printing the times."""
    folders = simulated_folders(simulated)
    real_folder = write_real_study_toml(tmp / f"real-{name}", name, args.data)
    with ForeignLoad() as reading:
        real = study_scores(real_folder, role="real study")
        t0 = time.perf_counter()
        sims = [study_scores(f, role="simulated study") for f in folders]
        sim_seconds = time.perf_counter() - t0
    with ForeignLoad() as drawing:
        result = check_scores(sims, real, groups=args.pairs, draws=args.draws, seed=args.seed,
                              level=args.level, scheme=args.scheme)
    with ForeignLoad() as writing:
        written = write_check(result, out / name)
    sizes = ", ".join(f"{n} {g}" for g, n in real.sizes.items())
    print(f"\n=== real {name} study ({sizes}) against {len(sims)} simulated studies")
    print(f"read {reading.wall:.2f} s (the {len(sims)} simulated folders {sim_seconds:.2f} s, "
          f"{sim_seconds / len(sims):.2f} s each; foreign load {reading.foreign:.2f} cores); "
          f"{result.draws} draws {drawing.wall:.2f} s (foreign load {drawing.foreign:.2f}); "
          f"write {writing.wall:.2f} s (foreign load {writing.foreign:.2f}); total "
          f"{reading.wall + drawing.wall + writing.wall:.2f} s")
    for sentence in result.sentences:
        print(f"  {sentence}")
    for note in result.notes:
        print(f"  note: {note}")
    print(f"wrote {written}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--followup", type=Path, nargs="*", default=[],
                    help="simulated thesis-followup study folders (or sweep folders)")
    ap.add_argument("--main", type=Path, nargs="*", default=[],
                    help="simulated thesis-main study folders (or sweep folders)")
    ap.add_argument("--draws", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--level", type=float, default=0.9)
    ap.add_argument("--scheme", default="study", choices=["study", "pooled"])
    ap.add_argument("--groups", default=None, help="SIMULATED=REAL pairs, the reference first")
    ap.add_argument("--out", type=Path, default=None, help="folder for the checks' folders")
    ap.add_argument("--data", type=Path, default=SHARED_DATA)
    args = ap.parse_args()
    if not (args.data / "studies.csv").is_file():
        print(f"real study logs not found at {args.data}; nothing to check")
        return
    if not args.followup and not args.main:
        ap.error("give simulated folders with --followup and/or --main")
    try:
        args.pairs = parse_group_pairs(args.groups) if args.groups else None
        with tempfile.TemporaryDirectory() as tmp:
            out = args.out or Path(tmp)
            out.mkdir(parents=True, exist_ok=True)
            for name, simulated in (("followup", args.followup), ("main", args.main)):
                if simulated:
                    run(name, simulated, args, out, Path(tmp))
    except SimStudyError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
