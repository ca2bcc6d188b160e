"""Every input of simstudy validated where it enters (issue 22): the game configuration, policy
files, simulation.json, checkpoints, evaluate's inputs, participant ids, the CLI's bounds."""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from simstudy.config import check_game
from simstudy.errors import SimStudyError
from simstudy.game import GameConfig
from simstudy.policy import POLICY_FORMAT, Policy, save_npz


@pytest.mark.parametrize(("change", "message"), [
    ({"x_range": (-0.174, -0.356)}, "x_range must be (low, high) with low < high"),
    ({"goal": (0.5, 0.251)}, "outside the box"),
    ({"start_offset": 0.5}, "leave the box"),
    ({"max_velocity": "0.2"}, "max_velocity must be a finite number, got '0.2'"),
    ({"goal_distance": float("nan")}, "goal_distance must be a finite number"),
    ({"max_steps": 1.5}, "max_steps must be a whole number"),
    ({"max_steps": 0}, "max_steps must be > 0"),
    ({"max_steps": 10**9}, "max_steps must be at most"),
    ({"y_range": (0.1,)}, "y_range must be 2 finite numbers"),
    ({"start_mode": "random"}, "start_mode must be one of"),
    ({"agent_delay_cycles": 25}, "less than cycles_per_step"),
    ({"stop_holdoff_cycles": -1}, "must be >= 0"),
])
def test_a_game_that_cannot_be_played_is_refused_naming_the_setting(change, message):
    with pytest.raises(SimStudyError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_game(replace(GameConfig(), **change))


def test_the_presets_games_are_valid():
    from simstudy.config import PRESETS, check

    for cfg in PRESETS.values():
        check(cfg)


# ------------------------------------------------------------------------------ policy files
def _policy_arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    header = {"format": POLICY_FORMAT, "activation": "relu", "obs_dim": 4, "n_actions": 3,
              "hidden": 8}
    return {"meta": np.array(json.dumps(header)), "w0": rng.normal(size=(8, 4)),
            "b0": np.zeros(8), "w1": rng.normal(size=(3, 8)), "b1": np.zeros(3)}


def _refused(path: Path, *parts: str) -> str:
    with pytest.raises(SimStudyError) as info:
        Policy.load(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and "\n" not in text
    assert "allow_pickle" not in text and "pickle" not in text.lower()
    for part in parts:
        assert part in text, text
    return text


def test_a_policy_with_nan_or_infinite_weights_is_refused(tmp_path):
    for bad in (np.nan, np.inf):
        arrays = _policy_arrays()
        arrays["w1"][1, 2] = bad
        save_npz(tmp_path / "p.npz", arrays)
        _refused(tmp_path / "p.npz", "w1 hold NaN or infinite values")


def test_a_policy_whose_meta_is_not_a_table_is_refused(tmp_path):
    for meta in ("5", "[1, 2]", "null", "not json"):
        arrays = _policy_arrays()
        arrays["meta"] = np.array(meta)
        save_npz(tmp_path / "p.npz", arrays)
        _refused(tmp_path / "p.npz", "meta")


def test_files_that_are_not_policies_are_refused_without_numpys_advice(tmp_path):
    np.save(tmp_path / "plain.npy", np.zeros(3))
    _refused(tmp_path / "plain.npy", "not a simstudy policy file")
    np.save(tmp_path / "objects.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    _refused(tmp_path / "objects.npy", "not a simstudy policy file")
    # an .npz whose weights are Python objects (loading them would need a pickle)
    with zipfile.ZipFile(tmp_path / "objects.npz", "w") as z:
        for name, value in _policy_arrays().items():
            buf = io.BytesIO()
            if name == "w0":
                np.lib.format.write_array(buf, np.array([object()] * 3), allow_pickle=True)
            else:
                np.lib.format.write_array(buf, value)
            z.writestr(f"{name}.npy", buf.getvalue())
    _refused(tmp_path / "objects.npz", "member w0 is not an array of numbers")
    arrays = _policy_arrays()
    arrays["w0"] = np.array(["secret text"] * 4)
    save_npz(tmp_path / "text.npz", arrays)
    assert "secret" not in _refused(tmp_path / "text.npz", "w0 is not an array of numbers")
    arrays = _policy_arrays()
    arrays["extra"] = np.zeros(2)
    save_npz(tmp_path / "extra.npz", arrays)
    _refused(tmp_path / "extra.npz", "not w0, b0, w1, b1")
    (tmp_path / "words.npz").write_text("password: hunter2\n")
    assert "hunter2" not in _refused(tmp_path / "words.npz", "not a simstudy policy file")


def test_a_valid_policy_still_loads(tmp_path):
    save_npz(tmp_path / "p.npz", _policy_arrays())
    policy = Policy.load(tmp_path / "p.npz")
    assert [w.shape for w, _ in policy.layers] == [(8, 4), (3, 8)]
    assert policy.probabilities(np.zeros((1, 4))).sum() == pytest.approx(1.0)
