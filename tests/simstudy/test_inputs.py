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


# ---------------------------------------------------------------------------------- helpers
torch = pytest.importorskip("torch")

from _cli_support import one_line_error  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from simstudy.checkpoint import CheckpointError  # noqa: E402
from simstudy.cli import app  # noqa: E402
from simstudy.evaluate import evaluate  # noqa: E402
from simstudy.protocol import checkpoint_folder, preset, run_study  # noqa: E402

SMOKE = ["--preset", "smoke", "--backend", "kinematic"]


@pytest.fixture(scope="module")
def smoke_study(tmp_path_factory) -> Path:
    return run_study(preset("smoke", backend="kinematic"),
                     tmp_path_factory.mktemp("smoke") / "study", seed=4)


# ------------------------------------------------------------------------------ checkpoints
def _rewrite(checkpoint: Path, change) -> None:
    """Rewrite a checkpoint's members through ``change(doc, arrays)``: a hand-made file whose
    every CRC is valid."""
    with zipfile.ZipFile(checkpoint) as z:
        doc = json.loads(z.read("state.json"))
        arrays = {n: z.read(n) for n in z.namelist() if n != "state.json"}
    change(doc, arrays)
    with zipfile.ZipFile(checkpoint, "w") as z:
        z.writestr("state.json", json.dumps(doc))
        for name, data in arrays.items():
            z.writestr(name, data)


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, array)
    return buf.getvalue()


@pytest.fixture(scope="module")
def checkpoint_bytes(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("ck") / "s"
    partial = run_study(preset("smoke", backend="kinematic"), out, seed=6, stop_after=1)
    return (partial / "checkpoint.npz").read_bytes()


def _resume_refused(tmp_path: Path, data: bytes, change, *parts: str) -> None:
    out = tmp_path / "s"
    checkpoint = checkpoint_folder(out) / "checkpoint.npz"
    checkpoint.parent.mkdir(parents=True)
    checkpoint.write_bytes(data)
    _rewrite(checkpoint, change)
    with pytest.raises(CheckpointError) as info:
        run_study(preset("smoke", backend="kinematic"), out, seed=6)
    text = str(info.value)
    assert text.startswith(f"{checkpoint}: the checkpoint does not fit this configuration (")
    for part in parts:
        assert part in text, text
    assert not out.exists()  # no truncated study written


def test_a_checkpoint_at_a_stage_the_protocol_does_not_have_is_refused(tmp_path,
                                                                        checkpoint_bytes):
    def stage_999(doc, arrays):
        doc["meta"]["stage"] = doc["state"]["stage"] = 999

    _resume_refused(tmp_path, checkpoint_bytes, stage_999,
                    "stage 999; this configuration has stages 1 to 3")


def test_a_checkpoint_with_a_mis_shaped_array_is_refused(tmp_path, checkpoint_bytes):
    def short_clock(doc, arrays):
        arrays[f"arrays/{doc['state']['clock']['__array__']}.npy"] = _npy(np.zeros(3))

    _resume_refused(tmp_path, checkpoint_bytes, short_clock,
                    "state.clock has shape (3,), this configuration (4,)")


def test_a_checkpoint_whose_records_skip_a_stage_is_refused(tmp_path, checkpoint_bytes):
    def two_stages(doc, arrays):
        doc["meta"]["stage"] = doc["state"]["stage"] = 2  # the games of stage 2 are missing

    _resume_refused(tmp_path, checkpoint_bytes, two_stages, "test games at stage 2")


# ------------------------------------------------------------------- evaluate's inputs
def _copy_with_game(study: Path, folder: Path, **game) -> Path:
    import shutil

    shutil.copytree(study, folder)
    sim = json.loads((folder / "simulation.json").read_text())
    sim["config"]["game"].update(game)
    (folder / "simulation.json").write_text(json.dumps(sim))
    return folder


@pytest.mark.parametrize(("game", "message"), [
    ({"max_velocity": "0.2"}, "game setting max_velocity must be a finite number, got '0.2'"),
    ({"x_range": [-0.174, -0.356]}, "x_range must be (low, high) with low < high"),
    ({"goal": [0.9, 0.251]}, "the goal (0.9, 0.251) lies outside the box"),
])
def test_evaluate_refuses_a_game_that_cannot_be_played(tmp_path, smoke_study, game, message):
    folder = _copy_with_game(smoke_study, tmp_path / "s", **game)
    with pytest.raises(SimStudyError) as info:
        evaluate(folder, episodes=2, noise_cm=(1.0,))
    text = str(info.value)
    assert text.startswith(f"{folder / 'simulation.json'}: ") and message in text, text


def test_evaluate_refuses_noise_that_leaves_the_workspace(tmp_path):
    save_npz(tmp_path / "p.npz", _policy_arrays())
    with pytest.raises(SimStudyError, match=r"noise of 1000 cm is more than half the workspace "
                       r"\(9\.\d cm\)"):
        evaluate(tmp_path / "p.npz", episodes=2, noise_cm=(1.0, 1000.0))


def test_evaluate_never_loads_a_policy_from_outside_the_study(tmp_path, smoke_study):
    import shutil

    folder = tmp_path / "a" / "b" / "study"
    shutil.copytree(smoke_study, folder)
    toml = (folder / "study.toml").read_text()
    (folder / "study.toml").write_text(toml.replace('id = "S01"', 'id = "../../pol/nan"'))
    (tmp_path / "a" / "b" / "pol").mkdir()
    save_npz(tmp_path / "a" / "b" / "pol" / "nan.npz", _policy_arrays())  # a playable policy
    with pytest.raises(SimStudyError, match=r"id '\.\./\.\./pol/nan'"):
        evaluate(folder, episodes=2, noise_cm=(1.0,))
    # a policy file that links out of the study
    (folder / "study.toml").write_text(toml)
    (folder / "policies" / "S01.npz").unlink()
    (folder / "policies" / "S01.npz").symlink_to(tmp_path / "a" / "b" / "pol" / "nan.npz")
    with pytest.raises(SimStudyError, match="points outside the study folder"):
        evaluate(folder, episodes=2, noise_cm=(1.0,))


# ---------------------------------------------------------------------- the CLI's bounds
@pytest.mark.parametrize(("args", "message"), [
    (["run", *SMOKE, "--participants", "100000000"],
     "--participants 100,000,000 is above the cap of 1,000"),
    (["run", *SMOKE, "--participants", "100000000", "--allow-large"], "of memory, more than"),
    (["run", *SMOKE, "--seed", "-1"], "--seed must be a whole number from 0"),
    (["sweep", "--preset", "smoke", "--per-group", "100000000"],
     "--per-group 100,000,000 is above the cap of 500"),
    (["sweep", "--preset", "smoke", "--seeds", "0-99999999"],
     "--seeds lists more than 1,000,000 values"),
    (["sweep", "--preset", "smoke", "--per-group", "100000000", "--allow-large"],
     "of memory, more than"),
    (["sweep", "--preset", "smoke", "--seeds", "0-20000"],
     "number of studies 20,001 is above the cap of 10,000"),
    (["power", "--preset", "smoke", "--groups", "NoTL,LfD", "--n", "100000"],
     "--n 100,000 is above the cap of 1,000"),
    (["power", "--preset", "smoke", "--groups", "NoTL,LfD", "--n", "4", "--draws",
      "100000000"], "--draws 100,000,000 is above the cap of 100,000"),
    (["power", "--preset", "smoke", "--groups", "NoTL,LfD", "--n", "4", "--seed", "-1"],
     "--seed must be a whole number >= 0"),
])
def test_sizes_beyond_the_caps_are_refused_before_any_work(tmp_path, args, message):
    one_line_error(CliRunner().invoke(app, [*args, "--out", str(tmp_path / "x")]), message)
    assert list(tmp_path.iterdir()) == []


def test_episodes_beyond_the_cap_and_beyond_memory(tmp_path):
    save_npz(tmp_path / "p.npz", _policy_arrays())
    args = ["evaluate", str(tmp_path / "p.npz"), "--episodes", "100000000", "--out",
            str(tmp_path / "e")]
    one_line_error(CliRunner().invoke(app, args),
                    "--episodes 100,000,000 is above the cap of 10,000")
    one_line_error(CliRunner().invoke(app, [*args, "--allow-large"]), "of memory, more than")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.npz"]


def test_draws_and_n_beyond_memory_are_refused_before_drawing(smoke_study, tmp_path):
    base = ["power", "--pool-from", str(smoke_study), "--groups", "NoTL,LfD", "--allow-large",
            "--out", str(tmp_path / "p")]
    one_line_error(CliRunner().invoke(app, [*base, "--n", "100000"]), "of memory, more than")
    one_line_error(CliRunner().invoke(app, [*base, "--n", "4", "--draws", "100000000000"]),
                    "of memory, more than")
    assert list(tmp_path.iterdir()) == []
