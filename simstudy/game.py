"""The collaborative UR3 game, stepped for many teams at once (one slot per team).

Everything here follows the original ROS game (``scripts/game_control_sign.py`` and
``src/acc_control_sign.cpp`` of StavrouNi/hrc_study_tsitosetal, thesis branch):

* The human steers the end effector (EE) along **y** with latched keyboard commands, the agent
  along **x** with one of three actions every 0.2 s: 0 -> 0, 1 -> +0.2, 2 -> -0.2 m/s^2.
  A changed action reaches the command loop 4 cycles (32 ms) into the decision, the previous
  one acting until then, as the real logs show (``GameConfig.agent_delay_cycles``).
  The human's key gives +-0.1 m/s^2 (``cmd_vel.linear.x / 5`` with the teleop speed 0.5).
* A 125 Hz command loop integrates the accelerations into a velocity command
  (``v += 0.008 a``), clips it to +-0.2 m/s, and stops an axis when the EE would leave the box
  within 10 ms (``p + 0.01 v`` outside), but only more than 50 cycles after the last stop; a
  stopped axis stays at rest until the commanded acceleration points back to the box centre.
* The game is won when the EE is within 0.01 m of the goal and slower than 0.05 m/s (Euclidean
  norms of the measured state after a decision); each step gives -1, a win +10; 150 steps (30 s)
  is a timeout.
* After a game the EE returns to a start position with the original's PI loop (``Kp = 12``,
  ``Ki = 0.2`` per 8 ms cycle, until within 0.5 mm).

The command loop runs here, in NumPy, for all slots; a *backend* (kinematic, or the MuJoCo arm of
:mod:`simstudy.robot`) turns the 125 Hz velocity commands into the measured EE state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, cast

import numpy as np

__all__ = [
    "AGENT_ACCELERATIONS",
    "Backend",
    "GameConfig",
    "KinematicBackend",
    "StepResult",
    "TeamGame",
    "command_chunk",
]

AGENT_ACCELERATIONS = np.array([0.0, 0.2, -0.2])
"""Acceleration of the agent's axis for actions 0, 1, 2 (m/s^2)."""

StartMode = Literal["edges", "corners", "human-axis"]

COUNTDOWN = (0.2, *([0.8 / 9] * 9))
"""The start countdown fitted to the real first logged states of both studies
(``benchmarks/starts.py --fit``, ``benchmarks/results/starts.txt``): no key before the first
decision in 20 % of the games, else the first key 1-9 decisions (0.2-1.8 s) before it, each
length equally likely."""


@dataclass(frozen=True)
class GameConfig:
    """Geometry, timing and rules of the game (defaults: the thesis' configuration)."""

    x_range: tuple[float, float] = (-0.356, -0.174)
    """box on the agent's axis x (m): the command loop's ``min_x``, ``max_x``"""
    y_range: tuple[float, float] = (0.162, 0.343)
    """box on the human's axis y (m)"""
    goal: tuple[float, float] = (-0.265, 0.251)
    """goal position (m)"""
    z: float = 0.173
    """height of the EE above the robot base (m)"""
    start_offset: float = 0.08
    """distance of the start edges (or corners) from the goal on each axis (m)"""
    start_mode: StartMode = "corners"
    """``"corners"``: one of the four corners (the original code and the thesis; the real first
    logged states lie 7.9-8.1 cm from the goal on the agent's axis, and at most 8.2 cm on the
    human's, nearer where the human's key acted in the countdown); ``"edges"``: x on one of the
    two start edges, y uniform along it (this simulator's earlier stand-in for the countdown);
    ``"human-axis"``: x at the goal, y at one of the two ends (familiarisation games, human
    only)"""
    countdown: tuple[float, ...] = COUNTDOWN
    """probabilities of 0, 1, 2, ... decisions (200 ms each) that the human plays before the
    first logged decision of a game, the agent's axis at rest: the real participants pressed
    their first key during the start beeps, so that the first logged state has often moved
    from the start toward the goal line (:meth:`TeamGame.countdown`)"""
    goal_distance: float = 0.01
    """win when the distance to the goal is at most this (m)"""
    goal_velocity: float = 0.05
    """... and the speed at most this (m/s)"""
    max_velocity: float = 0.2
    """velocity command limit per axis (m/s)"""
    human_acceleration: float = 0.1
    """acceleration of one human key press (m/s^2)"""
    cycle_s: float = 0.008
    """period of the command loop (125 Hz)"""
    cycles_per_step: int = 25
    """command cycles per 0.2 s agent decision"""
    agent_delay_cycles: int = 4
    """command cycles of a decision before the agent's new action takes effect (the previous
    one holds until then). Measured in the real logs of both studies (``benchmarks/plant.py``):
    the x velocity changes by 0.034-0.035 m/s over a decision that changes the action from 0 to
    +-0.2 m/s^2, not 0.040, by 0.040 when the action repeats, and for every pair of actions the
    change puts the new acceleration at cycle 3.3-3.8 (mean 3.5, 28 ms after the state is read);
    of the integers, 4 fits the nine pairs best (mean error 0.0007 m/s, 3: 0.0009)"""
    max_steps: int = 150
    """steps of a game before the timeout (30 s)"""
    stop_lookahead_s: float = 0.01
    """the boundary stop predicts ``p + lookahead * v``"""
    stop_holdoff_cycles: int = 50
    """cycles after a stop before the boundary is checked again"""
    win_reward: float = 10.0
    """reward of the winning step"""
    step_reward: float = -1.0
    """reward of every other step"""
    reset_kp: float = 12.0
    """proportional gain of the reset loop"""
    reset_ki: float = 0.2
    """integral gain of the reset loop (per cycle, as in the original)"""
    reset_tolerance: float = 0.0005
    """the reset ends within this distance of the start (m)"""

    @property
    def step_s(self) -> float:
        """Duration of one agent decision (0.2 s)."""
        return self.cycle_s * self.cycles_per_step

    @property
    def lows(self) -> np.ndarray:
        return np.array([self.x_range[0], self.y_range[0]])

    @property
    def highs(self) -> np.ndarray:
        return np.array([self.x_range[1], self.y_range[1]])

    def sample_start(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` start positions, shape ``(n, 2)``."""
        goal = np.asarray(self.goal)
        sx = rng.choice([-1.0, 1.0], size=n)
        if self.start_mode == "human-axis":
            return goal + self.start_offset * np.stack([np.zeros(n), sx], axis=1)
        if self.start_mode == "corners":
            sy = rng.choice([-1.0, 1.0], size=n)
        else:
            sy = rng.uniform(-1.0, 1.0, size=n)
        return goal + self.start_offset * np.stack([sx, sy], axis=1)

    def sample_countdown(self, rng: np.random.Generator) -> int:
        """Decisions the human plays before a game's first logged one (:attr:`countdown`)."""
        if len(self.countdown) == 1:
            return 0
        return int(rng.choice(len(self.countdown), p=np.asarray(self.countdown)))


@dataclass
class _LoopState:
    """Per-slot state of the 125 Hz command loop (arrays of shape ``(n, 2)``)."""

    v: np.ndarray
    stop: np.ndarray
    count: np.ndarray
    acc: np.ndarray
    """the accelerations in force at the end of the last decision (the latched commands)"""


def _new_loop(n: int) -> _LoopState:
    return _LoopState(np.zeros((n, 2)), np.zeros((n, 2), bool), np.zeros((n, 2), np.int64),
                      np.zeros((n, 2)))


def command_chunk(cfg: GameConfig, loop: _LoopState, p0: np.ndarray, acc: np.ndarray,
                  slots: np.ndarray, switch: np.ndarray | None = None) -> np.ndarray:
    """Run the 125 Hz command loop over one 0.2 s decision for the given slots.

    The loop checks the boundary against the EE position it predicts from its own integrated
    command (``p0`` plus the commands so far); the kinematic backend makes that exact.

    Parameters
    ----------
    cfg
        Game configuration.
    loop
        Command-loop state of all slots; updated in place for ``slots``.
    p0
        EE positions of the slots at the start of the decision, ``(k, 2)``.
    acc
        Commanded accelerations of the slots, ``(k, 2)`` (x: agent, y: human).
    slots
        Indices of the slots that play.
    switch
        Cycle of the decision (0-24) from which ``acc`` applies, ``(k, 2)``; before it the
        previous decision's accelerations still hold (a key pressed part-way through the
        200 ms). ``None``: from the first cycle.

    Returns
    -------
    numpy.ndarray
        Velocity commands, ``(cycles_per_step, k, 2)``.
    """
    n_c, dt = cfg.cycles_per_step, cfg.cycle_s
    v0, stop0, count0 = loop.v[slots], loop.stop[slots], loop.count[slots]
    if switch is None or not np.any(switch):
        out, stop, count = _segment(cfg, p0, v0, stop0, count0, acc)
    else:
        # two segments with constant accelerations: the old ones up to the switch, then the new
        first, stop1, count1 = _segment(cfg, p0, v0, stop0, count0, loop.acc[slots])
        at = np.maximum(switch - 1, 0)[None]  # the last cycle of the first segment
        began = switch > 0
        v_s = np.where(began, np.take_along_axis(first, at, 0)[0], v0)
        stop_s = np.where(began, np.take_along_axis(stop1, at, 0)[0], stop0)
        count_s = np.where(began, np.take_along_axis(count1, at, 0)[0], count0)
        p_s = p0 + np.where(began, dt * np.take_along_axis(np.cumsum(first, 0), at, 0)[0], 0.0)
        second, stop2, count2 = _segment(cfg, p_s, v_s, stop_s, count_s, acc)
        c = np.arange(n_c)[:, None, None]
        shifted = np.clip(c - switch, 0, n_c - 1)  # cycle c is cycle c - switch of the second
        out = np.where(c < switch, first, np.take_along_axis(second, shifted, 0))
        stop = np.where(c < switch, stop1, np.take_along_axis(stop2, shifted, 0))
        count = np.where(c < switch, count1, np.take_along_axis(count2, shifted, 0))
    loop.v[slots] = out[-1]
    loop.stop[slots] = stop[-1]
    loop.count[slots] = count[-1]
    loop.acc[slots] = acc
    return out


def _segment(cfg: GameConfig, p0: np.ndarray, v0: np.ndarray, stop0: np.ndarray,
             count0: np.ndarray, acc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The command loop over one decision's cycles with constant accelerations, in closed form.

    With constant accelerations there is at most one stop and one release per axis (after a
    release the count restarts at 0 and needs 51 cycles, more than the 25 of a decision).
    ``_command_chunk_loop`` is the literal loop; a test holds the two equal.

    Returns the velocity command, the stop flag and the cycle count after every cycle, each
    ``(cycles_per_step, k, 2)``.
    """
    lo, hi = cfg.lows, cfg.highs
    centre = (lo + hi) / 2
    n_c, dt, vmax = cfg.cycles_per_step, cfg.cycle_s, cfg.max_velocity
    c = np.arange(n_c)[:, None, None]  # 0-based cycle index
    dta = dt * acc
    blocked = np.where(p0 < centre, acc <= 0, acc >= 0)
    held, free = stop0 & blocked, ~stop0
    ramp = np.clip(v0 + (c + 1) * dta, -vmax, vmax)
    start_p = p0 + dt * (np.cumsum(ramp, axis=0) - ramp)  # EE position when cycle c starts
    ahead = start_p + cfg.stop_lookahead_s * ramp
    trig = (free & (count0 + c + 1 > cfg.stop_holdoff_cycles)
            & ((ahead > hi) | (ahead < lo)))
    hit = trig.any(axis=0)
    first = np.where(hit, trig.argmax(axis=0), n_c)  # cycle of the new stop (n_c: none)
    after = np.clip(c - first, 0, None)  # cycles since the new stop
    out = np.where(c < first, ramp,
                   np.where(blocked, 0.0, np.clip(after * dta, -vmax, vmax)))
    out = np.where(held, 0.0, out)
    stop = held | (hit & (c >= first) & (blocked | (c == first)))
    count = np.where(held, 0, np.where(stop0, c, count0 + c + 1))
    count = np.where(hit & (c > first), np.where(blocked, 0, c - first - 1), count)
    return out, stop, count


def _command_chunk_loop(cfg: GameConfig, loop: _LoopState, p0: np.ndarray, acc: np.ndarray,
                        slots: np.ndarray, switch: np.ndarray | None = None) -> np.ndarray:
    """The command loop of ``acc_control_sign.cpp``, cycle by cycle (reference for tests)."""
    lo, hi = cfg.lows, cfg.highs
    centre = (lo + hi) / 2
    v, stop = loop.v[slots].copy(), loop.stop[slots].copy()
    count, p = loop.count[slots].copy(), p0.copy()
    before = loop.acc[slots].copy()
    switch = np.zeros(acc.shape, np.int64) if switch is None else switch
    out = np.empty((cfg.cycles_per_step, *p0.shape))
    for c in range(cfg.cycles_per_step):
        a = np.where(c < switch, before, acc)
        count += 1
        v = np.clip(v + cfg.cycle_s * a, -cfg.max_velocity, cfg.max_velocity)
        if_stopped_blocked = np.where(p < centre, a <= 0, a >= 0)
        hold = stop & if_stopped_blocked
        v = np.where(hold, 0.0, v)  # a stopped axis rests until the command points inward
        count = np.where(stop, 0, count)
        ahead = p + cfg.stop_lookahead_s * v
        new_stop = (~stop & (count > cfg.stop_holdoff_cycles) & ((ahead > hi) | (ahead < lo)))
        v = np.where(new_stop, 0.0, v)
        stop = hold | new_stop
        out[c] = v
        p = p + cfg.cycle_s * v
    loop.v[slots], loop.stop[slots], loop.count[slots] = v, stop, count
    loop.acc[slots] = acc
    return out


def reset_path(cfg: GameConfig, p: np.ndarray, start: np.ndarray,
               max_cycles: int = 20_000) -> np.ndarray:
    """End positions of the original's PI reset loop from ``p`` to ``start`` (both ``(k, 2)``).

    Kinematic: the EE follows the PI velocity command exactly; the loop stops each slot once it
    is within ``reset_tolerance`` of its start.
    """
    p = p.copy()
    integral = np.zeros_like(p)
    moving = np.linalg.norm(p - start, axis=1) >= cfg.reset_tolerance
    for _ in range(max_cycles):
        if not moving.any():
            break
        err = start - p
        integral += np.where(moving[:, None], err, 0.0)
        v = cfg.reset_kp * err + cfg.reset_ki * integral
        p = np.where(moving[:, None], p + cfg.cycle_s * v, p)
        moving &= np.linalg.norm(p - start, axis=1) >= cfg.reset_tolerance
    return p


class Backend(Protocol):
    """Turns 125 Hz velocity commands into the measured EE state, for ``n`` slots."""

    n: int

    def place(self, slots: np.ndarray, positions: np.ndarray) -> None:
        """Put the EE of ``slots`` at rest at ``positions`` (``(k, 2)``)."""

    def track(self, slots: np.ndarray, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Follow ``commands`` (``(cycles, k, 2)`` m/s); return measured positions and
        velocities ``(k, 2)`` at the end."""

    def state(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured positions and velocities of ``slots``."""

    def snapshot(self) -> object:
        """Everything needed to continue bit for bit (for resuming a run)."""

    def restore(self, snapshot: object) -> None:
        """Undo to a :meth:`snapshot`."""


class KinematicBackend:
    """The EE follows the integrated velocity command exactly (no arm)."""

    def __init__(self, n: int, cfg: GameConfig) -> None:
        self.n = n
        self.cfg = cfg
        self.p = np.tile(np.asarray(cfg.goal, float), (n, 1))
        self.v = np.zeros((n, 2))

    def place(self, slots: np.ndarray, positions: np.ndarray) -> None:
        self.p[slots] = positions
        self.v[slots] = 0.0

    def track(self, slots: np.ndarray, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.p[slots] + self.cfg.cycle_s * commands.sum(axis=0)
        self.p[slots] = p
        self.v[slots] = commands[-1]
        return p.copy(), commands[-1].copy()

    def state(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.p[slots].copy(), self.v[slots].copy()

    def snapshot(self) -> object:
        return (self.p.copy(), self.v.copy())

    def restore(self, snapshot: object) -> None:
        p, v = cast("tuple[np.ndarray, np.ndarray]", snapshot)
        self.p, self.v = p.copy(), v.copy()


@dataclass(frozen=True)
class StepResult:
    """What one decision produced for the slots that played (arrays over those slots)."""

    slots: np.ndarray
    obs: np.ndarray
    """state ``[x, y, vx, vy]`` before the decision, ``(k, 4)``"""
    next_obs: np.ndarray
    """state after the decision"""
    reward: np.ndarray
    done: np.ndarray
    won: np.ndarray
    step: np.ndarray
    """1-based step index within the game"""


@dataclass
class TeamGame:
    """The game for ``n`` teams at once; every slot plays its own sequence of games."""

    n: int
    backend: Backend
    cfg: GameConfig = field(default_factory=GameConfig)

    def __post_init__(self) -> None:
        self.loop = _new_loop(self.n)
        self.steps = np.zeros(self.n, np.int64)
        self.start = np.zeros((self.n, 2))

    def reset(self, slots: np.ndarray, rng_per_slot: list[np.random.Generator]) -> np.ndarray:
        """Start a new game in ``slots``: draw a start, run the reset loop, zero the commands.

        Returns the start positions actually reached, ``(k, 2)``.
        """
        slots = np.asarray(slots)
        if len(slots) == 0:
            return np.zeros((0, 2))
        starts = np.concatenate([self.cfg.sample_start(rng_per_slot[i], 1) for i in slots])
        p, _ = self.backend.state(slots)
        reached = reset_path(self.cfg, p, starts)
        self.backend.place(slots, reached)
        self.loop.v[slots] = 0.0
        self.loop.stop[slots] = False
        self.loop.count[slots] = 0
        self.loop.acc[slots] = 0.0
        self.steps[slots] = 0
        self.start[slots] = starts
        return reached

    def observe(self, slots: np.ndarray) -> np.ndarray:
        p, v = self.backend.state(slots)
        return np.concatenate([p, v], axis=1)

    def countdown(self, slots: np.ndarray, human_acc: np.ndarray,
                  human_switch: np.ndarray | None = None) -> None:
        """One 0.2 s decision of the start countdown for ``slots``: the human's key acts (from
        cycle ``human_switch``), the agent's axis stays at rest, and nothing counts: no step,
        no reward, no win (the game starts with its first logged decision)."""
        slots = np.asarray(slots)
        if len(slots) == 0:
            return
        obs = self.observe(slots)
        acc = np.stack([np.zeros(len(slots)), human_acc], axis=1)
        human = np.zeros(len(slots), np.int64) if human_switch is None else human_switch
        switch = np.stack([np.zeros(len(slots), np.int64), human], axis=1)
        self.backend.track(slots, command_chunk(self.cfg, self.loop, obs[:, :2], acc, slots,
                                                switch))

    def step(self, slots: np.ndarray, agent_action: np.ndarray, human_acc: np.ndarray,
             human_switch: np.ndarray | None = None) -> StepResult:
        """One 0.2 s decision for ``slots``: agent action (0, 1, 2) and human acceleration.

        ``human_switch`` is the 8 ms cycle (0-24) of the decision at which the human's new
        command takes effect (a key pressed part-way through); ``None``: at once. A changed
        agent action takes effect at cycle ``cfg.agent_delay_cycles``.
        """
        slots = np.asarray(slots)
        obs = self.observe(slots)
        acc = np.stack([AGENT_ACCELERATIONS[agent_action], human_acc], axis=1)
        agent_switch = np.where(acc[:, 0] != self.loop.acc[slots, 0],
                                self.cfg.agent_delay_cycles, 0)
        human = np.zeros(len(slots), np.int64) if human_switch is None else human_switch
        switch = np.stack([agent_switch, human], axis=1)
        commands = command_chunk(self.cfg, self.loop, obs[:, :2], acc, slots, switch)
        p, v = self.backend.track(slots, commands)
        next_obs = np.concatenate([p, v], axis=1)
        self.steps[slots] += 1
        won = ((np.linalg.norm(p - np.asarray(self.cfg.goal), axis=1) <= self.cfg.goal_distance)
               & (np.linalg.norm(v, axis=1) <= self.cfg.goal_velocity))
        reward = np.where(won, self.cfg.win_reward, self.cfg.step_reward)
        done = won | (self.steps[slots] >= self.cfg.max_steps)
        return StepResult(slots, obs, next_obs, reward, done, won, self.steps[slots].copy())
