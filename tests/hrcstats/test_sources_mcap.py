"""The MCAP source kind: flat-message fast path, generic fallback, bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hrcstats.errors import DataError
from hrcstats.sources.mcap import _flat_decoder, _flat_fields, read_mcap_log

SEP = "=" * 80
RESULT = """builtin_interfaces/Time stamp
string phase
uint32 block
uint32 game
string outcome
float64 reward_sum
uint32 steps
float64 duration_s
float64 distance_m
"""
STEP = """builtin_interfaces/Time stamp
string phase
uint32 game
uint32 step
float64 x
float64 y
float64 vx
float64 vy
float64 x_next
float64 y_next
float64 human_action
int8 agent_action
float64 human_acc
float64 agent_acc
"""
# a non-flat variant of the step message (nested type): read through mcap-ros2-support
STEP_NESTED = STEP + "Extra extra\n" + SEP + """
MSG: demo_msgs/Extra
float64 value
"""


def _write(path: Path, step_def: str, games: list[tuple[str, int, list[tuple[float, float]]]]):
    from mcap_ros2.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        rs = w.register_msgdef("demo_msgs/msg/GameResult", RESULT)
        ss = w.register_msgdef("demo_msgs/msg/GameStep", step_def)
        t = 1_700_000_000 * 10**9
        counters: dict[str, int] = {}
        for phase, won_at, path_xy in games:
            counters[phase] = counters.get(phase, 0) + 1
            game = counters[phase]
            for k in range(len(path_xy) - 1):
                t += 200_000_000
                msg = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "phase": phase,
                       "game": game, "step": k + 1, "x": path_xy[k][0], "y": path_xy[k][1],
                       "vx": 0.0, "vy": 0.0, "x_next": path_xy[k + 1][0],
                       "y_next": path_xy[k + 1][1], "human_action": 0.1, "agent_action": 2,
                       "human_acc": 0.1, "agent_acc": -0.2, "extra": {"value": 1.0}}
                w.write_message("/game/step", ss, msg, log_time=t)
            steps = len(path_xy) - 1
            w.write_message("/game/result", rs, {
                "stamp": {"sec": t // 10**9, "nanosec": 0}, "phase": phase, "block": 1,
                "game": game, "outcome": "win" if won_at else "loss",
                "reward_sum": float(11 - steps) if won_at else -150.0, "steps": steps,
                "duration_s": steps * 0.2, "distance_m": 0.01 * steps}, log_time=t)
        w.finish()


GAMES = [("familiarisation", 1, [(0.0, 0.0), (0.0, 0.01)]),
         ("test", 1, [(0.0, 0.0), (0.01, 0.0), (0.02, 0.0)]),
         ("test", 1, [(0.0, 0.0), (0.0, 0.01)]),
         ("train", 1, [(0.1, 0.1), (0.1, 0.11), (0.1, 0.12), (0.1, 0.13)])]


@pytest.mark.parametrize("step_def", [STEP, STEP_NESTED], ids=["flat", "nested"])
def test_reads_games_and_steps(tmp_path, step_def):
    path = tmp_path / "p.mcap"
    _write(path, step_def, GAMES)
    run = read_mcap_log(path)
    assert set(run.phases) == {"test", "train"}
    test = run.phases["test"]
    assert test.games["steps"].tolist() == [2, 1]
    assert test.games["reward_sum"].tolist() == [9.0, 10.0]
    assert test.steps["x_next"].tolist() == [0.01, 0.02, 0.0]
    assert test.steps["agent_action"].dtype == np.int64
    assert run.phases["train"].steps["y"].tolist() == [0.1, 0.11, 0.12]
    assert any("familiarisation" in n for n in run.notes)


def test_flat_decoder_matches_mcap_ros2(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "p.mcap"
    _write(path, STEP, GAMES)
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, _, message, decoded in reader.iter_decoded_messages(topics=["/game/step"]):
            fast = _flat_decoder(_flat_fields(schema.data.decode()))(message.data)
            for name in ("phase", "game", "step", "x", "y_next", "agent_action", "agent_acc"):
                assert fast[name] == getattr(decoded, name)
            assert fast["stamp"] == (decoded.stamp.sec, decoded.stamp.nanosec)


def test_truncated_and_missing_files_are_errors(tmp_path):
    path = tmp_path / "p.mcap"
    _write(path, STEP, GAMES)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match=r"cut\.mcap"):
        read_mcap_log(cut)
    with pytest.raises(DataError, match="does not exist"):
        read_mcap_log(tmp_path / "missing.mcap")
    bad = tmp_path / "bad.mcap"
    _write(bad, STEP, [("test", 1, [(0.0, 0.0), (0.0, 0.01)]),
                       ("test", 1, [(0.5, 0.5), (0.5, 0.51)])])
    run = read_mcap_log(bad)  # separate games may start anywhere
    assert len(run.phases["test"].games) == 2
