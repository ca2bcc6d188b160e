"""Where the games start: the first logged state of every game, real logs against simulated
studies.

For the real studies (main and follow-up) and any simulated study folders given, the quantiles
of the start's distance from the goal on each axis (|x0 - goal_x| on the agent's, |y0 - goal_y|
on the human's), a histogram of |y0 - goal_y| in 1 cm bins, and the human's velocity at the first
logged step (its size, and the share of games in which it already points to the goal line).
``GameConfig.start_mode = "edges"`` draws y0 uniformly within ``start_offset`` of the goal; the
real first states are further from the goal line, and the human is often already moving.

``--fit`` fits :attr:`simstudy.game.GameConfig.countdown` (the decisions the human plays before
the first logged one) to the real first states of both studies together: for every countdown
length D = 0 .. 16 it plays the countdown of many simulated participants (the population, every
practice block equally often, from the corners) and takes the joint histogram of |y0 - goal_y| (5 mm
bins up to 7.5 cm, then one) and the velocity toward the goal line (5 bins); the countdown is
none with probability p0, else uniform on 1 .. K decisions, with (p0, K) the least-squares fit of
the real histogram by the mixture of those of D = 0 .. 16 (p0 in steps of 0.01, K = 1 .. 16).
It then prints the fitted start states beside the real ones.

Usage (from the repository root)::

    PYTHONPATH=$PWD python benchmarks/starts.py [--fit] [SIM_STUDY ...]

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
from simstudy.game import GameConfig, KinematicBackend, TeamGame
from simstudy.humans import HumanTeam, sample_profiles


def first_states(study: Study) -> np.ndarray:
    """``(x0 - goal_x, y0 - goal_y, vx0, vy0)`` of every game's first logged step."""
    s = study.steps.sort_values(["participant", "phase", "game", "step"])
    first = s.groupby(["participant", "phase", "game"], observed=True).first()
    gx, gy = study.design.goal
    return np.column_stack([first["x"] - gx, first["y"] - gy, first["vx"], first["vy"]])


def describe(name: str, states: np.ndarray) -> None:
    dx, dy, vy = states[:, 0], states[:, 1], states[:, 3]
    q = [0.05, 0.25, 0.5, 0.75, 0.95]
    print(f"{name}: {len(dy)} games")
    print(f"  |x0 - goal_x| quantiles {q}: {np.round(np.quantile(np.abs(dx), q), 3)}")
    print(f"  |y0 - goal_y| quantiles {q}: {np.round(np.quantile(np.abs(dy), q), 3)}")
    hist = np.histogram(np.abs(dy), bins=np.arange(0, 0.11, 0.01))[0]
    print(f"  |y0 - goal_y| per 1 cm from 0 to 10 cm: {hist}")
    toward = np.mean((np.abs(vy) > 0.005) & (np.sign(vy) == np.sign(-dy)))
    print(f"  |vy0| quartiles {np.round(np.quantile(np.abs(vy), [0.25, 0.5, 0.75]), 3)} m/s; "
          f"already moving toward the goal line in {toward:.2f} of the games")
    speed = -np.sign(dy) * vy
    print(f"  velocity toward the goal line, quantiles {q}: {np.round(np.quantile(speed, q), 3)}")


def simulated_first_states(game: GameConfig, countdown: int, n: int, seed: int) -> np.ndarray:
    """First logged states of ``n`` games of the simulated population (kinematic backend,
    practice blocks 1-8 equally often) after ``countdown`` decisions of the human alone."""
    rng = np.random.default_rng(seed)
    profiles = sample_profiles(n, rng)
    humans = HumanTeam(profiles, game.goal[1], game.human_acceleration)
    slots = np.arange(n)
    humans.set_block(slots, rng.integers(1, 9, size=n))
    team = TeamGame(n, KinematicBackend(n, game), game)
    rngs = [np.random.default_rng([seed, i]) for i in range(n)]
    team.reset(slots, rngs)
    humans.start_game(slots, team.observe(slots))
    for _ in range(countdown):
        _, acc, switch = humans.act(slots, team.observe(slots), rngs)
        team.countdown(slots, acc, switch)
    obs = team.observe(slots)
    return np.column_stack([obs[:, 0] - game.goal[0], obs[:, 1] - game.goal[1], obs[:, 2],
                            obs[:, 3]])


DISTANCE_BINS = np.array([*np.arange(0.0, 0.0751, 0.005), 1.0])
"""|y0 - goal_y| bins of the fit (m): 5 mm up to 7.5 cm, then one bin for the starts that have
not moved (the real corners lie 7.9-8.1 cm from the goal line)"""
SPEED_BINS = np.array([-1.0, 0.01, 0.03, 0.05, 0.07, 1.0])
"""bins of the velocity toward the goal line at the first step (m/s)"""


def _histogram(states: np.ndarray) -> np.ndarray:
    dy, vy = states[:, 1], states[:, 3]
    h = np.histogram2d(np.abs(dy), -np.sign(dy) * vy, bins=[DISTANCE_BINS, SPEED_BINS])[0]
    return h.ravel() / len(states)


def fit_countdown(real: np.ndarray, longest: int = 16, n: int = 4000) -> np.ndarray:
    """NNLS weights of countdown lengths 0 .. ``longest`` fitted to the real joint histogram of
    |y0 - goal_y| and the velocity toward the goal line at the first step
    (:data:`DISTANCE_BINS` x :data:`SPEED_BINS`), normalised to probabilities."""
    game = GameConfig(start_mode="corners")
    target = _histogram(real)
    columns = [_histogram(simulated_first_states(game, d, n, 100 + d))
               for d in range(longest + 1)]
    basis = np.column_stack(columns)
    best: tuple[float, np.ndarray] | None = None
    for still in np.arange(0.0, 0.61, 0.01):
        for k in range(1, longest + 1):
            w = np.zeros(longest + 1)
            w[0], w[1 : k + 1] = still, (1.0 - still) / k
            err = float(np.sum((basis @ w - target) ** 2))
            if best is None or err < best[0]:
                best = (err, w[: k + 1])
    assert best is not None
    return best[1]


def main() -> None:
    from conftest import write_real_study_toml

    args = sys.argv[1:]
    fit = "--fit" in args
    real = []
    with tempfile.TemporaryDirectory() as tmp:
        for study in ("main", "followup"):
            states = first_states(load_study(write_real_study_toml(Path(tmp) / study, study,
                                                                   _shared())))
            describe(f"real {study}", states)
            real.append(states)
    if fit:
        weights = fit_countdown(np.concatenate(real))
        print(f"fitted countdown (P of 0, 1, 2, ... decisions): {np.round(weights, 3).tolist()}")
        game = GameConfig(start_mode="corners", countdown=tuple(np.round(weights, 3)))
        rng = np.random.default_rng(7)
        draws = rng.choice(len(weights), size=4000, p=weights / weights.sum())
        sim = np.concatenate([simulated_first_states(game, int(d), int((draws == d).sum()),
                                                     200 + int(d))
                              for d in np.unique(draws)])
        describe("simulated with the fitted countdown (population, kinematic)", sim)
    for path in (a for a in args if a != "--fit"):
        describe(f"simulated {Path(path).name}", first_states(load_study(path)))


if __name__ == "__main__":
    main()
