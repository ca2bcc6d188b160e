"""The simstudy command line."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

pytest.importorskip("torch")

from simstudy.cli import app


def test_bad_options_exit_with_one_line(tmp_path):
    result = CliRunner().invoke(app, ["run", "--preset", "nope", "--out", str(tmp_path / "x")])
    assert result.exit_code == 1
    assert "unknown preset 'nope'" in result.output
    result = CliRunner().invoke(app, ["run", "--backend", "bullet", "--out", str(tmp_path / "x")])
    assert result.exit_code == 1 and "--backend" in result.output


def test_run_smoke_writes_a_study_and_evaluate_plays_its_agents(tmp_path):
    out = tmp_path / "study"
    result = CliRunner().invoke(app, ["run", "--preset", "smoke", "--backend", "kinematic",
                                      "--participants", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "study.toml").is_file() and (out / "logs" / "S01.mcap").is_file()
    result = CliRunner().invoke(app, ["evaluate", str(out), "--episodes", "4", "--noise-cm",
                                      "0.5,2", "--out", str(tmp_path / "eval")])
    assert result.exit_code == 0, result.output
    table = (tmp_path / "eval" / "robustness.csv").read_text().splitlines()
    assert table[0].count("success") == 2  # one column pair per noise level
    assert any(line.startswith("S01") for line in table)
    _one_line_error(CliRunner().invoke(app, ["evaluate", str(out), "--noise-cm", "a,b",
                                             "--out", str(tmp_path / "e2")]), "--noise-cm")


def test_missing_simulation_extra_is_one_line(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "torch", None)  # "import torch" now fails as if absent
    for name in ("simstudy.protocol", "simstudy.sac"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    result = CliRunner().invoke(app, ["run", "--preset", "smoke", "--out", str(tmp_path / "x")])
    assert result.exit_code == 1
    assert "simstudy needs torch" in result.output and "hrcstats[sim]" in result.output


def _one_line_error(result, *parts: str) -> None:
    assert result.exit_code == 1, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for part in parts:
        assert part in lines[0], result.output


def test_every_command_has_help():
    for command in ("run", "sweep", "power", "presets", "evaluate", "version"):
        result = CliRunner().invoke(app, [command, "--help"])
        assert result.exit_code == 0 and "Usage" in result.output, result.output


def test_presets_prints_each_preset_on_one_line():
    from simstudy.protocol import PRESETS

    result = CliRunner().invoke(app, ["presets"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert len(lines) == len(PRESETS)
    for line, name in zip(lines, sorted(PRESETS), strict=True):
        assert line.split()[0] == name and line.endswith("  " + PRESETS[name].title)


def test_sweep_and_power_options_are_checked_before_any_work(tmp_path):
    out = str(tmp_path / "x")
    run = CliRunner().invoke
    _one_line_error(run(app, ["sweep", "--out", out]), "--preset")
    _one_line_error(run(app, ["sweep", "--out", out, "--preset", "nope"]), "unknown preset")
    _one_line_error(run(app, ["sweep", "--out", out, "--preset", "smoke", "--seeds", "3-1"]),
                    "--seeds")
    _one_line_error(run(app, ["sweep", "--out", out, "--preset", "smoke", "--backend",
                              "bullet"]), "kinematic or mujoco")
    _one_line_error(run(app, ["sweep", "--out", out, "--preset", "smoke", "--workers", "2",
                              "--scheduler", "tcp://127.0.0.1:8786"]), "--workers")
    _one_line_error(run(app, ["sweep", "--out", out, "--grid", str(tmp_path / "g.toml")]),
                    "does not exist")
    _one_line_error(run(app, ["power", "--out", out, "--n", "4"]), "--pool-from")
    _one_line_error(run(app, ["power", "--out", out, "--n", "4,x", "--preset", "smoke"]),
                    "--n")
    _one_line_error(run(app, ["power", "--out", out, "--n", "4", "--alpha", "a",
                              "--preset", "smoke"]), "--alpha")
    _one_line_error(run(app, ["power", "--out", out, "--n", "4", "--pool-from",
                              str(tmp_path / "pool")]), "neither a study folder")
    _one_line_error(run(app, ["power", "--out", out, "--n", "4", "--pool-from", out]),
                    "is the input")
    _one_line_error(run(app, ["power", "--out", out, "--n", "4", "--preset", "thesis-main",
                              "--groups", "NoTL,XYZ"]), "--groups must name two")


@pytest.mark.slow
def test_sweep_then_power_from_its_studies(tmp_path):
    from simstudy.protocol import PRESETS
    from simstudy.sweep import StudyTask

    out = tmp_path / "sweep"
    args = ["sweep", "--preset", "smoke", "--per-group", "2", "--workers", "2", "--out",
            str(out)]
    result = CliRunner().invoke(app, [*args, "--seeds", "0-1"])
    assert result.exit_code == 0, result.output
    assert "physics: kinematic (the default for sweeps" in result.output
    assert "2 simulated, 0 resumed from a checkpoint, 0 already finished, 0 failed" in result.output
    # a third study whose folder is taken: reported, the finished two are not simulated again
    blocked = out / "studies" / StudyTask("smoke", "kinematic", 2, 2).name
    blocked.mkdir()
    (blocked / "x.txt").write_text("x")
    result = CliRunner().invoke(app, [*args, "--seeds", "0-2"])
    assert result.exit_code == 1
    assert "0 simulated, 0 resumed from a checkpoint, 2 already finished, 1 failed" in result.output
    assert f"error: {blocked.name}: " in result.output

    groups = PRESETS["smoke"].groups
    if len(groups) < 2:
        pytest.skip("the smoke preset has one condition; power needs two")
    power = tmp_path / "power"
    result = CliRunner().invoke(app, ["power", "--pool-from", str(out / "studies" / "smoke-"
                                      f"kinematic-{2 * len(groups)}p-seed0"),
                                      "--pool-from", str(out / "studies" / "smoke-"
                                      f"kinematic-{2 * len(groups)}p-seed1"),
                                      "--groups", ",".join(groups[:2]), "--n", "2,3",
                                      "--draws", "20", "--alpha", "0.05,0.2",
                                      "--out", str(power)])
    assert result.exit_code == 0, result.output
    assert f"pool: 4 {groups[0]} and 4 {groups[1]} participants" in result.output
    assert "power of last-block Mann-Whitney U at alpha 0.05: n=2 " in result.output
    assert "note: " in result.output  # the pool is smaller than four times the largest n
    for name in ("power.csv", "effects.csv", "effect_sizes.csv", "pool_tests.csv",
                 "power_curve.svg", "power_curve.png"):
        assert (power / name).is_file()
    if len(groups) > 2:
        result = CliRunner().invoke(app, ["power", "--preset", "smoke", "--n", "2",
                                          "--out", str(power)])
        _one_line_error(result, "choose them with --groups")


def test_device_cuda_without_a_gpu_is_one_line(tmp_path):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    result = CliRunner().invoke(app, ["run", "--preset", "smoke", "--device", "cuda",
                                      "--out", str(tmp_path / "x")])
    _one_line_error(result, "no CUDA device")
    _one_line_error(CliRunner().invoke(app, ["run", "--device", "tpu", "--out",
                                             str(tmp_path / "y")]), "cpu or cuda")


@pytest.mark.parametrize("value", ["0", "two", "-1"])
def test_train_processes_must_be_auto_or_a_number(tmp_path, value):
    result = CliRunner().invoke(app, ["run", "--preset", "smoke", "--train-processes", value,
                                      "--out", str(tmp_path / "x")])
    _one_line_error(result, "--train-processes must be auto or a whole number")
