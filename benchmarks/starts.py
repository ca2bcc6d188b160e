"""Where the games start: the first logged state of every game, real logs against simulated
studies.

For the real studies (main and follow-up) and any simulated study folders given, the quantiles
of the start's distance from the goal on each axis (|x0 - goal_x| on the agent's, |y0 - goal_y|
on the human's), a histogram of |y0 - goal_y| in 1 cm bins, and the human's velocity at the first
logged step (its size, and the share of games in which it already points to the goal line).
``GameConfig.start_mode = "edges"`` draws y0 uniformly within ``start_offset`` of the goal; the
real first states are further from the goal line, and the human is often already moving.

Usage (from the repository root)::

    PYTHONPATH=$PWD python benchmarks/starts.py [SIM_STUDY ...]

Needs ../shared/data/roboskel-hrc.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from calibration import _shared

from hrcstats import load_study
from hrcstats.study import Study


def describe(name: str, study: Study) -> None:
    s = study.steps.sort_values(["participant", "phase", "game", "step"])
    first = s.groupby(["participant", "phase", "game"], observed=True).first()
    gx, gy = study.design.goal
    dx, dy = (first["x"] - gx).to_numpy(), (first["y"] - gy).to_numpy()
    vy = first["vy"].to_numpy()
    q = [0.05, 0.25, 0.5, 0.75, 0.95]
    print(f"{name}: {len(dy)} games")
    print(f"  |x0 - goal_x| quantiles {q}: {np.round(np.quantile(np.abs(dx), q), 3)}")
    print(f"  |y0 - goal_y| quantiles {q}: {np.round(np.quantile(np.abs(dy), q), 3)}")
    hist = np.histogram(np.abs(dy), bins=np.arange(0, 0.11, 0.01))[0]
    print(f"  |y0 - goal_y| per 1 cm from 0 to 10 cm: {hist}")
    toward = np.mean((np.abs(vy) > 0.005) & (np.sign(vy) == np.sign(-dy)))
    print(f"  |vy0| quartiles {np.round(np.quantile(np.abs(vy), [0.25, 0.5, 0.75]), 3)} m/s; "
          f"already moving toward the goal line in {toward:.2f} of the games")


def main() -> None:
    from conftest import write_real_study_toml

    with tempfile.TemporaryDirectory() as tmp:
        for study in ("main", "followup"):
            describe(f"real {study}", load_study(write_real_study_toml(Path(tmp) / study, study,
                                                                       _shared())))
    for path in sys.argv[1:]:
        describe(f"simulated {Path(path).name}", load_study(path))


if __name__ == "__main__":
    main()
