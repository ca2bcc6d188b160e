"""hrcstats init: study.toml from a folder of runs.

References: the real studies' participants and groups as ``studies.csv`` of the data folder
lists them (the follow-up's TXK run, named no_TL, belongs to TL: original-study.md, key finding
5), and synthetic run folders from ``make_example_study`` (whose study.toml lists the groups the
runs were made for).
"""

from __future__ import annotations

import csv
import shutil
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hrcstats import load_study
from hrcstats.cli import app
from hrcstats.datasets import make_example_study
from hrcstats.init_study import InitError, init_study, write_init

MAIN_RULES = [("*_no_TL_*", "NoTL"), ("*_LfD_TL_*", "TL")]


def _listed(shared_data: Path, study: str) -> dict[str, tuple[str, str]]:
    with (shared_data / "studies.csv").open(newline="") as f:
        return {r["participant"]: (r["group"], Path(r["run"]).name)
                for r in csv.DictReader(f) if r["study"] == study}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """A folder of 3 + 3 synthetic runs and an expert run, named as the lab names them."""
    study = make_example_study(tmp_path_factory.mktemp("example") / "study", seed=3,
                               games_per_block=2, training_sessions=2, participants_per_group=3,
                               surveys=False, reference=True)
    return study / "games_info"


@pytest.mark.realdata
def test_the_real_main_study(shared_data, tmp_path):
    out = tmp_path / "main"
    manifest, decisions, notes = init_study(
        shared_data / "games_info", out, include=["70K_*"], exclude=["*expert*"],
        groups=MAIN_RULES, references=["*expert0.98we*"])
    want = _listed(shared_data, "main")
    got = {t.id: (t.group, Path(t.path).name) for t in manifest.participants}
    assert got == want
    assert [t.id for t in manifest.references] == ["expert0.98we"]
    assert manifest.design.groups == ("NoTL", "TL")
    assert manifest.design.test_block_labels == ("Baseline", "2", "3", "4", "5", "6")
    assert sum("left out" in n for n in notes) == 7  # the other expert runs
    write_init(manifest, out, decisions)
    study = load_study(out, surveys="lazy")
    assert len(study.participants) == 16 and len(study.references) == 1


@pytest.mark.realdata
def test_the_real_follow_up_with_its_mislabelled_run(shared_data, tmp_path):
    out = tmp_path / "followup"
    manifest, decisions, notes = init_study(
        shared_data / "games_info", out, include=["9[68]K_*hase2*"],
        groups=[("*TXK*", "TL"), ("*_no_TL*", "NoTL"), ("*TL*", "TL")], order=["NoTL", "TL"])
    want = _listed(shared_data, "followup")
    assert {t.id: (t.group, Path(t.path).name) for t in manifest.participants} == want
    assert manifest.design.groups == ("NoTL", "TL")
    assert len(manifest.design.test_block_labels) == 8
    txk = next(d for d in decisions if d.id == "TXK")
    assert txk.rule == "pattern '*TXK*'"
    assert any(n.startswith("98K_every10_uniform_200ms_phase2TXK_no_TL_1: put in TL by")
               for n in notes)
    write_init(manifest, out, decisions)
    assert len(load_study(out, surveys="lazy").participants) == 8


def test_synthetic_runs_get_the_groups_they_were_made_for(runs, tmp_path):
    made = tomllib.loads((runs.parent / "study.toml").read_text())
    manifest, decisions, _ = init_study(runs, tmp_path / "s", groups=MAIN_RULES,
                                        references=["*expert*"], games_per_block=2)
    assert {t.id: t.group for t in manifest.participants} == {
        p["id"]: p["group"] for p in made["participants"]}
    assert manifest.design.test_block_labels == tuple(made["design"]["test_block_labels"])
    assert all(not Path(t.path).is_absolute() for t in manifest.participants)
    path = write_init(manifest, tmp_path / "s", decisions)
    assert path.read_text().startswith("# Written by hrcstats init")
    assert load_study(tmp_path / "s", surveys="lazy").groups == ("NoTL", "TL")


def test_a_groups_csv_decides_before_the_patterns(runs, tmp_path):
    table = tmp_path / "groups.csv"
    first = sorted(p.name for p in runs.iterdir() if "_no_TL_" in p.name)[0]
    table.write_text(f"run,group,id\ngames_info/{first},TL,Z9\n")
    _, decisions, _ = init_study(runs, tmp_path / "s", groups=MAIN_RULES,
                                        groups_csv=table, references=["*expert*"],
                                        games_per_block=2)
    z9 = next(d for d in decisions if d.id == "Z9")
    assert (z9.group, z9.rule, z9.run) == ("TL", "groups.csv row 2", first)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"groups": [("*_no_TL_*", "NoTL")]}, r"no group \(no --group pattern matches it\)"),
    ({"groups": MAIN_RULES, "id_pattern": r"^(?P<id>\d+)K"}, "both have the id '70'"),
    ({"groups": MAIN_RULES, "id_pattern": r"^\d+K"}, r"needs a named group \(\?P<id>"),
    ({"groups": MAIN_RULES, "id_pattern": r"(?P<id>"}, "is not a regular expression"),
    ({"groups": MAIN_RULES, "include": ["nothing*"]}, "is a reference; a study needs participants"),
    ({"groups": MAIN_RULES, "order": ["TL"]}, "must name each group of the runs once"),
    ({"groups": MAIN_RULES, "games_per_block": 0}, "at least 1"),
])
def test_what_cannot_make_a_study_is_an_error_naming_the_run(runs, tmp_path, kwargs, message):
    with pytest.raises(InitError, match=message):
        init_study(runs, tmp_path / "s", references=["*expert*"], **{"games_per_block": 2,
                                                                     **kwargs})


def test_an_unsafe_id_and_mixed_sources_are_refused(runs, tmp_path):
    odd = tmp_path / "runs"
    shutil.copytree(runs, odd)
    first = sorted(odd.iterdir())[0]
    first.rename(odd / "70K_every10_uniform_200ms_a b$c_no_TL_1")
    with pytest.raises(InitError, match=r"its id 'a b\$c' is not a safe file name"):
        init_study(odd, tmp_path / "s", groups=MAIN_RULES, references=["*expert*"],
                   games_per_block=2)
    (odd / "x.mcap").write_bytes(b"")
    with pytest.raises(InitError, match=r"both run folders .* and MCAP logs"):
        init_study(odd, tmp_path / "s", groups=MAIN_RULES)


def test_an_existing_study_toml_is_never_replaced(runs, tmp_path):
    manifest, decisions, _ = init_study(runs, tmp_path / "s", groups=MAIN_RULES,
                                        references=["*expert*"], games_per_block=2)
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "study.toml").write_text("mine")
    with pytest.raises(InitError, match=r"never replaces a study\.toml"):
        write_init(manifest, tmp_path / "s", decisions)
    assert (tmp_path / "s" / "study.toml").read_text() == "mine"


def test_the_command_prints_its_decisions_and_validates(runs, tmp_path):
    result = CliRunner().invoke(app, [
        "init", str(runs), "--out", str(tmp_path / "s"), "--group", "*_no_TL_*=NoTL",
        "--group", "*_LfD_TL_*=TL", "--reference", "*expert*", "--order", "NoTL,TL",
        "--games-per-block", "2"])
    assert result.exit_code == 0, result.output
    assert "(pattern '*_no_TL_*')" in result.output and "reference" in result.output
    assert "it validates" in result.output
    again = CliRunner().invoke(app, ["init", str(runs), "--out", str(tmp_path / "s"),
                                     "--group", "*=NoTL"])
    assert again.exit_code == 1 and "never replaces" in again.output
    bad = CliRunner().invoke(app, ["init", str(runs), "--out", str(tmp_path / "t"),
                                   "--group", "NoTL"])
    assert bad.exit_code == 1 and "give PATTERN=GROUP" in bad.output
    assert "Traceback" not in bad.output


def test_runs_that_do_not_validate_leave_no_study_toml(runs, tmp_path):
    broken = tmp_path / "runs"
    shutil.copytree(runs, broken)
    victim = sorted(p for p in broken.iterdir() if "_no_TL_" in p.name)[0]
    (victim / "data" / "rl_test_data.csv").write_text("garbage\n1,2\n")
    result = CliRunner().invoke(app, ["init", str(broken), "--out", str(tmp_path / "s"),
                                      "--group", "*_no_TL_*=NoTL", "--group", "*_LfD_TL_*=TL",
                                      "--reference", "*expert*", "--games-per-block", "2"])
    assert result.exit_code == 1
    assert "was not kept" in result.output and victim.name in result.output
    assert not (tmp_path / "s" / "study.toml").exists()
