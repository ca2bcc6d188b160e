"""Teams playing the protocol together: simulated humans, one batched agent, their records.

A :class:`Session` plays the stages of the protocol (:func:`stages`: familiarisation and
baseline, then the batches of training games, offline session and test games; see
:mod:`simstudy.protocol` for the flow) for the participants of a study, for the expert's session
and for the initialised agents' block (:mod:`simstudy.transfer`). Its state goes into the
checkpoints (:meth:`Session.state`), as plain values and arrays for :mod:`simstudy.checkpoint`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Literal, Protocol

import numpy as np

from simstudy.agents import TeamAgents
from simstudy.config import Condition, StudyConfig
from simstudy.game import AGENT_ACCELERATIONS, Backend, KinematicBackend, TeamGame
from simstudy.humans import HumanProfile, HumanTeam, sample_profiles
from simstudy.policy import Policy
from simstudy.records import SESSION_FIELDS, StudyRecords

__all__ = ["AgentModel", "Session", "familiarisation_game", "make_backend", "stages"]


class AgentModel(Protocol):
    """What a :class:`Session` asks of its agents, slot by slot: a
    :class:`~simstudy.agents.TeamAgents` of its own, or its slots of one shared by several
    studies (:mod:`simstudy.batch`)."""

    def sample_actions(self, obs: np.ndarray, slots: np.ndarray,
                       rngs: list[np.random.Generator]) -> np.ndarray: ...

    def add(self, slots: np.ndarray, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            next_obs: np.ndarray, done: np.ndarray, end: np.ndarray,
            human_key: np.ndarray) -> None: ...

    def add_demonstrations(self, slot: int, demos: dict[str, np.ndarray]) -> None: ...

    def set_networks(self, slot: int, arrays: dict[str, np.ndarray]) -> None: ...

    def networks(self, slot: int) -> dict[str, np.ndarray]: ...

    def policy(self, slot: int, **meta: Any) -> Policy: ...

    def pretrain(self, updates: int, on_chunk: Callable[[int, int], None] | None = None,
                 ) -> dict[str, np.ndarray]: ...

    def train(self, updates: int, demo_share: np.ndarray,
              on_chunk: Callable[[int, int], None] | None = None) -> dict[str, np.ndarray]: ...

    def state(self) -> dict[str, Any]: ...

    def load_state(self, state: dict[str, Any]) -> None: ...


def make_backend(cfg: StudyConfig, n: int) -> Backend:
    """The physics of ``n`` slots: the kinematic backend, or the MuJoCo arm."""
    if cfg.backend == "kinematic":
        return KinematicBackend(n, cfg.game)
    from simstudy.robot import MujocoBackend  # mujoco only where it runs

    return MujocoBackend(n, cfg.game)


class Session:
    """Teams playing the protocol together: simulated humans, one batched agent, records.

    Used for the participants of a study, for the expert's session and for the initialised
    agents' block (:mod:`simstudy.transfer`). ``entropy`` is the root of every random draw: the
    teams' profiles (when drawn from the population) and one set of streams per team (starts,
    human, actions, agent, PPR). ``shared_agents=True`` leaves :attr:`agent` to the caller,
    who builds one model for several sessions from their :attr:`sac_rngs` and
    :attr:`entropy_targets` (:mod:`simstudy.batch`). ``train_processes``: the processes the
    SAC agents' offline sessions are sharded over (:class:`~simstudy.sac.DiscreteSAC`; the
    same bits for any value).
    """

    def __init__(self, cfg: StudyConfig, entropy: np.random.SeedSequence,
                 profiles: list[HumanProfile] | None = None, ids: list[str] | None = None,
                 expert_policy: Policy | None = None, shared_agents: bool = False,
                 train_processes: int | Literal["auto"] = 1) -> None:
        self.cfg = cfg
        n = cfg.participants
        population, *people = entropy.spawn(n + 1)
        streams = [p.spawn(5) for p in people]
        self.start_rngs = [np.random.default_rng(s[0]) for s in streams]
        self.human_rngs = [np.random.default_rng(s[1]) for s in streams]
        self.action_rngs = [np.random.default_rng(s[2]) for s in streams]
        self.sac_rngs = [np.random.default_rng(s[3]) for s in streams]
        """the agents' generators (initial weights, replay sampling)"""
        self.ppr_rngs = [np.random.default_rng(s[4]) for s in streams]
        if profiles is None:
            profiles = sample_profiles(n, np.random.default_rng(population))
        groups = [cfg.groups[i % len(cfg.groups)] for i in range(n)]
        self.conditions: list[Condition] = [cfg.condition(g) for g in groups]
        width = max(2, len(str(n)))
        self.records = StudyRecords.empty(ids or [f"S{i + 1:0{width}d}" for i in range(n)],
                                          groups, profiles)
        self.humans = HumanTeam(profiles, cfg.game.goal[1], cfg.game.human_acceleration)
        self.entropy_targets = np.array([cfg.sac.entropy_target if c.target_entropy is None
                                         else c.target_entropy for c in self.conditions])
        """the agents' target entropies (nats)"""
        self.agent: AgentModel
        if not shared_agents:
            self.agent = TeamAgents(self.conditions, cfg.sac, self.sac_rngs,
                                    self.entropy_targets, device=cfg.device,
                                    processes=train_processes)
        self.expert_policy = expert_policy
        self.test_count = 0
        self.train_games = np.zeros(n, np.int64)  # training games played (PPR's schedule)
        self.clock = np.zeros(n)  # seconds since the participant's start, for log times
        self.stage = 0
        self.imitation: dict[str, np.ndarray] | None = None
        """the AMAC agents' stage-1 statistics"""
        self.timing = {"physics": 0.0, "action": 0.0, "training": 0.0, "human": 0.0}

    # -------------------------------------------------------------- checkpoints
    def state(self, backend: Backend) -> dict[str, Any]:
        """Everything needed to continue bit for bit (with the backend's state): counters,
        records, the agents, every random generator. The humans' keys, delay lines, skill and
        pace are not kept: every play() sets them for all slots before the first decision."""
        return {
            "stage": self.stage, "test_count": self.test_count, "clock": self.clock,
            "train_games": self.train_games, "records": self.records.state(),
            "imitation": self.imitation,
            "agent": self.agent.state(),
            "rngs": [[r.bit_generator.state for r in rs] for rs in
                     (self.start_rngs, self.human_rngs, self.action_rngs, self.ppr_rngs)],
            "backend": backend.snapshot(),
        }

    def load_state(self, state: dict[str, Any], backend: Backend) -> None:
        """Continue from :meth:`state`."""
        self.stage, self.test_count = state["stage"], state["test_count"]
        self.clock, self.train_games = state["clock"], state["train_games"]
        self.records = StudyRecords.from_state(state["records"])
        self.imitation = state["imitation"]
        self.agent.load_state(state["agent"])
        for rs, ss in zip((self.start_rngs, self.human_rngs, self.action_rngs, self.ppr_rngs),
                          state["rngs"], strict=True):
            for r, s in zip(rs, ss, strict=True):
                r.bit_generator.state = s
        backend.restore(state["backend"])

    # -------------------------------------------------------------- playing
    def play(self, game: TeamGame, phase: str, n_games: int, practice_block: int,
             random_agent: np.ndarray | bool, block: int, agent: bool = True) -> None:
        """Every slot plays ``n_games`` games of ``phase``; slots where ``random_agent`` holds
        get a uniformly random agent, the others sample their policy (``agent=False``: the
        agent does not act, familiarisation)."""
        n = self.cfg.participants
        random_agent = np.broadcast_to(np.asarray(random_agent, bool), (n,))
        ppr = np.array([c.transfer == "ppr" for c in self.conditions]) & (phase == "train")
        all_slots = np.arange(n)
        self.humans.set_block(all_slots, np.full(n, practice_block))
        played = np.zeros(n, np.int64)
        game_rows: list[list[np.ndarray]] = [[] for _ in range(n)]
        starts = self._start_games(game, all_slots)
        start_of = {int(slot): starts[i] for i, slot in enumerate(all_slots)}
        distance = np.zeros(n)
        first_in_phase = [sum(g["phase"] == phase for g in self.records.games[s]) for s in range(n)]
        if phase == "train":
            self.train_games += 1
        while True:
            slots = np.flatnonzero(played < n_games)
            if len(slots) == 0:
                break
            obs = game.observe(slots)
            t0 = time.perf_counter()
            key, human_acc, switch = self.humans.act(slots, obs, self.human_rngs)
            t1 = time.perf_counter()
            action = np.zeros(len(slots), np.int64)
            if agent:
                rand = random_agent[slots]
                if np.any(~rand):
                    action[~rand] = self.agent.sample_actions(obs[~rand], slots[~rand],
                                                              self.action_rngs)
                for j in np.flatnonzero(rand):
                    action[j] = self.action_rngs[slots[j]].integers(3)
            expert_acted = np.zeros(len(slots))
            for j in np.flatnonzero(ppr[slots]):
                s = int(slots[j])
                c = self.conditions[s].ppr
                step = len(game_rows[s])
                # Tsitos's code: ppr_request = randint(100) / 100; the expert acts if < psi
                if self.ppr_rngs[s].integers(100) / 100 < c.psi(int(self.train_games[s]), step):
                    assert self.expert_policy is not None
                    u = self.ppr_rngs[s].random(1)
                    action[j] = self.expert_policy.sample(obs[j : j + 1], u)[0]
                    expert_acted[j] = 1.0
            t2 = time.perf_counter()
            res = game.step(slots, action, human_acc, switch)
            t3 = time.perf_counter()
            self.timing["human"] += t1 - t0
            self.timing["action"] += t2 - t1
            self.timing["physics"] += t3 - t2
            if phase == "train":
                terminal = res.done if self.cfg.protocol.timeout_terminal else res.won
                self.agent.add(slots, res.obs, action, res.reward, res.next_obs,
                               terminal.astype(float), res.done.astype(float), key)
            agent_acc = AGENT_ACCELERATIONS[action]
            rows = np.column_stack([res.obs, res.next_obs, key * 0.1, action,
                                    human_acc, agent_acc, res.reward, expert_acted])
            distance[slots] += np.linalg.norm(res.next_obs[:, :2] - res.obs[:, :2], axis=1)
            for row, slot_id in zip(rows, slots, strict=True):
                game_rows[int(slot_id)].append(row)
            finished = slots[res.done]
            for j in np.flatnonzero(res.done):
                s = int(slots[j])
                steps = int(res.step[j])
                reward_sum = float(sum(r[12] for r in game_rows[s]))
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
                if phase == "train":
                    self.train_games[again] += 1
                new = self._start_games(game, again)
                for i, slot in enumerate(again):
                    start_of[int(slot)] = new[i]
        if phase == "test":
            self.test_count += n_games

    def _start_games(self, game: TeamGame, slots: np.ndarray) -> np.ndarray:
        """New games in ``slots``: the start drawn and reached, the human's keys released, then
        the countdown (:attr:`~simstudy.game.GameConfig.countdown`), in which the human plays
        and the agent does not; returns the drawn starts."""
        starts = game.reset(slots, self.start_rngs)
        self.humans.start_game(slots, game.observe(slots))
        todo = np.array([game.cfg.sample_countdown(self.start_rngs[s]) for s in slots], np.int64)
        for d in range(int(todo.max(initial=0))):
            active = slots[todo > d]
            _, human_acc, switch = self.humans.act(active, game.observe(active), self.human_rngs)
            game.countdown(active, human_acc, switch)
        return starts

    def offline_request(self, kind: str, b: int) -> tuple[str, int, np.ndarray] | None:
        """What the offline part of stage ``(kind, b)`` asks of the agents: ``("pretrain",
        updates, shares)`` for stage 1 of the AMAC agents at the start, ``("train", updates,
        shares)`` for the offline session of batch ``b`` (``shares``: each slot's
        demonstration share, LfD's), ``None`` when the stage has none."""
        if kind == "start":
            amac = [c.amac.pretrain_updates for c in self.conditions if c.transfer == "amac"]
            if not amac:
                return None
            return "pretrain", amac[0], np.zeros(self.cfg.participants)
        share = np.array([c.lfd.demo_shares[b - 1] if c.transfer == "lfd" else 0.0
                          for c in self.conditions])
        return "train", self.cfg.protocol.updates_per_session, share

    def offline(self, kind: str, b: int,
                on_chunk: Callable[[int, int], None] | None = None) -> None:
        """The offline part of stage ``(kind, b)`` (:meth:`offline_request`): stage 1 of the
        AMAC agents, or the offline session ``b`` of every agent (LfD: with its demonstration
        share), its statistics recorded per participant."""
        request = self.offline_request(kind, b)
        if request is None:
            return
        what, updates, share = request
        t0 = time.perf_counter()
        if what == "pretrain":
            self.imitation = self.agent.pretrain(updates, on_chunk=on_chunk)
            self.timing["training"] += time.perf_counter() - t0
            return
        stats = self.agent.train(updates, demo_share=share, on_chunk=on_chunk)
        self.timing["training"] += time.perf_counter() - t0
        for i in range(self.cfg.participants):
            self.records.sessions[i].append({
                "session": b, "updates": updates if updates > 0 else 0,
                **{f: float(stats[f][i]) for f in SESSION_FIELDS},
                "demo_share": float(share[i]), "t_start": float(self.clock[i]),
            })
            self.clock[i] += self.cfg.protocol.rest_s

    def play_before_offline(self, kind: str, b: int, game: TeamGame,
                            fam_game: TeamGame) -> None:
        """The games of stage ``(kind, b)`` before its offline part: familiarisation and
        baseline at the start, the training games of batch ``b``."""
        p = self.cfg.protocol
        if kind == "start":
            if p.familiarisation_games:
                self.play(fam_game, "familiarisation", p.familiarisation_games, 1, True, 1,
                          agent=False)
            self.play(game, "test", p.games_per_block, 2, True, 1)
            return
        initialised = np.array([c.initialised_agent for c in self.conditions])
        random_agent = (self.test_count <= p.random_agent_until_test_games) & ~initialised
        self.play(game, "train", p.games_per_block, 2 * b + 1, random_agent, b)

    def play_after_offline(self, kind: str, b: int, game: TeamGame) -> str:
        """The games of stage ``(kind, b)`` after its offline part (the test games of batch
        ``b``); return the stage's description."""
        p = self.cfg.protocol
        if kind == "start":
            return "familiarisation and baseline"
        initialised = np.array([c.initialised_agent for c in self.conditions])
        self.play(game, "test", p.games_per_block, 2 * b + 2,
                  (self.test_count < p.random_agent_until_test_games) & ~initialised, b + 1)
        return f"batch {b} of {p.batches}"

    def run_stage(self, kind: str, b: int, game: TeamGame, fam_game: TeamGame,
                  on_chunk: Callable[[int, int], None] | None = None) -> str:
        """Play one checkpointed stage; return its description. The three parts are apart
        so that :mod:`simstudy.batch` can run the offline parts of several sessions as one."""
        self.play_before_offline(kind, b, game, fam_game)
        self.offline(kind, b, on_chunk=on_chunk)
        return self.play_after_offline(kind, b, game)


def stages(cfg: StudyConfig) -> list[tuple[str, int]]:
    """The checkpointed stages: ("start", 0) (familiarisation and baseline), then ("batch", b)
    for b = 1..batches."""
    return [("start", 0), *[("batch", b) for b in range(1, cfg.protocol.batches + 1)]]


def familiarisation_game(cfg: StudyConfig, n: int, backend: Backend) -> TeamGame:
    """The familiarisation games: human only, a shorter time-out, a lower speed tolerance."""
    p = cfg.protocol
    fam_cfg = replace(cfg.game, start_mode="human-axis",
                      max_steps=round(p.familiarisation_max_s / cfg.game.step_s),
                      goal_velocity=p.familiarisation_goal_velocity)
    return TeamGame(n, backend, fam_cfg)
