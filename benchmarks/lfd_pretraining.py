"""Does the LfD agent need its pre-training? The first test block after offline session 1.

Runs ``thesis-followup`` (kinematic backend) up to the test games of batch 1 (familiarisation,
baseline, 10 training games with a uniformly random agent, one offline session of 14,000 updates
with 80 % demonstrations, 10 test games) twice from the same seed, the LfD agents pre-trained on
the demonstrations (``LfDConfig(pretrain="shared")``, the thesis's text) and not
(``"none"``), and prints every participant's block mean score and share of test steps at an x
wall (within 5 mm, :func:`calibration.at_x_wall`). The real follow-up's block 2 for comparison:
TL block means 15.3-113.0 (median 83.7) with 2 % of the steps at an x wall, No TL 0.0-42.6 with
66 % (``benchmarks/calibration.py``).

Usage (from the repository root; about 5 min per variant on one core)::

    PYTHONPATH=$PWD python benchmarks/lfd_pretraining.py [--seed 1] [--participants 8]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from calibration import at_x_wall

from simstudy.config import StudyConfig, preset
from simstudy.game import TeamGame
from simstudy.protocol import participants_session, start_torch
from simstudy.session import familiarisation_game, make_backend, stages
from simstudy.transfer import prepare_transfer


def first_test_block(cfg: StudyConfig, seed: int) -> list[tuple[str, float, float]]:
    """(group, block mean score, share of steps at an x wall) of every participant in the test
    block after offline session 1."""
    start_torch(cfg, seed)
    kit = prepare_transfer(cfg, seed)
    run = participants_session(cfg, seed, kit, train_processes=1)
    assert kit is not None
    kit.equip(run)
    backend = make_backend(cfg, cfg.participants)
    game = TeamGame(cfg.participants, backend, cfg.game)
    fam = familiarisation_game(cfg, cfg.participants, backend)
    for kind, b in stages(cfg)[:2]:
        run.run_stage(kind, b, game, fam)
    out = []
    for i in range(cfg.participants):
        games = [k for k, g in enumerate(run.records.games[i])
                 if g["phase"] == "test" and g["block"] == 2]
        score = np.mean([run.records.games[i][k]["reward_sum"] + 150 for k in games])
        x = np.concatenate([run.records.steps[i][k][:, 0] for k in games])
        wall = np.mean(at_x_wall(x, cfg.game.x_range))
        out.append((run.records.groups[i], float(score), float(wall)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--participants", type=int, default=8)
    args = ap.parse_args()
    base = preset("thesis-followup", participants=args.participants, backend="kinematic")
    print(f"thesis-followup, kinematic, {args.participants} participants, seed {args.seed}: "
          "the test block after offline session 1")
    for pretrain in ("shared", "none"):
        conds = tuple(replace(c, lfd=replace(c.lfd, pretrain=pretrain)) for c in base.conditions)
        rows = first_test_block(replace(base, conditions=conds), args.seed)
        print(f"\nLfD pretrain={pretrain!r}")
        for group in dict.fromkeys(g for g, _, _ in rows):
            scores = [s for g, s, _ in rows if g == group]
            walls = [w for g, _, w in rows if g == group]
            print(f"  {group:5s} block means {', '.join(f'{s:5.1f}' for s in scores)} "
                  f"(median {np.median(scores):5.1f}); at an x wall "
                  f"{', '.join(f'{w:.2f}' for w in walls)}")


if __name__ == "__main__":
    main()
