"""Every input of simstudy validated where it enters (issue 22): the game configuration, policy
files, simulation.json, checkpoints, evaluate's inputs, participant ids, the CLI's bounds."""

from __future__ import annotations

from dataclasses import replace

import pytest

from simstudy.config import check_game
from simstudy.errors import SimStudyError
from simstudy.game import GameConfig


@pytest.mark.parametrize(("change", "message"), [
    ({"x_range": (-0.174, -0.356)}, "x_range must be (low, high) with low < high"),
    ({"goal": (0.5, 0.251)}, "outside the box"),
    ({"start_offset": 0.5}, "leave the box"),
    ({"max_velocity": "0.2"}, "max_velocity must be a finite number, got '0.2'"),
    ({"goal_distance": float("nan")}, "goal_distance must be a finite number"),
    ({"max_steps": 1.5}, "max_steps must be a whole number"),
    ({"max_steps": 0}, "max_steps must be > 0"),
    ({"max_steps": 10**9}, "max_steps must be at most"),
    ({"y_range": (0.1,)}, "y_range must be 2 finite numbers"),
    ({"start_mode": "random"}, "start_mode must be one of"),
    ({"agent_delay_cycles": 25}, "less than cycles_per_step"),
    ({"stop_holdoff_cycles": -1}, "must be >= 0"),
])
def test_a_game_that_cannot_be_played_is_refused_naming_the_setting(change, message):
    with pytest.raises(SimStudyError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_game(replace(GameConfig(), **change))


def test_the_presets_games_are_valid():
    from simstudy.config import PRESETS, check

    for cfg in PRESETS.values():
        check(cfg)
