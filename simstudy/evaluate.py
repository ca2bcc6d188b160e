"""Robustness of trained agents: success and steps to the goal under start-position noise.

``simstudy evaluate`` plays every participant's final agent of a study folder (or one saved
policy file) with a named simulated partner, in the evaluation template of the 2025 paper on
asymmetric actor-critic learning (seed 001, its Tables 3-6): success rate and mean steps to the
goal under start-position noise of +-0.5, 1, 2, 3, 4 and 5 cm, 200 episodes per cell, and success
by initial state (start distance to the goal in bins, and start edge).

Definitions
-----------
Start-position noise of ``d`` cm
    The nominal start is drawn as the study's game draws it (:meth:`GameConfig.sample_start
    <simstudy.game.GameConfig.sample_start>`; with the default ``"edges"`` mode, x on one of the
    two start edges 8 cm either side of the goal and y uniform along the edge); then an offset
    uniform in ``[-d, d]`` cm on each axis is added, and the result is clipped to the workspace
    box. The end effector starts there at rest (the study's own games start where the reset loop
    stops, within 0.5 mm of the drawn start; here the start is exact). The thesis' box ends
    1.1 cm beyond the start edges on x, so from 1.1 cm of noise on, outward offsets on x are
    clipped to the box wall: at ``d`` cm, a share ``(d - 1.1) / (2 d)`` of the starts (39 % at
    5 cm) begin on the wall, which is where the game's boundary stop would hold them anyway.
Success
    The game is won (within 1 cm of the goal and slower than 5 cm/s) within the 150-step cap.
Steps to the goal
    The decision at which the game was won; a timeout counts as the 150-step cap. The mean is
    over *all* episodes of a cell (``mean_steps``); ``mean_steps_success`` is over the won ones.
Start edge
    The side of the nominal start on the agent's axis: ``"x-"`` (x = goal - 8 cm) or ``"x+"``.

Pairing and randomness
----------------------
Agents act by sampling their stochastic policy, as in the study's test games. The partner is a
:class:`~simstudy.humans.HumanTeam` of one :class:`Partner` profile (``expert``, ``novice``,
``median``; see :func:`partner`). Episode ``e`` draws its start, its partner's decisions and its
agent's action draws from three streams of ``SeedSequence(seed, spawn_key=(e, k))``, ``k`` =
0, 1, 2, whatever the agent and the noise level: every agent and every noise level meet the same
nominal starts, the same unit offsets (scaled by ``d``) and the same random numbers (common random
numbers, so that differences between agents or noise levels are not differences between draws),
and an agent evaluated alone from its policy file gives the same numbers as in its study.

All episodes of a chunk of agents (all cells of each) run at once as slots of one
:class:`~simstudy.game.TeamGame`, with the kinematic backend by default or the MuJoCo UR3.
"""

from __future__ import annotations

import html
import itertools
import json
import math
import os
import re
from dataclasses import asdict, dataclass, fields
from functools import cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from hrcstats.errors import StudyError
from hrcstats.manifest import Manifest
from hrcstats.outputs import check_output_folder, replace_output, write_csv
from simstudy import __version__
from simstudy.config import check_game
from simstudy.errors import SimStudyError, check_memory, output_errors
from simstudy.game import GameConfig, KinematicBackend, TeamGame
from simstudy.humans import EXPERT, HumanProfile, HumanTeam, sample_profiles
from simstudy.policy import Policy

__all__ = [
    "DISTANCE_BINS_CM",
    "NOISE_CM",
    "PARTNERS",
    "EvaluationResult",
    "Partner",
    "check_evaluation_folder",
    "evaluate",
    "evaluation_bytes",
    "partner",
    "write_evaluation",
]

BackendName = Literal["kinematic", "mujoco"]
PartnerName = Literal["expert", "novice", "median"]

NOISE_CM: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)
"""The paper's start-position noise levels (cm, half-width of the uniform offset per axis)."""

DISTANCE_BINS_CM: tuple[float, ...] = (0.0, 6.0, 8.0, 10.0, 12.0)
"""Left edges of the start-distance bins (cm); the last bin is open (``>= 12``). Nominal starts
lie 8.0 to 11.3 cm from the goal; 5 cm of noise spreads them over 3 to 13 cm."""

PARTNERS: tuple[str, ...] = ("expert", "novice", "median")
"""Names accepted by :func:`partner`."""

_MEDIAN_DRAWS = 10_001
"""Profiles drawn to find the population's median participant."""

_LAST_TEST_BLOCK = 12
"""Practice block of the last test block of the ``thesis-main`` protocol: familiarisation is block
1, the baseline block 2, then 5 batches of a training and a test block (3-12)."""

_MAX_SLOTS = 4_800
"""Largest number of episodes played at once (four agents of 6 x 200 episodes)."""

_CAP_STEPS = 150


@dataclass(frozen=True, slots=True)
class Partner:
    """A named simulated partner on the human's axis.

    Attributes
    ----------
    name
        Name given to :func:`evaluate` (``"expert"``, ``"novice"``, ``"median"``).
    profile
        The simulated participant.
    block
        Practice block the partner plays at (sets skill and pace, see
        :meth:`~simstudy.humans.HumanTeam.set_block`).
    description
        One sentence for tables and the HTML page.
    """

    name: str
    profile: HumanProfile
    block: int
    description: str


@cache
def _median_profile() -> HumanProfile:
    draws = sample_profiles(_MEDIAN_DRAWS, np.random.default_rng(0))
    return HumanProfile(
        skill0=float(np.median([p.skill0 for p in draws])),
        skill_inf=float(np.median([p.skill_inf for p in draws])),
        rate=float(np.median([p.rate for p in draws])),
        delay_steps=int(np.median([p.delay_steps for p in draws])))


def partner(name: str) -> Partner:
    """The named partner.

    Parameters
    ----------
    name
        ``"expert"``: :data:`simstudy.humans.EXPERT`, the practised lab member (skill 1, no
        learning). ``"novice"``: the simulated population's median participant (the median of
        each of skill, asymptote, learning rate and reaction delay over 10,001 profiles of
        :func:`~simstudy.humans.sample_profiles`, seed 0) as in the baseline test block (block
        2). ``"median"``: the same participant in the last test block of the main study
        (block 12), after the study's practice.

    Returns
    -------
    Partner
    """
    if name == "expert":
        return Partner("expert", EXPERT, 1, "the simulated expert, skill 1.0")
    if name in ("novice", "median"):
        prof = _median_profile()
        block = 2 if name == "novice" else _LAST_TEST_BLOCK
        where = "baseline block" if name == "novice" else "last test block of the main study"
        return Partner(name, prof, block, f"the median simulated participant in the {where}, "
                       f"skill {prof.skill(block):.2f}")
    raise SimStudyError(f"unknown partner {name!r}; choose one of {', '.join(PARTNERS)}")


@dataclass(frozen=True, slots=True)
class EvaluationResult:
    """What :func:`evaluate` measured.

    Attributes
    ----------
    episodes
        One row per episode: ``row`` (participant id, or ``expert`` for the study's expert
        agent), ``kind`` (``participant`` | ``reference`` | ``policy``), ``group``, ``noise_cm``,
        ``episode`` (0-based), ``edge`` (``x-`` | ``x+``), ``start_x``, ``start_y`` (m),
        ``start_distance_cm``, ``distance_bin``, ``success`` (bool), ``steps`` (the 150-step cap
        for a timeout).
    by_noise
        One row per agent or group and noise level: ``row``, ``kind`` (also ``group``: all
        episodes of a group's participants), ``group``, ``noise_cm``, ``episodes``,
        ``successes``, ``success_pct``, ``ci_low_pct``, ``ci_high_pct`` (Wilson 95 % interval of
        one agent's success rate; empty for groups, whose episodes are clustered by participant),
        ``mean_steps`` (all episodes, timeouts at 150), ``mean_steps_success`` (won episodes).
    by_start
        Success by initial state, pooled over the noise levels: ``row``, ``kind``, ``group``,
        ``factor`` (``distance`` | ``edge``), ``level`` (bin label or edge), ``episodes``,
        ``successes``, ``success_pct``, ``mean_steps``.
    robustness
        The paper's Tables 3-4 layout: one row per agent or group, for each noise level the
        columns ``"<d> cm success %"`` and ``"<d> cm mean steps"``.
    initial_state
        The paper's Tables 5-6 layout: one row per agent or group, success % per start-distance
        bin (``"[8, 10) cm"`` ...) and per start edge (``"edge x-"``, ``"edge x+"``).
    settings
        Target, partner, seed, episodes, noise levels, backend, game configuration and simstudy
        version (written as ``evaluation.json``).
    """

    episodes: pd.DataFrame
    by_noise: pd.DataFrame
    by_start: pd.DataFrame
    robustness: pd.DataFrame
    initial_state: pd.DataFrame
    settings: dict[str, Any]

    def to_frame(self) -> pd.DataFrame:
        """The robustness table (paper layout)."""
        return self.robustness


@dataclass(frozen=True, slots=True)
class _Agent:
    row: str
    kind: str
    group: str
    policy: Policy


# ---------------------------------------------------------------------------- targets
_SAFE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
"""A participant id that may name its policy file ``policies/<id>.npz``."""


def _policy_path(folder: Path, pid: str) -> Path:
    """``policies/<pid>.npz`` of the study ``folder``, refused unless ``pid`` is a plain file
    name and the file lies inside the study (no ``..``, no ``/``, no link out of it)."""
    if not _SAFE_ID.fullmatch(pid):
        raise SimStudyError(
            f"{folder / 'study.toml'}: participant id {pid!r} cannot name a policy file "
            "(policies/<id>.npz); ids are letters, digits, '.', '_' and '-', starting with a "
            "letter or digit")
    path = folder / "policies" / f"{pid}.npz"
    root = folder.resolve()
    if path.exists() and root not in path.resolve().parents:
        raise SimStudyError(f"{path} points outside the study folder {folder}; evaluate reads "
                            "only the policies inside the study")
    return path


def _read_study(folder: Path) -> tuple[list[_Agent], GameConfig, list[str]]:
    try:
        manifest = Manifest.read(folder)
    except StudyError as e:
        raise SimStudyError("; ".join(e.problems)) from None
    groups = list(manifest.design.groups)
    agents = []
    missing = []
    for team in manifest.participants:
        path = _policy_path(folder, team.id)
        if not path.is_file():
            missing.append(team.id)
            continue
        agents.append(_Agent(team.id, "participant", team.group, Policy.load(path)))
        if team.group not in groups:
            groups.append(team.group)
    if missing:
        raise SimStudyError(
            f"{folder}: no policy file for {', '.join(missing)} (expected "
            f"policies/<participant>.npz); simstudy run writes one per agent (older simulated "
            "folders and real studies have none: evaluate a policy file instead)")
    expert = _policy_path(folder, "expert")
    if expert.is_file():
        agents.append(_Agent("expert", "reference", "reference", Policy.load(expert)))
    return agents, _study_game(folder, manifest), groups


def _study_game(folder: Path, manifest: Manifest) -> GameConfig:
    path = folder / "simulation.json"
    if not path.is_file():  # a real study: the thesis' game in the study's geometry
        (x_range, y_range), goal = manifest.design.workspace, manifest.design.goal
        game = GameConfig(x_range=x_range, y_range=y_range, goal=goal)
        try:
            check_game(game)
        except SimStudyError as e:
            raise SimStudyError(f"{folder / 'study.toml'}: the study's workspace and goal "
                                f"cannot be played: {e}") from None
        return game
    try:
        sim = json.loads(path.read_text(encoding="utf-8"))
        game = sim["config"]["game"]
        known = {f.name for f in fields(GameConfig)}
        if not isinstance(game, dict):
            raise ValueError("config.game is not a table of settings")
        if set(game) - known:  # named in the message only by count: the file may be anything
            count = len(set(game) - known)
            raise ValueError(f"{count} game setting{'s' if count > 1 else ''} that simstudy's "
                             f"game does not have; its settings are {sorted(known)}")
        settings: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                                    for k, v in game.items()}
        cfg = GameConfig(**settings)
    except OSError as e:
        raise SimStudyError(f"{path}: cannot read the game configuration ({e.strerror or e})"
                            ) from None
    except UnicodeDecodeError:
        raise SimStudyError(f"{path}: cannot read the game configuration (not UTF-8 text)"
                            ) from None
    except json.JSONDecodeError:
        raise SimStudyError(f"{path}: cannot read the game configuration (not JSON)") from None
    except (ValueError, KeyError, TypeError) as e:
        what = f"no {e}" if isinstance(e, KeyError) else str(e)
        raise SimStudyError(f"{path}: cannot read the game configuration ({what})") from None
    try:
        check_game(cfg)
    except SimStudyError as e:
        raise SimStudyError(f"{path}: {e}") from None
    return cfg


def _read_target(target: Path) -> tuple[list[_Agent], GameConfig, list[str]]:
    if target.is_dir():
        if not (target / "study.toml").is_file():
            raise SimStudyError(f"{target} is a folder without study.toml; give a study folder "
                                "or a policy file (.npz)")
        return _read_study(target)
    if target.is_file():
        pol = Policy.load(target)
        row, group = pol.meta.get("participant"), pol.meta.get("condition")
        row = row if isinstance(row, str) and row and len(row) <= 100 else target.stem
        group = group if isinstance(group, str) and len(group) <= 100 else ""
        return [_Agent(row, "policy", group, pol)], GameConfig(), [group]
    raise SimStudyError(f"{target} does not exist; give a study folder or a policy file (.npz)")


def _check_policy(agent: _Agent) -> None:
    w0 = agent.policy.layers[0][0]
    out = agent.policy.layers[-1][0].shape[0]
    if w0.shape[1] != 4 or out != 3:
        raise SimStudyError(f"{agent.row}: the policy maps {w0.shape[1]} inputs to {out} actions; "
                            "the game needs 4 (x, y, vx, vy) to 3")


# ---------------------------------------------------------------------------- playing
def _streams(seed: int, episodes: int, k: int) -> list[np.random.SeedSequence]:
    return [np.random.SeedSequence(seed, spawn_key=(e, k)) for e in range(episodes)]


def _starts(cfg: GameConfig, seed: int, episodes: int,
            noise_cm: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Nominal starts ``(episodes, 2)`` and noisy starts ``(len(noise), episodes, 2)``."""
    nominal = np.empty((episodes, 2))
    unit = np.empty((episodes, 2))
    for e, ss in enumerate(_streams(seed, episodes, 0)):
        rng = np.random.default_rng(ss)
        nominal[e] = cfg.sample_start(rng, 1)[0]
        unit[e] = rng.uniform(-1.0, 1.0, size=2)
    d = np.asarray(noise_cm)[:, None, None] / 100.0
    return nominal, np.clip(nominal[None] + d * unit[None], cfg.lows, cfg.highs)


def _make_backend(backend: str, n: int, cfg: GameConfig):
    if backend == "kinematic":
        return KinematicBackend(n, cfg)
    from simstudy.robot import MujocoBackend

    return MujocoBackend(n, cfg)


def _play(agents: list[_Agent], starts: np.ndarray, prt: Partner, cfg: GameConfig,
          seed: int, backend: str) -> tuple[np.ndarray, np.ndarray]:
    """Play every agent from every start ``(cells, episodes, 2)`` at once.

    Returns success and steps, each ``(len(agents), cells, episodes)``.
    """
    n_cells, episodes = starts.shape[:2]
    per_agent = n_cells * episodes
    n = len(agents) * per_agent
    slots = np.arange(n)
    episode_of = np.tile(np.arange(episodes), n_cells * len(agents))
    human_ss, agent_ss = _streams(seed, episodes, 1), _streams(seed, episodes, 2)
    human_rngs = [np.random.default_rng(human_ss[e]) for e in episode_of]
    agent_rngs = [np.random.default_rng(agent_ss[e]) for e in episode_of]
    game = TeamGame(n, _make_backend(backend, n, cfg), cfg)
    game.backend.place(slots, np.tile(starts.reshape(per_agent, 2), (len(agents), 1)))
    humans = HumanTeam([prt.profile] * n, cfg.goal[1], cfg.human_acceleration)
    humans.set_block(slots, np.full(n, prt.block))
    humans.start_game(slots, game.observe(slots))
    success = np.zeros(n, bool)
    steps = np.full(n, cfg.max_steps, np.int64)
    owner = np.repeat(np.arange(len(agents)), per_agent)
    active = slots
    while len(active):
        obs = game.observe(active)
        _, human_acc, switch = humans.act(active, obs, human_rngs)
        u = np.array([agent_rngs[s].random() for s in active])
        action = np.empty(len(active), np.int64)
        who = owner[active]
        for a in np.unique(who):
            mine = who == a
            action[mine] = agents[a].policy.sample(obs[mine], u[mine])
        res = game.step(active, action, human_acc, switch)
        success[active[res.won]] = True
        steps[active[res.done]] = res.step[res.done]
        active = active[~res.done]
    shape = (len(agents), n_cells, episodes)
    return success.reshape(shape), steps.reshape(shape)


# ---------------------------------------------------------------------------- tables
def _wilson(k: int, n: int) -> tuple[float, float]:
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def _bin_labels(bins: tuple[float, ...]) -> list[str]:
    labels = [f"[{_num(lo)}, {_num(hi)}) cm" for lo, hi in itertools.pairwise(bins)]
    return [*labels, f">= {_num(bins[-1])} cm"]


def _num(x: float) -> str:
    return f"{x:g}"


def _summary(frame: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Episodes, successes, success % and mean steps per ``keys``, in the order of the
    categorical ``row`` (first appearance), then of the other keys (categorical or sorted)."""
    g = frame.groupby(keys, sort=True, observed=True)
    out = g.agg(episodes=("success", "size"), successes=("success", "sum"),
                mean_steps=("steps", "mean")).reset_index()
    out["success_pct"] = 100.0 * out["successes"] / out["episodes"]
    for k in keys:
        if isinstance(out[k].dtype, pd.CategoricalDtype):
            out[k] = out[k].astype(out[k].cat.categories.dtype)
    return out


def _rows_with_groups(episodes: pd.DataFrame, groups: list[str]) -> pd.DataFrame:
    """The episodes, plus a copy of every group's participant episodes as a ``group`` row
    (named as the group, or ``"group <name>"`` when an agent has that name)."""
    parts = [episodes]
    people = episodes[episodes["kind"] == "participant"]
    agents = set(episodes["row"])
    for g in groups:
        mine = people[people["group"] == g]
        if len(mine):
            parts.append(mine.assign(row=f"group {g}" if g in agents else g, kind="group"))
    rows = pd.concat(parts, ignore_index=True)
    rows["row"] = pd.Categorical(rows["row"], categories=list(dict.fromkeys(rows["row"])))
    return rows


def _by_noise(rows: pd.DataFrame) -> pd.DataFrame:
    out = _summary(rows, ["row", "kind", "group", "noise_cm"])
    won = rows[rows["success"]].groupby(["row", "noise_cm"], observed=True)["steps"].mean()
    out["mean_steps_success"] = [won.get((r, d), math.nan)
                                 for r, d in zip(out["row"], out["noise_cm"], strict=True)]
    ci = [_wilson(int(k), int(n)) if kind != "group" else (math.nan, math.nan)
          for k, n, kind in zip(out["successes"], out["episodes"], out["kind"], strict=True)]
    out["ci_low_pct"] = [100.0 * lo for lo, _ in ci]
    out["ci_high_pct"] = [100.0 * hi for _, hi in ci]
    return out[["row", "kind", "group", "noise_cm", "episodes", "successes", "success_pct",
                "ci_low_pct", "ci_high_pct", "mean_steps", "mean_steps_success"]]


def _by_start(rows: pd.DataFrame) -> pd.DataFrame:
    dist = _summary(rows, ["row", "kind", "group", "distance_bin"]).rename(
        columns={"distance_bin": "level"})
    edge = _summary(rows, ["row", "kind", "group", "edge"]).rename(columns={"edge": "level"})
    dist.insert(3, "factor", "distance")
    edge.insert(3, "factor", "edge")
    order = {r: i for i, r in enumerate(rows["row"].cat.categories)}
    out = pd.concat([dist, edge], ignore_index=True)
    out = out.sort_values("row", key=lambda r: r.map(order), kind="stable")
    return out[["row", "kind", "group", "factor", "level", "episodes", "successes",
                "success_pct", "mean_steps"]].reset_index(drop=True)


def _robustness(by_noise: pd.DataFrame) -> pd.DataFrame:
    keys = ["row", "kind", "group"]
    out = by_noise[keys].drop_duplicates().reset_index(drop=True)
    for d, cell in by_noise.groupby("noise_cm", sort=True):
        cell = cell.set_index("row")
        out[f"{_num(d)} cm success %"] = cell.loc[out["row"], "success_pct"].to_numpy()
        out[f"{_num(d)} cm mean steps"] = cell.loc[out["row"], "mean_steps"].to_numpy()
    return out


def _initial_state(by_start: pd.DataFrame, bin_labels: list[str]) -> pd.DataFrame:
    keys = ["row", "kind", "group"]
    out = by_start[keys].drop_duplicates().reset_index(drop=True)
    for factor, levels in (("distance", bin_labels), ("edge", ["x-", "x+"])):
        part = by_start[by_start["factor"] == factor]
        for level in levels:
            cell = part[part["level"] == level].set_index("row")["success_pct"]
            if len(cell) == 0:
                continue  # no start fell in this bin
            name = level if factor == "distance" else f"edge {level}"
            out[name] = [cell.get(r, math.nan) for r in out["row"]]
    return out


# ---------------------------------------------------------------------------- evaluate
def evaluate(target: str | os.PathLike[str], *, partner: str = "expert", seed: int = 0,
             episodes: int = 200, noise_cm: tuple[float, ...] = NOISE_CM,
             backend: BackendName = "kinematic",
             distance_bins_cm: tuple[float, ...] = DISTANCE_BINS_CM) -> EvaluationResult:
    """Success rate and steps to the goal of trained agents under start-position noise.

    Parameters
    ----------
    target
        A study folder (every ``[[participants]]`` agent's ``policies/<id>.npz``, plus
        ``policies/expert.npz`` as a reference row when present; the game configuration from
        ``simulation.json``) or one policy file (``.npz``, played in the thesis' game).
    partner
        The simulated partner on the human's axis: ``"expert"``, ``"novice"`` or ``"median"``
        (see :func:`partner`).
    seed
        Seed of every draw; the same inputs and seed give identical tables.
    episodes
        Episodes per agent and noise level (the paper: 200).
    noise_cm
        Start-position noise levels: half-width ``d`` (cm) of the uniform offset per axis
        (tables list them in increasing order).
    backend
        ``"kinematic"`` (the exact 125 Hz command loop, no arm) or ``"mujoco"`` (the UR3 arm).
    distance_bins_cm
        Left edges of the start-distance bins (cm), increasing; the last bin is open.

    Returns
    -------
    EvaluationResult
        The episodes, the tidy summaries and the paper-layout tables.

    Notes
    -----
    The definitions of noise, success, steps to the goal and start edge, and how episodes share
    their random numbers, are in the module docstring (:mod:`simstudy.evaluate`). Group rows
    pool all episodes of a group's participants (so their success % is the mean of the
    participants' success %); compare groups with a test on the participant rows, not with the
    pooled episodes.

    Examples
    --------
    >>> res = evaluate("sim-main/", partner="expert", seed=0)   # doctest: +SKIP
    >>> res.robustness                                          # doctest: +SKIP
    """
    prt = _partner_arg(partner)
    noise = _noise_arg(noise_cm)
    bins = _bins_arg(distance_bins_cm)
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise SimStudyError(f"episodes must be a whole number of at least 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise SimStudyError(f"seed must be a whole number >= 0, got {seed!r}")
    if backend not in ("kinematic", "mujoco"):
        raise SimStudyError(f"backend must be kinematic or mujoco, got {backend!r}")
    agents, cfg, groups = _read_target(Path(target))
    for a in agents:
        _check_policy(a)
    if cfg.max_steps != _CAP_STEPS:
        raise SimStudyError(f"the study's games last {cfg.max_steps} steps; the evaluation counts "
                            f"timeouts at the original game's cap of {_CAP_STEPS}")
    widest = 100.0 * min(cfg.x_range[1] - cfg.x_range[0], cfg.y_range[1] - cfg.y_range[0]) / 2
    if noise[-1] > widest:
        raise SimStudyError(f"noise of {_num(noise[-1])} cm is more than half the workspace "
                            f"({widest:.1f} cm): every start would be pushed onto its walls; "
                            f"give noise levels up to {widest:.1f} cm (the paper: 0.5 to 5)")
    check_memory(f"an evaluation of {len(agents):,} agents x {len(noise)} noise levels x "
                 f"{int(episodes):,} episodes", evaluation_bytes(len(agents), len(noise),
                                                                 int(episodes)),
                 "play fewer episodes per agent and noise level")
    episodes, seed = int(episodes), int(seed)
    nominal, starts = _starts(cfg, seed, episodes, noise)
    per_chunk = max(1, _MAX_SLOTS // (len(noise) * episodes))
    success, steps = [], []
    for i in range(0, len(agents), per_chunk):
        s, k = _play(agents[i:i + per_chunk], starts, prt, cfg, seed, backend)
        success.append(s)
        steps.append(k)
    won, n_steps = np.concatenate(success), np.concatenate(steps)
    table = _episode_table(agents, noise, nominal, starts, won, n_steps, cfg, bins)
    rows = _rows_with_groups(table, groups)
    by_noise = _by_noise(rows)
    by_start = _by_start(rows)
    settings = {
        "target": str(target), "partner": prt.name, "partner_description": prt.description,
        "partner_profile": asdict(prt.profile), "partner_block": prt.block, "seed": seed,
        "episodes": episodes, "noise_cm": list(noise), "distance_bins_cm": list(bins),
        "backend": backend, "game": asdict(cfg), "simstudy": __version__,
    }
    return EvaluationResult(table, by_noise, by_start, _robustness(by_noise),
                            _initial_state(by_start, _bin_labels(bins)), settings)


def evaluation_bytes(agents: int, levels: int, episodes: int) -> int:
    """An upper estimate of the memory of :func:`evaluate`: the episode table and its copies
    for the group rows (about 600 bytes an episode), and one chunk of episodes played at once
    (a game slot and two random generators each, about 4 KB)."""
    slots = max(_MAX_SLOTS, levels * episodes)
    return 600 * agents * levels * episodes + 4_000 * slots


def _episode_table(agents: list[_Agent], noise: tuple[float, ...], nominal: np.ndarray,
                   starts: np.ndarray, won: np.ndarray, steps: np.ndarray, cfg: GameConfig,
                   bins: tuple[float, ...]) -> pd.DataFrame:
    n_a, n_c, n_e = won.shape
    goal = np.asarray(cfg.goal)
    dist_cm = 100.0 * np.linalg.norm(starts - goal, axis=2)  # (cells, episodes)
    labels = np.array(_bin_labels(bins))
    which = np.searchsorted(np.asarray(bins), dist_cm, side="right") - 1
    edge = np.where(nominal[:, 0] < goal[0], "x-", "x+")
    rep = (n_a, 1, 1)
    table = pd.DataFrame({
        "row": np.repeat([a.row for a in agents], n_c * n_e),
        "kind": np.repeat([a.kind for a in agents], n_c * n_e),
        "group": np.repeat([a.group for a in agents], n_c * n_e),
        "noise_cm": np.tile(np.repeat(np.asarray(noise), n_e), n_a),
        "episode": np.tile(np.arange(n_e), n_a * n_c),
        "edge": pd.Categorical(np.tile(edge, n_a * n_c), categories=["x-", "x+"]),
        "start_x": np.tile(starts[:, :, 0][None], rep).ravel(),
        "start_y": np.tile(starts[:, :, 1][None], rep).ravel(),
        "start_distance_cm": np.tile(dist_cm[None], rep).ravel(),
        "distance_bin": pd.Categorical(np.tile(labels[which][None], rep).ravel(),
                                       categories=labels),
        "success": won.ravel(),
        "steps": steps.ravel(),
    })
    return table


def _partner_arg(name: str) -> Partner:
    if not isinstance(name, str):
        raise SimStudyError(f"partner must be a name ({', '.join(PARTNERS)}), got {name!r}")
    return partner(name)


def _noise_arg(noise_cm: tuple[float, ...]) -> tuple[float, ...]:
    try:
        noise = tuple(float(d) for d in noise_cm)
    except (TypeError, ValueError):
        raise SimStudyError(f"noise_cm must be a list of numbers (cm), got {noise_cm!r}") from None
    if not noise:
        raise SimStudyError("noise_cm is empty; give at least one noise level (cm)")
    if any(not math.isfinite(d) or d < 0 for d in noise):
        raise SimStudyError(f"noise levels must be finite and >= 0 cm, got {list(noise_cm)}")
    if len(set(noise)) != len(noise):
        raise SimStudyError(f"noise levels repeat: {list(noise_cm)}")
    return tuple(sorted(noise))


def _bins_arg(bins_cm: tuple[float, ...]) -> tuple[float, ...]:
    try:
        bins = tuple(float(b) for b in bins_cm)
    except (TypeError, ValueError):
        raise SimStudyError(f"distance_bins_cm must be numbers (cm), got {bins_cm!r}") from None
    if not bins or bins[0] != 0.0 or any(b >= c for b, c in itertools.pairwise(bins)):
        raise SimStudyError(f"distance_bins_cm must start at 0 and increase, got {list(bins_cm)}")
    return bins


# ---------------------------------------------------------------------------- writing
_FILES = ("robustness.csv", "initial_state.csv", "by_noise.csv", "by_start.csv", "episodes.csv",
          "evaluation.json", "index.html")


WRITER = "simstudy evaluate"
"""The writer of an evaluation's folder, as :mod:`hrcstats.outputs` names it."""


def check_evaluation_folder(out_dir: str | os.PathLike[str],
                            target: str | os.PathLike[str]) -> Path:
    """Refuse, before any work, an output folder that an evaluation of ``target`` may not
    write: a file, a folder with entries an evaluation did not write, ``target`` itself or a
    folder holding it (:func:`hrcstats.outputs.check_output_folder`)."""
    with output_errors():
        return check_output_folder(out_dir, writer=WRITER, inputs=(target,))


def write_evaluation(result: EvaluationResult, out_dir: str | os.PathLike[str]) -> Path:
    """Write the tables as CSV, ``evaluation.json`` and ``index.html`` into ``out_dir``.

    ``robustness.csv`` and ``initial_state.csv`` are the paper-layout tables (numbers rounded
    to 0.1); ``by_noise.csv``, ``by_start.csv`` and ``episodes.csv`` are the tidy tables at full
    precision, written safe for spreadsheets (:func:`hrcstats.outputs.write_csv`: an id that
    starts like a formula is prefixed with a quote). The folder is written beside ``out_dir``
    and replaces it only when complete (:func:`hrcstats.outputs.replace_output`); a folder that
    an evaluation did not write, or that holds the evaluated study, is refused.

    Returns
    -------
    pathlib.Path
        The path of ``index.html``.
    """
    target = result.settings["target"]
    out = check_evaluation_folder(out_dir, target)
    with output_errors(), replace_output(out, writer=WRITER, inputs=(target,)) as tmp:
        write_csv(result.robustness.round(1), tmp / "robustness.csv", index=False)
        write_csv(result.initial_state.round(1), tmp / "initial_state.csv", index=False)
        write_csv(result.by_noise, tmp / "by_noise.csv", index=False)
        write_csv(result.by_start, tmp / "by_start.csv", index=False)
        write_csv(result.episodes, tmp / "episodes.csv", index=False)
        (tmp / "evaluation.json").write_text(
            json.dumps(result.settings, indent=1, sort_keys=True) + "\n", encoding="utf-8",
            newline="")
        (tmp / "index.html").write_text(_render_html(result), encoding="utf-8", newline="")
    return out / "index.html"


def _cell(x: Any, digits: int = 1) -> str:
    if isinstance(x, float | np.floating):
        return "" if math.isnan(x) else f"{x:.{digits}f}"
    return html.escape(str(x))


def _html_table(frame: pd.DataFrame, caption: str) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    body = "".join("<tr>" + "".join(f"<td>{_cell(v)}</td>" for v in row) + "</tr>\n"
                   for row in frame.itertuples(index=False))
    return (f"<table>\n<caption>{html.escape(caption)}</caption>\n<thead><tr>{head}</tr></thead>"
            f"\n<tbody>\n{body}</tbody>\n</table>\n")


def _render_html(result: EvaluationResult) -> str:
    """The self-contained HTML page of an evaluation (no scripts, no external files)."""
    s = result.settings
    noise = ", ".join(_num(d) for d in s["noise_cm"])
    first = result.by_start[result.by_start["row"] == result.by_start["row"].iloc[0]]
    counts = first.loc[:, ["factor", "level", "episodes"]]  # the same for every agent
    esc = html.escape
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>Evaluation: {esc(s["target"])}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em; max-width: 75em; }}
table {{ border-collapse: collapse; margin: 1em 0 2em; }}
caption {{ text-align: left; font-weight: bold; padding-bottom: 0.4em; }}
th, td {{ border-bottom: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }}
th:nth-child(-n+3), td:nth-child(-n+3) {{ text-align: left; }}
</style>
</head>
<body>
<h1>Evaluation of {esc(s["target"])}</h1>
<p>Partner: {esc(s["partner"])} ({esc(s["partner_description"])}). {s["episodes"]} episodes
per agent and noise level, seed {s["seed"]}, {esc(s["backend"])} physics, simstudy
{esc(s["simstudy"])}.</p>
<p>Start-position noise of d cm: the nominal start is drawn as the study's game draws it
({esc(s["game"]["start_mode"])}), an offset uniform in [-d, d] cm is added on each axis and the
start is clipped to the workspace. Start edge: the side of the nominal start on the agent's
axis (x- at goal x - {_num(100 * s["game"]["start_offset"])} cm, x+ the other). Success: the
goal is reached within the 150-step cap. Mean steps: over all episodes, a timeout counting 150.
Agents sample their stochastic policy. Every agent and noise level meets the same starts and
random numbers. Group rows pool the episodes of a group's participants.
Noise levels: {noise} cm.</p>
{_html_table(result.robustness, "Success % and mean steps to the goal by start-position noise")}
{_html_table(result.initial_state, "Success % by initial state (all noise levels pooled)")}
{_html_table(counts, "Episodes per agent in each initial-state level")}
</body>
</html>
"""
