"""Read one participant's MCAP log of ROS 2 game messages (source kind ``"mcap"``).

The layout is the one ``simstudy`` writes and a ROS 2 rig of the game would record
(``DESIGN.md``): topic ``/game/result`` with one ``GameResult`` per finished game and
``/game/step`` with one ``GameStep`` per 200 ms agent decision; other topics (training sessions,
anything a rig adds) are ignored. Messages are decoded from the definitions embedded in the
file: flat messages (primitives, strings, ``builtin_interfaces/Time``) by a small CDR decoder,
anything else by ``mcap-ros2-support``; fields a message has beyond the ones read here are
ignored. Games of phases other than ``test`` and ``train`` (for example familiarisation) are
counted in the notes and left out.

Integrity: the file is read front to back and every chunk's CRC is checked, and so is the
summary section's (the footer's ``summary_crc``), so a flipped bit is an error, never a shifted
position; every game must obey the game's rules
(:mod:`hrcstats.sources.rules`) and its ``outcome`` field must agree with its reward. Every
problem is one :class:`~hrcstats.errors.DataError` naming the file and the topic.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hrcstats.errors import DataError
from hrcstats.sources.ros1_csv import PhaseLog, RunLog
from hrcstats.sources.rules import GameRules, check_distances, check_games

__all__ = ["RESULT_TOPIC", "STEP_TOPIC", "read_mcap_log"]

RESULT_TOPIC = "/game/result"
STEP_TOPIC = "/game/step"

_RESULT_FIELDS = ("phase", "block", "game", "outcome", "reward_sum", "steps", "duration_s",
                  "distance_m")
_STEP_FIELDS = ("phase", "game", "step", "x", "y", "vx", "vy", "x_next", "y_next",
                "human_action", "agent_action", "human_acc", "agent_acc")


_PRIMITIVES = {
    "bool": ("?", 1), "byte": ("B", 1), "char": ("B", 1), "int8": ("b", 1), "uint8": ("B", 1),
    "int16": ("h", 2), "uint16": ("H", 2), "int32": ("i", 4), "uint32": ("I", 4),
    "int64": ("q", 8), "uint64": ("Q", 8), "float32": ("f", 4), "float64": ("d", 8),
}
_TIME_TYPES = {"builtin_interfaces/Time", "builtin_interfaces/msg/Time",
               "builtin_interfaces/Duration", "builtin_interfaces/msg/Duration"}


def _flat_fields(definition: str) -> list[tuple[str, str]] | None:
    """The fields of a flat ``ros2msg`` definition (primitives, strings, Time), else None."""
    fields = []
    for line in definition.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("===="):
            break  # dependencies follow; a flat message needs none (Time is built in)
        parts = line.split()
        if len(parts) < 2 or "=" in line.split(None, 1)[1].split()[0] or "=" in parts[1]:
            continue  # a constant
        typ, name = parts[0], parts[1]
        if typ not in _PRIMITIVES and typ != "string" and typ not in _TIME_TYPES:
            return None
        fields.append((typ, name))
    return fields


def _flat_decoder(fields: list[tuple[str, str]]):
    """A little-endian CDR decoder for a flat message: ``bytes -> dict``."""

    def decode(data: bytes) -> dict[str, object]:
        if data[1] != 1:
            raise ValueError("big-endian CDR is not supported")
        out: dict[str, object] = {}
        off = 4
        for typ, name in fields:
            if typ in _TIME_TYPES:
                off += -(off - 4) % 4
                out[name] = struct.unpack_from("<iI", data, off)
                off += 8
            elif typ == "string":
                off += -(off - 4) % 4
                (n,) = struct.unpack_from("<I", data, off)
                out[name] = data[off + 4 : off + 4 + n - 1].decode("utf-8")
                off += 4 + n
            else:
                code, size = _PRIMITIVES[typ]
                off += -(off - 4) % size
                (out[name],) = struct.unpack_from("<" + code, data, off)
                off += size
        return out

    return decode


def _decode_errors() -> tuple[type[BaseException], ...]:
    """What a damaged file or message can raise inside mcap, its decompressors and decoders."""
    import zstandard
    from mcap.exceptions import McapError

    # lz4 raises RuntimeError for a damaged frame; mcap-ros2-support raises ValueError,
    # IndexError, struct.error and RuntimeError for messages that do not fit their schema.
    return (McapError, zstandard.ZstdError, OSError, EOFError, ValueError, TypeError,
            IndexError, KeyError, AttributeError, struct.error, OverflowError, MemoryError,
            RuntimeError)


def _one_line(error: BaseException) -> str:
    return " ".join(f"{type(error).__name__}: {error}".split())


def _chunk_topics(path: Path, errors: tuple[type[BaseException], ...]) -> list[list[str]] | None:
    """The topics in each chunk, in file order, from the summary section (None without one)."""
    from mcap.reader import SeekingReader

    try:
        with path.open("rb") as f:
            summary = SeekingReader(f).get_summary()
    except errors:
        return None
    if summary is None:
        return None
    return [sorted(summary.channels[c].topic for c in index.message_index_offsets
                   if c in summary.channels)
            for index in sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset)]


_MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")
"""The footer record: opcode 0x02, its length (20), summary_start, summary_offset_start and
summary_crc (MCAP specification, "Footer")."""


def _check_summary_crc(path: Path) -> None:
    """Check the summary section against the footer's ``summary_crc`` (the mcap package checks
    the chunks' and the data section's CRCs, not this one).

    Raises
    ------
    DataError
        The CRC does not match, or the footer points outside the file.
    """
    with path.open("rb") as f:
        size = f.seek(0, os.SEEK_END)
        if size < 2 * len(_MAGIC) + _FOOTER.size:
            return  # too short to hold a footer: the reader says what is wrong
        f.seek(size - len(_MAGIC) - _FOOTER.size)
        opcode, length, start, _, expected = _FOOTER.unpack(f.read(_FOOTER.size))
        if opcode != 0x02 or length != _FOOTER.size - 9 or start == 0 or expected == 0:
            return  # no footer, no summary, or written without a CRC
        end = size - len(_MAGIC) - 4  # through summary_offset_start
        if not len(_MAGIC) <= start < end:
            raise DataError(f"{path}: the footer points the summary section to byte {start}, "
                            f"outside the file ({size} bytes); the file is damaged")
        f.seek(start)
        crc, left = 0, end - start
        while left:
            block = f.read(min(left, 1 << 20))
            crc = zlib.crc32(block, crc)
            left -= len(block)
    if crc != expected:
        raise DataError(f"{path}: the summary section is damaged (its CRC is {crc:#010x}, the "
                        f"footer says {expected:#010x}); the file was altered after it was "
                        "written (copy it again from the recording)")


def _message_decoder(schema: Any, channel: Any, factory: Any) -> Callable[[bytes], dict]:
    if schema.encoding == "ros2msg":
        flat = _flat_fields(schema.data.decode("utf-8"))
        if flat is not None:
            return _flat_decoder(flat)
    generic = factory.decoder_for(channel.message_encoding, schema)
    if generic is None:
        raise ValueError(f"cannot decode {channel.message_encoding!r} messages of schema "
                         f"{schema.name!r}")
    return lambda b: {k: getattr(m, k) for m in (generic(b),) for k in m.__slots__}


def _decode(path: Path) -> tuple[list[tuple], list[tuple], list[str]]:
    """The result and step messages' fields, and notes (chunks written without CRCs)."""
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk
    from mcap_ros2.decoder import DecoderFactory

    errors = _decode_errors()
    wanted = {RESULT_TOPIC: _RESULT_FIELDS, STEP_TOPIC: _STEP_FIELDS}
    rows: dict[str, list[tuple]] = {RESULT_TOPIC: [], STEP_TOPIC: []}
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    decoders: dict[int, Callable[[bytes], dict]] = {}
    factory = DecoderFactory()
    chunks = unchecked = 0

    def take(record: Any) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                raise DataError(f"{path}: a message refers to channel {record.channel_id}, "
                                "which the file never defines; the file is damaged")
            fields = wanted.get(channel.topic)
            if fields is None:
                return  # a topic this reader does not use
            where = f"{path}, topic {channel.topic}, message {len(rows[channel.topic]) + 1}"
            try:
                if channel.id not in decoders:
                    schema = schemas.get(channel.schema_id)
                    if schema is None:
                        raise ValueError(f"channel {channel.topic} has no schema")
                    decoders[channel.id] = _message_decoder(schema, channel, factory)
                msg = decoders[channel.id](record.data)
            except errors as e:
                raise DataError(f"{where}: cannot be decoded ({_one_line(e)}); the message does "
                                "not fit its schema or the file is damaged") from None
            missing = [k for k in fields if k not in msg]
            if missing:
                raise DataError(f"{where}: has no field(s) {', '.join(missing)}; a game log's "
                                f"{channel.topic} messages need {', '.join(fields)}")
            rows[channel.topic].append(tuple(msg[k] for k in fields))

    try:
        _check_summary_crc(path)
        with path.open("rb") as f:
            for record in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
                if not isinstance(record, Chunk):
                    take(record)
                    continue
                chunks += 1
                unchecked += record.uncompressed_crc == 0
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except errors as e:
                    topics = (_chunk_topics(path, errors) or [])[chunks - 1: chunks]
                    raise DataError(
                        f"{path}: chunk {chunks} ({record.compression or 'uncompressed'}, topics "
                        f"{', '.join(topics[0]) if topics and topics[0] else 'unknown'}) is "
                        f"damaged ({_one_line(e)}); the file was altered after it was written "
                        "(copy it again from the recording)"
                    ) from None
                for inner_record in inner:
                    take(inner_record)
    except DataError:  # a ValueError, already said in one line
        raise
    except errors as e:
        raise DataError(
            f"{path}: cannot be read as an MCAP file ({_one_line(e)}); the file may be "
            "truncated or damaged"
        ) from None
    notes = ([f"{path.name}: {unchecked} of {chunks} chunks carry no CRC, so damage to them "
              "cannot be detected"] if unchecked else [])
    return rows[RESULT_TOPIC], rows[STEP_TOPIC], notes


def read_mcap_log(path: str | os.PathLike[str], *, rules: GameRules | None = None) -> RunLog:
    """Read and check one participant's MCAP log.

    Parameters
    ----------
    path
        The ``.mcap`` file.
    rules
        The game's time-out, decision period and tolerances that every game is checked
        against (default: the original game's, :class:`~hrcstats.sources.rules.GameRules`).

    Returns
    -------
    RunLog
        The games and steps of the test and training phases (as
        :func:`hrcstats.sources.ros1_csv.read_run` returns them), plus notes.

    Raises
    ------
    DataError
        The file is not a readable MCAP game log (damaged, truncated, a chunk whose CRC does
        not match, a message that does not fit its schema), has no test games, a game breaks
        the game's rules, or its steps do not add up to its games; the message names the file,
        the topic and the game.
    """
    rules = GameRules() if rules is None else rules
    path = Path(path)
    if not path.is_file():
        raise DataError(f"MCAP log {path} does not exist; check the 'log' path in study.toml")
    results, step_rows, notes = _decode(path)
    if not results:
        raise DataError(f"{path}: no {RESULT_TOPIC} messages; the log holds no finished games")
    games_all = pd.DataFrame(results, columns=list(_RESULT_FIELDS))
    steps_all = pd.DataFrame(step_rows, columns=list(_STEP_FIELDS))
    other = sorted(set(games_all["phase"]) - {"test", "train"})
    for phase in other:
        notes.append(f"{int((games_all['phase'] == phase).sum())} {phase!r} games are not test "
                     "or training games and are left out")
    phases: dict[str, PhaseLog] = {}
    for phase in ("test", "train"):
        g = games_all[games_all["phase"] == phase].reset_index(drop=True)
        if g.empty:
            if phase == "test":
                raise DataError(f"{path}: no test games in {RESULT_TOPIC}; every run has test "
                                "games")
            continue
        expected = np.arange(1, len(g) + 1)
        if not np.array_equal(g["game"].to_numpy(), expected):
            bad = int(np.flatnonzero(g["game"].to_numpy() != expected)[0])
            raise DataError(f"{path}, topic {RESULT_TOPIC}: {phase} game number "
                            f"{int(g['game'][bad])} found where "
                            f"game {bad + 1} was expected; games must be numbered 1, 2, ... in "
                            "play order")
        where = _locator(path, phase)
        try:
            numbers = g[["reward_sum", "steps", "duration_s", "distance_m"]].astype(np.float64)
        except (TypeError, ValueError):
            raise DataError(f"{path}, topic {RESULT_TOPIC}: reward_sum, steps, duration_s and "
                            "distance_m must be numbers") from None
        check_games(numbers, rules, where)
        lost = (numbers["reward_sum"] == -rules.max_steps).to_numpy()
        said = g["outcome"].to_numpy()
        wrong = np.flatnonzero(said != np.where(lost, "loss", "win"))
        if len(wrong):
            i = int(wrong[0])
            raise DataError(f"{where(i)}: outcome {said[i]!r} contradicts its reward sum "
                            f"{numbers['reward_sum'][i]:g} at {int(numbers['steps'][i])} steps")
        games = pd.DataFrame({
            "game": g["game"].to_numpy(np.int64),
            "reward_sum": g["reward_sum"].to_numpy(np.float64),
            "steps": g["steps"].to_numpy(np.int64),
            "duration_s": g["duration_s"].to_numpy(np.float64),
            "distance_m": g["distance_m"].to_numpy(np.float64),
            "expert": np.zeros(len(g)),
        })
        s = steps_all[steps_all["phase"] == phase].drop(columns="phase").reset_index(drop=True)
        table, max_jitter, jitter_games = _check_steps(path, phase, games, s,
                                                       rules.position_tolerance_m)
        if table is not None:
            check_distances(games, table, where)
        if table is None:
            notes.append(f"{path.name}: no {STEP_TOPIC} messages for the {phase} games; "
                         "step-based measures are unavailable")
        elif jitter_games:
            notes.append(f"{path.name} ({phase}): {jitter_games} of {len(games)} games show "
                         f"jitter between steps of up to {max_jitter * 1000:.2f} mm")
        phases[phase] = PhaseLog(phase, games, table, max_jitter, jitter_games)
    return RunLog(path, phases, notes)


def _locator(path: Path, phase: str) -> Callable[[int], str]:
    """Names game ``i`` (0-based, in play order) of a phase for a message."""
    return lambda i: f"{path}, topic {RESULT_TOPIC}, {phase} game {i + 1}"


def _check_steps(path: Path, phase: str, games: pd.DataFrame, s: pd.DataFrame,
                 tolerance: float) -> tuple[pd.DataFrame | None, float, int]:
    if s.empty:
        return None, 0.0, 0
    counts = s.groupby("game").size()
    for game, steps in zip(games["game"], games["steps"], strict=True):
        found = int(counts.get(game, 0))
        if found != steps:
            raise DataError(f"{path}, topic {STEP_TOPIC}: {phase} game {game} has {steps} steps "
                            f"in {RESULT_TOPIC} "
                            f"but {found} {STEP_TOPIC} messages; the log is incomplete")
    orphans = sorted(set(counts.index) - set(games["game"]))
    if orphans:
        raise DataError(f"{path}, topic {STEP_TOPIC}: step messages of {phase} game "
                        f"{orphans[0]}, which has no {RESULT_TOPIC} message")
    s = s.sort_values(["game", "step"], kind="stable").reset_index(drop=True)
    numbered = s.groupby("game").cumcount().to_numpy() + 1
    misnumbered = np.flatnonzero(s["step"].to_numpy() != numbered)
    if len(misnumbered):
        k = int(misnumbered[0])
        raise DataError(f"{path}, topic {STEP_TOPIC}: {phase} game {int(s['game'][k])} has step "
                        f"{int(s['step'][k])} where step {numbered[k]} was expected; steps are "
                        "numbered 1, 2, ... within a game")
    bad_action = ~s["agent_action"].isin((0, 1, 2)).to_numpy()
    if bad_action.any():
        k = int(np.flatnonzero(bad_action)[0])
        raise DataError(f"{path}, topic {STEP_TOPIC}: {phase} game {int(s['game'][k])} step "
                        f"{int(s['step'][k])} has agent_action {s['agent_action'][k]}, not an "
                        "agent action (0, 1 or 2)")
    same = s["game"].to_numpy()[1:] == s["game"].to_numpy()[:-1]
    gap = np.hypot(s["x"].to_numpy()[1:] - s["x_next"].to_numpy()[:-1],
                   s["y"].to_numpy()[1:] - s["y_next"].to_numpy()[:-1])
    gap = np.where(same, gap, 0.0)
    if len(gap) and gap.max() > tolerance:
        k = int(np.argmax(gap > tolerance))
        raise DataError(f"{path}, topic {STEP_TOPIC}: {phase} game {int(s['game'][k + 1])} step "
                        f"{int(s['step'][k + 1])} starts {gap[k] * 1000:.1f} mm from where the "
                        f"previous step ended (tolerance {tolerance * 1000:.1f} mm)")
    per_game = pd.Series(gap).groupby(s["game"].to_numpy()[1:]).max() if len(gap) else pd.Series()
    jitter_games = int((per_game > 0).sum())
    table = pd.DataFrame({
        "game": s["game"].to_numpy(np.int64),
        "step": s["step"].to_numpy(np.int64),
        "x": s["x"].to_numpy(np.float64), "y": s["y"].to_numpy(np.float64),
        "vx": s["vx"].to_numpy(np.float64), "vy": s["vy"].to_numpy(np.float64),
        "x_next": s["x_next"].to_numpy(np.float64), "y_next": s["y_next"].to_numpy(np.float64),
        "human_action": s["human_action"].to_numpy(np.float64),
        "agent_action": s["agent_action"].to_numpy(np.int64),
        "human_acc": s["human_acc"].to_numpy(np.float64),
        "agent_acc": s["agent_acc"].to_numpy(np.float64),
    })
    return table, float(gap.max()) if len(gap) else 0.0, jitter_games
