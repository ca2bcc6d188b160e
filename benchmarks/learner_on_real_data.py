"""The simulator's learner trained on the real participants' own training games.

Issue 21, deliver 3: the simulated no-transfer agents of ``thesis-followup`` learn the task
faster than the real ones. This separates the learner from the data it learns from. For every
real follow-up participant, the transitions of its real training games (``rl_data.csv``) fill
the replay buffer block by block, exactly as the original game stored them (state before the
decision, the executed action, -1 per step and +10 on a win, terminal on a win and on a
time-out); after each block the simulator's discrete SAC (the preset's settings: ReLU, 0.4
nats, 14,000 updates per session) trains on everything stored so far, from several random
initialisations. Each learned policy is then read on the states of the real test block that
followed that session, beside the real agent's own actions on those states:

* ``drive``: how goal-directed the agent is away from the goal. On the test-block states more
  than 2 cm from the goal's x and slower than 0.05 m/s on x, the mean of P(accelerate toward
  the goal's x) - P(accelerate away). A uniformly random agent gives 0, one that always heads
  for the goal 1; for the real agent the share of its actual actions is used.
* ``at_x_wall``: the share of test-block steps with the EE within 5 mm of an x wall (real only:
  the learned policies are not played here).

If the learner trained on a real participant's data heads for the goal much more than that
participant's real agent did, the misfit is in the learner or its training loop; if it is as
aimless as the real agent, the data (what the team played) explains it.

Usage (from the repository root; needs ../shared/data/roboskel-hrc)::

    PYTHONPATH=$PWD python benchmarks/learner_on_real_data.py [--inits 3] [--updates 14000]
        [--participants AXG,LXG,MXB,SXB] [--simulated STUDY]

``--study STUDY --group NoTL`` does the same with the participants of that group of any study
folder (a simulated study): the learner trained on the simulated teams' training games beside
the simulated agents' own actions, the same comparison with the simulator's own data. Columns
``team_*`` describe the agent that played (real, or simulated).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

FOLLOWUP_RUNS = {
    "AXG": "98K_every10_uniform_200ms_phase2AXG_no_TL_1",
    "LXG": "98K_every10_uniform_200ms_phase2LXG_no_TL_1",
    "MXB": "98K_every10_uniform_200ms_phase2MXB_no_TL_1",
    "SXB": "98K_every10_uniform_200ms_phase2SXB_no_TL_1",
    "AXF": "98K_every10_uniform_200ms_phase2AXF_LfD_TL_1",
    "NXB": "98K_every10_uniform_200ms_phase2NXB_LfD_TL_1",
}
"""Real follow-up runs (the No-TL group, and two TL runs for contrast)."""
STATE = ["ee_pos_x_prev", "ee_pos_y_prev", "ee_vel_x_prev", "ee_vel_y_prev"]
NEXT = ["ee_pos_x_next", "ee_pos_y_next", "ee_vel_x_next", "ee_vel_y_next"]
GOAL_X = -0.265
X_RANGE = (-0.356, -0.174)


def _games(run: Path, phase: str) -> list[pd.DataFrame]:
    """The step rows of each game of ``phase`` ('train' or 'test'), terminator rows dropped,
    with the game's outcome in column ``won``."""
    games = pd.read_csv(run / "data" / ("data.csv" if phase == "train" else "test_data.csv"))
    steps = pd.read_csv(run / "data" / ("rl_data.csv" if phase == "train" else "rl_test_data.csv"))
    out, row = [], 0
    for rewards, n in zip(games["Rewards"], games["Episodes Duration in Timesteps"],
                          strict=True):
        n = int(n)
        out.append(steps.iloc[row: row + n].assign(won=rewards != -150))
        row += n + 1
    if row != len(steps):
        raise SystemExit(f"{run}: the games' step counts do not add up to the step rows")
    return out


def study_games(folder: Path, group: str) -> tuple[dict[str, list[pd.DataFrame]],
                                                   dict[str, list[pd.DataFrame]]]:
    """Per participant of ``group`` of a study folder, its training and test games as
    :func:`_games` gives them (columns STATE, NEXT, ``agent_action``, ``won``). A step's next
    state is the next step's state (the simulator logs no jitter); the last step's velocity is
    not logged, which does not matter: its transition is terminal."""
    from hrcstats import load_study

    study = load_study(folder, surveys="lazy")
    won = {(str(r.participant), r.phase, int(r.game)): r.outcome == "win"
           for r in study.games.itertuples()}
    train: dict[str, list[pd.DataFrame]] = {}
    test: dict[str, list[pd.DataFrame]] = {}
    steps = study.steps[study.steps["group"] == group]
    for (pid, phase, game), g in steps.groupby(["participant", "phase", "game"], observed=True):
        g = g.sort_values("step")
        state = g[["x", "y", "vx", "vy"]].to_numpy(float)
        nxt = np.vstack([state[1:], [[g["x_next"].iloc[-1], g["y_next"].iloc[-1], 0.0, 0.0]]])
        frame = pd.DataFrame(np.hstack([state, nxt]), columns=STATE + NEXT).assign(
            agent_action=g["agent_action"].to_numpy(int), won=won[(str(pid), phase, int(game))])
        (train if phase == "train" else test).setdefault(str(pid), []).append(frame)
    return train, test


def transitions(game: pd.DataFrame) -> dict[str, np.ndarray]:
    """What the original game stored for one training game: (s, a, r, s', done), the last
    transition terminal (a win, +10, or a time-out)."""
    n = len(game)
    reward = np.full(n, -1.0)
    done = np.zeros(n)
    done[-1] = 1.0
    if bool(game["won"].iloc[0]):
        reward[-1] = 10.0
    return {"obs": game[STATE].to_numpy(float), "action": game["agent_action"].to_numpy(int),
            "reward": reward, "next_obs": game[NEXT].to_numpy(float), "done": done}


def drive(obs: np.ndarray, probs: np.ndarray) -> float:
    """Mean P(toward the goal's x) - P(away) over the states of ``obs`` more than 2 cm from
    the goal's x and slower than 0.05 m/s on x (NaN when there are none)."""
    dx = obs[:, 0] - GOAL_X
    keep = (np.abs(dx) > 0.02) & (np.abs(obs[:, 2]) < 0.05)
    if not keep.any():
        return float("nan")
    toward = np.where(dx[keep] < 0, 1, 2)  # action 1 is +0.2 m/s^2, action 2 is -0.2
    away = 3 - toward
    p = probs[keep]
    rows = np.arange(len(p))
    return float(np.mean(p[rows, toward] - p[rows, away]))


def one_hot(actions: np.ndarray) -> np.ndarray:
    out = np.zeros((len(actions), 3))
    out[np.arange(len(actions)), actions.astype(int)] = 1.0
    return out


def at_wall(x: np.ndarray) -> float:
    return float(np.mean((x < X_RANGE[0] + 0.005) | (x > X_RANGE[1] - 0.005)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inits", type=int, default=3, help="random initialisations per participant")
    ap.add_argument("--updates", type=int, default=14000)
    ap.add_argument("--participants", default="AXG,LXG,MXB,SXB")
    ap.add_argument("--study", type=Path, default=None,
                    help="train on this study folder's participants instead of the real ones")
    ap.add_argument("--group", default="NoTL", help="the group of --study")
    args = ap.parse_args()
    import torch
    from calibration import _shared

    from simstudy.config import preset
    from simstudy.sac import DiscreteSAC

    torch.set_num_threads(1)
    if args.study is None:
        names = args.participants.split(",")
        runs = {p: _shared() / "games_info" / FOLLOWUP_RUNS[p] for p in names}
        train = {p: _games(r, "train") for p, r in runs.items()}
        test = {p: _games(r, "test") for p, r in runs.items()}
        source = "real"
    else:
        train, test = study_games(args.study, args.group)
        names = sorted(train)
        source = f"simulated ({args.study}, group {args.group})"
    cfg = preset("thesis-followup").sac
    n = len(names) * args.inits
    rngs = [np.random.default_rng(np.random.SeedSequence([2026, k])) for k in range(n)]
    model = DiscreteSAC(n, cfg, rngs)
    owner = [names[k // args.inits] for k in range(n)]
    commit = os.popen(f"git -C {REPO} rev-parse --short HEAD").read().strip()
    print(f"# {' '.join(sys.argv)}  (commit {commit})")
    print(f"# the simulator's DiscreteSAC ({cfg.activation}, target entropy "
          f"{cfg.entropy_target:.2f} nats, {args.updates} updates per session), {args.inits} "
          f"initialisations per participant, trained on that participant's {source} training games")
    rows = []
    t0 = time.perf_counter()
    for session in range(1, 8):
        for k in range(n):
            for game in train[owner[k]][10 * (session - 1): 10 * session]:
                tr = transitions(game)
                agents = np.array([k])
                for i in range(len(tr["action"])):
                    model.buffer.add(agents, tr["obs"][i][None], tr["action"][i: i + 1],
                                     tr["reward"][i: i + 1], tr["next_obs"][i][None],
                                     tr["done"][i: i + 1])
        stats = model.train(args.updates)
        block = session + 1  # the test block after this session
        for p in names:
            games = test[p][10 * (block - 1): 10 * block]
            steps = pd.concat(games)
            obs = steps[STATE].to_numpy(float)
            played = drive(obs, one_hot(steps["agent_action"].to_numpy()))
            learned = []
            for k in [k for k in range(n) if owner[k] == p]:
                pol = model.policy(k)
                learned.append(drive(obs, pol.probabilities(obs)))
            score = float(np.mean([150 + (11 - len(g) if g["won"].iloc[0] else -150)
                                   for g in games]))
            rows.append({"participant": p, "block": block, "team_score": score,
                         "team_at_x_wall": at_wall(obs[:, 0]), "team_drive": played,
                         "learned_drive_mean": float(np.mean(learned)),
                         "learned_drive_min": float(np.min(learned)),
                         "learned_drive_max": float(np.max(learned)),
                         "alpha_mean": float(np.mean(
                             stats.alpha[[k for k in range(n) if owner[k] == p]]))})
        print(f"# session {session} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    table = pd.DataFrame(rows)
    pd.set_option("display.width", 200)
    for p in names:
        print(f"\n{p}")
        print(table[table.participant == p].drop(columns="participant").set_index("block")
              .round(3).to_string())


if __name__ == "__main__":
    main()
