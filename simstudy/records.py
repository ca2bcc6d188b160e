"""What a simulated run produced, per participant: the records the writer turns into files.

:class:`StudyRecords` is filled by :class:`simstudy.session.Session` while the teams play, kept
in the checkpoints (:meth:`StudyRecords.state`, plain values and arrays that
:mod:`simstudy.checkpoint` stores without pickle), cached with the expert's session
(:mod:`simstudy.transfer`) and written by :mod:`simstudy.writer`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from simstudy.humans import HumanProfile

__all__ = ["GAME_FIELDS", "SESSION_FIELDS", "SESSION_RECORD_FIELDS", "STEP_FIELDS",
           "StudyRecords"]

STEP_FIELDS = ("x", "y", "vx", "vy", "x_next", "y_next", "vx_next", "vy_next", "human_action",
               "agent_action", "human_acc", "agent_acc", "reward", "expert_acted")
"""Columns of a step row; ``expert_acted`` is 1 where PPR's expert policy chose the action."""

GAME_FIELDS = ("phase", "block", "game", "outcome", "reward_sum", "steps", "duration_s",
               "distance_m", "start_x", "start_y", "t_start")
"""Keys of a game record (``t_start``: seconds since the participant's start, for log times)."""

SESSION_FIELDS = ("critic_loss", "actor_loss", "alpha", "entropy", "gail_critic_loss",
                  "discriminator_loss", "discriminator_accuracy")
"""Per-team statistics of an offline session (NaN where a condition has no such quantity)."""

SESSION_RECORD_FIELDS = ("session", "updates", *SESSION_FIELDS, "demo_share", "t_start")
"""Keys of an offline-session record."""


@dataclass(frozen=True)
class StudyRecords:
    """Everything a run produced, per participant (index ``i`` of every list).

    The lists grow while the teams play; the record itself is never replaced field by field.

    Attributes
    ----------
    ids
        Participant codes.
    groups
        Their groups (condition names).
    profiles
        The simulated participants.
    games
        Per participant: one dict per game (:data:`GAME_FIELDS`), in play order (all phases).
    steps
        Per participant: one array per game, rows of :data:`STEP_FIELDS`.
    sessions
        Per participant: one dict per offline session (:data:`SESSION_RECORD_FIELDS`).
    """

    ids: list[str]
    groups: list[str]
    profiles: list[HumanProfile]
    games: list[list[dict[str, Any]]]
    steps: list[list[np.ndarray]]
    sessions: list[list[dict[str, Any]]]

    @classmethod
    def empty(cls, ids: list[str], groups: list[str],
              profiles: list[HumanProfile]) -> StudyRecords:
        """Records of teams that have not played yet."""
        n = len(ids)
        return cls(ids, groups, profiles, [[] for _ in range(n)], [[] for _ in range(n)],
                   [[] for _ in range(n)])

    def state(self) -> dict[str, Any]:
        """The records as plain values (str, int, float, lists, dicts) and arrays."""
        return {"ids": list(self.ids), "groups": list(self.groups),
                "profiles": [asdict(p) for p in self.profiles],
                "games": [[dict(g) for g in games] for games in self.games],
                "steps": [list(steps) for steps in self.steps],
                "sessions": [[dict(s) for s in sessions] for sessions in self.sessions]}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> StudyRecords:
        """The records of :meth:`state`."""
        return cls(list(state["ids"]), list(state["groups"]),
                   [HumanProfile(**p) for p in state["profiles"]],
                   [list(g) for g in state["games"]],
                   [[np.asarray(s) for s in steps] for steps in state["steps"]],
                   [list(s) for s in state["sessions"]])
