"""Time the full report of the real main study: 16 participants, the expert reference team,
every step row (target: loading plus report under 3 s on the project's 2-core machine).

Run: PYTHONPATH=. python benchmarks/bench_report.py [--repeat 3] [--data DIR] [--kind thesis]
(DIR defaults to ../shared/data/roboskel-hrc.)

Each run times the plain load of the study (``load_study``) and the report built from it
(``build_report``: sections, figures, writing) in the same process, and prints both with the
foreign load (cores other processes kept busy meanwhile: a figure taken under load says little
about the idle machine). The summary line gives the best run against the 3 s target and checks
that the reruns are byte-identical.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO / "benchmarks"))

from _load import ForeignLoad  # noqa: E402
from conftest import SHARED_DATA, write_real_study_toml  # noqa: E402

from hrcstats import load_study  # noqa: E402
from hrcstats.report import build_report  # noqa: E402
from hrcstats.report.figures import available_cpus  # noqa: E402

EXPERT_RUN = "games_info/70K_every10_uniform_200ms_expert0.98we_LfD_TL_1"
TARGET_S = 3.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--data", type=Path, default=SHARED_DATA)
    parser.add_argument("--kind", default="thesis")
    args = parser.parse_args()
    if not (args.data / "studies.csv").is_file():
        sys.exit(f"real study logs not found at {args.data}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_real_study_toml(Path(tmp) / "main", "main", args.data,
                                       reference={"expert": EXPERT_RUN})
        runs, outputs = [], []
        for i in range(args.repeat):
            with ForeignLoad() as load_phase:
                study = load_study(folder)
            with ForeignLoad() as report_phase:
                index = build_report(study, out_dir=Path(tmp) / f"report{i}", kind=args.kind)
            total = load_phase.wall + report_phase.wall
            runs.append((total, load_phase, report_phase))
            outputs.append(index.parent)
            print(f"run {i + 1}: load {load_phase.wall:5.2f} s (foreign load "
                  f"{load_phase.foreign:.2f} cores)  report {report_phase.wall:5.2f} s (foreign "
                  f"load {report_phase.foreign:.2f} cores)  total {total:5.2f} s  "
                  f"({len(study.steps) + len(study.reference_steps):,} step rows, "
                  f"{len(study.participants)} participants + {len(study.references)} reference)")
        best, load_phase, report_phase = min(runs, key=lambda r: r[0])
        size = (outputs[0] / "index.html").stat().st_size
        same = all(
            (a / rel).read_bytes() == (b / rel).read_bytes()
            for a, b in itertools.pairwise(outputs)
            for rel in (p.relative_to(a) for p in a.rglob("*") if p.is_file())
        )
        print(f"best: load {load_phase.wall:.2f} s + report {report_phase.wall:.2f} s = "
              f"{best:.2f} s; target {TARGET_S:.0f} s: {'OK' if best < TARGET_S else 'SLOW'} "
              f"(ratio {best / TARGET_S:.2f}); foreign load {load_phase.foreign:.2f} / "
              f"{report_phase.foreign:.2f} cores; figures drawn on up to {available_cpus()} "
              f"CPUs; index.html {size / 1e6:.2f} MB; reruns byte-identical: {same}")


if __name__ == "__main__":
    main()
