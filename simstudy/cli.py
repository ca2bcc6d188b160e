"""Command line of simstudy: ``run`` (one study), ``sweep`` (a grid of studies on dask),
``power`` (a simulation-based power analysis) and ``presets``."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from hrcstats import HrcStatsError
from simstudy import __version__
from simstudy.errors import SimStudyError

app = typer.Typer(help="Simulate human-robot co-learning studies of the UR3 game.",
                  no_args_is_help=True, add_completion=False)


MAX_PARTICIPANTS = 1_000
"""Participants of one simulated study without ``--allow-large``."""
MAX_PER_GROUP = 500
"""Participants per group of a sweep's or a pool's studies without ``--allow-large``."""
MAX_STUDIES = 10_000
"""Studies of one sweep without ``--allow-large``."""
MAX_EPISODES = 10_000
"""Episodes per agent and noise level of an evaluation without ``--allow-large``."""
MAX_DRAWS = 100_000
"""Designs per n of a power analysis without ``--allow-large``."""
MAX_N = 1_000
"""Participants per group of a power analysis's designs without ``--allow-large``."""

_PARTICIPANTS_WHY = ("the thesis's studies have 8 to 16 participants, and every simulated one "
                     "keeps its games and replay buffer in memory while the study runs")
_ALLOW_LARGE = ("Go beyond the caps on sizes (participants, studies, episodes, draws, n) "
                "deliberately; what cannot fit in memory is refused all the same.")


@app.callback()
def _root() -> None:
    """Simulate human-robot co-learning studies of the UR3 game."""


@app.command()
def run(
    out: Annotated[Path, typer.Option(help="Study folder to create (new or empty). Rerunning "
                                      "resumes an interrupted run; on a finished run of the "
                                      "same options it says so and exits 0.")],
    preset: Annotated[str, typer.Option(help="Preset (simstudy presets lists them).")] = "smoke",
    participants: Annotated[int | None, typer.Option(
        help=f"Number of participants (default: the preset's; at most {MAX_PARTICIPANTS:,} "
             "without --allow-large).")] = None,
    seed: Annotated[int, typer.Option(help="Seed (a whole number >= 0); the same seed gives "
                                      "the same folder.")] = 0,
    backend: Annotated[str | None, typer.Option(help="Physics: mujoco (default) or "
                                                "kinematic.")] = None,
    device: Annotated[str, typer.Option(help="Where the agents train: cpu (default) or cuda "
                                        "(a GPU; results differ in the last bits).")] = "cpu",
    train_processes: Annotated[str, typer.Option(
        help="Processes the offline training shards the agents over, one torch thread each: "
             "auto (the usable cores; one for short sessions) or a number. The study folder "
             "is the same bytes for any value.")] = "auto",
    allow_large: Annotated[bool, typer.Option(help=_ALLOW_LARGE)] = False,
) -> None:
    """Simulate a study and write its folder. Rerunning an interrupted command resumes it.

    Example: simstudy run --preset smoke --out smoke_study/
    """
    _guarded(_run, out, preset, participants, seed, backend, device, train_processes,
             allow_large)


def _guarded(fn: Callable[..., None], *args: Any) -> None:
    """Run a command; a missing module of the ``sim`` extra or a SimStudyError is one line."""
    try:
        fn(*args)
    except ModuleNotFoundError as e:
        if e.name not in _SIMULATION_EXTRA:
            raise
        typer.echo(f"error: simstudy needs {e.name}, which is not installed; install the "
                   "simulation extra: pip install 'hrcstats[sim]'", err=True)
        raise typer.Exit(code=1) from None
    except (SimStudyError, HrcStatsError) as e:
        typer.echo(f"error: {' '.join(str(e).split()) if isinstance(e, HrcStatsError) else e}",
                   err=True)
        raise typer.Exit(code=1) from None


_SIMULATION_EXTRA = {"torch", "mujoco", "cmeel", "example_robot_data", "dask", "distributed"}
"""Modules of the ``sim`` extra (imported only when a simulation runs)."""


def _cap(option: str, value: int, cap: int, why: str, allow_large: bool) -> None:
    """Refuse ``value`` above ``cap`` unless ``--allow-large`` asks for it."""
    if value > cap and not allow_large:
        raise SimStudyError(f"{option} {value:,} is above the cap of {cap:,} ({why}); pass "
                            "--allow-large to go beyond it deliberately")


def _train_processes(text: str) -> int | Literal["auto"]:
    if text == "auto":
        return "auto"
    if not text.isdigit() or int(text) < 1:
        raise SimStudyError(f"--train-processes must be auto or a whole number >= 1, got "
                            f"{text!r}")
    return int(text)


def _run(out: Path, preset: str, participants: int | None, seed: int,
         backend: str | None, device: str = "cpu", train_processes: str = "auto",
         allow_large: bool = False) -> None:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from simstudy.protocol import MAX_SEED, check_new_study, finished_study, run_study
    from simstudy.protocol import preset as get_preset

    if backend not in (None, "mujoco", "kinematic"):
        raise SimStudyError(f"--backend must be mujoco or kinematic, got {backend!r}")
    if not 0 <= seed <= MAX_SEED:
        raise SimStudyError(f"--seed must be a whole number from 0 to {MAX_SEED:,}, got {seed}")
    processes = _train_processes(train_processes)
    if participants is not None:
        _cap("--participants", participants, MAX_PARTICIPANTS, _PARTICIPANTS_WHY, allow_large)
    cfg = get_preset(preset, participants=participants, backend=backend,  # type: ignore[arg-type]
                     device=device)
    if finished_study(cfg, out, seed):
        typer.echo(f"already finished: {out} holds this study (preset {cfg.name}, seed {seed}, "
                   f"{cfg.backend} physics); nothing to do")
        return
    check_new_study(cfg, out, seed)  # before the progress bar, so that a bad option is one line
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn(
            "{task.completed}/{task.total}"), TimeElapsedColumn(), transient=False) as bar:
        task = bar.add_task(f"{cfg.name}: {cfg.participants} participants", total=None)

        def progress(label: str, done: int, total: int) -> None:
            bar.update(task, description=f"{cfg.name}: {label}", completed=done, total=total)

        path = run_study(cfg, out, seed=seed, progress=progress, train_processes=processes)
    typer.echo(f"wrote {path}")


@app.command()
def presets() -> None:
    """List the presets, one a line: name and title. Example: simstudy presets"""
    _guarded(_presets)


def _presets() -> None:
    from simstudy.protocol import PRESETS

    width = max(len(name) for name in PRESETS)
    for name in sorted(PRESETS):
        typer.echo(f"{name:<{width}}  {PRESETS[name].title}")


_GRID_HELP = "Comma-separated; overrides the grid file's value."


@app.command()
def sweep(
    out: Annotated[Path, typer.Option(help="The sweep's folder: studies/, results.csv. An "
                                      "existing one is resumed.")],
    grid: Annotated[Path | None, typer.Option(help="Grid file (TOML: presets, seeds, "
                                              "per_group, backends, studies_per_task).")
                    ] = None,
    preset: Annotated[str | None, typer.Option(
        help=f"Presets, e.g. smoke,thesis-main (simstudy presets lists them). {_GRID_HELP}")
    ] = None,
    seeds: Annotated[str | None, typer.Option(
        help=f"Seeds, e.g. 0-19 or 0,5,7 (default 0). {_GRID_HELP}")] = None,
    per_group: Annotated[str | None, typer.Option(
        help=f"Participants per group, e.g. 4,8 (default: each preset's). {_GRID_HELP}")
    ] = None,
    backend: Annotated[str | None, typer.Option(
        help=f"kinematic (default for sweeps), mujoco, or both (kinematic,mujoco). "
             f"{_GRID_HELP}")] = None,
    workers: Annotated[int | None, typer.Option(
        help="Worker processes of the local cluster (default: one per core).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="Address of a running dask scheduler (tcp://host:8786) instead of a local "
             "cluster; one that does not answer within 5 s is an error.")] = None,
    retries: Annotated[int, typer.Option(
        help="Runs of a task after its worker died or it failed unexpectedly.")] = 2,
    studies_per_task: Annotated[int | None, typer.Option(
        help="Studies of one preset and backend (differing in seed and participants) that "
             "one task simulates in lockstep, their agents trained as one batched model: "
             "the same results, bit for bit, faster where training dominates small studies; "
             "a batch keeps no checkpoints (default 1: one study per task). Overrides the "
             "grid file's studies_per_task.")] = None,
    allow_large: Annotated[bool, typer.Option(help=_ALLOW_LARGE)] = False,
) -> None:
    """Simulate a grid of studies (presets x backends x participants per group x seeds) on
    dask.distributed and write one results table. Rerunning resumes.

    Example: simstudy sweep --preset smoke --seeds 0-19 --studies-per-task 4 --out sweep/
    """
    _guarded(_sweep, out, grid, preset, seeds, per_group, backend, workers, scheduler, retries,
             studies_per_task, allow_large)


def _names(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _backends(text: str) -> tuple[str, ...]:
    """``--backend``: names, ``both`` standing for kinematic and mujoco."""
    names = _names(text)
    return ("kinematic", "mujoco") if names == ("both",) else names


def _check_grid(grid: Any, workers: int | None, allow_large: bool) -> None:
    """The caps on a sweep's size (``--allow-large`` goes beyond them)."""
    import math

    _cap("the sweep's number of studies", math.prod(len(v) for v in (
        grid.presets, grid.seeds, grid.per_group, grid.backends)), MAX_STUDIES,
         "every study is a folder on disk and a task; a grid this large is usually a typo in "
         "--seeds", allow_large)
    for n in grid.per_group:
        if n is not None:
            _cap("--per-group", n, MAX_PER_GROUP, _PARTICIPANTS_WHY, allow_large)
    if workers is not None:
        _cap("--workers", workers, 4 * max(1, os.cpu_count() or 1), "one worker process per "
             "core is fastest; each holds its own copy of torch", allow_large)


def _grid(grid: Path | None, preset: str | None, seeds: str | None, per_group: str | None,
          backend: str | None, studies_per_task: int | None) -> Any:
    from simstudy.sweep import SweepGrid, parse_ints

    base = SweepGrid.from_toml(grid) if grid is not None else None
    if base is None and preset is None:
        raise SimStudyError("give the presets to sweep (--preset smoke) or a grid file (--grid)")
    return SweepGrid(
        presets=_names(preset) if preset is not None else base.presets,  # type: ignore[union-attr]
        seeds=parse_ints(seeds, "--seeds") if seeds is not None else
        (base.seeds if base else (0,)),
        per_group=parse_ints(per_group, "--per-group") if per_group is not None else
        (base.per_group if base else (None,)),
        backends=_backends(backend) if backend is not None else  # type: ignore[arg-type]
        (base.backends if base else ("kinematic",)),
        studies_per_task=studies_per_task if studies_per_task is not None else
        (base.studies_per_task if base else 1),
    )


def _sweep_progress(bar: Any, header: str) -> Callable[[int, int, str, str], None]:
    task = bar.add_task("studies", total=None, visible=False)
    counts: dict[str, int] = {}

    def progress(done: int, total: int, name: str, status: str) -> None:
        if not status:  # the sweep starts: its options are valid
            bar.console.print(header, soft_wrap=True, highlight=False, markup=False)
        else:
            counts[status] = counts.get(status, 0) + 1
            if status == "failed":
                bar.console.print(f"failed: {name}", soft_wrap=True, highlight=False,
                                  markup=False)
        text = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
        bar.update(task, completed=done, total=total, visible=True,
                   description=f"studies ({text})" if text else "studies")

    return progress


def _run_sweep(grid: Any, out: Path, workers: int | None, scheduler: str | None,
               retries: int) -> Any:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from simstudy.sweep import default_workers, run_sweep

    tasks = grid.tasks()
    where = (f"the dask scheduler at {scheduler}" if scheduler else
             f"a local cluster of {workers or default_workers()} worker processes")
    physics = ", ".join(grid.backends)
    note = (" (the default for sweeps: the game's exact 125 Hz command loop without the arm; "
            "--backend mujoco simulates the UR3)") if grid.backends == ("kinematic",) else ""
    count = "1 study" if len(tasks) == 1 else f"{len(tasks)} studies"
    header = f"{count} on {where}; physics: {physics}{note}"
    if grid.studies_per_task > 1:
        header += (f"; up to {grid.studies_per_task} studies of one preset and backend per task, "
                   "their agents trained as one batched model")
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn()) as bar:
        result = run_sweep(grid, out, scheduler=scheduler, workers=workers, retries=retries,
                           progress=_sweep_progress(bar, header))
    return result


def _sweep(out: Path, grid: Path | None, preset: str | None, seeds: str | None,
           per_group: str | None, backend: str | None, workers: int | None,
           scheduler: str | None, retries: int, studies_per_task: int | None,
           allow_large: bool = False) -> None:
    points = _grid(grid, preset, seeds, per_group, backend, studies_per_task)
    _check_grid(points, workers, allow_large)
    result = _run_sweep(points, out, workers, scheduler, retries)
    t = result.tasks
    count = t["status"].value_counts()
    typer.echo(f"wrote {result.path}: {len(t)} studies, {count.get('simulated', 0)} simulated, "
               f"{count.get('resumed', 0)} resumed from a checkpoint, "
               f"{count.get('skipped', 0)} already finished, {len(result.failed)} failed")
    _print_cost(result)
    for _, r in t[t["status"] == "failed"].iterrows():
        typer.echo(f"error: {r['study']}: {r['error']}", err=True)
    if result.failed:
        raise typer.Exit(code=1)


def _print_cost(result: Any) -> None:
    """The measured cost of the studies simulated now, and its projection to larger clusters."""
    t = result.tasks
    new = t[t["status"] == "simulated"]
    if new.empty:
        return
    participants = result.results.drop_duplicates("study").set_index("study")["participants"]
    per_participant = new["simulation_seconds"].sum() / participants[new["study"]].sum()
    typer.echo(f"{len(new)} studies simulated from scratch: {new['seconds'].mean():.1f} s each "
               f"on a worker ({new['simulation_seconds'].mean():.1f} s simulating, the rest "
               f"reading it back), {per_participant:.2f} s of simulation per participant; the "
               f"same studies would take {result.projected_seconds(10):.0f} s on 10 workers and "
               f"{result.projected_seconds(100):.0f} s on 100")


@app.command()
def power(
    out: Annotated[Path, typer.Option(help="Output folder: power.csv, effects.csv, "
                                      "effect_sizes.csv, power_curve.svg/.png (and pool/, the "
                                      "simulated pool's sweep).")],
    n: Annotated[str, typer.Option(help="Participants per group to evaluate, e.g. "
                                   "4,6,8,12,16.")],
    preset: Annotated[str | None, typer.Option(
        help="Simulate the pool with this preset (two groups; simstudy presets lists them)."
    )] = None,
    per_group: Annotated[int | None, typer.Option(
        help="Participants per group in each pool study (default: the preset's).")] = None,
    seeds: Annotated[str, typer.Option(help="Seeds of the pool studies, e.g. 0-3: one study "
                                       "per seed.")] = "0",
    backend: Annotated[str, typer.Option(help="Physics of the pool: kinematic (default) or "
                                         "mujoco.")] = "kinematic",
    pool_from: Annotated[list[Path] | None, typer.Option(
        help="Existing study folders (or folders of them, e.g. a sweep's) as the pool, "
             "instead of simulating; repeatable.")] = None,
    groups: Annotated[str | None, typer.Option(
        help="The two groups to compare, e.g. NoTL,LfD (default: the studies' two).")] = None,
    draws: Annotated[int, typer.Option(help=f"Designs drawn per n (at most {MAX_DRAWS:,} "
                                       "without --allow-large).")] = 1000,
    alpha: Annotated[str, typer.Option(help="Significance levels, e.g. 0.05,0.01 (all from "
                                       "the same designs).")] = "0.05",
    seed: Annotated[int, typer.Option(help="Seed of the draws.")] = 0,
    workers: Annotated[int | None, typer.Option(
        help="Worker processes of the local cluster that simulates the pool.")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="Address of a running dask scheduler for simulating the pool.")] = None,
    allow_large: Annotated[bool, typer.Option(help=_ALLOW_LARGE)] = False,
) -> None:
    """Simulation-based power analysis: draw many designs of n per group from a pool of
    simulated participants and run the report's tests on each. Rerunning resumes the pool.

    Example: simstudy power --preset thesis-followup --per-group 16 --seeds 0-1
    --n 4,6,8,12,16 --out power/
    """
    _guarded(_power, out, n, preset, per_group, seeds, backend, pool_from, groups, draws,
             alpha, seed, workers, scheduler, allow_large)


def _floats(text: str, what: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        shown = repr(text) if len(text) <= 80 else repr(text[:80] + "...")
        raise SimStudyError(f"{what} must be numbers separated by commas, got {shown}") from None


def _power(out: Path, n: str, preset: str | None, per_group: int | None, seeds: str,
           backend: str, pool_from: list[Path] | None, groups: str | None, draws: int,
           alpha: str, seed: int, workers: int | None, scheduler: str | None,
           allow_large: bool = False) -> None:
    import time

    from hrcstats.power import check_power_settings, pool_from_studies, power_analysis
    from simstudy.power import (
        POOL,
        check_simulated_power_folder,
        own_power_folder,
        write_simulated_power,
    )
    from simstudy.sweep import SweepGrid, groups_phrase, parse_ints

    ns = parse_ints(n, "--n")
    alphas = _floats(alpha, "--alpha")
    chosen = _names(groups) if groups is not None else None
    if (preset is None) == (not pool_from):
        raise SimStudyError("give either --preset (simulate the pool) or --pool-from (existing "
                            "study folders)")
    if seed < 0:
        raise SimStudyError(f"--seed must be a whole number >= 0, got {seed}")
    _cap("--draws", draws, MAX_DRAWS, "each design runs the robust ANOVA, about 10 ms: "
         f"{MAX_DRAWS:,} designs take about 20 minutes per n", allow_large)
    for size in ns:
        _cap("--n", size, MAX_N, "the robust ANOVA's matrices grow with the square of the "
             "designs' participants, and a pool is rarely larger than a few hundred",
             allow_large)
    check_power_settings(ns, draws, alphas)
    inputs = list(pool_from or ())
    check_simulated_power_folder(out, inputs)  # before any work
    start = time.perf_counter()
    if preset is not None:
        from simstudy.protocol import PRESETS

        if preset in PRESETS and chosen is None and len(PRESETS[preset].groups) != 2:
            g = PRESETS[preset].groups
            fix = ("choose them with --groups A,B" if len(g) > 2 else
                   "choose a preset with two groups (simstudy presets)")
            raise SimStudyError(f"preset {preset!r} has {groups_phrase(g)}; a power analysis "
                                f"compares two: {fix}")
        if preset in PRESETS and chosen is not None:
            unknown = [g for g in chosen if g not in PRESETS[preset].groups]
            if unknown or len(chosen) != 2:
                raise SimStudyError(f"--groups must name two of preset {preset!r}'s groups "
                                    f"{list(PRESETS[preset].groups)}, got {list(chosen)}")
        grid = SweepGrid(presets=(preset,), seeds=parse_ints(seeds, "--seeds"),
                         per_group=(per_group,), backends=(backend,))  # type: ignore[arg-type]
        _check_grid(grid, workers, allow_large)
        folder = own_power_folder(out)
        result = _run_sweep(grid, folder / POOL, workers, scheduler, retries=2)
        t = result.tasks
        if result.failed:
            why = t.loc[t["status"] == "failed", "error"].iloc[0]
            raise SimStudyError(f"{len(result.failed)} pool studies failed (the first: {why}); "
                                "fix the cause and rerun to resume")
        typer.echo(f"pool: {len(t)} studies ready after {time.perf_counter() - start:.1f} s")
        _print_cost(result)
        paths: list[Path] = [folder / POOL / "studies" / task.name for task in grid.tasks()]
    else:
        paths = inputs
    pool = pool_from_studies(paths, groups=chosen)
    typer.echo(f"pool: {pool.summary()}")
    t0 = time.perf_counter()
    result = power_analysis(pool, n_per_group=ns, draws=draws, alphas=alphas, seed=seed)
    written = write_simulated_power(result, out, inputs=inputs)
    typer.echo(f"{draws} designs per n for n = {', '.join(map(str, ns))} in "
               f"{time.perf_counter() - t0:.1f} s")
    for line in result.summary_lines():
        typer.echo(line)
    typer.echo(f"wrote {', '.join(p.name for p in written)} to {out}")


@app.command()
def evaluate(
    target: Annotated[Path, typer.Argument(help="A study folder (every participant's final "
                                           "agent, policies/<id>.npz) or one policy file.")],
    out: Annotated[Path, typer.Option(help="Folder to write the tables, evaluation.json and "
                                      "index.html into (new, empty, or an earlier evaluation).")],
    partner: Annotated[str, typer.Option(help="Simulated partner on the human's axis: expert, "
                                         "novice or median.")] = "expert",
    seed: Annotated[int, typer.Option(help="Seed; the same seed gives identical files.")] = 0,
    episodes: Annotated[int, typer.Option(help="Episodes per agent and noise level (at most "
                                          f"{MAX_EPISODES:,} without --allow-large).")] = 200,
    noise_cm: Annotated[str, typer.Option(help="Start-position noise levels in cm, "
                                          "comma-separated.")] = "0.5,1,2,3,4,5",
    backend: Annotated[str, typer.Option(help="Physics: kinematic (default) or "
                                         "mujoco.")] = "kinematic",
    allow_large: Annotated[bool, typer.Option(help=_ALLOW_LARGE)] = False,
) -> None:
    """Success rate and steps to the goal of trained agents under start-position noise.

    Example: simstudy evaluate sim-main/ --partner expert --seed 0 --episodes 200 --out eval/
    """
    _guarded(_evaluate, target, out, partner, seed, episodes, noise_cm, backend, allow_large)


def _evaluate(target: Path, out: Path, partner: str, seed: int, episodes: int, noise_cm: str,
              backend: str, allow_large: bool = False) -> None:
    from simstudy.evaluate import check_evaluation_folder, evaluate, write_evaluation

    _cap("--episodes", episodes, MAX_EPISODES, "the paper plays 200 per agent and noise "
         "level; every episode is a row of episodes.csv", allow_large)
    check_evaluation_folder(out, target)  # before any work
    levels = _floats(noise_cm, "--noise-cm")
    result = evaluate(target, partner=partner, seed=seed, episodes=episodes, noise_cm=levels,
                      backend=backend)  # type: ignore[arg-type]
    typer.echo(f"wrote {write_evaluation(result, out)}")


@app.command()
def check(
    studies: Annotated[list[Path], typer.Argument(
        help="Simulated study folders of one preset, or folders of them (a simstudy sweep's "
             "folder or its studies/).")],
    against: Annotated[Path, typer.Option(help="The real study folder (any study folder "
                                          "hrcstats reads) with the preset's design.")],
    out: Annotated[Path, typer.Option(help="Output folder: check.csv, draws.csv, studies.csv, "
                                      "check.json, index.html.")],
    groups: Annotated[str | None, typer.Option(
        help="SIMULATED=REAL pairs, the reference first, e.g. NoTL=NoTL,LfD=TL (default: the "
             "designs' groups in order).")] = None,
    blocks: Annotated[int | None, typer.Option(
        help="Compare test blocks 1 to N only (default: all; the studies must have as "
             "many).")] = None,
    draws: Annotated[int, typer.Option(help="Simulated studies drawn at the real group sizes "
                                       f"(at most {MAX_DRAWS:,} without --allow-large).")] = 2000,
    seed: Annotated[int, typer.Option(help="Seed of the draws.")] = 0,
    level: Annotated[float, typer.Option(help="Central share counted as inside (0.9: the "
                                         "5th-95th percentiles).")] = 0.9,
    scheme: Annotated[str, typer.Option(help="study (a simulated study, then its "
                                        "participants; default) or pooled.")] = "study",
    allow_large: Annotated[bool, typer.Option(help=_ALLOW_LARGE)] = False,
) -> None:
    """Predictive check: where the real study's block medians, last-block difference and its
    Mann-Whitney p fall among simulated studies of its group sizes.

    Example: simstudy check sweep/ --against real_followup/ --out check/
    """
    _guarded(_check, studies, against, out, groups, blocks, draws, seed, level, scheme,
             allow_large)


def _check(studies: list[Path], against: Path, out: Path, groups: str | None,
           blocks: int | None, draws: int, seed: int, level: float, scheme: str,
           allow_large: bool) -> None:
    from simstudy.check import check_command

    _cap("--draws", draws, MAX_DRAWS, "every draw is a row per group and block of draws.csv",
         allow_large)
    result = check_command(studies, against, out, groups=groups, blocks=blocks, draws=draws,
                           seed=seed, level=level, scheme=scheme)
    for sentence in result.sentences:
        typer.echo(sentence)
    for note in result.notes:
        typer.echo(f"note: {note}")
    typer.echo(f"wrote check.csv, draws.csv, studies.csv, check.json and index.html to {out}")


@app.command()
def version() -> None:
    """Print the version of simstudy."""
    typer.echo(__version__)


def main() -> None:
    """Entry point of the ``simstudy`` console script."""
    app()


if __name__ == "__main__":
    main()
