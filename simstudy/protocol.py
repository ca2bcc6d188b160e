"""The study protocol: the expert's session, the initialised agents, familiarisation, baseline,
batches of training games, offline sessions, test games.

Flow of one study (thesis chapter 5.2, ``scripts/game_control_sign.py``, Tsitos's code):

0. where the study has an expert (:class:`~simstudy.config.ExpertConfig`), the expert plays the
   whole protocol with a new agent first (cached by configuration and seed, see
   :mod:`simstudy.transfer`); its winning training games become the demonstrations, its final
   agent the expert policy of PPR;
1. where conditions start from an initialised agent, the expert plays a block with each of
   ``initialised_agents`` differently initialised agents; the median by mean score starts them;
2. LfD groups get one agent pre-trained on the demonstrations only;
3. every participant: familiarisation (human only, 10 s, speed tolerance 0.02 m/s); baseline
   test games with a uniformly random agent; then ``batches`` times: training games
   (transitions stored; PPR groups' agents replaced by the expert policy with probability psi;
   agents without an initialised start act uniformly at random in the first batch, the
   original's ``test_count <= stop_random_agent``), one offline session (LfD groups mix in their
   demonstration share), then test games (stochastic policy, nothing stored).

All participants of a study play at once, one slot of the vectorised game each; their agents
train together as one batched :class:`~simstudy.sac.DiscreteSAC`, whatever their condition.
:func:`run_study` checkpoints after the baseline and after every batch, and resumes from the
last checkpoint (``<out>.partial/checkpoint.npz``: arrays and JSON, :mod:`simstudy.checkpoint`).
The teams play in :class:`simstudy.session.Session`; the expert's knowledge comes from
:mod:`simstudy.transfer`; the folder is written by :class:`simstudy.writer.StudyWriter`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from hrcstats.manifest import Design
from simstudy import __version__
from simstudy.checkpoint import (
    CheckpointError,
    load_checkpoint,
    read_checkpoint_meta,
    save_checkpoint,
)
from simstudy.config import (
    CHECKPOINT_FORMAT,
    PRESETS,
    ProtocolConfig,
    StudyConfig,
    check,
    preset,
)
from simstudy.errors import SimStudyError
from simstudy.game import TeamGame
from simstudy.humans import EXPERT
from simstudy.records import STEP_FIELDS, StudyRecords
from simstudy.session import Session, familiarisation_game, make_backend, stages
from simstudy.surveys import survey_exports
from simstudy.transfer import TransferKit, prepare_transfer
from simstudy.writer import StudyWriter

__all__ = ["PRESETS", "STEP_FIELDS", "ProtocolConfig", "StudyConfig", "StudyRecords",
           "check_new_study", "finish_study", "participants_session", "preset", "run_study",
           "start_torch"]


def start_torch(cfg: StudyConfig, seed: int) -> None:
    """Set torch up for a study: its thread count, subnormals flushed, the global seed."""
    torch.set_num_threads(cfg.torch_threads)
    # Tiny gradients of saturated tanh units become subnormal floats, on which x86 CPUs are
    # many times slower (a 14,000-update session took 4x longer); flush them to zero.
    torch.set_flush_denormal(True)
    torch.manual_seed(seed)  # the only global seeding; all draws use the generators below


def check_new_study(cfg: StudyConfig, out: Path, seed: int) -> Path:
    """Refuse a study that cannot run into ``out`` (a finished study there, a file, other
    files, a checkpoint of another run, a bad configuration); return the path of its
    checkpoint, ``<out>.partial/checkpoint.npz`` (which need not exist)."""
    if (out / "study.toml").exists():
        raise SimStudyError(f"{out} already holds a study; choose another --out or delete it")
    if out.exists() and not out.is_dir():
        raise SimStudyError(f"{out} is a file; --out must name a new folder")
    if out.is_dir() and any(out.iterdir()):
        raise SimStudyError(f"{out} is a folder with other files in it; --out must name a new "
                            "(or empty) folder")
    check(cfg)
    partial = out.with_name(out.name + ".partial")
    checkpoint = partial / "checkpoint.npz"
    if (partial / "checkpoint.pkl").is_file():
        raise SimStudyError(
            f"{partial} holds a checkpoint of an older simstudy (checkpoint.pkl, a pickle, which "
            "simstudy no longer loads); delete it to rerun without resuming")
    if (checkpoint.is_file()
            and read_checkpoint_meta(checkpoint).get("fingerprint") != cfg.fingerprint(seed)):
        raise SimStudyError(
            f"{partial} holds a checkpoint of another configuration or seed, or of another "
            "simstudy version; delete it or rerun with the same options")
    return checkpoint


def run_study(cfg: StudyConfig, out: str | os.PathLike[str], *, seed: int = 0,
              progress: Callable[[str, int, int], None] | None = None,
              stop_after: int | None = None,
              train_processes: int | Literal["auto"] = "auto") -> Path:
    """Simulate a study and write its folder to ``out``; resume an interrupted run.

    Parameters
    ----------
    cfg
        The study (see :data:`PRESETS`).
    out
        The study folder to create. It must not exist yet (a finished run is never
        overwritten). Work in progress and the checkpoint live in ``<out>.partial/``.
    seed
        Seed of every random draw; the same seed gives a byte-identical folder.
    progress
        Called as ``progress(description, done, total)`` after every stage, and with the
        stages done so far after every chunk of updates of an offline session (see
        :meth:`~simstudy.sac.DiscreteSAC.train`).
    stop_after
        Stop (without writing the folder) after this many stages; for tests of resuming.
    train_processes
        Processes the offline sessions shard the agents over, one torch thread each
        (:mod:`simstudy.sharding`); ``"auto"``: the usable cores, capped by the agents, one
        process for sessions of fewer than 2,000 updates and inside a daemonic process (a
        dask worker). The folder is the same bytes for any value.

    Returns
    -------
    pathlib.Path
        The study folder.
    """
    out = Path(out)
    checkpoint = check_new_study(cfg, out, seed)
    partial = checkpoint.parent
    fingerprint = cfg.fingerprint(seed)
    start_torch(cfg, seed)
    kit = prepare_transfer(cfg, seed, progress=progress)
    run = participants_session(cfg, seed, kit, train_processes=train_processes)
    if kit is not None:
        kit.equip(run)
    backend = make_backend(cfg, cfg.participants)
    if checkpoint.is_file():
        _, state = load_checkpoint(checkpoint)
        try:
            run.load_state(state, backend)
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(
                f"{checkpoint}: the checkpoint does not fit this run ({e}); delete it to rerun "
                "without resuming") from None
    partial.mkdir(parents=True, exist_ok=True)
    game = TeamGame(cfg.participants, backend, cfg.game)
    fam_game = familiarisation_game(cfg, cfg.participants, backend)
    todo = stages(cfg)
    done_now = 0

    def training_progress(done: int, total: int) -> None:
        if progress is not None:
            kind, b = todo[run.stage]
            what = ("imitation (stage 1 of the AMAC agents)" if kind == "start"
                    else f"batch {b} of {cfg.protocol.batches}")
            progress(f"{what}: {done:,} of {total:,} updates", run.stage, len(todo))

    while run.stage < len(todo):
        kind, b = todo[run.stage]
        label = run.run_stage(kind, b, game, fam_game, on_chunk=training_progress)
        run.stage += 1
        save_checkpoint(checkpoint, run.state(backend),
                        meta={"fingerprint": fingerprint, "format": CHECKPOINT_FORMAT,
                              "simstudy": __version__, "stage": run.stage})
        if progress is not None:
            progress(label, run.stage, len(todo))
        done_now += 1
        if stop_after is not None and done_now >= stop_after and run.stage < len(todo):
            return partial
    finish_study(out, cfg, seed, run, kit)
    run_timing.clear()
    run_timing.update(run.timing)
    return out


def participants_session(cfg: StudyConfig, seed: int, kit: TransferKit | None,
                         shared_agents: bool = False,
                         train_processes: int | Literal["auto"] = 1) -> Session:
    """The session of a study's participants (their agents not yet equipped by ``kit``;
    ``shared_agents``: see :class:`~simstudy.session.Session`)."""
    profiles = None
    if cfg.participant_profile == "expert":
        profiles = [cfg.expert.profile if cfg.expert else EXPERT] * cfg.participants
    return Session(cfg, np.random.SeedSequence(seed), profiles=profiles,
                   expert_policy=kit.expert_policy if kit else None, shared_agents=shared_agents,
                   train_processes=train_processes)


def finish_study(out: Path, cfg: StudyConfig, seed: int, run: Session,
                 kit: TransferKit | None) -> None:
    """Write the folder of a finished run (atomically) and remove its checkpoint."""
    _write_study(out, cfg, seed, run, kit)
    partial = out.with_name(out.name + ".partial")
    (partial / "checkpoint.npz").unlink(missing_ok=True)
    try:
        partial.rmdir()
    except OSError:
        pass


run_timing: dict[str, float] = {}
"""Seconds spent in physics, action selection, humans and training by the last
:func:`run_study` call of this process (for ``benchmarks/bench_sim.py``)."""


def _design(cfg: StudyConfig) -> Design:
    """The manifest's design of a simulated study, the game's geometry included."""
    g = cfg.game
    return Design(between="group", groups=cfg.groups, test_block_labels=tuple(cfg.block_labels()),
                  games_per_block=cfg.protocol.games_per_block,
                  max_game_s=round(g.max_steps * g.step_s, 9), step_s=round(g.step_s, 12),
                  goal=g.goal, workspace=(g.x_range, g.y_range))


def _write_study(out: Path, cfg: StudyConfig, seed: int, run: Session,
                 kit: TransferKit | None) -> None:
    """The study folder: manifest, logs, policies, transfer artefacts, surveys, the simulation
    record."""
    records = run.records
    header = (f"written by simstudy {__version__}: preset {cfg.name!r}, seed {seed}, "
              f"{cfg.backend} physics; simulation.json holds the configuration",)
    meta = {"preset": cfg.name, "seed": str(seed), "simstudy": __version__,
            "backend": cfg.backend}
    with StudyWriter(out, design=_design(cfg), title=cfg.title, header=header) as w:
        for i, pid in enumerate(records.ids):
            w.add_participant(pid, records.groups[i])
            w.write_log(pid, records, i, {"participant": pid, "group": records.groups[i],
                                          **meta})
            w.write_policy(pid, run.agent.policy(i, participant=pid, condition=records.groups[i],
                                                 preset=cfg.name, seed=seed))
        if kit is not None:
            assert kit.expert_policy is not None and kit.demonstrations is not None
            w.add_reference("expert", label="expert (simulated)")
            w.write_log("expert", kit.expert, 0, {"participant": "expert", "group": "reference",
                                                  **meta}, day=len(records.ids))
            w.write_policy("expert", kit.expert_policy)
            w.write_arrays("transfer/demonstrations.npz", kit.demonstrations)
            if kit.ranking:
                w.write_file("transfer/initialised_agents.csv", kit.ranking_csv())
        for export in survey_exports(records, seed):
            w.add_survey(export.survey, export.data)
        w.write_json("simulation.json", _simulation_record(cfg, seed, records, kit,
                                                           run.imitation))


def _simulation_record(cfg: StudyConfig, seed: int, records: StudyRecords,
                       kit: TransferKit | None,
                       imitation: dict[str, np.ndarray] | None) -> dict[str, Any]:
    """``simulation.json``: the configuration, every participant's profile and condition, the
    AMAC agents' imitation statistics and the transfer's record."""
    sim: dict[str, Any] = {
        "simstudy": __version__, "seed": seed, "config": asdict(cfg),
        "participants": [
            {"id": pid, "group": records.groups[i], "profile": asdict(records.profiles[i]),
             "condition": asdict(cfg.condition(records.groups[i]))}
            for i, pid in enumerate(records.ids)],
    }
    if imitation is not None:  # stage 1 of the AMAC agents
        for i, entry in enumerate(sim["participants"]):
            if not np.isnan(imitation["actor_loss"][i]):
                entry["imitation"] = {k: float(v[i]) for k, v in imitation.items()
                                      if not np.isnan(v[i])}
    if kit is not None:
        demos = kit.demonstrations or {}
        sim["transfer"] = {
            "expert_profile": asdict(kit.expert.profiles[0]),
            "demonstrations": {
                "games": sorted({int(g) for g in demos.get("game", [])}),
                "transitions": len(demos.get("action", []))},
            "initialised_agents": kit.ranking, "pretraining": kit.pretraining}
    return sim
