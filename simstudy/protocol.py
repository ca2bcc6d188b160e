"""The study protocol: familiarisation, baseline, batches of training games, offline sessions,
test games; presets for the thesis' main study, its follow-up, and a smoke test.

Flow of one participant (thesis chapter 5.2 and ``scripts/game_control_sign.py``):

1. familiarisation: human-only games on the human's axis (10 s, speed tolerance 0.02 m/s);
2. baseline: test games with a uniformly random agent;
3. ``batches`` times: training games (transitions stored; the agent acts uniformly at random
   while the original's ``test_count <= stop_random_agent`` (10), i.e. in the first training
   batch, then samples its policy), one offline session of ``updates_per_session`` gradient
   updates, then test games (stochastic policy, nothing stored).

All participants of a study play at once, one slot of the vectorised game each; the agents train
together as one batched :class:`~simstudy.sac.DiscreteSAC`. :func:`run_study` checkpoints after
the baseline and after every batch, and resumes from the last checkpoint.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from simstudy.errors import SimStudyError
from simstudy.game import AGENT_ACCELERATIONS, GameConfig, KinematicBackend, TeamGame
from simstudy.humans import ControllerParams, HumanProfile, HumanTeam, sample_profiles
from simstudy.sac import DiscreteSAC, SACConfig

__all__ = ["PRESETS", "ProtocolConfig", "StudyConfig", "StudyRecords", "preset", "run_study"]

BackendName = Literal["mujoco", "kinematic"]
CHECKPOINT_FORMAT = 4
"""Version of the checkpoint contents; raised whenever they change, so that an old checkpoint is
refused with an explanation instead of failing half-way through a restore."""


@dataclass(frozen=True)
class ProtocolConfig:
    """Counts of the protocol; every one configurable."""

    familiarisation_games: int = 10
    """human-only games before the baseline"""
    familiarisation_max_s: float = 10.0
    """timeout of a familiarisation game (s)"""
    familiarisation_goal_velocity: float = 0.02
    """speed tolerance of a familiarisation game (m/s)"""
    games_per_block: int = 10
    """games of the baseline, of each training batch and of each test block"""
    batches: int = 5
    """batches of (training games, offline session, test games)"""
    updates_per_session: int = 14_000
    """gradient updates of one offline session"""
    random_agent_until_test_games: int = 10
    """the agent plays uniformly at random while fewer than this many test games are done
    plus the batch right after (the original's ``test_count <= stop_random_agent``)"""
    rest_s: float = 180.0
    """time of an offline session, for the log clock (s)"""
    between_games_s: float = 9.0
    """reset + countdown between games, for the log clock (s)"""


@dataclass(frozen=True)
class StudyConfig:
    """What a simulated study is: design, protocol, agent, game, physics."""

    name: str
    title: str
    participants: int
    groups: tuple[str, ...] = ("NoTL",)
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    game: GameConfig = field(default_factory=GameConfig)
    backend: BackendName = "mujoco"
    torch_threads: int = 1
    """torch threads for training. One: the batched update is a few hundred small kernels, and
    on a 2-core machine a second thread made it slower (18 against 12 ms per update of 16
    agents), as did two processes of 8 agents each (13 ms each)."""

    def fingerprint(self, seed: int) -> str:
        """A hash of the checkpoint format, the configuration, the simulated participants'
        controller and the seed (a checkpoint only resumes the same run of the same code)."""
        blob = json.dumps({"format": CHECKPOINT_FORMAT, "config": asdict(self),
                           "humans": asdict(ControllerParams()), "seed": seed},
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def block_labels(self) -> list[str]:
        return ["Baseline", *[str(b) for b in range(2, self.protocol.batches + 2)]]


PRESETS: dict[str, StudyConfig] = {
    "thesis-main": StudyConfig(
        name="thesis-main",
        title="Simulated main study (no transfer): tanh, target entropy 0.98 ln 3",
        participants=16,
        sac=SACConfig(activation="tanh", target_entropy_ratio=0.98),
    ),
    "thesis-followup": StudyConfig(
        name="thesis-followup",
        title="Simulated follow-up study (no transfer): ReLU, target entropy 0.4 nats",
        participants=8,
        protocol=ProtocolConfig(batches=7),
        sac=SACConfig(activation="relu", target_entropy=0.4),
    ),
    "smoke": StudyConfig(
        name="smoke",
        title="Smoke test: a tiny simulated study",
        participants=2,
        protocol=ProtocolConfig(familiarisation_games=1, games_per_block=2, batches=2,
                                updates_per_session=20, random_agent_until_test_games=2),
        sac=SACConfig(batch_size=32, target_entropy=0.4, activation="relu"),
        torch_threads=1,
    ),
}
"""The named presets of ``simstudy run --preset``."""


def preset(name: str, *, participants: int | None = None,
           backend: BackendName | None = None) -> StudyConfig:
    """A preset, optionally with another number of participants or physics backend."""
    if name not in PRESETS:
        raise SimStudyError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    cfg = PRESETS[name]
    if participants is not None:
        if participants < 1:
            raise SimStudyError(f"participants must be at least 1, got {participants}")
        cfg = replace(cfg, participants=participants)
    if backend is not None:
        cfg = replace(cfg, backend=backend)
    return cfg


@dataclass
class StudyRecords:
    """Everything a run produced, per participant (what the writer turns into files)."""

    ids: list[str]
    groups: list[str]
    profiles: list[HumanProfile]
    games: list[list[dict[str, Any]]]
    """per participant: one dict per game, in play order (all phases)"""
    steps: list[list[np.ndarray]]
    """per participant: one array per game, rows of :data:`STEP_FIELDS`"""
    sessions: list[list[dict[str, Any]]]
    """per participant: one dict per offline session"""


STEP_FIELDS = ("x", "y", "vx", "vy", "x_next", "y_next", "vx_next", "vy_next", "human_action",
               "agent_action", "human_acc", "agent_acc", "reward")


def _make_backend(cfg: StudyConfig, n: int):
    if cfg.backend == "kinematic":
        return KinematicBackend(n, cfg.game)
    from simstudy.robot import MujocoBackend

    return MujocoBackend(n, cfg.game)


class _Run:
    """The state of a running study (everything a checkpoint holds, except the backend)."""

    def __init__(self, cfg: StudyConfig, seed: int) -> None:
        import torch

        torch.set_num_threads(cfg.torch_threads)
        # Tiny gradients of saturated tanh units become subnormal floats, on which x86 CPUs
        # are many times slower (a 14,000-update session took 4x longer); flush them to zero.
        torch.set_flush_denormal(True)
        torch.manual_seed(seed)  # the only global seeding; all draws use the generators below
        self.cfg = cfg
        n = cfg.participants
        root = np.random.SeedSequence(seed)
        population, *people = root.spawn(n + 1)
        streams = [p.spawn(4) for p in people]
        self.start_rngs = [np.random.default_rng(s[0]) for s in streams]
        self.human_rngs = [np.random.default_rng(s[1]) for s in streams]
        self.action_rngs = [np.random.default_rng(s[2]) for s in streams]
        sac_rngs = [np.random.default_rng(s[3]) for s in streams]
        profiles = sample_profiles(n, np.random.default_rng(population))
        groups = [cfg.groups[i % len(cfg.groups)] for i in range(n)]
        width = max(2, len(str(n)))
        self.records = StudyRecords(
            ids=[f"S{i + 1:0{width}d}" for i in range(n)], groups=groups, profiles=profiles,
            games=[[] for _ in range(n)], steps=[[] for _ in range(n)],
            sessions=[[] for _ in range(n)])
        self.humans = HumanTeam(profiles, cfg.game.goal[1], cfg.game.human_acceleration)
        self.agent = DiscreteSAC(n, cfg.sac, sac_rngs)
        self.test_count = 0
        self.clock = np.zeros(n)  # seconds since the participant's start, for log times
        self.stage = 0
        self.timing = {"physics": 0.0, "action": 0.0, "training": 0.0, "human": 0.0}

    # -------------------------------------------------------------- checkpoints
    def snapshot(self, backend) -> bytes:
        # The humans' keys, delay lines, skill and pace are not kept: every play() sets them
        # for all slots before the first decision.
        state = {
            "stage": self.stage, "test_count": self.test_count, "clock": self.clock,
            "records": self.records, "agent": self.agent.state(),
            "rngs": [[r.bit_generator.state for r in rs] for rs in
                     (self.start_rngs, self.human_rngs, self.action_rngs)],
            "backend": backend.snapshot(),
        }
        return pickle.dumps(state, protocol=5)

    def restore(self, blob: bytes, backend) -> None:
        state = pickle.loads(blob)  # our own checkpoint file, written by snapshot()
        self.stage, self.test_count = state["stage"], state["test_count"]
        self.clock = state["clock"]
        self.records = state["records"]
        self.agent.load_state(state["agent"])
        for rs, ss in zip((self.start_rngs, self.human_rngs, self.action_rngs), state["rngs"],
                          strict=True):
            for r, s in zip(rs, ss, strict=True):
                r.bit_generator.state = s
        backend.restore(state["backend"])

    # -------------------------------------------------------------- playing
    def play(self, game: TeamGame, phase: str, n_games: int, practice_block: int,
             agent_mode: Literal["random", "policy", "none"], block: int) -> None:
        import time

        n = self.cfg.participants
        all_slots = np.arange(n)
        self.humans.set_block(all_slots, np.full(n, practice_block))
        played = np.zeros(n, np.int64)
        game_rows: list[list[np.ndarray]] = [[] for _ in range(n)]
        starts = game.reset(all_slots, self.start_rngs)
        self.humans.start_game(all_slots, game.observe(all_slots))
        start_of = {int(s): starts[i] for i, s in enumerate(all_slots)}
        distance = np.zeros(n)
        first_in_phase = [sum(g["phase"] == phase for g in self.records.games[s]) for s in range(n)]
        while True:
            slots = np.flatnonzero(played < n_games)
            if len(slots) == 0:
                break
            obs = game.observe(slots)
            t0 = time.perf_counter()
            key, human_acc, switch = self.humans.act(slots, obs, self.human_rngs)
            t1 = time.perf_counter()
            if agent_mode == "random":
                action = np.array([self.action_rngs[i].integers(3) for i in slots])
            elif agent_mode == "policy":
                action = self.agent.sample_actions(obs, slots, self.action_rngs)
            else:
                action = np.zeros(len(slots), np.int64)
            t2 = time.perf_counter()
            res = game.step(slots, action, human_acc, switch)
            t3 = time.perf_counter()
            self.timing["human"] += t1 - t0
            self.timing["action"] += t2 - t1
            self.timing["physics"] += t3 - t2
            if phase == "train":
                self.agent.buffer.add(slots, res.obs, action, res.reward, res.next_obs,
                                      res.won.astype(float))
            agent_acc = AGENT_ACCELERATIONS[action]
            rows = np.column_stack([res.obs, res.next_obs, key * 0.1, action,
                                    human_acc, agent_acc, res.reward])
            distance[slots] += np.linalg.norm(res.next_obs[:, :2] - res.obs[:, :2], axis=1)
            for j, s in enumerate(slots):
                game_rows[s].append(rows[j])
            finished = slots[res.done]
            for j in np.flatnonzero(res.done):
                s = int(slots[j])
                steps = int(res.step[j])
                reward_sum = float(sum(r[-1] for r in game_rows[s]))
                self.records.steps[s].append(np.array(game_rows[s]))
                self.records.games[s].append({
                    "phase": phase, "block": block,
                    "game": first_in_phase[s] + int(played[s]) + 1,
                    "outcome": "win" if bool(res.won[j]) else "loss",
                    "reward_sum": reward_sum, "steps": steps,
                    "duration_s": steps * game.cfg.step_s,
                    "distance_m": float(distance[s]),
                    "start_x": float(start_of[s][0]), "start_y": float(start_of[s][1]),
                    "t_start": float(self.clock[s]),
                })
                self.clock[s] += steps * game.cfg.step_s + self.cfg.protocol.between_games_s
                game_rows[s] = []
                distance[s] = 0.0
                played[s] += 1
            again = finished[played[finished] < n_games]
            if len(again):
                new = game.reset(again, self.start_rngs)
                self.humans.start_game(again, game.observe(again))
                for i, s in enumerate(again):
                    start_of[int(s)] = new[i]
        if phase == "test":
            self.test_count += n_games

    def train(self, session: int, on_chunk: Callable[[int, int], None] | None = None) -> None:
        import time

        t0 = time.perf_counter()
        stats = self.agent.train(self.cfg.protocol.updates_per_session, on_chunk=on_chunk)
        self.timing["training"] += time.perf_counter() - t0
        for i in range(self.cfg.participants):
            self.records.sessions[i].append({
                "session": session, "updates": stats.updates,
                "critic_loss": float(stats.critic_loss[i]),
                "actor_loss": float(stats.actor_loss[i]), "alpha": float(stats.alpha[i]),
                "entropy": float(stats.entropy[i]), "demo_share": 0.0,
                "t_start": float(self.clock[i]),
            })
            self.clock[i] += self.cfg.protocol.rest_s


def _stages(cfg: StudyConfig) -> list[tuple[str, int]]:
    """The checkpointed stages: ("fam+baseline", 0), then ("batch", b) for b = 1..batches."""
    return [("start", 0), *[("batch", b) for b in range(1, cfg.protocol.batches + 1)]]


def run_study(cfg: StudyConfig, out: str | os.PathLike[str], *, seed: int = 0,
              progress: Callable[[str, int, int], None] | None = None,
              stop_after: int | None = None) -> Path:
    """Simulate a study and write its folder to ``out``; resume an interrupted run.

    Parameters
    ----------
    cfg
        The study (see :data:`PRESETS`).
    out
        The study folder to create. It must not exist yet (a finished run is never
        overwritten). Work in progress and the checkpoint live in ``<out>.partial/``.
    seed
        Seed of every random draw; the same seed gives a byte-identical folder.
    progress
        Called as ``progress(description, done, total)`` after every stage, and with the
        stages done so far after every chunk of updates of an offline session (see
        :meth:`~simstudy.sac.DiscreteSAC.train`).
    stop_after
        Stop (without writing the folder) after this many stages; for tests of resuming.

    Returns
    -------
    pathlib.Path
        The study folder.
    """
    from simstudy.writer import StudyWriter

    out = Path(out)
    if (out / "study.toml").exists():
        raise SimStudyError(f"{out} already holds a study; choose another --out or delete it")
    if out.exists() and not out.is_dir():
        raise SimStudyError(f"{out} is a file; --out must name a new folder")
    if out.is_dir() and any(out.iterdir()):
        raise SimStudyError(f"{out} is a folder with other files in it; --out must name a new "
                            "(or empty) folder")
    _check(cfg)
    partial = out.with_name(out.name + ".partial")
    checkpoint = partial / "checkpoint.pkl"
    fingerprint = cfg.fingerprint(seed)
    run = _Run(cfg, seed)
    backend = _make_backend(cfg, cfg.participants)
    if checkpoint.is_file():
        header, _, blob = checkpoint.read_bytes().partition(b"\n")
        if header.decode() == fingerprint:
            run.restore(blob, backend)
        else:
            raise SimStudyError(
                f"{partial} holds a checkpoint of another configuration or seed, or of another "
                "simstudy version; delete it or rerun with the same options")
    partial.mkdir(parents=True, exist_ok=True)
    game = TeamGame(cfg.participants, backend, cfg.game)
    p = cfg.protocol
    fam_cfg = replace(cfg.game, start_mode="human-axis",
                      max_steps=round(p.familiarisation_max_s / cfg.game.step_s),
                      goal_velocity=p.familiarisation_goal_velocity)
    fam_game = TeamGame(cfg.participants, backend, fam_cfg)
    stages = _stages(cfg)
    done_now = 0

    def training_progress(done: int, total: int) -> None:
        if progress is not None:
            progress(f"batch {stages[run.stage][1]} of {p.batches}: {done:,} of {total:,} "
                     "updates", run.stage, len(stages))

    while run.stage < len(stages):
        kind, b = stages[run.stage]
        if kind == "start":
            if p.familiarisation_games:
                run.play(fam_game, "familiarisation", p.familiarisation_games, 1, "none", 1)
            run.play(game, "test", p.games_per_block, 2, "random", 1)
            label = "familiarisation and baseline"
        else:
            random_agent = run.test_count <= p.random_agent_until_test_games
            run.play(game, "train", p.games_per_block, 2 * b + 1,
                     "random" if random_agent else "policy", b)
            run.train(b, on_chunk=training_progress)
            run.play(game, "test", p.games_per_block, 2 * b + 2,
                     "random" if run.test_count < p.random_agent_until_test_games else "policy",
                     b + 1)
            label = f"batch {b} of {p.batches}"
        run.stage += 1
        tmp = checkpoint.with_suffix(".tmp")
        tmp.write_bytes(fingerprint.encode() + b"\n" + run.snapshot(backend))
        os.replace(tmp, checkpoint)
        if progress is not None:
            progress(label, run.stage, len(stages))
        done_now += 1
        if stop_after is not None and done_now >= stop_after and run.stage < len(stages):
            return partial
    with StudyWriter(out, cfg, seed=seed) as writer:
        writer.write(run.records)
    for f in (checkpoint,):
        f.unlink(missing_ok=True)
    try:
        partial.rmdir()
    except OSError:
        pass
    run_timing.update(run.timing)
    return out


run_timing: dict[str, float] = {}
"""Seconds spent in physics, action selection, humans and training by the last
:func:`run_study` call of this process (for ``benchmarks/bench_sim.py``)."""


def _check(cfg: StudyConfig) -> None:
    p = cfg.protocol
    for name in ("games_per_block", "batches"):
        if getattr(p, name) < 1:
            raise SimStudyError(f"protocol {name} must be at least 1, got {getattr(p, name)}")
    if p.updates_per_session < 0:
        raise SimStudyError("protocol updates_per_session must be >= 0")
    if not math.isclose(cfg.game.step_s, 0.2):
        raise SimStudyError("the game's decision period must be 0.2 s (25 cycles of 8 ms)")
