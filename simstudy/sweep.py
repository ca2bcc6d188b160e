"""Sweeps: a grid of simulated studies run as independent tasks on dask.distributed.

A sweep is the product of presets x backends x participants per group x seeds. Every point
of the grid is one task (or shares one with others of its configuration: *Batches* below) that
writes one ordinary study folder (exactly what ``simstudy run`` writes) under
``OUT/studies/``, and one results table, ``OUT/results.csv``, is gathered as the tasks
finish: one row per study and group with the per-block medians of the participants'
block mean score, the last-block Mann-Whitney test of the block mean score and the robust
mixed ANOVA (``bwtrim``) of the normalised distance, computed as ``hrcstats report`` computes
them, or the reason they could not be computed.

::

    OUT/
      .hrcstats-output.json   the marker: OUT was written by simstudy sweep (hrcstats.outputs)
      sweep.toml          the grid of the last run (``simstudy sweep --grid OUT/sweep.toml``
                          repeats it)
      results.csv         one row per study and group, in the grid's order
      studies/<name>/     one study folder per task, e.g. smoke-kinematic-2p-seed0
      studies/.<name>.simstudy-summary.json   the finished study's results rows, kept
      studies/.<name>.simstudy-partial/       a study in progress (its checkpoint)
      .simstudy-sweep/    the studies' locks and the sweep's temporary files

Owning the folder
    ``OUT`` must be new, empty, or a folder an earlier ``simstudy sweep`` wrote (its marker
    names the sweep and it holds nothing else); any other folder is refused before anything is
    written, and so is a sweep while another holds ``OUT``'s lock
    (:func:`hrcstats.outputs.output_lock`, held for the whole sweep).
Restarting
    A study folder that holds ``study.toml`` is finished and is not simulated again; one that
    only has a checkpoint resumes from it (see :func:`simstudy.protocol.run_study`). A finished
    folder counts only if its ``simulation.json`` records the task's preset, backend,
    participants and seed (:func:`check_study_identity`; a folder swapped with another, or
    renamed, is an error naming it, never a mislabelled row). Each finished study's rows are
    kept beside it, tied to the folder's content (:func:`study_fingerprint`), the versions
    of simstudy and hrcstats and a hash of the code that computes them, so that a restart
    reads them instead of loading the folder again (:func:`kept_rows`); a folder changed
    since is read again. A restart that finds every
    study finished starts no cluster. Rerunning the same command after a crash, a kill or a
    lost cluster therefore finishes the sweep, and, since every study is a function of its
    configuration and seed, writes the same ``results.csv`` byte for byte as an uninterrupted
    sweep. A grid may also grow between runs (more seeds): the finished studies are reused.
Failures
    A worker process that dies (killed, out of memory) takes its task with it; the scheduler
    runs the task again on another worker, up to ``retries`` times
    (``distributed.scheduler.allowed-failures``) and the study resumes from its checkpoint. A task
    that raises an unexpected exception is retried ``retries`` times as well (dask's
    ``retries``). A study whose options are invalid, or whose folder cannot be read back, fails
    at once with its one-line error; it is listed with status ``failed`` in ``results.csv``
    while the other tasks go on.
Batches
    With ``studies_per_task = K`` (``--studies-per-task K``) a task runs up to K studies that
    are still to be simulated and differ only in seed and participants (same preset and
    backend; :func:`simstudy.batch.batch_key`) in lockstep, their agents trained as one
    batched model (:func:`simstudy.batch.run_studies`). Every study folder, and so
    ``results.csv``, is byte for byte what K = 1 writes; a batched model is cheaper per agent
    than several small ones, so this helps where training dominates and studies are small
    (a few participants each). A batch keeps no checkpoints: a worker that dies mid-batch
    makes the task rerun the batch from its start. Finished studies and studies with a
    checkpoint to resume run as tasks of their own. A study of a batch that cannot start fails
    with its error while the others go on; should the batch itself fail, its studies run
    again one by one, each with its own result or error. A batched study's ``seconds`` are
    its share of the batch's time.
Physics
    Sweeps use the kinematic backend by default (the exact 125 Hz command loop of the game
    without the arm, which the MuJoCo UR3 follows to 0.3 mm; see
    ``shared/reference/simulation.md``); ask for ``backend="mujoco"`` to simulate the arm.

Clusters
    By default :func:`run_sweep` starts a ``distributed.LocalCluster`` sized to the machine:
    one worker *process* per core, one thread each (training uses torch, which holds the GIL in
    many small kernels, and every study sets its own torch thread count). For more machines,
    start a scheduler and workers with dask's own tools and pass the scheduler's address::

        dask scheduler                                   # prints tcp://HOST:8786
        dask worker tcp://HOST:8786 --nworkers 8 --nthreads 1     # on each machine
        simstudy sweep --grid sweep.toml --out /shared/sweep --scheduler tcp://HOST:8786

    On a SLURM cluster, dask-jobqueue starts the workers as batch jobs::

        from dask_jobqueue import SLURMCluster
        cluster = SLURMCluster(cores=8, processes=8, memory="16GB", walltime="04:00:00")
        cluster.scale(jobs=10)                           # 80 worker processes
        print(cluster.scheduler_address)                 # pass it to --scheduler

    The workers need the same installation of ``hrcstats[sim]`` and must see ``OUT`` at the
    same path (a shared file system): they write the study folders, the client writes
    ``results.csv``. Raise ``distributed.scheduler.allowed-failures`` in the scheduler's dask
    configuration to allow more worker deaths per task than its default of 3. If a sweep's
    client is killed while an external cluster keeps running its tasks, a restarted sweep
    waits for such a task (a lock per study) instead of simulating the same study twice. An
    address that does not answer fails within :data:`CONNECT_TIMEOUT_S` seconds, before
    anything is written.

This module reads the finished study folders with :func:`hrcstats.load_study` and runs
:func:`hrcstats.stats.mann_whitney` and :func:`hrcstats.stats.robust_mixed_anova` on them. That
goes beyond DESIGN.md's rule that simstudy uses only ``hrcstats.instruments``, on purpose: a
sweep is an analysis consumer of the study folders simstudy wrote (like ``hrcstats report``),
and its table must contain exactly the report's tests, so it calls hrcstats' public API
instead of keeping a second copy of the statistics. The simulation itself still does not use
hrcstats.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import time
import tomllib
import uuid
from collections.abc import Callable, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from functools import cache
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np
import pandas as pd

from hrcstats import HrcStatsError
from simstudy.errors import SimStudyError, check_memory, disk_error, output_errors

if TYPE_CHECKING:
    from collections.abc import Iterator

    from simstudy.config import StudyConfig

__all__ = [
    "Backend",
    "StudyTask",
    "SweepGrid",
    "SweepResult",
    "check_study_identity",
    "close_local_cluster",
    "default_workers",
    "groups_phrase",
    "kept_rows",
    "parse_ints",
    "run_sweep",
    "scheduler_address",
    "study_fingerprint",
    "summary_path",
    "write_atomic",
]

Backend = Literal["kinematic", "mujoco"]
"""Physics of a simulated study (see :class:`simstudy.protocol.StudyConfig`)."""

_BASE_COLUMNS = ("study", "preset", "backend", "participants", "seed", "status", "group", "n")


# --------------------------------------------------------------------------------------------
# The grid


MAX_VALUES = 1_000_000
"""Most values one option of a grid may list (``--seeds 0-99999999`` would hold 100 million
studies)."""


def parse_ints(text: str, what: str) -> tuple[int, ...]:
    """Parse ``"0-19"``, ``"4,8"`` or ``"0-4,10"`` into integers (ranges include both ends).

    Raises
    ------
    SimStudyError
        The text is not a comma-separated list of integers and ``a-b`` ranges.
    """
    values: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", part)
        if m:
            lo, hi = int(m[1]), int(m[2])
            if hi < lo:
                raise SimStudyError(f"{what}: the range {part!r} ends before it starts")
            if len(values) + hi - lo + 1 > MAX_VALUES:
                raise SimStudyError(f"{what} lists more than {MAX_VALUES:,} values ({text!r}); "
                                    "give a smaller range")
            values.extend(range(lo, hi + 1))
        elif re.fullmatch(r"\d{1,30}", part):
            values.append(int(part))
        else:
            raise SimStudyError(f"{what} must be whole numbers >= 0 separated by commas, with "
                                f"ranges like 0-19; got {text!r}")
    if len(set(values)) != len(values):
        raise SimStudyError(f"{what} lists a value twice: {text!r}")
    return tuple(values)


@dataclass(frozen=True)
class StudyTask:
    """One point of a sweep's grid: one simulated study."""

    preset: str
    """name of the preset (a key of :data:`simstudy.protocol.PRESETS`)"""
    backend: Backend
    """physics backend"""
    per_group: int | None
    """participants per group (``None``: the preset's own number of participants)"""
    seed: int
    """seed of the study"""

    def config(self) -> StudyConfig:
        """The study's configuration."""
        from simstudy.config import PRESETS, preset

        if self.preset not in PRESETS:  # preset() says which presets exist
            preset(self.preset)
        groups = len(PRESETS[self.preset].groups)
        total = None if self.per_group is None else self.per_group * groups
        return preset(self.preset, participants=total, backend=self.backend)

    @property
    def name(self) -> str:
        """The study folder's name, e.g. ``smoke-kinematic-2p-seed0`` (2 participants)."""
        return f"{self.preset}-{self.backend}-{self.config().participants}p-seed{self.seed}"


@dataclass(frozen=True)
class SweepGrid:
    """A grid of simulated studies: presets x backends x participants per group x seeds.

    The tasks are in that order (:meth:`tasks`), which is the row order of the results table.
    """

    presets: tuple[str, ...]
    """preset names"""
    seeds: tuple[int, ...] = (0,)
    """seeds; one study per seed"""
    per_group: tuple[int | None, ...] = (None,)
    """participants per group; ``None`` keeps each preset's own number"""
    backends: tuple[Backend, ...] = ("kinematic",)
    """physics backends (the kinematic one by default)"""
    studies_per_task: int = 1
    """studies of one configuration (differing only in seed and participants) that one task
    runs in lockstep with their agents trained as one batched model (:mod:`simstudy.batch`);
    the results are the same bits for any value"""

    def __post_init__(self) -> None:
        from simstudy.config import PRESETS

        k = self.studies_per_task
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise SimStudyError(f"studies per task must be a whole number >= 1, got {k!r}")

        for name, values in (("presets", self.presets), ("seeds", self.seeds),
                             ("per_group", self.per_group), ("backends", self.backends)):
            if not values:
                raise SimStudyError(f"the sweep's {name} are empty; give at least one")
            if len(set(values)) != len(values):
                raise SimStudyError(f"the sweep's {name} list a value twice: {list(values)}")
        unknown = [p for p in self.presets if p not in PRESETS]
        if unknown:
            raise SimStudyError(f"unknown preset {unknown[0]!r}; choose from {sorted(PRESETS)} "
                                "(simstudy presets lists them)")
        bad = [b for b in self.backends if b not in get_args(Backend)]
        if bad:
            raise SimStudyError(f"backend must be kinematic or mujoco, got {bad[0]!r}")
        for s in self.seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise SimStudyError(f"seeds must be whole numbers >= 0, got {s!r}")
        for n in self.per_group:
            if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
                raise SimStudyError(f"participants per group must be whole numbers >= 1, "
                                    f"got {n!r}")

    def tasks(self) -> tuple[StudyTask, ...]:
        """The studies of the grid, in the results table's order."""
        return tuple(StudyTask(p, b, n, s) for p, b, n, s in
                     product(self.presets, self.backends, self.per_group, self.seeds))

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> SweepGrid:
        """Read a grid file.

        ::

            presets = ["smoke", "thesis-followup"]
            seeds = "0-19"              # or a list: [0, 1, 2]
            per_group = [4, 8]          # participants per group (default: each preset's own)
            backends = ["kinematic"]    # or ["mujoco"], or both
            studies_per_task = 4        # batch up to 4 studies per task (default 1)
        """
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SimStudyError(f"grid file {path} does not exist") from None
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
            raise SimStudyError(f"grid file {path} cannot be read: {e}") from None
        known = {"presets", "seeds", "per_group", "backends", "studies_per_task"}
        extra = sorted(set(data) - known)
        if extra:
            raise SimStudyError(f"grid file {path}: unknown key {extra[0]!r}; the keys are "
                                f"{sorted(known)}")
        if "presets" not in data:
            raise SimStudyError(f"grid file {path} has no presets = [...]")

        def strings(key: str, default: Sequence[str]) -> tuple[Any, ...]:
            v = data.get(key, list(default))
            v = [v] if isinstance(v, str) else v
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                raise SimStudyError(f"grid file {path}: {key} must be a list of names, got {v!r}")
            return tuple(v)

        def ints(key: str, default: tuple[Any, ...]) -> tuple[Any, ...]:
            if key not in data:
                return default
            v = data[key]
            if isinstance(v, str):
                return parse_ints(v, f"grid file {path}: {key}")
            if isinstance(v, int) and not isinstance(v, bool):
                v = [v]
            if not isinstance(v, list) or not all(
                    isinstance(x, int) and not isinstance(x, bool) for x in v):
                raise SimStudyError(f"grid file {path}: {key} must be a list of whole numbers "
                                    f"or a string like \"0-19\", got {v!r}")
            return tuple(v)

        k = data.get("studies_per_task", 1)
        if isinstance(k, bool) or not isinstance(k, int):
            raise SimStudyError(f"grid file {path}: studies_per_task must be a whole number, "
                                f"got {k!r}")
        return cls(presets=strings("presets", ()), seeds=ints("seeds", (0,)),
                   per_group=ints("per_group", (None,)),
                   backends=strings("backends", ("kinematic",)), studies_per_task=k)

    def to_toml(self) -> str:
        """The grid as a grid file (what :meth:`from_toml` reads)."""
        def q(values: Sequence[Any]) -> str:
            return "[" + ", ".join(f'"{v}"' if isinstance(v, str) else str(v)
                                   for v in values) + "]"

        lines = ["# a grid of simulated studies, written by simstudy sweep",
                 f"presets = {q(self.presets)}", f"seeds = {q(self.seeds)}"]
        if self.per_group != (None,):
            lines.append(f"per_group = {q(self.per_group)}")
        lines.append(f"backends = {q(self.backends)}")
        if self.studies_per_task != 1:
            lines.append(f"studies_per_task = {self.studies_per_task}")
        return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# One study's rows of the results table


def groups_phrase(groups: Sequence[str]) -> str:
    """``"one group (NoTL)"``, ``"3 groups (NoTL, LfD, PPR)"``: for messages."""
    count = "one group" if len(groups) == 1 else f"{len(groups)} groups"
    return f"{count} ({', '.join(groups)})"


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return text or type(e).__name__


# --------------------------------------------------------------------------------------------
# A finished study: its identity, and its rows kept beside it


SUMMARY_FORMAT = 1
"""Version of the kept rows (``.<name>.simstudy-summary.json``); raised when their content
changes, so that older rows are recomputed."""

_IDENTITY = ("preset", "backend", "participants", "seed")
"""What a finished study folder must record (in its ``simulation.json``) to count as a task's."""


def _identity(task: StudyTask, cfg: StudyConfig) -> dict[str, Any]:
    return {"preset": task.preset, "backend": task.backend, "participants": cfg.participants,
            "seed": task.seed}


def _describe(identity: dict[str, Any]) -> str:
    return (f"preset {identity['preset']!r}, {identity['backend']} physics, "
            f"{identity['participants']} participants, seed {identity['seed']}")


def check_study_identity(folder: str | os.PathLike[str], task: StudyTask) -> None:
    """Refuse a finished study folder that is not the study of ``task``: the preset, backend,
    number of participants and seed that its ``simulation.json`` records must be the task's
    (a sweep trusts the content of a folder, not its name).

    Raises
    ------
    SimStudyError
        The folder records another study (folders swapped or renamed), or its
        ``simulation.json`` is missing or unreadable; the message names the folder.
    """
    folder = Path(folder)
    record = folder / "simulation.json"
    try:
        sim = json.loads(record.read_text(encoding="utf-8"))
        config = sim["config"]
        found = {"preset": config["name"], "backend": config["backend"],
                 "participants": config["participants"], "seed": sim["seed"]}
    except FileNotFoundError:
        raise SimStudyError(f"{folder} has no simulation.json, so it is not a study simstudy "
                            "simulated; move it out of the sweep's studies/ folder") from None
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        raise SimStudyError(f"{folder}: its simulation.json cannot be read as simstudy writes "
                            "it; move the folder out of the sweep's studies/ folder or delete "
                            "it to simulate the study again") from None
    expected = _identity(task, task.config())
    if found != expected or not all(isinstance(found[k], type(expected[k])) for k in _IDENTITY):
        shown = (_describe(found) if all(isinstance(v, str | int) and len(str(v)) <= 40
                                         for v in found.values()) else "another study")
        raise SimStudyError(f"{folder} holds the study of {shown}, not the study of its name "
                            f"({_describe(expected)}): folders swapped or renamed? Move it out "
                            "of the sweep's studies/ folder (or delete it to simulate it again)")


def summary_path(folder: str | os.PathLike[str]) -> Path:
    """Where the results rows of the study folder ``folder`` are kept:
    ``.<name>.simstudy-summary.json`` beside it."""
    folder = Path(folder)
    return folder.parent / f".{folder.name}.simstudy-summary.json"


def study_fingerprint(folder: str | os.PathLike[str]) -> str:
    """A fingerprint of a study folder's content: the relative path of every entry, the mode,
    size and modification time (ns) of every file, and the SHA-256 of ``study.toml`` and
    ``simulation.json``.

    Any file written again, added, removed or renamed changes the times or the listing, and
    the two hashed files bind the folder's identity (configuration and seed) even where a
    copy keeps the times. Hashing every log instead would cost a read of the whole folder
    (tens of MB for a thesis-size study) on each restart of a sweep; a file changed in place
    with its size and time set back by hand is the one change this does not see.
    """
    folder = Path(folder)
    h = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        name = path.relative_to(folder).as_posix()
        if path.is_dir() and not path.is_symlink():
            h.update(f"{name}/\n".encode())
            continue
        st = path.lstat()
        h.update(f"{name}\0{st.st_mode:o}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    for name in ("study.toml", "simulation.json"):
        h.update(name.encode() + b"\0" + hashlib.sha256((folder / name).read_bytes()).digest())
    return h.hexdigest()


def _versions() -> dict[str, Any]:
    import hrcstats
    import simstudy

    return {"format": SUMMARY_FORMAT, "simstudy": simstudy.__version__,
            "hrcstats": hrcstats.__version__, "code": _analysis_code()}


@cache
def _analysis_code() -> str:
    """SHA-256 of the code that computes a study's rows: this module and hrcstats' sources
    (the version numbers alone do not change with every edit)."""
    import hrcstats

    h = hashlib.sha256(Path(__file__).read_bytes())
    root = Path(hrcstats.__file__).parent
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def _summarise_task(task: StudyTask, folder: Path) -> pd.DataFrame:
    """The rows of a task's finished study (its identity checked), kept beside the folder."""
    from hrcstats.power import summarise_study

    check_study_identity(folder, task)
    rows = summarise_study(folder)
    record = {**_versions(), "identity": _identity(task, task.config()),
              "fingerprint": study_fingerprint(folder), "columns": list(rows.columns),
              "dtypes": [str(t) for t in rows.dtypes],
              "rows": [[None if isinstance(v, float) and math.isnan(v) else v for v in row]
                       for row in rows.astype(object).itertuples(index=False)]}
    write_atomic(summary_path(folder), (json.dumps(record, allow_nan=False, default=_plain)
                                        + "\n").encode("utf-8"))
    return rows


def _plain(value: Any) -> Any:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return None if math.isnan(value) else float(value)
    raise TypeError(f"a {type(value).__name__} cannot be kept in a summary")


def kept_rows(folder: str | os.PathLike[str], task: StudyTask) -> pd.DataFrame | None:
    """The results rows kept beside a finished study folder, when they are still its rows:
    written by this code of simstudy and hrcstats for this task, and the folder unchanged since
    (:func:`study_fingerprint`); ``None`` otherwise (the rows are then recomputed)."""
    folder = Path(folder)
    try:
        record = json.loads(summary_path(folder).read_text(encoding="utf-8"))
        if (not isinstance(record, dict)
                or any(record.get(k) != v for k, v in _versions().items())
                or record.get("identity") != _identity(task, task.config())
                or record.get("fingerprint") != study_fingerprint(folder)):
            return None
        rows = pd.DataFrame(record["rows"], columns=record["columns"], dtype=object)
        return rows.astype(dict(zip(record["columns"], record["dtypes"], strict=True)))
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        return None


# --------------------------------------------------------------------------------------------
# The task that runs on a worker


@contextmanager
def _study_lock(root: Path, name: str) -> Iterator[None]:
    """Hold an exclusive lock for one study of the sweep at ``root`` (released by the OS if
    the process dies); a second holder waits."""
    locks = root / _WORK / "locks"
    locks.mkdir(parents=True, exist_ok=True)
    with open(locks / f"{name}.lock", "a+b") as f:
        try:
            import fcntl
        except ImportError:  # not POSIX: no second client can race on this machine anyway
            yield
            return
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _simulate(task: StudyTask, root: Path) -> tuple[str, float]:
    """Simulate one study unless it is finished (the caller holds its lock); its status
    (``skipped``, ``resumed``, ``simulated``) and the seconds spent simulating."""
    from simstudy.protocol import checkpoint_folder, remove_checkpoint, run_study

    cfg = task.config()
    folder = root / "studies" / task.name
    if (folder / "study.toml").is_file():
        # killed after the folder was written, before its checkpoint was removed
        remove_checkpoint(folder)
        return "skipped", 0.0
    status = "resumed" if checkpoint_folder(folder).is_dir() else "simulated"
    t0 = time.perf_counter()
    run_study(cfg, folder, seed=task.seed)
    return status, time.perf_counter() - t0


def _failed(error: str) -> dict[str, Any]:
    return {"status": "failed", "error": error, "rows": None, "seconds": math.nan,
            "simulation_seconds": math.nan, "batch_size": 1}


def _run_task(task: StudyTask, out: str) -> dict[str, Any]:
    """Simulate one study unless it is finished, and summarise it (runs on a worker)."""
    start = time.perf_counter()
    root = Path(out)
    try:
        with _study_lock(root, task.name):
            status, simulation = _simulate(task, root)
            rows = _summarise_task(task, root / "studies" / task.name)
    except (SimStudyError, HrcStatsError) as e:
        return {**_failed(_one_line(e)), "seconds": time.perf_counter() - start}
    return {"status": status, "error": "", "rows": rows, "seconds": time.perf_counter() - start,
            "simulation_seconds": simulation, "batch_size": 1}


def _run_batch(tasks: Sequence[StudyTask], out: str) -> list[dict[str, Any]]:
    """Simulate several studies of one configuration as one batch (:mod:`simstudy.batch`),
    and summarise each (runs on a worker).

    A study that cannot start (its folder holds other files, ...) fails with its error and
    the others go on; one already finished, or with a checkpoint to resume, runs alone.
    Should the batch itself fail, its studies run again one by one, so that each gets its
    own result or its own error (an unexpected error of a study then fails that study, not
    the task: dask's retries are for workers that die).
    """
    from hrcstats.outputs import output_lock
    from simstudy.batch import BatchStudy, run_studies
    from simstudy.protocol import check_new_study, checkpoint_folder

    root = Path(out)
    studies = root / "studies"
    infos: dict[int, dict[str, Any]] = {}
    shares: dict[int, float] = {}
    with ExitStack() as locks:
        for name in sorted({t.name for t in tasks}):  # one order: no deadlock between tasks
            locks.enter_context(_study_lock(root, name))
        together = []
        with ExitStack() as folders:  # the study folders' own locks, while the batch runs
            for i, task in enumerate(tasks):
                folder = studies / task.name
                if (folder / "study.toml").is_file() or checkpoint_folder(folder).is_dir():
                    continue  # alone, below
                try:
                    with output_errors():
                        folders.enter_context(output_lock(folder))
                    check_new_study(task.config(), folder, task.seed)
                except SimStudyError as e:
                    infos[i] = _failed(_one_line(e))
                    continue
                together.append(i)
            if len(together) > 1:
                t0 = time.perf_counter()
                try:
                    run_studies([BatchStudy(tasks[i].config(), studies / tasks[i].name,
                                            tasks[i].seed) for i in together])
                except Exception:  # the studies run again one by one below
                    pass
                else:
                    for i in together:  # each study's share of the batch
                        shares[i] = (time.perf_counter() - t0) / len(together)
        for i, task in enumerate(tasks):
            if i in infos:
                continue
            start = time.perf_counter()
            try:
                if i in shares:
                    status, simulation = "simulated", shares[i]
                else:
                    status, simulation = _simulate(task, root)
                    if i in together and status == "skipped":  # the batch wrote it, then failed
                        status = "simulated"
                rows = _summarise_task(task, studies / task.name)
            except (SimStudyError, HrcStatsError) as e:
                infos[i] = _failed(_one_line(e))
            except Exception as e:
                infos[i] = _failed(f"{type(e).__name__}: {_one_line(e)}")
            else:
                infos[i] = {"status": status, "error": "", "rows": rows,
                            "seconds": simulation + time.perf_counter() - start,
                            "simulation_seconds": simulation,
                            "batch_size": len(together) if i in shares else 1}
    return [infos[i] for i in range(len(tasks))]


def _task_groups(tasks: Sequence[StudyTask], configs: Sequence[StudyConfig], k: int,
                 studies: Path, todo: Sequence[int] | None = None) -> list[list[int]]:
    """The sweep's tasks as lists of grid indices (of ``todo``, default all): the studies still
    to simulate from scratch, up to ``k`` of one configuration (:func:`simstudy.batch.batch_key`)
    per task in the grid's order; every other study (finished, or a checkpoint to resume) a
    task of its own."""
    from simstudy.batch import batch_key

    groups: list[list[int]] = []
    filling: dict[str, list[int]] = {}
    from simstudy.protocol import checkpoint_folder

    for i in range(len(tasks)) if todo is None else todo:
        task, cfg = tasks[i], configs[i]
        folder = studies / task.name
        if k == 1 or (folder / "study.toml").is_file() or checkpoint_folder(folder).is_dir():
            groups.append([i])
            continue
        key = batch_key(cfg)
        group = filling.get(key)
        if group is None or len(group) == k:
            group = filling[key] = []
            groups.append(group)
        group.append(i)
    return groups


# --------------------------------------------------------------------------------------------
# The sweep


@dataclass(frozen=True, slots=True)
class SweepResult:
    """Result of :func:`run_sweep`.

    Attributes
    ----------
    results
        The results table (what ``results.csv`` holds): one row per study and group with the
        columns ``study, preset, backend, participants, seed, status`` (``ok`` or ``failed``),
        then those of :func:`hrcstats.power.summarise_study`.
    tasks
        One row per study: ``study, status`` (``simulated``, ``resumed``, ``skipped``: already
        finished, or ``failed``), ``error`` (the one-line error of a failed study),
        ``seconds`` (the task's time on its worker, reading the study back included) and
        ``simulation_seconds`` (the part spent in :func:`~simstudy.protocol.run_study`, or the
        study's share of its batch's :func:`~simstudy.batch.run_studies`; 0 for a finished
        study) and ``batch_size`` (the studies simulated together with it as one batch, itself
        included; 1: alone). Times are not deterministic, so they are not in ``results.csv``.
    path
        ``results.csv``.
    """

    results: pd.DataFrame
    tasks: pd.DataFrame
    path: Path
    failed: tuple[str, ...] = field(default=())
    """names of the failed studies"""

    def to_frame(self) -> pd.DataFrame:
        """The results table."""
        return self.results

    def projected_seconds(self, workers: int) -> float:
        """Wall time the studies simulated from scratch in this run would take on ``workers``
        workers: ceil(tasks / workers) rounds of their mean time on a worker (a task: a study,
        or a batch of ``batch_size`` studies).

        The tasks are independent, so this ignores only the cluster's start-up and scheduling,
        and assumes workers as fast as this run's. NaN when no study was simulated from
        scratch (finished and resumed studies do not show a study's full cost).
        """
        new = self.tasks[self.tasks["status"] == "simulated"]
        if new.empty:
            return math.nan
        tasks = round(float((1.0 / new["batch_size"]).sum()))
        return math.ceil(tasks / workers) * float(new["seconds"].sum()) / tasks


def default_workers() -> int:
    """Worker processes of the default LocalCluster: the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _pending_rows(cfg: StudyConfig, status: str, note: str) -> pd.DataFrame:
    """Rows of a study without results: its groups and their sizes, as the protocol assigns
    participants to groups in turn."""
    rows = [{"group": g, "n": math.ceil((cfg.participants - i) / len(cfg.groups)), "note": note}
            for i, g in enumerate(cfg.groups)]
    return pd.DataFrame(rows).assign(_status=status)


def _table(tasks: Sequence[StudyTask], configs: Sequence[StudyConfig],
           done: dict[int, dict[str, Any]]) -> pd.DataFrame:
    frames = []
    for i, (task, cfg) in enumerate(zip(tasks, configs, strict=True)):
        info = done.get(i)
        if info is None:
            part = _pending_rows(cfg, "pending", "")
        elif info["rows"] is None:
            part = _pending_rows(cfg, "failed", f"failed: {info['error']}")
        else:
            part = info["rows"].assign(_status="ok")
        frames.append(part.assign(study=task.name, preset=task.preset, backend=task.backend,
                                  participants=cfg.participants, seed=task.seed))
    table = pd.concat(frames, ignore_index=True).rename(columns={"_status": "status"})
    n_blocks = max(c.protocol.batches + 1 for c in configs)
    medians = [f"median_score_block_{b}" for b in range(1, n_blocks + 1)]
    from hrcstats.power import SUMMARY_TEST_COLUMNS

    columns = [*_BASE_COLUMNS, *medians, *SUMMARY_TEST_COLUMNS]
    for c in columns:
        if c not in table:
            table[c] = np.nan
    for c in ("mw_u_group", "mw_method", "note"):
        table[c] = table[c].astype(object).where(table[c].notna(), "")
    table["last_block"] = table["last_block"].astype("Int64")
    return table[columns]


def write_atomic(path: Path, data: bytes, *, scratch: Path | None = None) -> None:
    """Replace ``path`` with ``data`` at once: a temporary file in ``scratch`` (a folder of
    the same disk; default ``path``'s folder) renamed over it. A disk that refuses (full,
    read-only) is a :class:`SimStudyError` naming ``path``; the temporary file is removed."""
    tmp = (scratch or path.parent) / f".{path.name}.{uuid.uuid4().hex}.simstudy-tmp"
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError as e:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise disk_error(path, e) from None


def _csv(table: pd.DataFrame) -> bytes:
    return table.to_csv(index=False, lineterminator="\n").encode("utf-8")


def run_sweep(
    grid: SweepGrid,
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    retries: int = 2,
    progress: Callable[[int, int, str, str], None] | None = None,
) -> SweepResult:
    """Run every study of a grid as a dask task and gather the results table.

    Parameters
    ----------
    grid
        The studies.
    out
        The sweep's folder: new, empty, or one an earlier sweep wrote (which is resumed).
    scheduler
        Address of a running dask scheduler (``tcp://host:8786``); ``None`` starts a
        ``LocalCluster`` of ``workers`` processes with one thread each.
    workers
        Worker processes of the local cluster (default :func:`default_workers`).
    retries
        How often a task is run again after its worker died or it raised an unexpected
        error.
    progress
        Called as ``progress(done, total, study, status)`` once the options, the folder and
        the scheduler are checked (with ``done = 0`` and empty ``study`` and ``status``), for
        every finished study whose kept rows are read (``skipped``), and whenever a study
        finishes.

    Returns
    -------
    SweepResult
        The results table, also written (atomically) to ``OUT/results.csv`` after every
        finished study, with status ``pending`` for the studies still running.

    Raises
    ------
    SimStudyError
        Bad options, a folder the sweep did not write, another sweep holding the folder, a
        grid too large for the memory, or the scheduler cannot be reached (all before
        anything is written).
    """
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise SimStudyError(f"retries must be a whole number >= 0, got {retries!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise SimStudyError(f"workers must be a whole number >= 1, got {workers!r}")
    if scheduler is not None and workers is not None:
        raise SimStudyError("--workers sizes the local cluster; with --scheduler the cluster "
                            "has the workers it was started with")
    address = None if scheduler is None else scheduler_address(scheduler)
    from hrcstats.outputs import check_output_folder

    with output_errors():
        out = check_output_folder(out, writer=SWEEP_WRITER)
    tasks = grid.tasks()
    configs = [t.config() for t in tasks]
    check_sweep_memory(configs, workers or (1 if scheduler else default_workers()))
    client = None if address is None else _connect(address)
    try:
        return _sweep_locked(grid, out, tasks, configs, client, workers, retries, progress)
    finally:
        if client is not None:
            client.close()


SWEEP_WRITER = "simstudy sweep"
"""The writer of a sweep's folder, as :mod:`hrcstats.outputs` names it."""

_WORK = ".simstudy-sweep"
"""The sweep's own working folder inside ``OUT``: the studies' locks and temporary files."""

_ENTRIES = ("studies", "results.csv", "sweep.toml", _WORK)
"""What a sweep writes into its folder (listed in the folder's marker)."""

CONNECT_TIMEOUT_S = 5.0
"""Seconds to wait for a dask scheduler to answer before the sweep gives up."""

_STUDY_BYTES = 8_000
"""Memory of one grid point on the client (its task, configuration and results rows)."""


def check_sweep_memory(configs: Sequence[StudyConfig], workers: int) -> None:
    """Refuse a grid whose tasks, or whose largest studies run side by side on ``workers``
    local workers, cannot fit in memory (before anything starts)."""
    from simstudy.config import study_memory_bytes

    check_memory(f"a sweep of {len(configs):,} studies", len(configs) * _STUDY_BYTES,
                 "sweep fewer seeds or presets at once (a grown grid reuses the finished "
                 "studies)")
    largest = max(configs, key=lambda c: c.participants)
    check_memory(f"{min(workers, len(configs))} studies of {largest.participants:,} "
                 f"participants ({largest.name}) side by side",
                 min(workers, len(configs)) * study_memory_bytes(largest),
                 "simulate fewer participants per group or use fewer workers")


def scheduler_address(text: str) -> str:
    """The address of a dask scheduler, ``tcp://HOST:PORT`` (a bare ``HOST:PORT`` means tcp).

    Raises
    ------
    SimStudyError
        The text is not of that form.
    """
    m = re.fullmatch(r"(?:tcp://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(\d{1,5})", text.strip())
    if m is None or not 0 < int(m[2]) < 65536:
        raise SimStudyError(f"--scheduler must be the address of a dask scheduler, "
                            f"tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786), got {text!r}")
    return f"tcp://{m[1]}:{int(m[2])}"


def _connect(address: str) -> Any:
    """A client of the scheduler at ``address``, or a one-line error within
    :data:`CONNECT_TIMEOUT_S` seconds (nothing is written before it)."""
    import socket

    from distributed import Client

    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    try:  # a plain connection first: a refused or unroutable address fails without dask
        socket.create_connection((host.strip("[]"), int(port)),
                                 timeout=CONNECT_TIMEOUT_S).close()
    except OSError as e:
        raise SimStudyError(f"cannot connect to the dask scheduler at {address!r}: "
                            f"{e.strerror or _one_line(e)}; start it (dask scheduler) or check "
                            "the address") from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S)
    except Exception:  # anything that answered but is not a dask scheduler
        raise SimStudyError(f"cannot connect to the dask scheduler at {address!r}: what "
                            f"answers there is not a dask scheduler (no reply within "
                            f"{CONNECT_TIMEOUT_S:g} s); check the address") from None


def _own_folder(out: Path) -> None:
    """Mark a new or empty sweep folder as the sweep's (an owned one is left as it is)."""
    from hrcstats.outputs import MARKER, replace_output

    if (out / MARKER).is_file():
        return
    with output_errors(), replace_output(out, writer=SWEEP_WRITER, entries_hint=_ENTRIES):
        pass


def _sweep_locked(grid: SweepGrid, out: Path, tasks: Sequence[StudyTask],
                  configs: Sequence[StudyConfig], client: Any, workers: int | None,
                  retries: int, progress: Callable[[int, int, str, str], None] | None
                  ) -> SweepResult:
    """:func:`run_sweep` from the folder's check on: own it, lock it, take the kept rows of
    the finished studies, run the others."""
    from hrcstats.outputs import check_output_folder, output_lock

    _own_folder(out)
    with output_errors(), output_lock(out):
        check_output_folder(out, writer=SWEEP_WRITER)  # still ours, now that we hold it
        scratch = out / _WORK
        try:
            (out / "studies").mkdir(exist_ok=True)
            scratch.mkdir(exist_ok=True)
        except OSError as e:
            raise disk_error(out, e) from None
        write_atomic(out / "sweep.toml", grid.to_toml().encode("utf-8"), scratch=scratch)
        names = [t.name for t in tasks]
        done: dict[int, dict[str, Any]] = {}
        for i, task in enumerate(tasks):
            folder = out / "studies" / task.name
            rows = kept_rows(folder, task) if (folder / "study.toml").is_file() else None
            if rows is not None:
                done[i] = {"status": "skipped", "error": "", "rows": rows, "seconds": 0.0,
                           "simulation_seconds": 0.0, "batch_size": 1}
        results_path = out / "results.csv"
        write_atomic(results_path, _csv(_table(tasks, configs, done)), scratch=scratch)
        if progress is not None:
            progress(0, len(tasks), "", "")
            for k, i in enumerate(sorted(done)):
                progress(k + 1, len(tasks), names[i], "skipped")
        todo = [i for i in range(len(tasks)) if i not in done]
        if todo:
            _run_tasks(tasks, configs, todo, done, out, client, workers, retries, progress,
                       grid.studies_per_task)
    results = _table(tasks, configs, done)
    summary = pd.DataFrame({"study": names,
                            "status": [done[i]["status"] for i in range(len(tasks))],
                            "error": [done[i]["error"] for i in range(len(tasks))],
                            "seconds": [done[i]["seconds"] for i in range(len(tasks))],
                            "simulation_seconds": [done[i]["simulation_seconds"]
                                                   for i in range(len(tasks))],
                            "batch_size": [done[i]["batch_size"] for i in range(len(tasks))]})
    failed = tuple(n for n, s in zip(names, summary["status"], strict=True) if s == "failed")
    return SweepResult(results=results, tasks=summary, path=results_path, failed=failed)


def _run_tasks(tasks: Sequence[StudyTask], configs: Sequence[StudyConfig], todo: list[int],
               done: dict[int, dict[str, Any]], out: Path, client: Any, workers: int | None,
               retries: int, progress: Callable[[int, int, str, str], None] | None,
               studies_per_task: int) -> None:
    """Run the studies ``todo`` on the cluster (a local one when ``client`` is None), filling
    ``done`` and rewriting ``results.csv`` as they finish."""
    from dask import config as dask_config
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if client is None:
            with dask_config.set({"distributed.scheduler.allowed-failures": retries}):
                cluster = LocalCluster(n_workers=workers or default_workers(),
                                       threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=50)
            client = Client(cluster)
        where = str(out)
        names = [t.name for t in tasks]
        with client:
            futures: dict[Any, list[int]] = {}
            for group in _task_groups(tasks, configs, studies_per_task, out / "studies", todo):
                first = tasks[group[0]]
                future: Any
                if len(group) == 1:
                    future = client.submit(_run_task, first, where, retries=retries,
                                           key=f"simstudy-{first.name}-{uuid.uuid4().hex[:8]}")
                else:
                    future = client.submit(_run_batch, [tasks[i] for i in group], where,
                                           retries=retries, key=f"simstudy-batch-{first.name}-"
                                           f"{len(group)}-{uuid.uuid4().hex[:8]}")
                futures[future] = group
            for future in as_completed(futures):
                group = futures[future]
                if future.status == "error":
                    exc = future.exception()
                    assert exc is not None
                    infos = [_failed(f"{type(exc).__name__}: {_one_line(exc)}")] * len(group)
                else:
                    infos = [future.result()] if len(group) == 1 else future.result()
                for i, info in zip(group, infos, strict=True):
                    done[i] = info
                write_atomic(out / "results.csv", _csv(_table(tasks, configs, done)),
                             scratch=out / _WORK)
                if progress is not None:
                    for k, (i, info) in enumerate(zip(group, infos, strict=True)):
                        progress(len(done) - len(group) + k + 1, len(tasks), names[i],
                                 str(info["status"]))
    finally:
        if cluster is not None:
            close_local_cluster(cluster)


def close_local_cluster(cluster: Any) -> None:
    """Close a sweep's local cluster. A shutdown slower than distributed's timeout (worker
    processes on a loaded machine, seen after a 2-hour sweep) loses nothing, since every
    finished study and ``results.csv`` are written by then, so it is not an error: the workers
    are daemons and exit with this process."""
    try:
        cluster.close()
    except TimeoutError:  # asyncio's TimeoutError is the builtin since Python 3.11
        pass
