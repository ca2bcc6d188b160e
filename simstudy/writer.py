"""Write a simulated study as a study folder (``study.toml`` + one MCAP log per participant).

The folder is built in ``.<name>.simstudy-tmp-<hex>/`` beside ``out`` (a fresh name no user's
folder has) and renamed to ``out`` only when complete, so a partial folder never looks like a
study; on an error the temporary folder is removed, and nothing else is. Output is
deterministic: log times come from the simulated clock (not the wall clock), keys and files are
written in a fixed order, floats with ``repr``.

MCAP logs hold ROS 2 messages (``ros2msg`` schemas embedded in the file, CDR encoding):

``/game/step`` (``simstudy_msgs/msg/GameStep``)
    one per 200 ms agent decision: state before and after, both players' commands, reward, and
    whether PPR's expert policy chose the agent's action.
``/game/result`` (``simstudy_msgs/msg/GameResult``)
    one per finished game: phase, block, game, outcome, reward sum, steps, duration, distance,
    start position.
``/agent/training`` (``simstudy_msgs/msg/TrainingSession``)
    one per offline session: updates, mean losses, temperature, policy entropy, demo share, and
    for the AMAC-GAIL agents the GAIL critic's and the discriminator's losses and the
    discriminator's held-out accuracy.

Beside the logs: ``policies/<id>.npz`` (every agent's final policy, :mod:`simstudy.policy`), and
with an expert ``logs/expert.mcap`` (its session, the study's ``[[reference]]`` team),
``policies/expert.npz``, ``transfer/demonstrations.npz`` (the LfD buffer: ``obs, action, reward,
next_obs, done, end, game``) and ``transfer/initialised_agents.csv`` (the ranking of the
initialised agents); ``simulation.json`` holds the configuration, every participant's condition
and the pre-training statistics.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import uuid
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from hrcstats.manifest import Design, Manifest, SourceKind, Survey, Team
from simstudy import __version__
from simstudy.policy import Policy, save_npz
from simstudy.records import StudyRecords

__all__ = ["MESSAGE_DEFINITIONS", "TOPICS", "StudyWriter", "write_mcap_log"]

EPOCH_NS = 1_704_067_200 * 10**9
"""Log time of the first participant's first game (2024-01-01 UTC); one day per participant."""

MESSAGE_DEFINITIONS: dict[str, str] = {
    "simstudy_msgs/msg/GameStep": """\
# One 200 ms agent decision of the UR3 co-learning game (state before and after it).
builtin_interfaces/Time stamp
string phase
uint32 block
uint32 game
uint32 step
float64 x
float64 y
float64 vx
float64 vy
float64 x_next
float64 y_next
float64 vx_next
float64 vy_next
float64 human_action
int8 agent_action
float64 human_acc
float64 agent_acc
float64 reward
int8 expert_acted
""",
    "simstudy_msgs/msg/GameResult": """\
# One finished game.
builtin_interfaces/Time stamp
string phase
uint32 block
uint32 game
string outcome
float64 reward_sum
uint32 steps
float64 duration_s
float64 distance_m
float64 start_x
float64 start_y
""",
    "simstudy_msgs/msg/TrainingSession": """\
# One offline training session of the agent (means over its last 100 updates).
# gail_critic_loss, discriminator_loss and discriminator_accuracy (balanced accuracy on held-out
# expert and agent transitions) belong to the AMAC-GAIL method; NaN for the other agents.
builtin_interfaces/Time stamp
uint32 session
uint32 updates
float64 critic_loss
float64 actor_loss
float64 alpha
float64 entropy
float64 demo_share
float64 gail_critic_loss
float64 discriminator_loss
float64 discriminator_accuracy
""",
}

TOPICS = {"step": "/game/step", "result": "/game/result", "training": "/agent/training"}


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}


def _fields(definition: str) -> list[tuple[str, str]]:
    out = []
    for line in definition.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            typ, name = line.split()[:2]
            out.append((typ, name))
    return out


_FIELDS = {name: _fields(text) for name, text in MESSAGE_DEFINITIONS.items()}
_PACK = {"uint32": ("<I", 4), "int8": ("<b", 1), "float64": ("<d", 8)}


_LAYOUTS: dict[tuple, struct.Struct] = {}


def _layout(datatype: str, string_sizes: tuple[int, ...]) -> struct.Struct:
    """The little-endian CDR layout of a flat message with strings of the given sizes."""
    key = (datatype, string_sizes)
    if key not in _LAYOUTS:
        fmt, off, strings = ["<4s"], 0, iter(string_sizes)

        def align(size: int) -> None:
            nonlocal off
            pad = -off % size
            if pad:
                fmt.append(f"{pad}x")
            off += pad

        for typ, _ in _FIELDS[datatype]:
            if typ == "builtin_interfaces/Time":
                align(4)
                fmt.append("II")
                off += 8
            elif typ == "string":
                n = next(strings)
                align(4)
                fmt.append(f"I{n}s")
                off += 4 + n
            else:
                code, size = _PACK[typ]
                align(size)
                fmt.append(code[1])
                off += size
        _LAYOUTS[key] = struct.Struct("".join(fmt))
    return _LAYOUTS[key]


def _cdr(datatype: str, msg: dict) -> bytes:
    """CDR (little endian) of a flat message, as ``mcap-ros2-support`` writes it, faster."""
    values: list = [b"\x00\x01\x00\x00"]  # encapsulation header: CDR_LE
    sizes = []
    for typ, name in _FIELDS[datatype]:
        value = msg[name]
        if typ == "builtin_interfaces/Time":
            values += (value["sec"], value["nanosec"])
        elif typ == "string":
            raw = value.encode("utf-8") + b"\x00"
            sizes.append(len(raw))
            values += (len(raw), raw)
        else:
            values.append(value)
    return _layout(datatype, tuple(sizes)).pack(*values)


def write_mcap_log(path: Path, index: int, records: StudyRecords, metadata: dict[str, str],
                   day: int | None = None) -> None:
    """Write participant ``index`` of ``records`` to the MCAP file ``path``; its log times start
    ``day`` days (default ``index``) after :data:`EPOCH_NS`."""
    base = EPOCH_NS + (index if day is None else day) * 86_400 * 10**9
    events: list[tuple[int, int, str, dict]] = []
    order = 0
    for game, rows in zip(records.games[index], records.steps[index], strict=True):
        t0 = base + round(game["t_start"] * 1e9)
        for k, r in enumerate(rows.tolist()):
            t = t0 + k * 200_000_000
            events.append((t, order, "step", {
                "stamp": _stamp(t), "phase": game["phase"], "block": game["block"],
                "game": game["game"], "step": k + 1,
                "x": r[0], "y": r[1], "vx": r[2], "vy": r[3], "x_next": r[4], "y_next": r[5],
                "vx_next": r[6], "vy_next": r[7], "human_action": r[8],
                "agent_action": int(r[9]), "human_acc": r[10], "agent_acc": r[11],
                "reward": r[12], "expert_acted": int(r[13])}))
            order += 1
        t = t0 + len(rows) * 200_000_000
        result = {k: game[k] for k in ("phase", "block", "game", "outcome", "reward_sum",
                                       "steps", "duration_s", "distance_m", "start_x",
                                       "start_y")}
        events.append((t, order, "result", {"stamp": _stamp(t), **result}))
        order += 1
    for s in records.sessions[index]:
        t = base + round(s["t_start"] * 1e9)
        events.append((t, order, "training", {
            "stamp": _stamp(t), **{k: s[k] for k in (
                "session", "updates", "critic_loss", "actor_loss", "alpha", "entropy",
                "demo_share", "gail_critic_loss", "discriminator_loss",
                "discriminator_accuracy")}}))
        order += 1
    events.sort(key=lambda e: (e[0], e[1]))
    kinds = {"step": "simstudy_msgs/msg/GameStep", "result": "simstudy_msgs/msg/GameResult",
             "training": "simstudy_msgs/msg/TrainingSession"}
    with path.open("wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=f"simstudy {__version__}")
        channels = {}
        for kind, datatype in kinds.items():
            schema = writer.register_schema(name=datatype, encoding="ros2msg",
                                            data=MESSAGE_DEFINITIONS[datatype].encode())
            channels[kind] = writer.register_channel(topic=TOPICS[kind], message_encoding="cdr",
                                                     schema_id=schema)
        writer.add_metadata("participant", metadata)
        for seq, (t, _, kind, msg) in enumerate(events):
            writer.add_message(channels[kind], log_time=t, data=_cdr(kinds[kind], msg),
                               publish_time=t, sequence=seq)
        writer.finish()


class StudyWriter:
    """Context manager that writes a study folder atomically: register, then write.

    Teams are registered (:meth:`add_participant`, :meth:`add_reference`) and their logs
    written by id (:meth:`write_log`); surveys, policies and other files are added as they
    are; leaving the ``with`` block writes ``study.toml`` (through
    :class:`hrcstats.manifest.Manifest`) and renames the folder into place. On an error nothing
    is left behind. The writer decides nothing about the study: what it holds comes from the
    caller (:func:`simstudy.protocol.run_study`).

    Examples
    --------
    >>> with StudyWriter(out, design=design, title="Pilot") as w:   # doctest: +SKIP
    ...     w.add_participant("S01", "NoTL")
    ...     w.write_log("S01", records, 0, {"participant": "S01"})
    """

    def __init__(self, out: str | os.PathLike[str], *, design: Design, title: str,
                 source: SourceKind = "mcap", header: Sequence[str] = ()) -> None:
        self.out = Path(out)
        self.tmp = self.out.parent / f".{self.out.name}.simstudy-tmp-{uuid.uuid4().hex}"
        self.design, self.title, self.source, self.header = design, title, source, header
        self._participants: list[Team] = []
        self._references: list[Team] = []
        self._surveys: list[Survey] = []

    def __enter__(self) -> StudyWriter:
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.tmp.mkdir()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        try:
            Manifest(self.design, tuple(self._participants), tuple(self._references),
                     tuple(self._surveys), self.title, self.source).write(self.tmp,
                                                                          header=self.header)
            os.replace(self.tmp, self.out)
        except BaseException:
            shutil.rmtree(self.tmp, ignore_errors=True)
            raise

    # ------------------------------------------------------------------ registering
    def add_participant(self, pid: str, group: str) -> None:
        """Register participant ``pid`` of ``group``; its log is ``logs/<pid>.mcap``."""
        self._participants.append(Team(pid, f"logs/{pid}.mcap", group))

    def add_reference(self, rid: str, *, label: str = "") -> None:
        """Register the reference team ``rid`` (e.g. the expert); its log is
        ``logs/<rid>.mcap``."""
        self._references.append(Team(rid, f"logs/{rid}.mcap", label=label))

    # ------------------------------------------------------------------ writing
    def write_log(self, pid: str, records: StudyRecords, index: int, metadata: dict[str, str],
                  *, day: int | None = None) -> None:
        """Write the log of registered team ``pid``: team ``index`` of ``records``."""
        if pid not in {t.id for t in (*self._participants, *self._references)}:
            raise ValueError(f"team {pid!r} is not registered; add it before writing its log")
        (self.tmp / "logs").mkdir(exist_ok=True)
        write_mcap_log(self.tmp / "logs" / f"{pid}.mcap", index, records, metadata, day=day)

    def add_survey(self, survey: Survey, data: bytes) -> None:
        """Write a questionnaire export to ``survey.file`` and list it in ``[[surveys]]``."""
        self.write_file(survey.file, data)
        self._surveys.append(survey)

    def write_policy(self, name: str, policy: Policy) -> None:
        """``policies/<name>.npz``."""
        (self.tmp / "policies").mkdir(exist_ok=True)
        policy.save(self.tmp / "policies" / f"{name}.npz")

    def write_arrays(self, path: str, arrays: dict[str, np.ndarray]) -> None:
        """An ``.npz`` file of ``arrays`` at ``path`` (relative to the study folder)."""
        target = self.tmp / path
        target.parent.mkdir(parents=True, exist_ok=True)
        save_npz(target, arrays)

    def write_file(self, path: str, data: bytes) -> None:
        """The bytes ``data`` at ``path`` (relative to the study folder)."""
        target = self.tmp / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)

    def write_json(self, path: str, value: Any) -> None:
        """``value`` as indented JSON with sorted keys at ``path``."""
        self.write_file(path, (json.dumps(value, indent=1, sort_keys=True, default=str)
                               + "\n").encode("utf-8"))
