"""The game rules and the 125 Hz command loop, against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from simstudy.game import GameConfig, KinematicBackend, TeamGame, reset_path


def _game(n: int = 1, **kw) -> TeamGame:
    cfg = GameConfig(**kw)
    return TeamGame(n, KinematicBackend(n, cfg), cfg)


def _place(game: TeamGame, xy) -> None:
    game.backend.place(np.arange(game.n), np.atleast_2d(np.asarray(xy, float)))


def test_velocity_integrates_at_125_hz_and_saturates():
    game = _game(agent_delay_cycles=0)
    _place(game, game.cfg.goal)
    res = game.step(np.array([0]), np.array([1]), np.array([0.1]))
    # 25 cycles of v += 0.008 * a: agent 0.2 m/s^2 -> 0.04 m/s, human 0.1 -> 0.02 m/s
    np.testing.assert_allclose(res.next_obs[0, 2:], [0.04, 0.02], atol=1e-12)
    # p = sum_k 0.008 * v_k with v_k = 0.008 a k, k = 1..25
    expected = 0.008 * 0.008 * 0.2 * 25 * 26 / 2
    assert res.next_obs[0, 0] - res.obs[0, 0] == pytest.approx(expected, abs=1e-12)
    game2 = _game()
    _place(game2, (-0.35, 0.25))
    for _ in range(6):  # 1.2 s of +0.2 m/s^2 would reach 0.24 m/s: the command saturates
        res = game2.step(np.array([0]), np.array([1]), np.array([0.0]))
    assert res.next_obs[0, 2] == pytest.approx(0.2)


def test_a_changed_agent_action_acts_from_the_fourth_cycle():
    # the real rig (benchmarks/plant.py): dv 0.0344-0.0347 m/s for 0 -> +-0.2 m/s^2, 0.0405
    # for a repeated action, -0.0285 to -0.0289 for a reversal, 0.0058-0.0060 for +0.2 -> 0
    game = _game()
    assert game.cfg.agent_delay_cycles == 4
    _place(game, (-0.32, game.cfg.goal[1]))
    dv = []
    for action in (1, 1, 2, 0):
        res = game.step(np.array([0]), np.array([action]), np.array([0.0]))
        dv.append(res.next_obs[0, 2] - res.obs[0, 2])
    step = 0.008 * 0.2  # one cycle of 0.2 m/s^2
    np.testing.assert_allclose(dv, [21 * step, 25 * step, (4 - 21) * step, -4 * step],
                               atol=1e-12)
    # from rest the EE first moves in cycle 5: p = sum_k 0.008 * 0.0016 k, k = 1..21
    game2 = _game()
    _place(game2, game2.cfg.goal)
    res = game2.step(np.array([0]), np.array([1]), np.array([0.0]))
    assert res.next_obs[0, 0] - res.obs[0, 0] == pytest.approx(0.008 * step * 21 * 22 / 2,
                                                               abs=1e-12)


def test_boundary_stop_holds_until_the_command_points_back():
    game = _game()
    _place(game, (-0.20, game.cfg.goal[1]))
    stopped_at = None
    for k in range(30):
        res = game.step(np.array([0]), np.array([1]), np.array([0.0]))
        if res.next_obs[0, 2] == 0.0 and stopped_at is None:
            stopped_at = k
    assert stopped_at is not None
    x = res.next_obs[0, 0]
    assert x <= game.cfg.x_range[1] + 1e-9
    # still pushing outward: stays at rest
    res = game.step(np.array([0]), np.array([1]), np.array([0.0]))
    assert res.next_obs[0, 2] == 0.0 and res.next_obs[0, 0] == x
    # zero acceleration also holds (only a command toward the centre releases the stop)
    res = game.step(np.array([0]), np.array([0]), np.array([0.0]))
    assert res.next_obs[0, 2] == 0.0
    res = game.step(np.array([0]), np.array([2]), np.array([0.0]))
    assert res.next_obs[0, 2] < 0.0


def test_win_reward_and_timeout():
    game = _game(n=2)
    _place(game, [game.cfg.goal, (-0.35, 0.17)])
    res = game.step(np.arange(2), np.array([0, 0]), np.array([0.0, 0.0]))
    assert list(res.won) == [True, False]
    assert list(res.reward) == [10.0, -1.0]
    assert list(res.done) == [True, False]
    for _ in range(148):
        res = game.step(np.array([1]), np.array([0]), np.array([0.0]))
    assert not res.done[0]
    res = game.step(np.array([1]), np.array([0]), np.array([0.0]))
    assert res.done[0] and not res.won[0] and res.step[0] == 150


def test_starts_at_the_corners_or_on_the_edges_of_the_agent_axis():
    cfg = GameConfig(start_mode="edges")
    starts = cfg.sample_start(np.random.default_rng(1), 400)
    np.testing.assert_allclose(np.unique(np.round(starts[:, 0], 9)), [-0.345, -0.185])
    assert np.all(np.abs(starts[:, 1] - cfg.goal[1]) <= 0.08)
    assert len(np.unique(np.round(starts[:, 1], 6))) > 100
    corners = GameConfig().sample_start(np.random.default_rng(1), 100)  # the default
    assert len({tuple(c) for c in np.round(corners, 9)}) == 4


def test_the_countdown_moves_only_the_human_axis_and_counts_no_step():
    cfg = GameConfig()
    game = TeamGame(2, KinematicBackend(2, cfg), cfg)
    start = game.reset(np.arange(2), [np.random.default_rng(s) for s in (1, 2)])
    toward = np.sign(cfg.goal[1] - start[:, 1]) * cfg.human_acceleration
    for _ in range(3):  # 3 decisions with the key toward the goal line from the first cycle
        game.countdown(np.arange(2), toward)
    obs = game.observe(np.arange(2))
    np.testing.assert_array_equal(obs[:, 0], start[:, 0])  # the agent's axis at rest
    np.testing.assert_array_equal(obs[:, 2], 0.0)
    # 75 cycles of 0.1 m/s^2 from rest: v = 75 * 0.008 * 0.1, y moved by sum_c c * 0.008^2 * 0.1
    np.testing.assert_allclose(np.abs(obs[:, 3]), 0.06, rtol=1e-12)
    np.testing.assert_allclose(np.abs(obs[:, 1] - start[:, 1]), 0.1 * 0.008 ** 2 * 75 * 76 / 2,
                               rtol=1e-9)
    np.testing.assert_array_equal(game.steps, 0)


def test_the_countdown_follows_its_distribution():
    cfg = GameConfig()
    assert cfg.countdown[0] == pytest.approx(0.2) and sum(cfg.countdown) == pytest.approx(1.0)
    draws = np.array([cfg.sample_countdown(np.random.default_rng([5, i])) for i in range(4000)])
    assert set(np.unique(draws)) == set(range(10))
    assert abs(np.mean(draws == 0) - 0.2) < 0.02  # 4000 draws: 3 standard errors is 0.019
    none = GameConfig(countdown=(1.0,))
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    assert none.sample_countdown(rng) == 0 and rng.bit_generator.state == state


def test_reset_loop_ends_within_half_a_millimetre():
    cfg = GameConfig()
    start = np.array([[-0.345, 0.20]])
    end = reset_path(cfg, np.array([[-0.2, 0.3]]), start)
    assert 0 < np.linalg.norm(end - start) < 0.0005


@pytest.mark.parametrize("mid_decision_keys", [False, True])
def test_closed_form_command_loop_equals_the_cycle_loop(mid_decision_keys):
    from copy import deepcopy

    from simstudy.game import _command_chunk_loop, _new_loop, command_chunk

    cfg = GameConfig()
    rng = np.random.default_rng(9)
    n = 400
    loop_a = _new_loop(n)
    p = cfg.lows + rng.random((n, 2)) * (cfg.highs - cfg.lows)
    stops = 0
    for _ in range(60):  # random play near and away from the walls, stops and releases
        acc = rng.choice([-0.2, 0.0, 0.2], (n, 2))
        switch = rng.integers(0, 25, (n, 2)) if mid_decision_keys else None
        loop_b = deepcopy(loop_a)
        slots = np.arange(n)
        a = command_chunk(cfg, loop_a, p, acc, slots, switch)
        b = _command_chunk_loop(cfg, loop_b, p, acc, slots, switch)
        np.testing.assert_allclose(a, b, atol=1e-12)
        np.testing.assert_array_equal(loop_a.stop, loop_b.stop)
        np.testing.assert_array_equal(loop_a.count, loop_b.count)
        stops += int(loop_a.stop.sum())
        p = p + cfg.cycle_s * a.sum(axis=0)
    assert stops > 100  # the walls were really hit
