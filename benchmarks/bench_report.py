"""Time the full report of the real main study: 16 participants, the expert reference team,
every step row (target: loading plus report under 3 s on the project's 2-core machine), and the
report with every figure format against the default one (target: at most 2x).

Run: PYTHONPATH=. python benchmarks/bench_report.py [--repeat 3] [--data DIR] [--kind thesis]
[--figures pdf,svg,png] (DIR defaults to ../shared/data/roboskel-hrc.)

Each run times the plain load of the study (``load_study``), the report built from it with the
default figure files (``build_report``: sections, figures as SVG and PNG, tables as CSV, LaTeX
and Word, writing) and the same report with the ``--figures`` formats, in the same process, and
prints them with the foreign load (cores other processes kept busy meanwhile: a figure taken
under load says little about the idle machine). The summary line gives the best run against the
3 s target, the best report with all formats against the best default one (the baseline, 2x
target), and checks that the reruns are byte-identical.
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
FORMATS_TARGET = 2.0
"""The report with every figure format may take at most this multiple of the default one."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--data", type=Path, default=SHARED_DATA)
    parser.add_argument("--kind", default="thesis")
    parser.add_argument("--figures", default="pdf,svg,png",
                        help="figure formats of the compared report (default: all)")
    args = parser.parse_args()
    formats = [f for f in args.figures.split(",") if f.strip()]
    if not (args.data / "studies.csv").is_file():
        sys.exit(f"real study logs not found at {args.data}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_real_study_toml(Path(tmp) / "main", "main", args.data,
                                       reference={"expert": EXPERT_RUN})
        runs, outputs, formatted = [], [], []
        for i in range(args.repeat):
            with ForeignLoad() as load_phase:
                study = load_study(folder)
            with ForeignLoad() as report_phase:
                index = build_report(study, out_dir=Path(tmp) / f"report{i}", kind=args.kind)
            with ForeignLoad() as formats_phase:
                build_report(study, out_dir=Path(tmp) / f"formats{i}", kind=args.kind,
                             figures=formats)
            total = load_phase.wall + report_phase.wall
            runs.append((total, load_phase, report_phase))
            formatted.append(formats_phase)
            outputs.append(index.parent)
            print(f"run {i + 1}: load {load_phase.wall:5.2f} s (foreign load "
                  f"{load_phase.foreign:.2f} cores)  report {report_phase.wall:5.2f} s (foreign "
                  f"load {report_phase.foreign:.2f} cores)  total {total:5.2f} s  "
                  f"({len(study.steps) + len(study.reference_steps):,} step rows, "
                  f"{len(study.participants)} participants + {len(study.references)} reference); "
                  f"with figures {','.join(formats)}: {formats_phase.wall:5.2f} s (foreign load "
                  f"{formats_phase.foreign:.2f} cores)")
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
        base = min(r[2].wall for r in runs)
        fmt = min(formatted, key=lambda p: p.wall)
        ratio = fmt.wall / base
        print(f"figures {','.join(formats)}: best report {fmt.wall:.2f} s against the default "
              f"{base:.2f} s: ratio {ratio:.2f}, target {FORMATS_TARGET:g}x: "
              f"{'OK' if ratio <= FORMATS_TARGET else 'SLOW'} (foreign load {fmt.foreign:.2f} "
              "cores)")


if __name__ == "__main__":
    main()
