"""The analysis runs without the simulator's dependencies: ``import hrcstats``, the command line
and the whole report never import torch, MuJoCo or simstudy (``pip install .`` without
``[sim]`` must be enough; .ci/run also renders the example's report in such an environment)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import hrcstats

REPO = Path(__file__).resolve().parents[2]
SIMULATOR_MODULES = ("torch", "mujoco", "simstudy", "example_robot_data", "distributed")

_REPORT_SCRIPT = """
import json, sys
from pathlib import Path
import hrcstats
import hrcstats.cli
from hrcstats.datasets import make_example_study
from hrcstats.report import build_report

out = Path(sys.argv[1])
study = make_example_study(out / "study", participants_per_group=2, training_sessions=2)
build_report(study, out_dir=out / "report")
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in {names})))
"""


def _run(code: str, *args: str) -> list[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)}
    result = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                            env=env, cwd=REPO, check=False)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.splitlines()[-1])


def test_import_hrcstats_imports_no_simulator_module():
    names = set(SIMULATOR_MODULES)
    loaded = _run(f"import json, sys, hrcstats\nprint(json.dumps(sorted(m for m in sys.modules "
                  f"if m.split('.')[0] in {names!r})))")
    assert loaded == []


@pytest.mark.slow
def test_the_report_imports_no_simulator_module(tmp_path):
    loaded = _run(_REPORT_SCRIPT.format(names=repr(set(SIMULATOR_MODULES))), str(tmp_path))
    assert loaded == []
    assert (tmp_path / "report" / "index.html").is_file()


def test_dir_lists_the_lazily_imported_subpackages():
    assert {"stats", "datasets", "load_study", "Study"} <= set(dir(hrcstats))
    assert hrcstats.stats.mann_whitney.__module__ == "hrcstats.stats.nonparametric"
    assert callable(hrcstats.datasets.make_example_study)


def test_an_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'not_a_module'"):
        hrcstats.not_a_module  # noqa: B018
