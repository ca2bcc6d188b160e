"""simstudy.sweep: grids, the results table of a study, and sweeps on a real dask cluster.

Reference values: the per-block medians and the last-block Mann-Whitney test are recomputed here
from the study's tidy games table with plain pandas and ``scipy.stats.mannwhitneyu`` (not through
hrcstats.measures); the robust ANOVA's numbers are checked against ``robust_mixed_anova`` on a
block table built here with pandas (its agreement with R's WRS2 is tested in
tests/hrcstats/test_robust.py). The sweeps run on a real 2-worker ``distributed.LocalCluster``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import mannwhitneyu

from hrcstats import load_study
from hrcstats.stats import robust_mixed_anova

pytest.importorskip("torch")
dask = pytest.importorskip("dask")
distributed = pytest.importorskip("distributed")

from hrcstats.power import summarise_study  # noqa: E402
from simstudy.errors import SimStudyError  # noqa: E402
from simstudy.protocol import PRESETS, checkpoint_folder, preset, run_study  # noqa: E402
from simstudy.sweep import StudyTask, SweepGrid, parse_ints, run_sweep  # noqa: E402

GRID = SweepGrid(presets=("smoke",), seeds=(0, 1, 2, 3))
"""The suite's sweep: four smoke studies (kinematic physics, the preset's participants)."""


def _read(path: Path) -> pd.DataFrame:
    """A results table, with empty text cells as "" (as summarise_study returns them)."""
    table = pd.read_csv(path)
    for c in ("mw_u_group", "mw_method", "note"):
        table[c] = table[c].astype(object).where(table[c].notna(), "")
    return table


# ------------------------------------------------------------------------------- the grid
def test_parse_ints():
    assert parse_ints("0-3", "--seeds") == (0, 1, 2, 3)
    assert parse_ints("4, 8,10-11", "--seeds") == (4, 8, 10, 11)
    for bad, what in (("3-1", "ends before"), ("a", "whole numbers"), ("1,1", "twice"),
                      ("-2", "whole numbers"), ("", "whole numbers")):
        with pytest.raises(SimStudyError, match=what):
            parse_ints(bad, "--seeds")


def test_grid_order_names_and_validation():
    grid = SweepGrid(presets=("smoke", "thesis-main"), seeds=(1, 0), per_group=(None, 2))
    tasks = grid.tasks()
    assert [(t.preset, t.per_group, t.seed) for t in tasks[:4]] == [
        ("smoke", None, 1), ("smoke", None, 0), ("smoke", 2, 1), ("smoke", 2, 0)]
    assert all(t.backend == "kinematic" for t in tasks)  # the sweeps' default physics
    smoke_n = PRESETS["smoke"].participants
    assert tasks[0].name == f"smoke-kinematic-{smoke_n}p-seed1"
    # per group: the total is n times the preset's number of groups
    assert tasks[2].config().participants == 2 * len(PRESETS["smoke"].groups)
    assert tasks[2].config().backend == "kinematic"
    for kwargs, what in (({"presets": ("nope",)}, "unknown preset 'nope'"),
                         ({"presets": ("smoke",), "seeds": (1, 1)}, "twice"),
                         ({"presets": ("smoke",), "seeds": (-1,)}, ">= 0"),
                         ({"presets": ("smoke",), "per_group": (0,)}, ">= 1"),
                         ({"presets": ("smoke",), "backends": ("bullet",)}, "kinematic or"),
                         ({"presets": ()}, "empty")):
        with pytest.raises(SimStudyError, match=what):
            SweepGrid(**kwargs)


def test_grid_file_round_trip_and_errors(tmp_path):
    grid = SweepGrid(presets=("smoke", "thesis-followup"), seeds=(0, 5), per_group=(4, 8),
                     backends=("kinematic", "mujoco"))
    path = tmp_path / "sweep.toml"
    path.write_text(grid.to_toml())
    assert SweepGrid.from_toml(path) == grid
    path.write_text('presets = ["smoke"]\nseeds = "0-2"\n')
    assert SweepGrid.from_toml(path) == SweepGrid(presets=("smoke",), seeds=(0, 1, 2))
    for text, what in (('presets = ["smoke"]\nseed = [1]\n', "unknown key 'seed'"),
                       ("seeds = [1]\n", "no presets"),
                       ('presets = ["smoke"]\nseeds = [1.5]\n', "whole numbers"),
                       ("presets = [", "cannot be read")):
        path.write_text(text)
        with pytest.raises(SimStudyError, match=what):
            SweepGrid.from_toml(path)
    with pytest.raises(SimStudyError, match="does not exist"):
        SweepGrid.from_toml(tmp_path / "missing.toml")


# ------------------------------------------------------------------ one study's table rows
@pytest.fixture(scope="module")
def four_per_group(tmp_path_factory) -> Path:
    """A smoke study with 4 participants per group (every group can be tested)."""
    groups = len(PRESETS["smoke"].groups)
    cfg = preset("smoke", participants=4 * groups, backend="kinematic")
    return run_study(cfg, tmp_path_factory.mktemp("study") / "s", seed=3)


@pytest.mark.slow
def test_summary_of_a_study_against_pandas_and_scipy(four_per_group):
    rows = summarise_study(four_per_group)
    games = load_study(four_per_group).games
    test = games[games["phase"] == "test"]
    means = test.groupby(["participant", "group", "block"], observed=True)["score"].mean()
    means = means.reset_index()
    groups = list(PRESETS["smoke"].groups)
    assert list(rows["group"]) == groups and list(rows["n"]) == [4] * len(groups)
    last = int(means["block"].max())
    assert (rows["last_block"] == last).all()
    for _, r in rows.iterrows():
        for b in range(1, last + 1):
            v = means[(means["group"] == r["group"]) & (means["block"] == b)]["score"]
            assert r[f"median_score_block_{b}"] == pytest.approx(float(np.median(v)))
    ref = means[(means["block"] == last) & (means["group"] == groups[0])]["score"]
    assert np.isnan(rows.at[0, "mw_p"])  # the reference group's row holds no comparison
    for i, g in enumerate(groups[1:], start=1):
        other = means[(means["block"] == last) & (means["group"] == g)]["score"]
        ties = pd.concat([ref, other]).duplicated().any()
        # hrcstats' rule (scipy's): exact without ties and with <= 8 values in a group
        expected = mannwhitneyu(ref, other, method="asymptotic" if ties else "exact")
        assert rows.at[i, "mw_u_group"] == groups[0]
        assert rows.at[i, "mw_u"] == pytest.approx(expected.statistic)
        assert rows.at[i, "mw_p"] == pytest.approx(expected.pvalue, rel=1e-12)
        assert rows.at[i, "mw_rank_biserial"] == pytest.approx(
            2 * expected.statistic / (len(ref) * len(other)) - 1)
    dist = test.groupby(["participant", "group", "block"], observed=True)[
        "normalized_distance"].mean().rename("d").reset_index()
    dist["group"] = dist["group"].astype(str)
    try:
        table = robust_mixed_anova(dist, dv="d", between="group", within="block",
                                   subject="participant").table
    except Exception as e:  # the note must then say why
        assert "robust mixed ANOVA not computed" in rows.at[0, "note"], e
        assert rows["anova_group_p"].isna().all()
    else:
        assert (rows["anova_group_f"] == table.at[0, "statistic"]).all()
        assert (rows["anova_group_p"] == table.at[0, "p_value"]).all()
        assert (rows["anova_interaction_df2"] == table.at[2, "df2"]).all()
        assert (rows["note"] == "").all()


@pytest.mark.slow
def test_summary_of_a_one_participant_per_group_study_says_why(tmp_path):
    cfg = preset("smoke", participants=len(PRESETS["smoke"].groups), backend="kinematic")
    rows = summarise_study(run_study(cfg, tmp_path / "s", seed=0))
    assert rows["anova_group_p"].isna().all()
    assert rows["note"].str.contains("robust mixed ANOVA not computed: .*effective sample "
                                     "size", regex=True).all()


# ---------------------------------------------------------------------- sweeps on dask
@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as c:
        yield c


@pytest.fixture(scope="module")
def swept(tmp_path_factory, cluster):
    out = tmp_path_factory.mktemp("sweep") / "full"
    return out, run_sweep(GRID, out, scheduler=cluster.scheduler_address)


@pytest.fixture(scope="module")
def uninterrupted(swept) -> Path:
    return swept[0]


@pytest.mark.slow
def test_sweep_result_and_its_projection_to_larger_clusters(swept):
    out, result = swept
    assert set(result.tasks["status"]) == {"simulated"} and result.failed == ()
    assert result.path == out / "results.csv"
    pd.testing.assert_frame_equal(_read(result.path), result.results.astype(
        {"last_block": "int64"}), check_dtype=False)
    seconds = result.tasks["seconds"]
    assert (result.tasks["simulation_seconds"] > 0).all()
    assert (seconds >= result.tasks["simulation_seconds"]).all()
    # four independent studies: four rounds on one worker, two on two, one on four or more
    assert result.projected_seconds(1) == pytest.approx(seconds.sum())
    assert result.projected_seconds(2) == pytest.approx(2 * seconds.mean())
    assert result.projected_seconds(100) == pytest.approx(seconds.mean())


@pytest.mark.slow
def test_sweep_writes_one_study_folder_per_task_and_the_table(uninterrupted):
    table = _read(uninterrupted / "results.csv")
    groups = PRESETS["smoke"].groups
    assert len(table) == len(GRID.tasks()) * len(groups)
    assert list(table["study"].drop_duplicates()) == [t.name for t in GRID.tasks()]
    assert (table["status"] == "ok").all() and (table["backend"] == "kinematic").all()
    for task in GRID.tasks():
        rows = summarise_study(uninterrupted / "studies" / task.name)
        mine = table[table["study"] == task.name].reset_index(drop=True)
        pd.testing.assert_frame_equal(mine[rows.columns], rows, check_dtype=False)
    assert SweepGrid.from_toml(uninterrupted / "sweep.toml") == GRID


@pytest.mark.slow
def test_interrupted_sweep_resumes_to_the_same_bytes(tmp_path, cluster, uninterrupted):
    out = tmp_path / "sweep"
    # the interruption: the first two studies finished, the third one half-way
    run_sweep(SweepGrid(presets=("smoke",), seeds=(0, 1)), out,
              scheduler=cluster.scheduler_address)
    third = GRID.tasks()[2]
    run_study(third.config(), out / "studies" / third.name, seed=third.seed, stop_after=1)
    assert checkpoint_folder(out / "studies" / third.name).is_dir()
    result = run_sweep(GRID, out, scheduler=cluster.scheduler_address)
    assert list(result.tasks["status"]) == ["skipped", "skipped", "resumed", "simulated"]
    assert (out / "results.csv").read_bytes() == (uninterrupted / "results.csv").read_bytes()
    assert not checkpoint_folder(out / "studies" / third.name).exists()


@pytest.mark.slow
def test_a_failing_study_is_reported_and_the_others_go_on(tmp_path, cluster, uninterrupted):
    out = tmp_path / "sweep"
    shutil.copytree(uninterrupted, out)  # the finished studies keep their rows
    bad = GRID.tasks()[1]
    shutil.rmtree(out / "studies" / bad.name)
    (out / "studies" / bad.name).mkdir(parents=True)
    (out / "studies" / bad.name / "notes.txt").write_text("not a study")
    result = run_sweep(GRID, out, scheduler=cluster.scheduler_address)
    assert result.failed == (bad.name,)
    error = result.tasks.set_index("study").at[bad.name, "error"]
    assert "folder with other files in it (notes.txt)" in error and "\n" not in error
    table = _read(out / "results.csv")
    failed = table[table["study"] == bad.name]
    assert (failed["status"] == "failed").all()
    assert failed["note"].str.startswith("failed: ").all()
    good = table[table["study"] != bad.name]
    full = _read(uninterrupted / "results.csv")
    pd.testing.assert_frame_equal(good.reset_index(drop=True),  # last_block: blanks -> float
                                  full[full["study"] != bad.name].reset_index(drop=True),
                                  check_dtype=False)


@pytest.mark.slow
def test_a_task_whose_worker_dies_is_run_again(tmp_path, cluster, uninterrupted):
    grid = SweepGrid(presets=("smoke",), seeds=(0, 1))
    with distributed.Client(cluster) as client:
        pids = client.run(os.getpid)
        out = tmp_path / "sweep"
        box: dict[str, object] = {}
        thread = threading.Thread(target=lambda: box.update(result=run_sweep(
            grid, out, scheduler=cluster.scheduler_address)))
        thread.start()
        deadline = time.monotonic() + 120
        victim = None
        while victim is None and time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items() if keys]
            if busy and any(checkpoint_folder(out / "studies" / t.name).exists()
                            for t in grid.tasks()):
                victim = busy[0]
            time.sleep(0.05)
        assert victim is not None, "no task started"
        os.kill(pids[victim], signal.SIGKILL)  # the worker dies mid-study
        thread.join(timeout=300)
    result = box["result"]
    assert result.failed == ()  # type: ignore[attr-defined]
    full = _read(uninterrupted / "results.csv")
    mine = _read(out / "results.csv")
    pd.testing.assert_frame_equal(mine, full[full["seed"].isin([0, 1])].reset_index(drop=True))


def test_run_sweep_rejects_bad_options(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(SimStudyError, match="is a file"):
        run_sweep(GRID, tmp_path / "file", workers=1)
    with pytest.raises(SimStudyError, match="retries"):
        run_sweep(GRID, tmp_path / "x", retries=-1)
    with pytest.raises(SimStudyError, match="--workers sizes the local cluster"):
        run_sweep(GRID, tmp_path / "x", workers=2, scheduler="tcp://127.0.0.1:1")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}), pytest.raises(
            SimStudyError, match="cannot connect to the dask scheduler"):
        run_sweep(SweepGrid(presets=("smoke",)), tmp_path / "x",
                  scheduler="tcp://127.0.0.1:9")


def test_study_task_of_an_unknown_preset_says_which_exist():
    with pytest.raises(SimStudyError, match="unknown preset"):
        StudyTask("nope", "kinematic", None, 0).config()


# --------------------------------------------------------------- several studies per task
def test_grid_file_studies_per_task(tmp_path):
    grid = SweepGrid(presets=("smoke",), seeds=(0, 1, 2), studies_per_task=4)
    path = tmp_path / "sweep.toml"
    path.write_text(grid.to_toml())
    assert "studies_per_task = 4" in path.read_text()
    assert SweepGrid.from_toml(path) == grid
    assert "studies_per_task" not in SweepGrid(presets=("smoke",)).to_toml()  # the default
    for text, what in (('presets = ["smoke"]\nstudies_per_task = "4"\n', "whole number"),
                       ('presets = ["smoke"]\nstudies_per_task = 0\n', ">= 1")):
        path.write_text(text)
        with pytest.raises(SimStudyError, match=what):
            SweepGrid.from_toml(path)


def test_task_groups_batch_only_studies_of_one_configuration_still_to_simulate(tmp_path):
    from simstudy.sweep import _task_groups

    grid = SweepGrid(presets=("smoke", "thesis-followup"), seeds=(0, 1, 2), per_group=(1, 2))
    tasks = grid.tasks()  # smoke 1/group x 3 seeds, smoke 2/group x 3, then the follow-up's
    configs = [t.config() for t in tasks]
    studies = tmp_path / "studies"
    (studies / tasks[1].name).mkdir(parents=True)
    (studies / tasks[1].name / "study.toml").write_text("")  # finished: a task of its own
    checkpoint_folder(studies / tasks[4].name).mkdir()  # a checkpoint to resume: alone
    assert _task_groups(tasks, configs, 1, studies) == [[i] for i in range(12)]
    # participants differ within a preset's batch; presets never share one
    assert _task_groups(tasks, configs, 4, studies) == [
        [0, 2, 3, 5], [1], [4], [6, 7, 8, 9], [10, 11]]
    assert _task_groups(tasks, configs, 2, studies) == [
        [0, 2], [1], [3, 5], [4], [6, 7], [8, 9], [10, 11]]


@pytest.mark.slow
def test_four_studies_per_task_write_the_same_results_table(tmp_path, cluster, uninterrupted):
    out = tmp_path / "sweep"
    grid = SweepGrid(presets=GRID.presets, seeds=GRID.seeds, studies_per_task=4)
    result = run_sweep(grid, out, scheduler=cluster.scheduler_address)
    assert result.failed == () and set(result.tasks["status"]) == {"simulated"}
    assert list(result.tasks["batch_size"]) == [4, 4, 4, 4]  # one task
    assert (out / "results.csv").read_bytes() == (uninterrupted / "results.csv").read_bytes()
    for task in GRID.tasks():  # and the study folders themselves
        mine, theirs = out / "studies" / task.name, uninterrupted / "studies" / task.name
        files = sorted(p.relative_to(mine) for p in mine.rglob("*") if p.is_file())
        assert files == sorted(p.relative_to(theirs) for p in theirs.rglob("*") if p.is_file())
        assert all((mine / f).read_bytes() == (theirs / f).read_bytes() for f in files)
    # one task on any number of workers: one round of the batch's time
    batch_seconds = result.tasks["seconds"].sum()
    assert result.projected_seconds(1) == pytest.approx(batch_seconds)
    assert result.projected_seconds(100) == pytest.approx(batch_seconds)
    assert SweepGrid.from_toml(out / "sweep.toml") == grid


@pytest.mark.slow
def test_a_restarted_sweep_batches_what_is_left(tmp_path, cluster, uninterrupted):
    out = tmp_path / "sweep"
    run_sweep(SweepGrid(presets=("smoke",), seeds=(0,)), out,
              scheduler=cluster.scheduler_address)
    bad = GRID.tasks()[2]
    (out / "studies" / bad.name).mkdir(parents=True)
    (out / "studies" / bad.name / "notes.txt").write_text("not a study")
    grid = SweepGrid(presets=GRID.presets, seeds=GRID.seeds, studies_per_task=4)
    result = run_sweep(grid, out, scheduler=cluster.scheduler_address)
    tasks = result.tasks.set_index("study")
    assert list(result.tasks["status"]) == ["skipped", "simulated", "failed", "simulated"]
    assert list(result.tasks["batch_size"]) == [1, 2, 1, 2]  # the bad one left the batch
    assert result.failed == (bad.name,)
    assert "folder with other files in it (notes.txt)" in tasks.at[bad.name, "error"]
    table, full = _read(out / "results.csv"), _read(uninterrupted / "results.csv")
    assert (table.loc[table["study"] == bad.name, "status"] == "failed").all()
    pd.testing.assert_frame_equal(table[table["study"] != bad.name].reset_index(drop=True),
                                  full[full["study"] != bad.name].reset_index(drop=True),
                                  check_dtype=False)


@pytest.mark.slow
def test_a_batch_that_fails_reruns_its_studies_one_by_one(tmp_path, monkeypatch,
                                                          uninterrupted):
    import simstudy.batch
    from simstudy.sweep import _run_batch

    def broken(*args, **kwargs):
        raise RuntimeError("the batch broke")

    monkeypatch.setattr(simstudy.batch, "run_studies", broken)
    tasks = GRID.tasks()[:2]
    infos = _run_batch(tasks, str(tmp_path))
    assert [i["status"] for i in infos] == ["simulated", "simulated"]
    assert [i["batch_size"] for i in infos] == [1, 1]  # simulated alone, after all
    for task, info in zip(tasks, infos, strict=True):
        expected = summarise_study(uninterrupted / "studies" / task.name)
        pd.testing.assert_frame_equal(info["rows"], expected)


def test_sweep_command_checks_studies_per_task(tmp_path):
    from typer.testing import CliRunner

    from simstudy.cli import app

    result = CliRunner().invoke(app, ["sweep", "--out", str(tmp_path / "x"), "--preset",
                                      "smoke", "--studies-per-task", "0"])
    assert result.exit_code == 1
    assert result.output.strip() == ("error: studies per task must be a whole number >= 1, "
                                     "got 0")
    grid = tmp_path / "g.toml"
    grid.write_text('presets = ["smoke"]\nstudies_per_task = 3\n')
    assert SweepGrid.from_toml(grid).studies_per_task == 3
    help_text = CliRunner().invoke(app, ["sweep", "--help"]).output
    assert "--studies-per-task" in help_text


# ------------------------------------------------------- content, not names; kept rows
def _copy(uninterrupted: Path, out: Path) -> Path:
    """A copy of the finished sweep (file times kept, as a restart finds them)."""
    return Path(shutil.copytree(uninterrupted, out, symlinks=True))


@pytest.mark.slow
def test_a_restarted_finished_sweep_reads_the_kept_rows_without_a_cluster(
        tmp_path, monkeypatch, uninterrupted):
    import hrcstats.power

    out = _copy(uninterrupted, tmp_path / "sweep")

    def no(*args, **kwargs):
        raise AssertionError("a finished study was loaded again, or a cluster started")

    monkeypatch.setattr(hrcstats.power, "summarise_study", no)
    monkeypatch.setattr(distributed, "LocalCluster", no)
    result = run_sweep(GRID, out, workers=1)
    assert list(result.tasks["status"]) == ["skipped"] * len(GRID.tasks())
    assert (out / "results.csv").read_bytes() == (uninterrupted / "results.csv").read_bytes()


@pytest.mark.slow
def test_a_study_changed_since_its_rows_were_kept_is_read_again(tmp_path, cluster,
                                                                uninterrupted):
    from simstudy.sweep import kept_rows

    out = _copy(uninterrupted, tmp_path / "sweep")
    task = GRID.tasks()[1]
    folder = out / "studies" / task.name
    toml = (folder / "study.toml").read_text()
    moved = toml.replace('id = "S01"\ngroup = "NoTL"', 'id = "S01"\ngroup = "LfD"')
    assert moved != toml
    (folder / "study.toml").write_text(moved)  # S01 now counts in the LfD group
    assert kept_rows(folder, task) is None
    run_sweep(GRID, out, scheduler=cluster.scheduler_address)
    table, full = _read(out / "results.csv"), _read(uninterrupted / "results.csv")
    mine = table[table["study"] == task.name].reset_index(drop=True)
    fresh = summarise_study(folder)
    pd.testing.assert_frame_equal(mine[fresh.columns], fresh, check_dtype=False)
    assert list(mine["n"]) != list(full.loc[full["study"] == task.name, "n"])
    pd.testing.assert_frame_equal(table[table["study"] != task.name].reset_index(drop=True),
                                  full[full["study"] != task.name].reset_index(drop=True))
    pd.testing.assert_frame_equal(kept_rows(folder, task), fresh)  # the new rows are kept


@pytest.mark.slow
def test_swapped_study_folders_are_errors_naming_them_not_mislabelled_rows(
        tmp_path, cluster, uninterrupted):
    out = _copy(uninterrupted, tmp_path / "sweep")
    a, b = (out / "studies" / t.name for t in GRID.tasks()[:2])
    a.rename(out / "studies" / "x")
    b.rename(a)
    (out / "studies" / "x").rename(b)
    result = run_sweep(GRID, out, scheduler=cluster.scheduler_address)
    assert result.failed == (a.name, b.name)
    errors = result.tasks.set_index("study")["error"]
    assert errors[a.name].startswith(
        f"{a} holds the study of preset 'smoke', kinematic physics, 4 participants, seed 1, "
        "not the study of its name (preset 'smoke', kinematic physics, 4 participants, seed 0)")
    assert f"{b} holds the study of " in errors[b.name] and "seed 0, not" in errors[b.name]
    table = _read(out / "results.csv")
    assert (table.loc[table["study"].isin([a.name, b.name]), "status"] == "failed").all()


def test_kept_rows_are_tied_to_the_folder_and_the_code(tmp_path):
    from simstudy.sweep import _summarise_task, kept_rows, summary_path

    task = StudyTask("smoke", "kinematic", None, 1)
    folder = run_study(task.config(), tmp_path / "studies" / task.name, seed=1)
    rows = _summarise_task(task, folder)
    pd.testing.assert_frame_equal(kept_rows(folder, task), rows)
    assert kept_rows(folder, StudyTask("smoke", "kinematic", None, 2)) is None  # another task
    record = json.loads(summary_path(folder).read_text())
    record["code"] = "0" * 64  # rows of other code
    summary_path(folder).write_text(json.dumps(record))
    assert kept_rows(folder, task) is None
    _summarise_task(task, folder)
    os.utime(folder / "logs" / "S01.mcap", ns=(0, 0))  # a log written again
    assert kept_rows(folder, task) is None


def test_a_slow_cluster_shutdown_after_the_last_study_is_not_an_error():
    """Seen on a loaded machine: every study and results.csv written, then LocalCluster.close
    timed out and the sweep ended in a traceback (exit 1)."""
    from simstudy.sweep import close_local_cluster

    class SlowToClose:
        closed = False

        def close(self) -> None:
            self.closed = True
            raise TimeoutError("Nanny failed to close within 30 seconds")

    cluster = SlowToClose()
    close_local_cluster(cluster)
    assert cluster.closed

    class Broken:
        def close(self) -> None:
            raise RuntimeError("not a timeout")

    with pytest.raises(RuntimeError):
        close_local_cluster(Broken())
