"""Simulated participants: a keyboard controller on the human's axis (y), for many at once.

Each participant chooses one of three latched keys (+a, 0, -a; the real game's "i", "k", "m")
once per 0.2 s decision, looking at the EE state with a reaction delay; a changed key is pressed
at a random 8 ms cycle of the decision, since real presses fall anywhere in the 125 Hz loop (so
velocities are not multiples of a * 0.2 s). The controller is a bang-bang tracker of a desired
velocity that points to the goal:

``v_des = clip(gain * (y_goal - y), -v_cap, v_cap)``; press ``sign(v_des - vy)`` when the mismatch
is larger than a hysteresis band, and with probability ``lag`` keep the latched key instead of
reacting (Reddy et al.'s "laggy pilot"), with probability ``noise`` press a random direction key
(their "noisy pilot"). Inside the band the latched key is kept, and only rarely (``coast``) the
0 key pressed: real participants almost always hold a direction key (0 in 0-7 % of the
follow-up's test steps) and hover about the goal line by switching between the two. The state
the participant reacts to is the delayed one carried forward, by a share of the delay that grows
with practice (none at first, all of it once the personal learning is done, as the expert's "no
delay"), through the keys it has pressed since: an internal forward model, the lead a practised
human operator builds into the loop (McRuer). Without it a participant with a 0.4 s delay circles
the goal line in a wide limit cycle however long it practises.

A participant's *skill* ``s`` in [0, 1] sets gain, speed cap, hysteresis, lag and noise. Skill
grows across blocks as an exponential approach to a personal asymptote (Heathcote, Brown &
Mewhort 2000): ``s_b = s_inf - (s_inf - s_0) exp(-rate (b - 1))``. The same learning progress
lowers the speed cap (``pace_drop``): participants learn not to rush ahead of the agent. The
controller's settings were fitted, with anticipation on, to the human side of the real logs
(``benchmarks/human_model.py`` prints both): the population with a uniformly random agent in its
baseline block and with a trained agent in later blocks, and the expert, against the real
baselines, the real TL groups' later blocks and the real expert runs (command-switch rate, share
of non-zero commands, mean ``|vy|``, steps to win).

Latent traits (Big Five, attitude to AI) are drawn per participant; they shift skill and
learning a little and produce the questionnaire answers of :mod:`simstudy.surveys`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["EXPERT", "HumanProfile", "HumanTeam", "sample_profiles"]

DECISION_S = 0.2
"""Time between two decisions (s): the game's step, at which keys are chosen and observed."""

TRAITS = ("extraversion", "agreeableness", "conscientiousness", "neuroticism", "openness",
          "ai_attitude", "gaming")
"""Latent traits on a standard-normal scale."""


@dataclass(frozen=True)
class HumanProfile:
    """One simulated participant.

    Attributes
    ----------
    skill0
        Skill in the first block (0 = novice, 1 = expert).
    skill_inf
        Personal asymptote of the skill.
    rate
        Learning rate per block of the exponential approach.
    delay_steps
        Reaction delay in 0.2 s decisions (1 = sees the state of the previous decision).
    traits
        Latent traits (``TRAITS``), standard-normal scale.
    """

    skill0: float = 0.3
    skill_inf: float = 0.8
    rate: float = 0.35
    delay_steps: int = 1
    traits: dict[str, float] = field(default_factory=dict)

    def progress(self, block: int) -> float:
        """Share of the personal learning done by block ``block``: ``1 - exp(-rate (b - 1))``
        (``block`` is the 1-based count of blocks played, test and training)."""
        return float(1.0 - np.exp(-self.rate * (block - 1)))

    def skill(self, block: int) -> float:
        """Skill in block ``block``: ``s_0 + (s_inf - s_0) progress(block)``."""
        return float(self.skill0 + (self.skill_inf - self.skill0) * self.progress(block))


EXPERT = HumanProfile(skill0=0.9, skill_inf=0.9, rate=0.0, delay_steps=0)
"""A practised player (the lab's expert, thesis 5.2.2: "up to 30-40 hours of gameplay"): no
reaction delay (anticipation, which practice buys), no further learning. Calibrated against the
real expert's games (``benchmarks/calibration.py --expert``): with a uniformly random agent 50.8
(IQR 41-58) mean score per 10-game block over 40 simulated blocks, against the real expert
sessions' baselines (9 runs, median 41.8, range 0-71); with 40 untrained agents, per-agent means
median 51.4 (10-96) against the 15 initialised-agent runs' 54.0 (20-83). Human side with a
uniformly random agent (``benchmarks/human_model.py``): switch rate 0.24, non-zero commands 0.99,
mean ``|vy|`` 0.025 m/s, against the real expert runs' 0.16-0.29, 0.95-1.0 and 0.021-0.037."""


def sample_profiles(n: int, rng: np.random.Generator) -> list[HumanProfile]:
    """Draw ``n`` participants from the calibrated population."""
    out = []
    for _ in range(n):
        traits = {t: float(rng.standard_normal()) for t in TRAITS}
        base = 0.25 + 0.08 * traits["gaming"] + 0.04 * traits["conscientiousness"]
        skill0 = float(np.clip(base + 0.08 * rng.standard_normal(), 0.02, 0.7))
        skill_inf = float(np.clip(skill0 + 0.45 + 0.1 * rng.standard_normal()
                                  + 0.04 * traits["openness"], skill0, 1.0))
        rate = float(np.clip(0.35 + 0.1 * rng.standard_normal(), 0.05, 1.0))
        delay = int(rng.random() < 0.3) + 1
        out.append(HumanProfile(skill0, skill_inf, rate, delay, traits))
    return out


@dataclass(frozen=True)
class ControllerParams:
    """Maps skill to controller settings (linear in skill between novice and expert)."""

    gain: tuple[float, float] = (0.8, 2.0)
    """gain of the desired velocity toward the goal (1/s), novice -> expert"""
    v_cap: tuple[float, float] = (0.05, 0.04)
    """largest desired speed (m/s) before practice"""
    pace_drop: float = 0.3
    """share of the speed cap that practice takes away, scaled by the learning progress
    (participants learn not to rush ahead of the agent: the real No-TL mean ``|vy|`` falls from
    0.042-0.049 to 0.022-0.033 m/s over the test blocks while their wins rise)"""
    hysteresis: tuple[float, float] = (0.015, 0.008)
    """band of velocity mismatch inside which the latched key is kept (m/s)"""
    lag: tuple[float, float] = (0.5, 0.02)
    """probability of not reacting at a decision"""
    noise: tuple[float, float] = (0.08, 0.015)
    """probability of a random direction key"""
    coast: tuple[float, float] = (0.01, 0.01)
    """probability of pressing 0 ("keep moving") when the velocity is inside the band"""
    anticipation_onset: float = 3.0
    """the share of the reaction delay the participant compensates with an internal forward
    model (the delayed state carried forward by the keys pressed since) is
    ``progress ** anticipation_onset``: none before practice, all of it once the personal
    learning is done (the expert's "no delay"). McRuer's human operator builds such lead into
    the loop with practice; the forward model comes after the basic control, hence the power:
    3 leaves the population's baseline with a uniformly random agent near where it is without
    anticipation (median 7.4 against 7.1 points per game; the real baselines' medians are 0-17)
    while practised participants with a trained partner reach the real TL group (145.9 in the
    follow-up's last test block, 121.2 without; the real TL group 142-149):
    ``benchmarks/human_model.py``, results in ``benchmarks/results/human_model.txt``"""

    def at(self, name: str, skill: np.ndarray) -> np.ndarray:
        lo, hi = getattr(self, name)
        return lo + (hi - lo) * skill


class HumanTeam:
    """The human players of all slots, with their latched keys and delayed observations."""

    def __init__(self, profiles: list[HumanProfile], goal_y: float, acceleration: float,
                 params: ControllerParams | None = None) -> None:
        self.profiles = profiles
        self.n = len(profiles)
        self.goal_y = goal_y
        self.acceleration = acceleration
        self.params = params or ControllerParams()
        self.key = np.zeros(self.n, np.int64)  # -1, 0, +1
        self.delay = np.array([p.delay_steps for p in profiles], np.int64)
        self.history = np.zeros((self.n, 3, 2))  # last observations (y, vy), newest first
        # keys of the last decisions, newest first: one per observation the delay can reach back
        self.key_history = np.zeros((self.n, self.history.shape[1] - 1), np.int64)
        self.skill = np.array([p.skill0 for p in profiles])
        self.pace = np.ones(self.n)  # factor on the speed cap, falls with practice
        self.lead = np.zeros(self.n)  # share of the delay the forward model compensates

    def set_block(self, slots: np.ndarray, blocks: np.ndarray) -> None:
        """Set the skill, pace and anticipation of ``slots`` for the blocks they are playing."""
        for s, b in zip(slots, blocks, strict=True):
            self.skill[s] = self.profiles[s].skill(int(b))
            progress = self.profiles[s].progress(int(b))
            self.pace[s] = 1.0 - self.params.pace_drop * progress
            self.lead[s] = progress ** self.params.anticipation_onset

    def start_game(self, slots: np.ndarray, obs: np.ndarray) -> None:
        """New game: keys released, the delay line filled with the start state."""
        self.key[slots] = 0
        self.key_history[slots] = 0
        self.history[slots] = obs[:, None, [1, 3]]

    def act(self, slots: np.ndarray, obs: np.ndarray,
            rngs: list[np.random.Generator]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Keys for this decision.

        Returns ``(key in {-1,0,1}, acceleration m/s^2, switch)``: a changed key is pressed at
        a uniformly random 8 ms cycle ``switch`` (0-24) of the 200 ms decision, as real key
        presses fall anywhere in the 125 Hz loop; unchanged keys have ``switch`` 0.
        """
        h = self.history[slots]
        h[:, 1:] = h[:, :-1].copy()
        h[:, 0] = obs[:, [1, 3]]
        self.history[slots] = h
        delay = self.delay[slots]
        seen = h[np.arange(len(slots)), delay]
        s = self.skill[slots]
        prm = self.params
        y, vy = self._anticipate(seen[:, 0], seen[:, 1], self.key_history[slots], delay,
                                 self.lead[slots])
        err = self.goal_y - y
        cap = prm.at("v_cap", s) * self.pace[slots]
        v_des = np.clip(prm.at("gain", s) * err, -cap, cap)
        mismatch = v_des - vy
        band = prm.at("hysteresis", s)
        wanted = np.where(mismatch > band, 1, np.where(mismatch < -band, -1, 9))
        key = self.key[slots].copy()
        u = np.array([r.random(5) for r in (rngs[i] for i in slots)])
        react = u[:, 0] >= prm.at("lag", s)
        key = np.where(react & (wanted != 9), wanted, key)
        key = np.where(react & (wanted == 9) & (u[:, 3] < prm.at("coast", s)), 0, key)
        noisy = u[:, 1] < prm.at("noise", s)
        random_key = np.where(u[:, 2] < 0.5, -1, 1)
        key = np.where(noisy, random_key, key)
        switch = np.where(key != self.key[slots], np.floor(u[:, 4] * 25).astype(np.int64), 0)
        self.key[slots] = key
        self.key_history[slots] = np.column_stack([key, self.key_history[slots, :-1]])
        return key, key * self.acceleration, switch

    def _anticipate(self, y: np.ndarray, vy: np.ndarray, keys: np.ndarray, delay: np.ndarray,
                    share: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state the participant acts on: the one it saw ``delay`` decisions ago, moved
        ``share`` of the way to the forward model's prediction of now (the seen state carried
        through the keys pressed since, oldest first, one decision each at the key's
        acceleration)."""
        y_hat, vy_hat = y.copy(), vy.copy()
        for back in range(int(delay.max(initial=0)), 0, -1):
            acting = delay >= back
            v_next = vy_hat + keys[:, back - 1] * self.acceleration * DECISION_S
            y_hat = np.where(acting, y_hat + 0.5 * DECISION_S * (vy_hat + v_next), y_hat)
            vy_hat = np.where(acting, v_next, vy_hat)
        return y + share * (y_hat - y), vy + share * (vy_hat - vy)
