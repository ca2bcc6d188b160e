"""The simulated participants alone: their scores with a uniformly random and a trained partner.

Plays the simulated population (30 participants drawn as a study draws them, seed 5) at chosen
practice blocks, 100 games each from the same starts, with two agents on the agent's axis: a
uniformly random one and a trained policy (``--policy``, e.g. a simulated study's
``policies/expert.npz``). Prints the population's median per-game score for every variant of the
participants' anticipation (``ControllerParams.anticipation_onset``; ``none``: no forward model),
beside the real references the variants are judged by:

* the real baselines (the first test block, played with a uniformly random agent): medians 0-6
  points per game in the four real groups (main study No TL 6.2, TL 17.0 in its first block,
  follow-up No TL 0.0, TL 5.4);
* the real follow-up TL group in its last test blocks, with agents that learnt from the expert:
  142-149 (its four participants' block means in blocks 6-8).

Practice blocks count every block played (familiarisation 1, baseline 2, then training and test
blocks alternate): test block k of a study is practice block 2k.

Usage::

    PYTHONPATH=$PWD python benchmarks/human_model.py --policy STUDY/policies/expert.npz
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from simstudy.game import GameConfig, KinematicBackend, TeamGame
from simstudy.humans import ControllerParams, HumanTeam, sample_profiles
from simstudy.policy import Policy

BLOCKS = {"random": (2, 4, 16), "trained": (3, 4, 8, 16)}
"""Practice blocks played with each partner (2 = the baseline, 16 = the follow-up's last test
block)."""


def population_scores(policy: Policy, params: ControllerParams, block: int, *,
                      participants: int = 30, games: int = 100, seed: int = 0) -> np.ndarray:
    """Mean score per game of each simulated participant at practice block ``block``."""
    cfg = GameConfig()
    profiles = sample_profiles(participants, np.random.default_rng(5))
    n = participants * games
    slots = np.arange(n)
    starts = cfg.sample_start(np.random.default_rng(seed), games)
    game = TeamGame(n, KinematicBackend(n, cfg), cfg)
    game.backend.place(slots, np.tile(starts, (participants, 1)))
    humans = HumanTeam([p for p in profiles for _ in range(games)], cfg.goal[1],
                       cfg.human_acceleration, params)
    humans.set_block(slots, np.full(n, block))
    humans.start_game(slots, game.observe(slots))
    rngs = [np.random.default_rng([seed, 1, s % games]) for s in slots]
    agent_rng = np.random.default_rng([seed, 2])
    score = np.zeros(n)
    active = slots
    while len(active):
        obs = game.observe(active)
        _, acc, switch = humans.act(active, obs, rngs)
        action = policy.sample(obs, agent_rng.random(len(active)))
        res = game.step(active, action, acc, switch)
        won = active[res.won]
        score[won] = 161 - res.step[res.won]
        active = active[~res.done]
    return score.reshape(participants, games).mean(axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True, help="a trained policy (.npz)")
    ap.add_argument("--onsets", default="none,1,2,3", help="anticipation onsets to compare")
    args = ap.parse_args()
    trained = Policy.load(args.policy)
    uniform = replace(trained, layers=tuple((w * 0, b * 0) for w, b in trained.layers))
    print("median per-game score of 30 simulated participants (100 games each, kinematic)")
    for onset in args.onsets.split(","):
        params = ControllerParams(anticipation_onset=1e9 if onset == "none" else float(onset))
        cells = []
        for name, policy in (("random", uniform), ("trained", trained)):
            for block in BLOCKS[name]:
                med = float(np.median(population_scores(policy, params, block)))
                cells.append(f"{name} b{block} {med:5.1f}")
        print(f"onset {onset:>4}: " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
