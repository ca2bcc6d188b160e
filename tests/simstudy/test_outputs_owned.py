"""Output folders owned by their writer (issue 22): simstudy run, evaluate, sweep and power
never delete or overwrite what they did not write, never write into their inputs, and hold a
lock per output folder, so that a second writer fails at once."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("torch")

from _cli_support import one_line_error

from simstudy.cli import app
from simstudy.errors import SimStudyError
from simstudy.policy import Policy
from simstudy.protocol import checkpoint_folder, preset, run_study

SMOKE = ["--preset", "smoke", "--backend", "kinematic"]


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for folders)."""
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
            for p in sorted(root.rglob("*"))}


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def smoke_study(tmp_path_factory) -> Path:
    return run_study(preset("smoke", backend="kinematic"),
                     tmp_path_factory.mktemp("smoke") / "study", seed=5)


@pytest.fixture
def policy_file(tmp_path) -> Path:
    rng = np.random.default_rng(1)
    path = tmp_path / "agent.npz"
    Policy(((rng.normal(size=(8, 4)), np.zeros(8)), (rng.normal(size=(3, 8)), np.zeros(3))),
           "relu", {"participant": "A1"}).save(path)
    return path


# ------------------------------------------------------------------------------- simstudy run
def test_run_leaves_sibling_folders_named_like_its_old_temporaries_alone(tmp_path):
    # simstudy used <out>.tmp and <out>.partial and deleted a user's folders of those names
    for name in ("study.tmp", "study.partial"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "thesis.tex").write_text("mine")
    before = _tree(tmp_path)
    cfg = preset("smoke", backend="kinematic")
    partial = run_study(cfg, tmp_path / "study", seed=2, stop_after=1)
    assert partial == tmp_path / ".study.simstudy-partial"
    run_study(cfg, tmp_path / "study", seed=2)  # resumes and finishes
    after = _tree(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith("study/") and k != "study"} \
        == before
    assert (tmp_path / "study" / "study.toml").is_file() and not partial.exists()


def test_run_refuses_the_current_folder_in_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    one_line_error(CliRunner().invoke(app, ["run", *SMOKE, "--out", "."]),
                    "is the current folder")
    (tmp_path / "notes.txt").write_text("x")
    one_line_error(CliRunner().invoke(app, ["run", *SMOKE, "--out", "."]),
                    "is the current folder")
    assert _tree(tmp_path) == {"notes.txt": b"x"}


def test_run_into_a_symlink_to_an_empty_folder_writes_the_folder(tmp_path):
    (tmp_path / "target").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "target", target_is_directory=True)
    result = CliRunner().invoke(app, ["run", *SMOKE, "--participants", "1", "--out",
                                      str(tmp_path / "link")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "link").is_symlink() and (tmp_path / "target" / "study.toml").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]  # nothing beside


def test_run_on_its_finished_study_says_so_and_exits_0(smoke_study):
    before = _files(smoke_study)
    result = CliRunner().invoke(app, ["run", *SMOKE, "--seed", "5", "--out", str(smoke_study)])
    assert result.exit_code == 0, result.output
    assert result.output.strip() == (f"already finished: {smoke_study} holds this study (preset "
                                     "smoke, seed 5, kinematic physics); nothing to do")
    one_line_error(CliRunner().invoke(app, ["run", *SMOKE, "--seed", "6", "--out",
                                             str(smoke_study)]),
                    "already holds a study of another configuration, seed or simstudy version")
    assert _files(smoke_study) == before


def test_a_full_disk_leaves_no_partial_checkpoint(tmp_path, monkeypatch):
    import simstudy.checkpoint

    class FullDisk(zipfile.ZipFile):
        def writestr(self, *args, **kwargs):
            super().writestr(*args, **kwargs)  # some bytes reach the disk, then it is full
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(simstudy.checkpoint.zipfile, "ZipFile", FullDisk)
    with pytest.raises(SimStudyError) as info:
        run_study(preset("smoke", backend="kinematic"), tmp_path / "s", seed=1)
    assert str(info.value) == (f"cannot write {checkpoint_folder(tmp_path / 's')}/checkpoint.npz: "
                               "the disk is full; free some space or choose another disk")
    assert list(checkpoint_folder(tmp_path / "s").iterdir()) == []
    assert not (tmp_path / "s").exists()


def test_a_read_only_disk_is_one_line_and_leaves_no_folder(tmp_path, monkeypatch):
    from simstudy import writer

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(writer, "write_mcap_log", read_only)
    result = CliRunner().invoke(app, ["run", *SMOKE, "--participants", "1", "--out",
                                      str(tmp_path / "s")])
    one_line_error(result, f"cannot write {tmp_path / 's'}: the disk is read-only")
    # the run's checkpoint is kept (a rerun on a writable disk resumes); no folder half-written
    assert sorted(p.name for p in tmp_path.iterdir()) == [".s.simstudy-partial"]


@pytest.mark.slow
def test_two_runs_on_one_folder_the_second_fails_at_once_and_kill_resumes(tmp_path):
    """Two real processes: the second exits 1 at once while the first holds the folder; the
    first writes the whole study. A run killed with SIGKILL resumes to the same bytes."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    command = [sys.executable, "-m", "simstudy.cli", "run", *SMOKE, "--seed", "3"]
    out = tmp_path / "a"
    first = subprocess.Popen([*command, "--out", str(out)], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    lock = tmp_path / ".a.hrcstats-lock"
    deadline = time.monotonic() + 120
    while not lock.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert lock.exists(), first.communicate()
    second = subprocess.run([*command, "--out", str(out)], env=env, capture_output=True,
                            text=True, timeout=120)
    assert second.returncode == 1
    assert second.stderr.strip().splitlines() == [
        f"error: {out} is being written by another command (pid {first.pid}); wait for it to "
        "finish"]
    assert "wrote" not in second.stdout
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    assert f"wrote {out}" in stdout
    expected = _files(out)
    assert {"study.toml", "simulation.json", "logs/expert.mcap", "policies/S04.npz",
            "transfer/demonstrations.npz"} <= set(expected)
    # killed with SIGKILL after its first checkpoint: the same command resumes, same bytes
    out = tmp_path / "b"
    killed = subprocess.Popen([*command, "--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    checkpoint = checkpoint_folder(out) / "checkpoint.npz"
    deadline = time.monotonic() + 300
    while not checkpoint.exists() and killed.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    if not checkpoint.exists():
        pytest.skip("the run finished before it could be killed")
    again = subprocess.run([*command, "--out", str(out)], env=env, capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert _files(out) == expected
    # beside the folders only the killed run's lock file, unlocked (hrcstats.outputs keeps a
    # lock file that a process it did not create it in has locked)
    assert sorted(p.name for p in tmp_path.iterdir()) in (["a", "b"],
                                                          [".b.hrcstats-lock", "a", "b"])


# -------------------------------------------------------------------------- simstudy evaluate
def test_evaluate_never_replaces_a_folder_it_did_not_write(tmp_path, policy_file):
    proj = tmp_path / "proj"
    proj.mkdir()
    (proj / "thesis.tex").write_text("my thesis")
    (proj / "evaluation.json").write_text("{}")  # looked like an earlier evaluation
    before = _tree(tmp_path)
    line = one_line_error(CliRunner().invoke(app, ["evaluate", str(policy_file), "--episodes",
                                                    "2", "--noise-cm", "1", "--out",
                                                    str(proj)]),
                           "holds entries simstudy evaluate did not write")
    assert "thesis.tex" in line
    assert _tree(tmp_path) == before


def test_evaluate_rewrites_its_own_folder_and_never_its_input(tmp_path, smoke_study,
                                                             policy_file):
    args = ["--episodes", "2", "--noise-cm", "1"]
    out = tmp_path / "eval"
    for _ in range(2):  # the second run replaces the first evaluation
        result = CliRunner().invoke(app, ["evaluate", str(policy_file), *args, "--out",
                                          str(out)])
        assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [
        ".hrcstats-output.json", "by_noise.csv", "by_start.csv", "episodes.csv",
        "evaluation.json", "index.html", "initial_state.csv", "robustness.csv"]
    before = _tree(smoke_study.parent)
    for target in (smoke_study, smoke_study.parent):
        one_line_error(CliRunner().invoke(app, ["evaluate", str(smoke_study), *args, "--out",
                                                 str(target)]), "input")
    assert _tree(smoke_study.parent) == before


def test_evaluate_csv_cells_cannot_run_as_formulas(tmp_path):
    from hrcstats.outputs import read_csv

    rng = np.random.default_rng(2)
    path = tmp_path / "p.npz"
    Policy(((rng.normal(size=(8, 4)), np.zeros(8)), (rng.normal(size=(3, 8)), np.zeros(3))),
           "relu", {"participant": "=cmd|' /C calc'!A0", "condition": "@SUM(1)"}).save(path)
    result = CliRunner().invoke(app, ["evaluate", str(path), "--episodes", "2", "--noise-cm",
                                      "1", "--out", str(tmp_path / "e")])
    assert result.exit_code == 0, result.output
    for name in ("robustness.csv", "by_noise.csv", "episodes.csv"):
        text = (tmp_path / "e" / name).read_text()
        assert "\n'=cmd|' /C calc'!A0," in text and ",'@SUM(1)," in text, name
        assert read_csv(tmp_path / "e" / name).loc[0, "row"] == "=cmd|' /C calc'!A0"


# ----------------------------------------------------------------------------- simstudy sweep
def test_sweep_refuses_a_folder_it_did_not_write_before_any_work(tmp_path):
    proj = tmp_path / "myproj"
    proj.mkdir()
    (proj / "results.csv").write_text("my results\n")
    (proj / "sweep.toml").write_text("# my notes\n")
    before = _tree(tmp_path)
    one_line_error(CliRunner().invoke(app, ["sweep", "--preset", "smoke", "--out", str(proj)]),
                    "holds entries simstudy sweep did not write (results.csv, sweep.toml)")
    assert _tree(tmp_path) == before


def test_an_unreachable_scheduler_fails_at_once_and_writes_nothing(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "sweep"
    one_line_error(CliRunner().invoke(app, ["sweep", "--preset", "smoke", "--out", str(out),
                                             "--scheduler", f"tcp://127.0.0.1:{port}"]),
                    f"cannot connect to the dask scheduler at 'tcp://127.0.0.1:{port}'")
    one_line_error(CliRunner().invoke(app, ["sweep", "--preset", "smoke", "--out", str(out),
                                             "--scheduler", "nope"]),
                    "--scheduler must be the address of a dask scheduler")
    assert list(tmp_path.iterdir()) == []


def test_sweep_backend_both_is_what_its_help_says(tmp_path):
    from simstudy.cli import _grid

    help_text = CliRunner().invoke(app, ["sweep", "--help"]).output.replace("│", " ")
    assert "or both (kinematic,mujoco)" in " ".join(help_text.split())
    grid = _grid(None, "smoke", "0", None, "both", None)
    assert grid.backends == ("kinematic", "mujoco")


# ----------------------------------------------------------------------------- simstudy power
def test_power_checks_its_output_before_any_work(tmp_path, smoke_study):
    (tmp_path / "power.csv").write_text("a file\n")
    one_line_error(CliRunner().invoke(app, ["power", "--pool-from", str(tmp_path / "nowhere"),
                                             "--n", "2", "--out", str(tmp_path / "power.csv")]),
                    "is a file")
    before = _tree(smoke_study.parent)
    for out in (smoke_study, smoke_study.parent):  # never into the pool's studies
        one_line_error(CliRunner().invoke(app, ["power", "--pool-from", str(smoke_study),
                                                 "--n", "2", "--out", str(out)]), "input")
    assert _tree(smoke_study.parent) == before


def test_power_writes_its_folder_and_rewrites_only_its_own(tmp_path, smoke_study):
    from simstudy.protocol import PRESETS

    groups = ",".join(PRESETS["smoke"].groups[:2])
    args = ["power", "--pool-from", str(smoke_study), "--groups", groups, "--n", "2",
            "--draws", "3"]
    out = tmp_path / "power"
    for _ in range(2):
        result = CliRunner().invoke(app, [*args, "--out", str(out)])
        assert result.exit_code == 0, result.output
        # the lock a killed run's pool sweep leaves behind does not make the folder foreign
        (out / ".pool.hrcstats-lock").write_text("")
    assert (out / ".hrcstats-output.json").is_file() and (out / "power.csv").is_file()
    (out / "notes.md").write_text("mine")
    one_line_error(CliRunner().invoke(app, [*args, "--out", str(out)]), "notes.md")
    assert (out / "notes.md").read_text() == "mine"
    assert json.loads((out / ".hrcstats-output.json").read_text())["writer"] == "simstudy power"
