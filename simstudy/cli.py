"""Command line of simstudy: ``simstudy run --preset NAME --out STUDY/``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from simstudy import __version__
from simstudy.errors import SimStudyError

app = typer.Typer(help="Simulate human-robot co-learning studies of the UR3 game.",
                  no_args_is_help=True, add_completion=False)


@app.callback()
def _root() -> None:
    """Simulate human-robot co-learning studies of the UR3 game."""


@app.command()
def run(
    out: Annotated[Path, typer.Option(help="Study folder to create (must not exist).")],
    preset: Annotated[str, typer.Option(help="smoke, thesis-main or thesis-followup.")] = "smoke",
    participants: Annotated[int | None, typer.Option(help="Number of participants "
                                                     "(default: the preset's).")] = None,
    seed: Annotated[int, typer.Option(help="Seed; the same seed gives the same folder.")] = 0,
    backend: Annotated[str | None, typer.Option(help="Physics: mujoco (default) or "
                                                "kinematic.")] = None,
) -> None:
    """Simulate a study and write its folder. Rerunning an interrupted command resumes it.

    Example: simstudy run --preset smoke --out smoke_study/
    """
    try:
        _run(out, preset, participants, seed, backend)
    except ModuleNotFoundError as e:
        if e.name not in _SIMULATION_EXTRA:
            raise
        typer.echo(f"error: simstudy needs {e.name}, which is not installed; install the "
                   "simulation extra: pip install 'hrcstats[sim]'", err=True)
        raise typer.Exit(code=1) from None


_SIMULATION_EXTRA = {"torch", "mujoco", "cmeel", "example_robot_data"}
"""Modules of the ``sim`` extra (imported only when a simulation runs)."""


def _run(out: Path, preset: str, participants: int | None, seed: int,
         backend: str | None) -> None:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from simstudy.protocol import preset as get_preset
    from simstudy.protocol import run_study

    try:
        if backend not in (None, "mujoco", "kinematic"):
            raise SimStudyError(f"--backend must be mujoco or kinematic, got {backend!r}")
        cfg = get_preset(preset, participants=participants, backend=backend)  # type: ignore[arg-type]
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn(
                "{task.completed}/{task.total}"), TimeElapsedColumn(), transient=False) as bar:
            task = bar.add_task(f"{cfg.name}: {cfg.participants} participants", total=None)

            def progress(label: str, done: int, total: int) -> None:
                bar.update(task, description=f"{cfg.name}: {label}", completed=done,
                           total=total)

            path = run_study(cfg, out, seed=seed, progress=progress)
    except SimStudyError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(code=1) from None
    typer.echo(f"wrote {path}")


@app.command()
def version() -> None:
    """Print the version of simstudy."""
    typer.echo(__version__)


def main() -> None:
    """Entry point of the ``simstudy`` console script."""
    app()


if __name__ == "__main__":
    main()
