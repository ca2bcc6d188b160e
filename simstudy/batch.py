"""Several studies of one configuration run in lockstep, their agents trained as one model.

A study's agents are a batched model (:class:`~simstudy.agents.TeamAgents`) that trains every
agent bit for bit as it would alone, so the agents of *several* studies that differ only in
their seed, number of participants or title can share one such model: :func:`run_studies`
plays every study's games with its own :class:`~simstudy.session.Session` (its own simulated
humans, random streams, records and folder), but runs the offline sessions of all of them as
one training call of one model built from every study's conditions, generators and target
entropies (:func:`play_in_lockstep`). The parts that come before the participants do the same
(:func:`simstudy.transfer.prepare_transfers`): the experts' sessions of all studies play in
lockstep as one model, round by round (a second round for the experts short of
demonstrations), and the LfD pre-trainings train as one model. A batched model costs less per
agent than several small ones (few agents leave the small matrix products of an update mostly
overhead), which is what a sweep of small studies gains (``simstudy sweep --studies-per-task``).

Each study folder is byte for byte the folder :func:`simstudy.protocol.run_study` writes for
that study alone: every random draw comes from the study's own generators, and an agent's
arithmetic does not depend on the other rows of the model (one torch thread per kernel, the
configuration's ``torch_threads = 1``; see :class:`~simstudy.sac.DiscreteSAC`).

Checkpoints
    A batch keeps none: an interrupted batch reruns from its start (its studies are small by
    design). Finished folders are written atomically, as :func:`~simstudy.protocol.run_study`
    writes them, one after the other at the end; a study that already holds a checkpoint of
    its own from an interrupted :func:`~simstudy.protocol.run_study` may join a batch, whose
    finished folder then replaces it (same configuration and seed, so the same bytes).
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from simstudy.agents import TeamAgents
from simstudy.config import StudyConfig
from simstudy.errors import SimStudyError
from simstudy.game import TeamGame
from simstudy.policy import Policy
from simstudy.protocol import (
    check_new_study,
    finish_study,
    participants_session,
    start_torch,
)
from simstudy.session import Session, familiarisation_game, make_backend, stages
from simstudy.transfer import prepare_transfers

__all__ = ["BatchStudy", "batch_key", "check_batchable", "play_in_lockstep", "run_studies"]

_FREE_FIELDS = ("participants", "title")
"""The fields of :class:`~simstudy.config.StudyConfig` in which studies of one batch may
differ (and the seed, which is not part of the configuration)."""


@dataclass(frozen=True)
class BatchStudy:
    """One study of a batch (:func:`run_studies`)."""

    cfg: StudyConfig
    """its configuration"""
    out: Path
    """its study folder (must not hold a study yet)"""
    seed: int
    """its seed"""


def _fixed_part(cfg: StudyConfig) -> dict[str, Any]:
    """The configuration without :data:`_FREE_FIELDS`, as ``asdict`` values."""
    return asdict(replace(cfg, participants=1, title=""))


def batch_key(cfg: StudyConfig) -> str:
    """A key that is equal for exactly the configurations that can share a batch: everything
    but :data:`_FREE_FIELDS`."""
    return json.dumps(_fixed_part(cfg), sort_keys=True, default=str)


def _difference(a: Any, b: Any, path: str) -> tuple[str, Any, Any] | None:
    """The first field path where two ``asdict`` values differ, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = sorted(set(a) | set(b), key=lambda k: (k != "name", k))  # the preset first
        for key in keys:
            found = _difference(a.get(key), b.get(key), f"{path}.{key}" if path else key)
            if found is not None:
                return found
        return None
    if isinstance(a, list | tuple) and isinstance(b, list | tuple) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _difference(x, y, f"{path}[{i}]")
            if found is not None:
                return found
        return None
    return None if a == b else (path, a, b)


def check_batchable(configs: Sequence[StudyConfig]) -> None:
    """Refuse configurations that cannot train as one model.

    Raises
    ------
    SimStudyError
        Two configurations differ in a field other than ``participants`` and ``title``; the
        message names the field (e.g. ``protocol.updates_per_session``) and both values.
    """
    if not configs:
        raise SimStudyError("a batch needs at least one study")
    first = _fixed_part(configs[0])
    for k, cfg in enumerate(configs[1:], start=2):
        found = _difference(first, _fixed_part(cfg), "")
        if found is not None:
            where, a, b = found
            values = "" if isinstance(a, dict | list) else f" ({a!r} and {b!r})"
            raise SimStudyError(
                f"study {k} of the batch differs from study 1 in {where}{values}; the studies "
                "of a batch may differ only in seed, participants and title (run the others "
                "in a batch of their own)")


class _SlotView:
    """One study's slots ``offset .. offset + n - 1`` of a model shared by a batch, as the
    study's :class:`~simstudy.session.Session` sees its agents
    (:class:`~simstudy.session.AgentModel`).

    Acting, storing and the networks go straight to the shared model. The offline parts
    (:meth:`pretrain`, :meth:`train`) return the study's rows of the batch's joint session,
    which :func:`run_studies` runs once for all studies before each session records its part.
    """

    def __init__(self, shared: TeamAgents, offset: int, n: int,
                 action_rngs: list[np.random.Generator]) -> None:
        self.shared = shared
        self.offset = offset
        self.n = n
        self.action_rngs = action_rngs
        """every slot's action generator, in the shared model's order"""
        self.part: tuple[str, int, np.ndarray, dict[str, np.ndarray]] | None = None
        """this study's part of the joint offline session: kind, updates, shares, statistics"""

    def rows_of(self, stats: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """This study's rows of per-slot statistics of the shared model."""
        return {f: v[self.offset : self.offset + self.n] for f, v in stats.items()}

    def sample_actions(self, obs: np.ndarray, slots: np.ndarray,
                       rngs: list[np.random.Generator]) -> np.ndarray:
        lo, hi = self.offset, self.offset + self.n
        every = [*self.action_rngs[:lo], *rngs, *self.action_rngs[hi:]]
        return self.shared.sample_actions(obs, slots + lo, every)

    def add(self, slots: np.ndarray, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            next_obs: np.ndarray, done: np.ndarray, end: np.ndarray,
            human_key: np.ndarray) -> None:
        self.shared.add(slots + self.offset, obs, action, reward, next_obs, done, end,
                        human_key)

    def add_demonstrations(self, slot: int, demos: dict[str, np.ndarray]) -> None:
        self.shared.add_demonstrations(slot + self.offset, demos)

    def set_networks(self, slot: int, arrays: dict[str, np.ndarray]) -> None:
        self.shared.set_networks(slot + self.offset, arrays)

    def networks(self, slot: int) -> dict[str, np.ndarray]:
        return self.shared.networks(slot + self.offset)

    def policy(self, slot: int, **meta: Any) -> Policy:
        return self.shared.policy(slot + self.offset, **meta)

    def _take(self, kind: str, updates: int, share: np.ndarray) -> dict[str, np.ndarray]:
        part, self.part = self.part, None
        if part is None or part[0] != kind or part[1] != updates or not np.array_equal(
                part[2], share):
            raise RuntimeError(f"the batch ran no joint {kind} session of {updates} updates "
                               "with these shares for this study")
        return part[3]

    def pretrain(self, updates: int, on_chunk: Callable[[int, int], None] | None = None,
                 ) -> dict[str, np.ndarray]:
        return self._take("pretrain", updates, np.zeros(self.n))

    def train(self, updates: int, demo_share: np.ndarray,
              on_chunk: Callable[[int, int], None] | None = None) -> dict[str, np.ndarray]:
        return self._take("train", updates, demo_share)

    def state(self) -> dict[str, Any]:
        raise SimStudyError(_NO_CHECKPOINTS)

    def load_state(self, state: dict[str, Any]) -> None:
        raise SimStudyError(_NO_CHECKPOINTS)


_NO_CHECKPOINTS = ("the studies of a batch keep no checkpoints (an interrupted batch reruns); "
                   "run the study alone with run_study to checkpoint it")


@dataclass
class _Member:
    """A session of a running lockstep."""

    session: Session
    view: _SlotView
    game: TeamGame
    fam_game: TeamGame


def _joint_offline(members: list[_Member], shared: TeamAgents, kind: str, b: int,
                   on_chunk: Callable[[int, int], None] | None) -> None:
    """The offline part of stage ``(kind, b)`` of every session as one call of the shared
    model; each view keeps its session's rows for the session to record."""
    requests = [m.session.offline_request(kind, b) for m in members]
    asked = [r for r in requests if r is not None]
    if not asked:
        return
    what, updates = asked[0][0], asked[0][1]
    assert all(r[0] == what and r[1] == updates for r in asked)  # one configuration
    share = np.concatenate([r[2] if r is not None else np.zeros(m.view.n)
                            for m, r in zip(members, requests, strict=True)])
    if what == "pretrain":
        stats = shared.pretrain(updates, on_chunk=on_chunk)
    else:
        stats = shared.train(updates, demo_share=share, on_chunk=on_chunk)
    for m, r in zip(members, requests, strict=True):
        if r is not None:
            m.view.part = (what, updates, r[2], m.view.rows_of(stats))


def play_in_lockstep(sessions: Sequence[Session], what: str, *,
                     equip: Callable[[int, Session], None] | None = None,
                     progress: Callable[[str, int, int], None] | None = None,
                     train_processes: int | Literal["auto"] = "auto") -> None:
    """Play sessions of one configuration (but for ``participants`` and ``title``) stage by
    stage together, their agents one batched model: the sessions' games one after the other,
    every offline session as one training call.

    The sessions must have been built with ``shared_agents=True``; each gets a view of its
    slots of the shared model as its :attr:`~simstudy.session.Session.agent` (which it keeps,
    so that its policies can be read afterwards), then ``equip(i, session)`` runs (to start
    the agents, e.g. :meth:`~simstudy.transfer.TransferKit.equip`). Every session ends with
    the same bits it would alone (:func:`simstudy.transfer.play_alone`). A
    :data:`simstudy.transfer.SessionRunner` with ``what`` naming the sessions in ``progress``.
    """
    cfg = sessions[0].cfg
    check_batchable([s.cfg for s in sessions])
    shared = TeamAgents([c for s in sessions for c in s.conditions], cfg.sac,
                        [r for s in sessions for r in s.sac_rngs],
                        np.concatenate([s.entropy_targets for s in sessions]),
                        device=cfg.device, processes=train_processes)
    action_rngs = [r for s in sessions for r in s.action_rngs]
    members: list[_Member] = []
    offset = 0
    for i, session in enumerate(sessions):
        n = session.cfg.participants
        view = _SlotView(shared, offset, n, action_rngs)
        offset += n
        session.agent = view
        if equip is not None:
            equip(i, session)
        backend = make_backend(session.cfg, n)
        members.append(_Member(session, view, TeamGame(n, backend, session.cfg.game),
                               familiarisation_game(session.cfg, n, backend)))
    todo = stages(cfg)
    for k, (kind, b) in enumerate(todo):
        def training_progress(done: int, total: int, kind: str = kind, b: int = b,
                              k: int = k) -> None:
            if progress is not None:
                stage = ("imitation (stage 1 of the AMAC agents)" if kind == "start"
                         else f"batch {b} of {cfg.protocol.batches}")
                progress(f"{what}: {stage}: {done:,} of {total:,} updates", k, len(todo))

        for m in members:
            m.session.play_before_offline(kind, b, m.game, m.fam_game)
        _joint_offline(members, shared, kind, b, training_progress)
        label = ""
        for m in members:
            m.session.offline(kind, b)
            label = m.session.play_after_offline(kind, b, m.game)
            m.session.stage += 1
        if progress is not None:
            progress(f"{what}: {label}", k + 1, len(todo))


def run_studies(studies: Sequence[BatchStudy], *,
                progress: Callable[[str, int, int], None] | None = None,
                train_processes: int | Literal["auto"] = "auto") -> list[Path]:
    """Simulate several studies of one configuration in lockstep and write their folders.

    Parameters
    ----------
    studies
        The studies; their configurations may differ only in ``participants`` and ``title``
        (:func:`check_batchable`), their seeds freely, their folders must differ.
    progress
        Called as ``progress(description, done, total)`` after every stage of the batch (the
        same stages as one study's), and with the stages done so far after every chunk of
        updates of an offline session.

    Returns
    -------
    list of pathlib.Path
        The study folders, in the order of ``studies``; each byte for byte what
        :func:`~simstudy.protocol.run_study` writes for that study alone.

    Raises
    ------
    SimStudyError
        A study cannot run (as :func:`~simstudy.protocol.run_study` says), the configurations
        differ in another field, or two studies share a folder.

    Notes
    -----
    No checkpoints: an interrupted batch reruns from the start; the folders are written only
    when every study has finished its protocol, each atomically.
    """
    studies = [replace(s, out=Path(s.out)) for s in studies]
    check_batchable([s.cfg for s in studies])
    folders = [os.path.abspath(s.out) for s in studies]
    for i, f in enumerate(folders):
        if f in folders[:i]:
            raise SimStudyError(f"two studies of the batch write to {studies[i].out}; give "
                                "every study its own folder")
    for s in studies:
        check_new_study(s.cfg, s.out, s.seed)
    cfg = studies[0].cfg
    start_torch(cfg, studies[0].seed)
    kits = prepare_transfers(
        [(s.cfg, s.seed) for s in studies], progress,
        runner=functools.partial(play_in_lockstep, progress=progress,
                                 train_processes=train_processes))
    sessions = [participants_session(s.cfg, s.seed, kit, shared_agents=True)
                for s, kit in zip(studies, kits, strict=True)]

    def equip(i: int, session: Session) -> None:
        kit = kits[i]
        if kit is not None:
            kit.equip(session)

    what = f"{len(studies)} studies" if len(studies) > 1 else "the study"
    play_in_lockstep(sessions, what, equip=equip, progress=progress,
                     train_processes=train_processes)
    for study, kit, session in zip(studies, kits, sessions, strict=True):
        finish_study(study.out, study.cfg, study.seed, session, kit)
    return [s.out for s in studies]
