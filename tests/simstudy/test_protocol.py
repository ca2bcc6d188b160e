"""Running the smoke preset: determinism, resume after an interruption, folder contents."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from simstudy.errors import SimStudyError
from simstudy.protocol import preset, run_study


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def smoke_cfg():
    return preset("smoke", backend="kinematic")


@pytest.fixture(scope="module")
def smoke_study(tmp_path_factory, smoke_cfg) -> Path:
    return run_study(smoke_cfg, tmp_path_factory.mktemp("a") / "study", seed=7)


def test_same_seed_gives_byte_identical_folder(tmp_path, smoke_cfg, smoke_study):
    again = run_study(smoke_cfg, tmp_path / "study", seed=7)
    assert _files(again) == _files(smoke_study)
    other = run_study(smoke_cfg, tmp_path / "other", seed=8)
    assert _files(other)["logs/S01.mcap"] != _files(smoke_study)["logs/S01.mcap"]


def test_progress_reports_stages_and_training_updates(tmp_path, smoke_cfg, smoke_study):
    seen = []
    again = run_study(smoke_cfg, tmp_path / "study", seed=7,
                      progress=lambda label, done, total: seen.append((label, done, total)))
    # (the expert's session came from the cache the first run filled; in a batch, the SAC
    # agents' updates are reported, then the AMAC agents')
    assert seen == [("imitation (stage 1 of the AMAC agents): 20 of 20 updates", 0, 3),
                    ("familiarisation and baseline", 1, 3),
                    *[("batch 1 of 2: 20 of 20 updates", 1, 3)] * 2, ("batch 1 of 2", 2, 3),
                    *[("batch 2 of 2: 20 of 20 updates", 2, 3)] * 2, ("batch 2 of 2", 3, 3)]
    assert _files(again) == _files(smoke_study)  # reporting changes nothing


def test_resume_after_interruption_gives_the_same_folder(tmp_path, smoke_cfg, smoke_study):
    out = tmp_path / "study"
    partial = run_study(smoke_cfg, out, seed=7, stop_after=2)
    assert partial == tmp_path / ".study.simstudy-partial"
    assert not out.exists() and (partial / "checkpoint.npz").is_file()
    run_study(smoke_cfg, out, seed=7)  # the same command again resumes
    assert _files(out) == _files(smoke_study)
    assert not partial.exists()


def test_refuses_to_overwrite_and_to_mix_checkpoints(tmp_path, smoke_cfg, smoke_study):
    with pytest.raises(SimStudyError, match="already holds a study"):
        run_study(smoke_cfg, smoke_study, seed=7)
    (tmp_path / "file").write_text("x")
    with pytest.raises(SimStudyError, match="is a file"):
        run_study(smoke_cfg, tmp_path / "file", seed=7)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("x")
    with pytest.raises(SimStudyError, match=r"other files in it \(notes\.txt\)"):
        run_study(smoke_cfg, tmp_path / "full", seed=7)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "full"]  # nothing left behind
    run_study(smoke_cfg, tmp_path / "s", seed=1, stop_after=1)
    with pytest.raises(SimStudyError, match="another configuration or seed"):
        run_study(smoke_cfg, tmp_path / "s", seed=2)


def test_folder_layout(smoke_study, smoke_cfg):
    names = set(_files(smoke_study))
    assert {"study.toml", "simulation.json", "logs/S01.mcap", "logs/S02.mcap"} <= names
    text = (smoke_study / "study.toml").read_text()
    assert 'kind = "mcap"' in text and 'test_block_labels = ["Baseline", "2", "3"]' in text


def test_mcap_log_has_embedded_ros2_definitions(smoke_study):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (smoke_study / "logs" / "S01.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        assert schemas == {"simstudy_msgs/msg/GameStep": "ros2msg",
                           "simstudy_msgs/msg/GameResult": "ros2msg",
                           "simstudy_msgs/msg/TrainingSession": "ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        sessions = [m for _, c, _, m in reader.iter_decoded_messages(topics=["/agent/training"])]
    assert [s.session for s in sessions] == [1, 2]
    assert all(s.updates == 20 for s in sessions)


def test_unknown_preset_and_bad_counts():
    with pytest.raises(SimStudyError, match="unknown preset"):
        preset("nope")
    with pytest.raises(SimStudyError, match="at least 1"):
        preset("smoke", participants=0)


def test_thesis_presets_match_the_thesis():
    main, follow = preset("thesis-main"), preset("thesis-followup")
    assert main.participants == 16 and main.protocol.batches == 5
    assert main.protocol.updates_per_session == 14_000 and main.protocol.games_per_block == 10
    assert main.sac.activation == "tanh"
    assert main.sac.entropy_target == pytest.approx(0.98 * np.log(3))
    assert follow.protocol.batches == 7 and follow.sac.entropy_target == 0.4
    assert follow.sac.activation == "relu"
    assert main.backend == "mujoco"
    assert replace(main, participants=3).participants == 3
