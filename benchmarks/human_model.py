"""The simulated participants alone: their play with a uniformly random and a trained partner.

Plays the simulated population (30 participants drawn as a study draws them, seed 5) at chosen
practice blocks, 100 games each from the same starts, and the expert profile (1,000 games), with
two agents on the agent's axis: a uniformly random one and a trained policy (``--policy``, e.g.
a simulated study's ``policies/expert.npz``). For every variant of the participants' anticipation
(``ControllerParams.anticipation_onset``; ``none``: no forward model) it prints, per partner and
block, the median per-participant mean score and the human side of the play: the command-switch
rate per step, the share of steps with a non-zero command, the mean |vy| (m/s) and the median
steps of a won game, beside the real references the settings are judged by:

* the real baselines (the first test block, played with a uniformly random agent): score medians
  0-17 in the four real groups (main study No TL 6.2, TL 17.0, follow-up No TL 0.0, TL 5.4);
  switch rate 0.16-0.22, non-zero 0.84-0.96, |vy| 0.036-0.049;
* the real follow-up TL group in its last test blocks, with agents that learnt from the expert:
  scores 142-149 (its four participants' block means in blocks 6-8), switch rate 0.20-0.26,
  non-zero 0.99-1.0, |vy| 0.034-0.036, 12-16 steps per won game;
* the real expert runs: baselines with a random agent median 41.8 (0-71), switch rate 0.16-0.29,
  non-zero 0.95-1.0, |vy| 0.021-0.037 in every block.

Practice blocks count every block played (familiarisation 1, baseline 2, then training and test
blocks alternate): test block k of a study is practice block 2k.

Usage::

    PYTHONPATH=$PWD python benchmarks/human_model.py --policy STUDY/policies/expert.npz
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace

import numpy as np

from simstudy.game import GameConfig, KinematicBackend, TeamGame
from simstudy.humans import EXPERT, ControllerParams, HumanProfile, HumanTeam, sample_profiles
from simstudy.policy import Policy

BLOCKS = {"random": (2, 4, 16), "trained": (3, 4, 8, 16)}
"""Practice blocks played with each partner (2 = the baseline, 16 = the follow-up's last test
block)."""


@dataclass(frozen=True)
class Play:
    """What a population's games show."""

    scores: np.ndarray
    """mean score per game of each participant"""
    switch_rate: float
    nonzero: float
    mean_abs_vy: float
    median_steps_win: float

    def cell(self) -> str:
        return (f"{np.median(self.scores):5.1f} sw {self.switch_rate:.2f} nz {self.nonzero:.2f} "
                f"vy {self.mean_abs_vy:.3f} st {self.median_steps_win:3.0f}")


def play(policy: Policy, params: ControllerParams, block: int, profiles: list[HumanProfile], *,
         games: int = 100, seed: int = 0) -> Play:
    """``games`` games of every participant in ``profiles`` at practice block ``block``, all
    from the same starts. The human-side measures skip each game's first step (the key is still
    released), as ``benchmarks/calibration.py`` does for the logs."""
    cfg = GameConfig()
    n = len(profiles) * games
    slots = np.arange(n)
    starts = cfg.sample_start(np.random.default_rng(seed), games)
    game = TeamGame(n, KinematicBackend(n, cfg), cfg)
    game.backend.place(slots, np.tile(starts, (len(profiles), 1)))
    humans = HumanTeam([p for p in profiles for _ in range(games)], cfg.goal[1],
                       cfg.human_acceleration, params)
    humans.set_block(slots, np.full(n, block))
    humans.start_game(slots, game.observe(slots))
    rngs = [np.random.default_rng([seed, 1, s % games]) for s in slots]
    agent_rng = np.random.default_rng([seed, 2])
    score = np.zeros(n)
    steps_win = []
    previous = np.zeros(n, np.int64)
    switches = nonzero = counted = 0
    speed = 0.0
    active = slots
    first = True
    while len(active):
        obs = game.observe(active)
        key, acc, switch = humans.act(active, obs, rngs)
        if not first:
            switches += int((key != previous[active]).sum())
            nonzero += int((key != 0).sum())
            counted += len(active)
            speed += float(np.abs(obs[:, 3]).sum())
        first = False
        previous[active] = key
        action = policy.sample(obs, agent_rng.random(len(active)))
        res = game.step(active, action, acc, switch)
        won = active[res.won]
        score[won] = 161 - res.step[res.won]
        steps_win.extend(res.step[res.won].tolist())
        active = active[~res.done]
    return Play(score.reshape(len(profiles), games).mean(axis=1), switches / counted,
                nonzero / counted, speed / counted,
                float(np.median(steps_win)) if steps_win else float("nan"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True, help="a trained policy (.npz)")
    ap.add_argument("--onsets", default="none,3", help="anticipation onsets to compare")
    args = ap.parse_args()
    trained = Policy.load(args.policy)
    uniform = replace(trained, layers=tuple((w * 0, b * 0) for w, b in trained.layers))
    population = sample_profiles(30, np.random.default_rng(5))
    print("score: median per-game score of 30 simulated participants (100 games each, "
          "kinematic); sw: switch rate, nz: non-zero commands, vy: mean |vy| (m/s), st: median "
          "steps of a won game")
    for onset in args.onsets.split(","):
        params = ControllerParams(anticipation_onset=1e9 if onset == "none" else float(onset))
        print(f"onset {onset}:")
        for name, policy in (("random", uniform), ("trained", trained)):
            for block in BLOCKS[name]:
                print(f"  {name:7} b{block:<2} {play(policy, params, block, population).cell()}",
                      flush=True)
    for name, policy in (("random", uniform), ("trained", trained)):
        expert = play(policy, ControllerParams(), 2, [EXPERT] * 10)
        print(f"expert with a {name} agent: {expert.cell()}", flush=True)


if __name__ == "__main__":
    main()
