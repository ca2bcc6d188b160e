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
last checkpoint (``.<name>.simstudy-partial/checkpoint.npz`` beside the study folder ``<name>``:
arrays and JSON, :mod:`simstudy.checkpoint`), checked against the configuration before it is
used. A run holds the lock of its folder (:func:`hrcstats.outputs.output_lock`) from start to
end, so that a second run on the same folder fails at once instead of sharing its checkpoint.
The teams play in :class:`simstudy.session.Session`; the expert's knowledge comes from
:mod:`simstudy.transfer`; the folder is written by :class:`simstudy.writer.StudyWriter`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from hrcstats.manifest import Design
from hrcstats.outputs import check_output_folder, output_lock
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
    study_memory_bytes,
)
from simstudy.errors import SimStudyError, check_memory, disk_error, output_errors
from simstudy.game import TeamGame
from simstudy.humans import EXPERT
from simstudy.records import GAME_FIELDS, SESSION_RECORD_FIELDS, STEP_FIELDS, StudyRecords
from simstudy.session import Session, familiarisation_game, make_backend, stages
from simstudy.surveys import survey_exports
from simstudy.transfer import TransferKit, prepare_transfer
from simstudy.writer import StudyWriter

__all__ = ["MAX_SEED", "PRESETS", "STEP_FIELDS", "ProtocolConfig", "StudyConfig", "StudyRecords",
           "check_new_study", "checkpoint_folder", "finish_study", "finished_study",
           "participants_session", "preset", "remove_checkpoint", "run_study", "start_torch"]

MAX_SEED = 2**63 - 1
"""Largest seed of a study (torch's global seed takes 64 bits)."""

_WRITER = "simstudy run"
"""The writer of a study folder, as :mod:`hrcstats.outputs` names it."""


def start_torch(cfg: StudyConfig, seed: int) -> None:
    """Set torch up for a study: its thread count, subnormals flushed, the global seed."""
    torch.set_num_threads(cfg.torch_threads)
    # Tiny gradients of saturated tanh units become subnormal floats, on which x86 CPUs are
    # many times slower (a 14,000-update session took 4x longer); flush them to zero.
    torch.set_flush_denormal(True)
    torch.manual_seed(seed)  # the only global seeding; all draws use the generators below


def checkpoint_folder(out: str | os.PathLike[str]) -> Path:
    """The folder of the checkpoint of the study folder ``out``: ``.<name>.simstudy-partial``
    beside it (a name no user's folder has; simstudy never touches ``<name>.partial``)."""
    out = Path(out)
    return out.parent / f".{out.name}.simstudy-partial"


def _study_path(out: str | os.PathLike[str]) -> Path:
    """``out`` as an absolute path (``.`` and ``..`` resolved; a symbolic link to a folder
    replaced by that folder, as :func:`hrcstats.outputs.check_output_folder` does)."""
    path = Path(os.path.abspath(Path(out).expanduser()))
    if path == Path.cwd():
        raise SimStudyError(f"--out {out} is the current folder; name a new folder for the study")
    return path.resolve() if path.is_symlink() and path.exists() else path


def _check_seed(seed: int) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not (
            0 <= seed <= MAX_SEED):
        raise SimStudyError(f"the seed must be a whole number from 0 to {MAX_SEED:,}, got "
                            f"{seed!r}")


def finished_study(cfg: StudyConfig, out: str | os.PathLike[str], seed: int) -> bool:
    """Whether ``out`` already holds the finished study of ``cfg`` and ``seed``.

    False when ``out`` holds no study (no ``study.toml``); True when its ``simulation.json``
    records this configuration, seed and simstudy version.

    Raises
    ------
    SimStudyError
        ``out`` holds another study (another configuration, seed or simstudy version), or one
        whose ``simulation.json`` cannot be read.
    """
    path = _study_path(out)
    if not (path / "study.toml").is_file():
        return False
    record = path / "simulation.json"
    try:
        sim = json.loads(record.read_text(encoding="utf-8"))
        same = (isinstance(sim, dict) and sim.get("seed") == seed
                and sim.get("simstudy") == __version__
                and sim.get("config") == json.loads(json.dumps(asdict(cfg), default=str)))
    except (OSError, UnicodeDecodeError, ValueError):
        raise SimStudyError(f"{out} already holds a study whose simulation.json cannot be read; "
                            "choose another --out") from None
    if not same:
        raise SimStudyError(f"{out} already holds a study of another configuration, seed or "
                            "simstudy version; choose another --out or delete it")
    return True


def check_new_study(cfg: StudyConfig, out: Path, seed: int) -> Path:
    """Refuse a study that cannot run into ``out`` (a finished study there, a file, other
    files, the current folder, a checkpoint of another run, a bad configuration, a study too
    large for the memory); return the path of its checkpoint,
    ``.<name>.simstudy-partial/checkpoint.npz`` beside ``out`` (which need not exist)."""
    _check_seed(seed)
    path = _study_path(out)
    if (path / "study.toml").exists():
        raise SimStudyError(f"{out} already holds a study; choose another --out or delete it")
    if path.is_dir() and not path.is_symlink():
        entries = sorted(os.listdir(path))
        if entries:
            shown = ", ".join(entries[:5]) + (f" and {len(entries) - 5} more"
                                               if len(entries) > 5 else "")
            raise SimStudyError(f"{out} is a folder with other files in it ({shown}); --out "
                                "must name a new (or empty) folder")
    with output_errors():
        path = check_output_folder(path, writer=_WRITER)
    check(cfg)
    check_memory(f"a study of {cfg.participants:,} participants ({cfg.name})",
                 study_memory_bytes(cfg), "simulate fewer participants (a sweep of several "
                 "seeds describes a population as well)")
    checkpoint = checkpoint_folder(path) / "checkpoint.npz"
    if checkpoint.is_file() and read_checkpoint_meta(checkpoint).get(
            "fingerprint") != cfg.fingerprint(seed):
        raise SimStudyError(
            f"{checkpoint.parent} holds a checkpoint of another configuration or seed, or of "
            "another simstudy version; delete it or rerun with the same options")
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
        overwritten; an empty folder may be given). The checkpoint lives in
        ``.<name>.simstudy-partial/`` beside it (:func:`checkpoint_folder`), the folder being
        written in ``.<name>.simstudy-tmp-<hex>/``; the lock ``.<name>.hrcstats-lock``
        (:func:`hrcstats.outputs.output_lock`) is held for the whole run. A folder that already
        holds a study is refused (:func:`finished_study` tells whether it is this study).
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
    _check_seed(seed)
    path = _study_path(out)
    with output_errors(), output_lock(path):
        done = _run_locked(cfg, path, seed, progress, stop_after, train_processes)
    return Path(out) if done == path else done


def _run_locked(cfg: StudyConfig, out: Path, seed: int,
                progress: Callable[[str, int, int], None] | None, stop_after: int | None,
                train_processes: int | Literal["auto"]) -> Path:
    """:func:`run_study` with the folder's lock held."""
    checkpoint = check_new_study(cfg, out, seed)
    partial = checkpoint.parent
    fingerprint = cfg.fingerprint(seed)
    start_torch(cfg, seed)
    kit = prepare_transfer(cfg, seed, progress=progress)
    run = participants_session(cfg, seed, kit, train_processes=train_processes)
    if kit is not None:
        kit.equip(run)
    backend = make_backend(cfg, cfg.participants)
    todo = stages(cfg)
    if checkpoint.is_file():
        meta, state = load_checkpoint(checkpoint)
        _check_checkpoint(checkpoint, meta, state, run.state(backend), cfg)
        try:
            run.load_state(state, backend)
        except (KeyError, IndexError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(
                f"{checkpoint}: the checkpoint does not fit this run ({e}); delete it to rerun "
                "without resuming") from None
    try:
        partial.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise disk_error(partial, e) from None
    game = TeamGame(cfg.participants, backend, cfg.game)
    fam_game = familiarisation_game(cfg, cfg.participants, backend)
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


class _Misfit(Exception):
    """A checkpoint's value that does not fit the run (the message says where and how)."""


def _check_checkpoint(path: Path, meta: dict[str, Any], state: Any, reference: dict[str, Any],
                      cfg: StudyConfig) -> None:
    """Refuse a checkpoint whose stage, structure or arrays do not fit ``cfg``.

    ``reference`` is the state of the run before its first stage: every table, list and
    array of the checkpoint must have its keys, lengths, types, dtypes and shapes (the replay
    buffers may have grown on their row axis; lists and tables empty at the start are the
    records, checked against the protocol: the games, steps and sessions of ``stage`` stages).
    """
    todo = stages(cfg)
    stage = meta.get("stage")
    try:
        if isinstance(stage, bool) or not isinstance(stage, int) or not 1 <= stage <= len(todo):
            raise _Misfit(f"stage {stage!r}; this configuration has stages 1 to {len(todo)}")
        if not isinstance(state, dict) or state.get("stage") != stage:
            raise _Misfit("its state is not at the stage its header names")
        _fits(state, reference, "state")
        _fits_protocol(state, cfg, stage)
    except _Misfit as e:
        raise CheckpointError(f"{path}: the checkpoint does not fit this configuration ({e}); "
                              "delete it to rerun without resuming") from None


def _fits(value: Any, ref: Any, where: str) -> None:
    """``value`` has the structure of ``ref`` (see :func:`_check_checkpoint`)."""
    if ref is None or (isinstance(ref, dict | list) and not ref):
        return  # filled while the run plays (imitation statistics, optimiser states, records)
    if isinstance(ref, np.ndarray | torch.Tensor):
        if type(value) is not type(ref) or value.dtype != ref.dtype or value.ndim != ref.ndim:
            raise _Misfit(f"{where} is not a {ref.ndim}-dimensional array of {ref.dtype}")
        free = {1} if ".buffer." in f"{where}." or ".demos." in f"{where}." else set()
        if any(a != b for k, (a, b) in enumerate(zip(value.shape, ref.shape, strict=True))
               if k not in free):
            raise _Misfit(f"{where} has shape {tuple(value.shape)}, this configuration "
                          f"{tuple(ref.shape)}")
        return
    if isinstance(ref, dict):
        if not isinstance(value, dict) or set(value) != set(ref):
            raise _Misfit(f"{where} does not hold the entries of this configuration")
        for key, item in ref.items():
            _fits(value[key], item, f"{where}.{key}")
        return
    if isinstance(ref, list | tuple):
        if type(value) is not type(ref) or len(value) != len(ref):
            raise _Misfit(f"{where} does not have the {len(ref)} entries of this configuration")
        for i, (a, b) in enumerate(zip(value, ref, strict=True)):
            _fits(a, b, f"{where}[{i}]")
        return
    if type(value) is not type(ref):
        raise _Misfit(f"{where} is a {type(value).__name__}, not a {type(ref).__name__}")


def _fits_protocol(state: dict[str, Any], cfg: StudyConfig, stage: int) -> None:
    """The records hold the games and offline sessions of ``stage`` stages of the protocol."""
    p = cfg.protocol
    games = p.familiarisation_games + p.games_per_block * (1 + 2 * (stage - 1))
    if state["test_count"] != p.games_per_block * stage:
        raise _Misfit(f"{state['test_count']!r} test games at stage {stage}")
    records = state["records"]
    for i in range(cfg.participants):
        who = f"participant {i + 1}"
        played, rows, sessions = (records["games"][i], records["steps"][i],
                                  records["sessions"][i])
        if not isinstance(played, list) or not isinstance(rows, list) or len(played) != games \
                or len(rows) != games:
            raise _Misfit(f"{who} does not have the {games} games of stage {stage}")
        if not isinstance(sessions, list) or len(sessions) != stage - 1:
            raise _Misfit(f"{who} does not have the {stage - 1} offline sessions of stage "
                          f"{stage}")
        for k, (g, r) in enumerate(zip(played, rows, strict=True)):
            if not isinstance(g, dict) or set(g) != set(GAME_FIELDS):
                raise _Misfit(f"game {k + 1} of {who} lacks the fields of a game")
            steps = g["steps"]
            if (not isinstance(r, np.ndarray) or r.dtype != np.float64
                    or r.shape != (steps, len(STEP_FIELDS))):
                raise _Misfit(f"the steps of game {k + 1} of {who} are not {steps!r} rows of "
                              f"{len(STEP_FIELDS)} numbers")
        if any(not isinstance(x, dict) or set(x) != set(SESSION_RECORD_FIELDS)
               for x in sessions):
            raise _Misfit(f"an offline session of {who} lacks the fields of a session")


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
    out = _study_path(out)
    try:
        _write_study(out, cfg, seed, run, kit)
    except OSError as e:
        raise disk_error(out, e) from None
    remove_checkpoint(out)


def remove_checkpoint(out: str | os.PathLike[str]) -> None:
    """Remove the checkpoint of the study folder ``out`` and its folder, if empty (nothing
    else is removed)."""
    partial = checkpoint_folder(out)
    for name in ("checkpoint.npz", "checkpoint.npz.tmp"):
        (partial / name).unlink(missing_ok=True)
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
            "expert_sessions": kit.expert_sessions,
            "initialised_agents": kit.ranking, "pretraining": kit.pretraining}
    return sim
