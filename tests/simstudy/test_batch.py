"""simstudy.batch: several studies in lockstep, their agents one batched model.

The reference is simstudy's own single-study path: every folder a batch writes must be byte
for byte the folder ``run_study`` writes for that study alone with the same seed (every file,
compared as bytes; the study folders hold MCAP logs, policies, surveys and simulation.json).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from simstudy.batch import BatchStudy, batch_key, check_batchable, run_studies
from simstudy.errors import SimStudyError
from simstudy.protocol import preset, run_study


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _assert_same_folders(batch: Path, alone: Path) -> None:
    mine, theirs = _files(batch), _files(alone)
    assert sorted(mine) == sorted(theirs)
    differ = [name for name in mine if mine[name] != theirs[name]]
    assert differ == [], f"{batch.name}: files differ from run_study's: {differ}"


@pytest.mark.slow
def test_three_smoke_studies_in_one_batch_write_run_studys_bytes(tmp_path, monkeypatch):
    # each side with a cache of its own, so that the batch plays the experts' sessions in
    # lockstep and pre-trains the LfD agents as one model, and run_study each alone: the
    # folders (expert logs, pre-training statistics, every agent) must not tell them apart.
    # Some of these seeds' experts play more than one session (short of demonstrations), so
    # the lockstep's later rounds hold fewer experts than the first (asserted below).
    cfg = preset("smoke", backend="kinematic")
    seeds = (0, 1, 2)
    monkeypatch.setenv("SIMSTUDY_CACHE", str(tmp_path / "cache-batch"))
    paths = run_studies([BatchStudy(cfg, tmp_path / "batch" / f"s{s}", s) for s in seeds])
    assert paths == [tmp_path / "batch" / f"s{s}" for s in seeds]
    monkeypatch.setenv("SIMSTUDY_CACHE", str(tmp_path / "cache-alone"))
    for s in seeds:
        alone = run_study(cfg, tmp_path / "alone" / f"s{s}", seed=s)
        _assert_same_folders(tmp_path / "batch" / f"s{s}", alone)
        assert (tmp_path / "batch" / f"s{s}" / "study.toml").is_file()
        assert not (tmp_path / "batch" / f"s{s}.partial").exists()
    played = [len(json.loads((tmp_path / "batch" / f"s{s}" / "simulation.json").read_text())
                  ["transfer"]["expert_sessions"]) for s in seeds]
    assert len(set(played)) > 1, played
    # the studies differ from each other (their own seeds), so the test compares something
    a, b = (_files(tmp_path / "batch" / f"s{s}") for s in seeds[:2])
    assert a["simulation.json"] != b["simulation.json"]


@pytest.mark.slow
def test_studies_of_different_sizes_share_a_batch(tmp_path, monkeypatch):
    # 2 participants: NoTL and LfD only (no AMAC agent, so no imitation stage of its own),
    # 5 participants: every condition, NoTL twice
    base = preset("smoke", backend="kinematic")
    studies = [BatchStudy(replace(base, participants=2, title="two"), tmp_path / "b2", 7),
               BatchStudy(replace(base, participants=5), tmp_path / "b5", 8)]
    monkeypatch.setenv("SIMSTUDY_CACHE", str(tmp_path / "cache-batch"))
    run_studies(studies)
    monkeypatch.setenv("SIMSTUDY_CACHE", str(tmp_path / "cache-alone"))
    for study in studies:
        alone = run_study(study.cfg, tmp_path / f"alone-{study.out.name}", seed=study.seed)
        _assert_same_folders(study.out, alone)


def test_batch_key_and_check_name_the_differing_field():
    base = preset("smoke", backend="kinematic")
    same = replace(base, participants=9, title="another title")
    assert batch_key(base) == batch_key(same)
    check_batchable([base, same])
    for other, field in (
            (replace(base, backend="mujoco"), "backend ('kinematic' and 'mujoco')"),
            (replace(base, protocol=replace(base.protocol, updates_per_session=5)),
             "protocol.updates_per_session (20 and 5)"),
            (replace(base, sac=replace(base.sac, batch_size=16)), "sac.batch_size (32 and 16)"),
            (replace(base, conditions=(replace(base.conditions[0], name="None"),
                                       *base.conditions[1:])),
             "conditions[0].name ('NoTL' and 'None')"),
            (preset("thesis-followup", backend="kinematic"), "name ('smoke' and "
                                                              "'thesis-followup')")):
        assert batch_key(other) != batch_key(base)
        with pytest.raises(SimStudyError) as info:
            check_batchable([base, other])
        assert str(info.value).startswith(
            f"study 2 of the batch differs from study 1 in {field}; "), info.value
    with pytest.raises(SimStudyError, match="at least one study"):
        check_batchable([])


def test_run_studies_refuses_what_run_study_refuses(tmp_path):
    cfg = preset("smoke", backend="kinematic")
    with pytest.raises(SimStudyError, match="two studies of the batch write to"):
        run_studies([BatchStudy(cfg, tmp_path / "s", 0), BatchStudy(cfg, tmp_path / "s", 1)])
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("x")
    with pytest.raises(SimStudyError, match="folder with other files"):
        run_studies([BatchStudy(cfg, tmp_path / "a", 0), BatchStudy(cfg, tmp_path / "busy", 1)])
    with pytest.raises(SimStudyError, match=r"differs from study 1 in protocol\.batches"):
        run_studies([BatchStudy(cfg, tmp_path / "a", 0),
                     BatchStudy(replace(cfg, protocol=replace(cfg.protocol, batches=3)),
                                tmp_path / "b", 1)])
    assert not (tmp_path / "a").exists()  # refused before anything ran


def test_a_view_of_a_shared_model_keeps_no_checkpoint():
    from simstudy.agents import TeamAgents
    from simstudy.batch import _SlotView

    cfg = preset("smoke", backend="kinematic")
    rngs = [np.random.default_rng(i) for i in range(2)]
    shared = TeamAgents([cfg.conditions[0]] * 2, cfg.sac, rngs, np.full(2, 0.4))
    view = _SlotView(shared, 1, 1, rngs)
    with pytest.raises(SimStudyError, match="keep no checkpoints"):
        view.state()
    with pytest.raises(RuntimeError, match="no joint train session"):
        view.train(20, np.zeros(1))  # only the batch's joint session may be handed out
