"""Read one participant's MCAP log of ROS 2 game messages (source kind ``"mcap"``).

The layout is the one ``simstudy`` writes and a ROS 2 rig of the game would record
(``DESIGN.md``): topic ``/game/result`` with one ``GameResult`` per finished game and
``/game/step`` with one ``GameStep`` per 200 ms agent decision; other topics (training sessions,
anything a rig adds) are ignored. Messages are decoded from the definitions embedded in the
file: flat messages (primitives, strings, ``builtin_interfaces/Time``) by a small CDR decoder,
anything else by ``mcap-ros2-support``. Games of phases other than ``test`` and ``train`` (for
example familiarisation) are counted in the notes and left out.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pandas as pd

from hrcstats.errors import DataError
from hrcstats.sources.ros1_csv import PhaseLog, RunLog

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


def _decode(path: Path) -> tuple[list[tuple], list[tuple]]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    results: list[tuple] = []
    steps: list[tuple] = []
    decoders: dict[int, object] = {}
    factory = DecoderFactory()
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(
                    topics=[RESULT_TOPIC, STEP_TOPIC], log_time_order=False):
                if schema is None:
                    raise ValueError(f"channel {channel.topic} has no schema")
                if schema.id not in decoders:
                    flat = (_flat_fields(schema.data.decode("utf-8"))
                            if schema.encoding == "ros2msg" else None)
                    if flat is not None:
                        decoders[schema.id] = _flat_decoder(flat)
                    else:  # anything else: the generic ROS 2 decoder of mcap-ros2-support
                        generic = factory.decoder_for(channel.message_encoding, schema)
                        if generic is None:
                            raise ValueError(f"cannot decode {channel.message_encoding!r} "
                                             f"messages of schema {schema.name!r}")
                        decoders[schema.id] = lambda b, g=generic: {
                            k: getattr(m, k) for m in (g(b),) for k in m.__slots__}
                msg = decoders[schema.id](message.data)  # type: ignore[operator]
                if channel.topic == RESULT_TOPIC:
                    results.append(tuple(msg[k] for k in _RESULT_FIELDS))
                else:
                    steps.append(tuple(msg[k] for k in _STEP_FIELDS))
    except (McapError, OSError, ValueError, AttributeError, KeyError, struct.error,
            UnicodeDecodeError) as e:
        raise DataError(
            f"{path}: cannot be read as an MCAP game log ({type(e).__name__}: {e}); the file may "
            f"be truncated, or its {RESULT_TOPIC} / {STEP_TOPIC} messages lack the fields "
            f"{', '.join(_RESULT_FIELDS)}"
        ) from None
    return results, steps


def read_mcap_log(path: str | os.PathLike[str], *, position_tolerance_m: float = 0.005) -> RunLog:
    """Read and check one participant's MCAP log.

    Parameters
    ----------
    path
        The ``.mcap`` file.
    position_tolerance_m
        Largest accepted distance between one step's end position and the next step's start
        position within a game; larger mismatches are errors.

    Returns
    -------
    RunLog
        The games and steps of the test and training phases (as
        :func:`hrcstats.sources.ros1_csv.read_run` returns them), plus notes.

    Raises
    ------
    DataError
        The file is not a readable MCAP game log, has no games, or its steps do not add up to
        its games; the message names the file, the phase and the game.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"MCAP log {path} does not exist; check the 'log' path in study.toml")
    results, step_rows = _decode(path)
    if not results:
        raise DataError(f"{path}: no {RESULT_TOPIC} messages; the log holds no finished games")
    games_all = pd.DataFrame(results, columns=list(_RESULT_FIELDS))
    steps_all = pd.DataFrame(step_rows, columns=list(_STEP_FIELDS))
    notes: list[str] = []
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
            raise DataError(f"{path}: {phase} game number {int(g['game'][bad])} found where "
                            f"game {bad + 1} was expected; games must be numbered 1, 2, ... in "
                            "play order")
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
                                                       position_tolerance_m)
        if table is None:
            notes.append(f"{path.name}: no {STEP_TOPIC} messages for the {phase} games; "
                         "step-based measures are unavailable")
        elif jitter_games:
            notes.append(f"{path.name} ({phase}): {jitter_games} of {len(games)} games show "
                         f"jitter between steps of up to {max_jitter * 1000:.2f} mm")
        phases[phase] = PhaseLog(phase, games, table, max_jitter, jitter_games)
    return RunLog(path, phases, notes)


def _check_steps(path: Path, phase: str, games: pd.DataFrame, s: pd.DataFrame,
                 tolerance: float) -> tuple[pd.DataFrame | None, float, int]:
    if s.empty:
        return None, 0.0, 0
    counts = s.groupby("game").size()
    for game, steps in zip(games["game"], games["steps"], strict=True):
        found = int(counts.get(game, 0))
        if found != steps:
            raise DataError(f"{path}: {phase} game {game} has {steps} steps in {RESULT_TOPIC} "
                            f"but {found} {STEP_TOPIC} messages; the log is incomplete")
    s = s.sort_values(["game", "step"], kind="stable").reset_index(drop=True)
    same = s["game"].to_numpy()[1:] == s["game"].to_numpy()[:-1]
    gap = np.hypot(s["x"].to_numpy()[1:] - s["x_next"].to_numpy()[:-1],
                   s["y"].to_numpy()[1:] - s["y_next"].to_numpy()[:-1])
    gap = np.where(same, gap, 0.0)
    if len(gap) and gap.max() > tolerance:
        k = int(np.argmax(gap > tolerance))
        raise DataError(f"{path}: {phase} game {int(s['game'][k + 1])} step "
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
