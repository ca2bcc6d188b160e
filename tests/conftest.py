"""Shared fixtures: the real study logs in ../shared (skipped when absent), tiny studies."""

from __future__ import annotations

import csv
import os
from collections.abc import Callable
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from hypothesis import settings

matplotlib.use("Agg")

# Property tests draw the same examples on every run (a CI run cannot fail by chance);
# `pytest --hypothesis-profile=explore` searches new ones.
settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = Path(
    os.environ.get("HRCSTATS_SHARED_DATA", REPO.parent / "shared" / "data" / "roboskel-hrc")
)

# The test blocks of each real study (thesis chapters 5-6).
REAL_STUDY_BLOCKS = {"main": 6, "followup": 8, "initialization": 1}


@pytest.fixture(autouse=True, scope="session")
def _own_transfer_cache(tmp_path_factory):
    """simstudy's transfer cache (the expert's sessions) in a fresh folder for the test run, so
    that no test depends on what an earlier run left in ~/.cache."""
    old = os.environ.get("SIMSTUDY_CACHE")
    os.environ["SIMSTUDY_CACHE"] = str(tmp_path_factory.mktemp("simstudy-cache"))
    yield
    if old is None:
        os.environ.pop("SIMSTUDY_CACHE", None)
    else:
        os.environ["SIMSTUDY_CACHE"] = old


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20231023)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real logs of the original study; skips the test when it is absent."""
    if not (SHARED_DATA / "studies.csv").is_file():
        pytest.skip(f"real study logs not found at {SHARED_DATA}")
    return SHARED_DATA


def write_real_study_toml(
    folder: Path, study: str, data: Path, *, reference: dict[str, str] | None = None
) -> Path:
    """Write ``folder/study.toml`` for one study of ``studies.csv`` (absolute run paths)."""
    from hrcstats.manifest import Design, Manifest, Team

    with (data / "studies.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["study"] == study]
    groups = sorted({r["group"] for r in rows}, key=lambda g: (g != "NoTL", g))
    labels = ["Baseline", *[str(b) for b in range(2, REAL_STUDY_BLOCKS[study] + 1)]]
    manifest = Manifest(
        Design(groups=tuple(groups), test_block_labels=tuple(labels)),
        participants=tuple(Team(r["participant"], str(data / r["run"]), r["group"])
                           for r in rows),
        references=tuple(Team(ref_id, str(data / run)) for ref_id, run in
                         (reference or {}).items()),
        title=f"Real {study} study",
    )
    folder.mkdir(parents=True, exist_ok=True)
    manifest.write(folder)
    return folder


@pytest.fixture(scope="session")
def real_study_path(shared_data: Path, tmp_path_factory) -> Callable[[str], Path]:
    """``real_study_path("main" | "followup" | "initialization")`` -> a study folder in a
    temporary directory whose study.toml points at the real runs."""
    made: dict[str, Path] = {}

    def make(study: str) -> Path:
        if study not in made:
            made[study] = write_real_study_toml(tmp_path_factory.mktemp(study), study, shared_data)
        return made[study]

    return make


@pytest.fixture(scope="session")
def tiny_study_template(tmp_path_factory) -> Path:
    """A tiny synthetic study (2 + 2 participants and an expert; 3 test blocks of 2 games; no
    questionnaires)."""
    from hrcstats.datasets import make_example_study

    return make_example_study(tmp_path_factory.mktemp("tiny") / "study", seed=3,
                              games_per_block=2, training_sessions=2,
                              participants_per_group=2, surveys=False)


@pytest.fixture
def tiny_study(tiny_study_template: Path, tmp_path: Path) -> Path:
    """A private copy of the tiny study that a test may modify or break."""
    import shutil

    return Path(shutil.copytree(tiny_study_template, tmp_path / "study"))
