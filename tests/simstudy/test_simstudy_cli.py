"""The simstudy command line."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

pytest.importorskip("torch")

from simstudy.cli import app


def test_commands_have_help():
    runner = CliRunner()
    for command in ("run", "version"):
        result = runner.invoke(app, [command, "--help"])
        assert result.exit_code == 0, result.output
        assert "Usage" in result.output


def test_bad_options_exit_with_one_line(tmp_path):
    result = CliRunner().invoke(app, ["run", "--preset", "nope", "--out", str(tmp_path / "x")])
    assert result.exit_code == 1
    assert "unknown preset 'nope'" in result.output
    result = CliRunner().invoke(app, ["run", "--backend", "bullet", "--out", str(tmp_path / "x")])
    assert result.exit_code == 1 and "--backend" in result.output


def test_run_smoke_writes_a_study(tmp_path):
    out = tmp_path / "study"
    result = CliRunner().invoke(app, ["run", "--preset", "smoke", "--backend", "kinematic",
                                      "--participants", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "study.toml").is_file() and (out / "logs" / "S01.mcap").is_file()


def test_missing_simulation_extra_is_one_line(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "torch", None)  # "import torch" now fails as if absent
    for name in ("simstudy.protocol", "simstudy.sac"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    result = CliRunner().invoke(app, ["run", "--preset", "smoke", "--out", str(tmp_path / "x")])
    assert result.exit_code == 1
    assert "simstudy needs torch" in result.output and "hrcstats[sim]" in result.output
