"""Simulated participants: learning curve, latched keys, the expert profile."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from simstudy.game import GameConfig, KinematicBackend, TeamGame
from simstudy.humans import EXPERT, ControllerParams, HumanProfile, HumanTeam, sample_profiles


def test_skill_is_an_exponential_approach_to_the_asymptote():
    p = HumanProfile(skill0=0.2, skill_inf=0.8, rate=0.5)
    s = np.array([p.skill(b) for b in range(1, 30)])
    assert s[0] == pytest.approx(0.2)
    np.testing.assert_allclose(0.8 - s, 0.6 * np.exp(-0.5 * np.arange(29)), atol=1e-12)
    assert EXPERT.skill(1) == EXPERT.skill(10) == 0.9 and EXPERT.delay_steps == 0


def test_population_is_reproducible_and_plausible():
    a = sample_profiles(50, np.random.default_rng(1))
    b = sample_profiles(50, np.random.default_rng(1))
    assert a == b
    assert all(0 < p.skill0 <= p.skill_inf <= 1 for p in a)
    assert {p.delay_steps for p in a} == {1, 2}


def _familiarisation_wins(profile: HumanProfile, games: int = 6) -> float:
    cfg = replace(GameConfig(), start_mode="human-axis", max_steps=100)
    n = games
    game = TeamGame(n, KinematicBackend(n, cfg), cfg)
    humans = HumanTeam([profile] * n, cfg.goal[1], cfg.human_acceleration)
    rngs = [np.random.default_rng(i) for i in range(n)]
    slots = np.arange(n)
    game.reset(slots, rngs)
    humans.start_game(slots, game.observe(slots))
    won = np.zeros(n, bool)
    alive = np.ones(n, bool)
    keys = set()
    for _ in range(cfg.max_steps):
        s = np.flatnonzero(alive)
        if not len(s):
            break
        before = humans.key[s].copy()
        key, acc, switch = humans.act(s, game.observe(s), rngs)
        keys |= set(key.tolist())
        np.testing.assert_allclose(np.abs(acc), np.abs(key) * 0.1)
        assert ((switch >= 0) & (switch < 25)).all() and (switch[key == before] == 0).all()
        res = game.step(s, np.zeros(len(s), np.int64), acc, switch)
        won[s[res.won]] = True
        alive[s[res.done]] = False
    assert keys <= {-1, 0, 1}
    return won.mean()


def test_expert_steers_the_human_axis_to_the_goal():
    assert _familiarisation_wins(EXPERT) >= 0.8


def test_forward_model_carries_the_delayed_state_through_the_keys_pressed_since():
    team = HumanTeam([HumanProfile(delay_steps=2)] * 3, 0.25, 0.1)
    y, vy = np.array([0.20, 0.20, 0.20]), np.array([0.0, 0.01, -0.02])
    keys = np.array([[1, 1], [0, -1], [1, 0]])  # newest first: key of t-1, key of t-2
    delay = np.array([2, 2, 1])
    full_y, full_vy = team._anticipate(y, vy, keys, delay, np.ones(3))
    # by hand: each 0.2 s interval adds a * 0.2 to v and the interval's mean speed * 0.2 to y
    v1 = 0.0 + 0.1 * 0.2
    expect_y0 = 0.20 + 0.1 * (0.0 + v1) + 0.1 * (v1 + v1 + 0.02)
    v_b = 0.01 - 0.02
    expect_y1 = 0.20 + 0.1 * (0.01 + v_b) + 0.1 * (v_b + v_b)
    expect_y2 = 0.20 + 0.1 * (-0.02 + 0.0)  # delay 1: only the newest key (+1)
    np.testing.assert_allclose(full_y, [expect_y0, expect_y1, expect_y2], atol=1e-15)
    np.testing.assert_allclose(full_vy, [0.04, v_b, 0.0], atol=1e-15)
    half_y, half_vy = team._anticipate(y, vy, keys, delay, np.full(3, 0.5))
    np.testing.assert_allclose(half_y, y + 0.5 * (full_y - y), atol=1e-15)
    np.testing.assert_allclose(half_vy, vy + 0.5 * (full_vy - vy), atol=1e-15)
    none_y, none_vy = team._anticipate(y, vy, keys, np.zeros(3, np.int64), np.ones(3))
    assert (none_y == y).all() and (none_vy == vy).all()


def _mean_steps(profile: HumanProfile, params: ControllerParams | None = None,
                games: int = 40) -> float:
    """Mean steps to the goal of human-only games (the agent's axis starts at the goal)."""
    cfg = replace(GameConfig(), start_mode="human-axis")
    game = TeamGame(games, KinematicBackend(games, cfg), cfg)
    humans = HumanTeam([profile] * games, cfg.goal[1], cfg.human_acceleration, params)
    rngs = [np.random.default_rng(i) for i in range(games)]
    slots = np.arange(games)
    game.reset(slots, rngs)
    humans.set_block(slots, np.full(games, 12))
    humans.start_game(slots, game.observe(slots))
    steps = np.full(games, cfg.max_steps)
    alive = slots
    while len(alive):
        _, acc, switch = humans.act(alive, game.observe(alive), rngs)
        res = game.step(alive, np.zeros(len(alive), np.int64), acc, switch)
        steps[alive[res.done]] = res.step[res.done]
        alive = alive[~res.done]
    return float(steps.mean())


def test_a_practised_participant_with_a_long_delay_settles_on_the_goal_line():
    # without anticipation the 0.4 s delay keeps a practised participant circling the goal
    # line; with it (learning done: the whole delay compensated) the participant settles nearly
    # as fast as with no delay. Full speed (no pace drop) so that the delay is what differs.
    # Measured: 15.2 mean steps, 101.0 without anticipation, 14.9 with no delay.
    practised = HumanProfile(skill0=0.7, skill_inf=0.7, rate=1.0, delay_steps=2)
    assert practised.progress(12) ** 3 > 0.9999
    lead = ControllerParams(pace_drop=0.0)
    no_lead = ControllerParams(pace_drop=0.0, anticipation_onset=1e9)  # progress < 1: none
    with_lead = _mean_steps(practised, lead)
    assert with_lead < 0.2 * _mean_steps(practised, no_lead)
    assert with_lead < 1.2 * _mean_steps(replace(practised, delay_steps=0), lead)


def test_anticipation_grows_with_practice():
    profile = HumanProfile(skill0=0.2, skill_inf=0.8, rate=0.35, delay_steps=1)
    team = HumanTeam([profile] * 3, 0.25, 0.1)
    team.set_block(np.arange(3), np.array([1, 2, 16]))
    np.testing.assert_allclose(team.lead, [profile.progress(b) ** 3 for b in (1, 2, 16)])
    assert team.lead[0] == 0.0 and team.lead[1] < 0.03 and team.lead[2] > 0.98


def test_a_noisy_press_is_a_direction_key_and_the_zero_key_is_rare():
    # real participants hold a direction key in 95-100 % of the follow-up's test steps; the
    # "noisy pilot" presses a wrong direction, not the 0 key
    profile = HumanProfile(skill0=0.5, skill_inf=0.5, rate=0.0, delay_steps=1)
    noisy = HumanTeam([profile] * 200, 0.25, 0.1, ControllerParams(noise=(1.0, 1.0)))
    obs = np.tile([-0.3, 0.2, 0.0, 0.0], (200, 1))
    noisy.start_game(np.arange(200), obs)
    rngs = [np.random.default_rng(i) for i in range(200)]
    key, _, _ = noisy.act(np.arange(200), obs, rngs)
    assert set(key.tolist()) == {-1, 1}
    steered = HumanTeam([profile] * 200, 0.25, 0.1)
    steered.start_game(np.arange(200), obs)
    keys = np.array([steered.act(np.arange(200), obs, rngs)[0] for _ in range(20)])
    assert (keys[5:] != 0).mean() > 0.95
