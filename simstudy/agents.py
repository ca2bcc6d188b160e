"""The agents of all teams of a session, whatever their condition.

SAC agents (no transfer, LfD, PPR) train as one batched :class:`~simstudy.sac.DiscreteSAC`; the
agents of the asymmetric multi-critic GAIL method (``transfer = "amac"``) as one batched
:class:`~simstudy.amac.AMACAgents`. Each team's slot maps to its row in its model; both models
keep the property that an agent trains bit for bit as it would alone, so a team's agent does not
depend on which other conditions share the study.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields
from typing import Any, Literal

import numpy as np

from simstudy.policy import Policy
from simstudy.records import SESSION_FIELDS
from simstudy.sac import DiscreteSAC, DQfDLosses, SACConfig, SessionStats

__all__ = ["TeamAgents"]

SAC_FIELDS = tuple(f.name for f in fields(SessionStats) if f.name != "updates")
"""The :data:`~simstudy.records.SESSION_FIELDS` an offline session of the SAC agents yields."""


class TeamAgents:
    """The agents of ``len(conditions)`` teams.

    Parameters
    ----------
    conditions
        The condition of each team (:class:`~simstudy.config.Condition`).
    sac_config
        The study's SAC settings (shared by both models).
    rngs
        One generator per team (initial weights, replay sampling).
    target_entropy
        Target entropy of each team's agent (nats).
    device
        Where the SAC model trains (the AMAC model always on the CPU).
    processes
        Processes the SAC model's training is sharded over (:mod:`simstudy.sharding`; the
        same bits for any number); ``"auto"``: the usable cores.
    """

    def __init__(self, conditions: list[Any], sac_config: SACConfig,
                 rngs: list[np.random.Generator], target_entropy: np.ndarray,
                 device: str = "cpu", processes: int | Literal["auto"] = 1) -> None:
        self.n = len(conditions)
        amac = np.array([c.transfer == "amac" for c in conditions], bool)
        self.sac_slots = np.flatnonzero(~amac)
        self.amac_slots = np.flatnonzero(amac)
        self.local = np.zeros(self.n, np.int64)
        self.local[self.sac_slots] = np.arange(len(self.sac_slots))
        self.local[self.amac_slots] = np.arange(len(self.amac_slots))
        self.is_amac = amac
        self.sac: DiscreteSAC | None = None
        self.amac: Any = None
        if len(self.sac_slots):
            self.sac = DiscreteSAC(len(self.sac_slots), sac_config,
                                   [rngs[i] for i in self.sac_slots],
                                   target_entropy[self.sac_slots], device=device,
                                   processes=processes)
            lfd = [conditions[i].lfd if conditions[i].transfer == "lfd" else None
                   for i in self.sac_slots]
            if any(x is not None for x in lfd):
                first = next(x for x in lfd if x is not None)
                self.sac.losses = DQfDLosses(
                    np.array([x.margin_weight if x else 0.0 for x in lfd]),
                    np.array([x.nstep_weight if x else 0.0 for x in lfd]),
                    np.array([x.l2_weight if x else 0.0 for x in lfd]),
                    margin=first.margin, nstep=first.nstep)
        if len(self.amac_slots):
            from simstudy.amac import AMACAgents

            method = conditions[int(self.amac_slots[0])].amac.method
            self.amac = AMACAgents(len(self.amac_slots), sac_config, method,
                                   [rngs[i] for i in self.amac_slots],
                                   target_entropy[self.amac_slots])

    # ------------------------------------------------------------------ acting
    def sample_actions(self, obs: np.ndarray, slots: np.ndarray,
                       rngs: list[np.random.Generator]) -> np.ndarray:
        """Actions of the agents of ``slots`` (their stochastic policies), ``obs: [k, 4]``."""
        out = np.zeros(len(slots), np.int64)
        for model, members in ((self.sac, self.sac_slots), (self.amac, self.amac_slots)):
            pick = np.flatnonzero(np.isin(slots, members))
            if model is None or not len(pick):
                continue
            local_rngs = [rngs[i] for i in members]
            out[pick] = model.sample_actions(obs[pick], self.local[slots[pick]], local_rngs)
        return out

    def add(self, slots: np.ndarray, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            next_obs: np.ndarray, done: np.ndarray, end: np.ndarray,
            human_key: np.ndarray) -> None:
        """Store one transition of each of ``slots`` (the human's latched key for AMAC)."""
        sac = ~self.is_amac[slots]
        if self.sac is not None and sac.any():
            self.sac.buffer.add(self.local[slots[sac]], obs[sac], action[sac], reward[sac],
                                next_obs[sac], done[sac], end[sac])
        if self.amac is not None and (~sac).any():
            a = ~sac
            self.amac.buffer.add(self.local[slots[a]], obs[a], action[a], reward[a],
                                 next_obs[a], done[a], end[a], human_key[a])

    def add_demonstrations(self, slot: int, demos: dict[str, np.ndarray]) -> None:
        """Give the agent of ``slot`` the expert's demonstrations (``DEMO_FIELDS``)."""
        model: Any = self.amac if self.is_amac[slot] else self.sac
        model.demos.extend(int(self.local[slot]), demos["obs"], demos["action"],
                           demos["reward"], demos["next_obs"], demos["done"], demos["end"])

    def set_networks(self, slot: int, arrays: dict[str, np.ndarray]) -> None:
        """Start the agent of ``slot`` from a SAC agent's networks (an AMAC agent takes the
        actor only: its critics see more than SAC's)."""
        if self.is_amac[slot]:
            self.amac.set_actor(int(self.local[slot]), arrays)
        else:
            assert self.sac is not None
            self.sac.set_networks(int(self.local[slot]), arrays)

    def networks(self, slot: int) -> dict[str, np.ndarray]:
        """The networks of a SAC agent (:meth:`~simstudy.sac.DiscreteSAC.networks`)."""
        assert self.sac is not None and not self.is_amac[slot]
        return self.sac.networks(int(self.local[slot]))

    def policy(self, slot: int, **meta: Any) -> Policy:
        """The final policy of the agent of ``slot``."""
        model: Any = self.amac if self.is_amac[slot] else self.sac
        return model.policy(int(self.local[slot]), **meta)

    # ------------------------------------------------------------------ training
    def pretrain(self, updates: int,
                 on_chunk: Callable[[int, int], None] | None = None) -> dict[str, np.ndarray]:
        """Stage 1 of the AMAC agents (imitation of the demonstrations); their statistics per
        slot (NaN for the others)."""
        out = {f: np.full(self.n, np.nan) for f in SESSION_FIELDS}
        if self.amac is not None:
            stats = self.amac.pretrain(updates, on_chunk=on_chunk)
            for f in SESSION_FIELDS:
                out[f][self.amac_slots] = getattr(stats, f)
        return out

    def train(self, updates: int, demo_share: np.ndarray,
              on_chunk: Callable[[int, int], None] | None = None) -> dict[str, np.ndarray]:
        """One offline session of every agent; per-slot statistics (:data:`SESSION_FIELDS`)."""
        out = {f: np.full(self.n, np.nan) for f in SESSION_FIELDS}
        if self.sac is not None:
            stats = self.sac.train(updates, on_chunk=on_chunk,
                                   demo_share=demo_share[self.sac_slots])
            for f in SAC_FIELDS:
                out[f][self.sac_slots] = getattr(stats, f)
        if self.amac is not None:
            stats = self.amac.train(updates, on_chunk=on_chunk)
            for f in SESSION_FIELDS:
                out[f][self.amac_slots] = getattr(stats, f)
        return out

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, Any]:
        return {"sac": self.sac.state() if self.sac is not None else None,
                "amac": self.amac.state() if self.amac is not None else None}

    def load_state(self, state: dict[str, Any]) -> None:
        if self.sac is not None:
            self.sac.load_state(state["sac"])
        if self.amac is not None:
            self.amac.load_state(state["amac"])
