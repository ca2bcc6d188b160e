"""The ``hrcstats`` command line: a thin layer over the library.

Every command parses its options, calls one library function, and turns an
:class:`~hrcstats.errors.HrcStatsError` into one line on stderr and exit code 1.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated, cast

import pandas as pd
import typer

from hrcstats import __version__
from hrcstats.errors import HrcStatsError, StudyError
from hrcstats.measures import DistanceNormalization, block_measures, normalized_distance
from hrcstats.outputs import check_output_file, write_csv
from hrcstats.study import Study, collapse_notes, load_study

__all__ = ["app", "main"]

app = typer.Typer(
    help="Analyse human-robot co-learning studies. Example: hrcstats report my_study/",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


class Phase(StrEnum):
    test = "test"
    train = "train"
    all = "all"


StudyArg = Annotated[
    Path, typer.Argument(help="Study folder (the one containing study.toml).", show_default=False)
]
OutOption = Annotated[
    Path | None,
    typer.Option("--out", "-o", help="Write the CSV to this file instead of standard output "
                 "(cells a spreadsheet would run as formulas start with a quote)."),
]
PhaseOption = Annotated[Phase, typer.Option(help="Which games: test, train or all.")]


class Normalization(StrEnum):
    study = "study"
    max_game = "max_game"
    block_max = "block_max"
    run_max = "run_max"


NormalizeOption = Annotated[
    Normalization,
    typer.Option(
        "--normalize",
        help="Duration normalisation of the travelled distance: the study's setting (default), "
        "max_game (x duration / 30 s), or the original scripts' block_max (statistics) and "
        "run_max (plots).",
    ),
]


@contextmanager
def _user_errors() -> Iterator[None]:
    """Turn input errors into one line on stderr and exit code 1 (no traceback)."""
    try:
        yield
    except HrcStatsError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(code=1) from None
    except OSError as e:
        typer.echo(f"error: {e.filename or ''}: {e.strerror or e}", err=True)
        raise typer.Exit(code=1) from None


def _select_phase(table: pd.DataFrame, phase: Phase) -> pd.DataFrame:
    return table if phase is Phase.all else table[table["phase"] == phase.value]


def _study_inputs(study: Study) -> list[Path]:
    """What the table commands read: ``study.toml``, the teams' logs, the survey exports."""
    teams = (*study.participants, *study.references)
    return [study.root / "study.toml", *(team.source for team in teams),
            *(Path(str(entry["file"])) for entry in study.surveys)]


def _write_csv(table: pd.DataFrame, out: Path | None, inputs: Sequence[Path] = ()) -> None:
    """The table as spreadsheet-safe CSV (:func:`hrcstats.outputs.write_csv`) on standard
    output or, written completely or not at all, in the file ``out`` (never one of
    ``inputs``)."""
    if out is not None:
        check_output_file(out, inputs=inputs)
    write_csv(table, sys.stdout if out is None else out, index=False, float_format="%.10g")
    if out is not None:
        typer.echo(f"wrote {out} ({len(table)} rows)", err=True)


def _games(study: Study, phase: Phase, normalize: Normalization) -> pd.DataFrame:
    games = study.games
    if normalize is not Normalization.study:
        games = games.assign(normalized_distance=normalized_distance(
            games, by=cast(DistanceNormalization, normalize.value),
            max_game_s=study.design.max_game_s))
    return _select_phase(games, phase)


def _table_command(build: Callable[[pd.DataFrame], pd.DataFrame], study: Path, phase: Phase,
                   normalize: Normalization, out: Path | None) -> None:
    with _user_errors():
        # the questionnaires are not read: a bad survey export does not stop the game tables
        loaded = load_study(study, surveys="lazy")
        table = build(_games(loaded, phase, normalize))
        # the normalisation of the distance travels with the numbers
        used = (loaded.design.normalize_distance_by if normalize is Normalization.study
                else normalize.value)
        column = ("mean_normalized_distance" if "mean_normalized_distance" in table
                  else "normalized_distance")
        if column in table:
            table.insert(table.columns.get_loc(column) + 1, "distance_normalization", used)
        _write_csv(table, out, _study_inputs(loaded))


@app.command()
def validate(
    study: StudyArg,
    games_only: Annotated[bool, typer.Option(
        "--games", help="Check only study.toml and the game logs, not the questionnaires.")
    ] = False,
) -> None:
    """Check a study folder: study.toml, every participant's logs, the split of steps into games,
    and the questionnaire exports (unless --games).

    Exits 0 and prints a summary when the study is valid; otherwise lists every problem found
    and exits 1. Example: hrcstats validate my_study/
    """
    try:
        loaded = load_study(study, surveys="lazy" if games_only else "check")
    except StudyError as e:
        typer.echo(f"{study}: {len(e.problems)} problem(s) found", err=True)
        for problem in e.problems:
            typer.echo(f"  - {problem}", err=True)
        raise typer.Exit(code=1) from None
    except HrcStatsError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(code=1) from None
    typer.echo(loaded.summary())
    if loaded.notes:
        typer.echo(f"notes ({len(loaded.notes)}):")
        ids = [p.id for p in (*loaded.participants, *loaded.references)]
        for note in collapse_notes(loaded.notes, ids):
            typer.echo(f"  - {note}")
    typer.echo("valid")


@app.command()
def games(study: StudyArg, phase: PhaseOption = Phase.test,
          normalize: NormalizeOption = Normalization.study, out: OutOption = None) -> None:
    """Write the tidy games table (one row per game) as CSV.

    Example: hrcstats games my_study/ --phase all --out games.csv
    """
    _table_command(lambda g: g, study, phase, normalize, out)


@app.command()
def blocks(study: StudyArg, phase: PhaseOption = Phase.test,
           normalize: NormalizeOption = Normalization.study, out: OutOption = None) -> None:
    """Write one row per participant and block (wins, mean score, normalised distance, minutes).

    Example: hrcstats blocks my_study/ --out blocks.csv
    """
    _table_command(block_measures, study, phase, normalize, out)


@app.command()
def report(
    study: StudyArg,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output folder (default STUDY/report). An earlier "
                     "report there is replaced only when the new one is complete; a folder "
                     "holding anything else (or the study itself) is refused."),
    ] = None,
    kind: Annotated[
        str,
        typer.Option(help="Report kind: thesis (all of the results chapter), summary, or the "
                     "path of a folder of your own (a report.toml and templates), such as "
                     "./our_kind; a bare name is always a built-in kind."),
    ] = "thesis",
    compare: Annotated[
        Path | None,
        typer.Option(help="A second study folder to show side by side.", show_default=False),
    ] = None,
    figures: Annotated[
        str,
        typer.Option(help="Formats of the figure files, of svg (text stays text), png (300 "
                     "dpi) and pdf (embedded fonts), e.g. pdf,svg,png."),
    ] = "svg,png",
) -> None:
    """Write the HTML report of STUDY: index.html, tables/ (CSV, LaTeX, Word) and figures/.

    Example: hrcstats report my_study/ --compare other_study/
    """
    from rich.console import Console

    from hrcstats.report import build_report

    console = Console(stderr=True)
    with _user_errors(), console.status("building the report", spinner="dots") as status:
        def progress(message: str) -> None:
            status.update(f"report: {message}")

        path = build_report(study, out_dir=out, kind=kind, compare=compare, progress=progress,
                            figures=[f for f in figures.split(",") if f.strip()])
    typer.echo(f"wrote {path}")


def _rules(values: Sequence[str] | None, option: str) -> list[tuple[str, str]]:
    out = []
    for value in values or ():
        pattern, sep, group = value.rpartition("=")
        if not sep or not pattern.strip() or not group.strip():
            raise HrcStatsError(f"{option} {value!r}: give PATTERN=GROUP, e.g. "
                                "'*_no_TL_*=NoTL'")
        out.append((pattern.strip(), group.strip()))
    return out


@app.command()
def init(
    runs: Annotated[Path, typer.Argument(help="The folder holding the game runs (run folders "
                                         "with data/test_data.csv, or .mcap logs).")],
    out: Annotated[Path, typer.Option(help="The study folder to write study.toml into (run "
                                      "paths are written relative to it).")],
    group: Annotated[list[str] | None, typer.Option(
        "--group", help="PATTERN=GROUP: runs whose name matches the shell pattern go in GROUP; "
        "the first matching rule wins, so an override goes first. Repeatable.")] = None,
    groups_csv: Annotated[Path | None, typer.Option(
        help="A CSV with columns run and group (and id) that decides before the patterns.")
    ] = None,
    reference: Annotated[list[str] | None, typer.Option(
        help="Pattern of reference runs (the expert's), drawn beside the groups. Repeatable.")
    ] = None,
    include: Annotated[list[str] | None, typer.Option(
        help="Take only runs whose name matches this pattern. Repeatable.")] = None,
    exclude: Annotated[list[str] | None, typer.Option(
        help="Leave out runs whose name matches this pattern. Repeatable.")] = None,
    id_pattern: Annotated[str | None, typer.Option(
        help="Regular expression with a group (?P<id>...) for the participant id in a run's "
        "name (default: the lab's folder names, e.g. GXL in 70K_every10_uniform_200ms_GXL_"
        "LfD_TL_1).")] = None,
    games_per_block: Annotated[int, typer.Option(help="Test games per block.")] = 10,
    title: Annotated[str, typer.Option(help="The study's title (default: the folder's name).")
                     ] = "",
    order: Annotated[str | None, typer.Option(
        help="The design's group order, the reference (control) group first, e.g. NoTL,TL "
        "(default: the order of the --group rules).")] = None,
) -> None:
    """Write study.toml from a folder of runs, print every decision, then validate it.

    Example: hrcstats init games_info --out main --include '70K_*' --exclude '*expert*'
    --group '*_no_TL_*=NoTL' --group '*_LfD_TL_*=TL' --reference '*expert0.98we*'
    """
    from hrcstats.init_study import LAB_ID_PATTERN, init_study, write_init

    with _user_errors():
        if (out / "study.toml").exists():
            raise HrcStatsError(f"{out / 'study.toml'} exists; hrcstats init never replaces a "
                                "study.toml: remove it or give another --out")
        manifest, decisions, notes = init_study(
            runs, out, groups=_rules(group, "--group"), groups_csv=groups_csv,
            references=reference or (), include=include or (), exclude=exclude or (),
            id_pattern=id_pattern or LAB_ID_PATTERN, games_per_block=games_per_block,
            title=title, order=[g.strip() for g in order.split(",")] if order else ())
        typer.echo(f"{len(decisions)} runs ({manifest.source}):")
        width = max(len(d.id) for d in decisions)
        for d in decisions:
            what = d.group if d.role == "participant" else "reference"
            typer.echo(f"  {d.id:<{width}}  {what:<10} {d.test_games:>4} test games  "
                       f"{d.run}  ({d.rule})")
        typer.echo(f"groups: {', '.join(manifest.design.groups)}; test blocks: "
                   f"{', '.join(manifest.design.test_block_labels)}")
        for note in notes:
            typer.echo(f"note: {note}")
        path = write_init(manifest, out, decisions)
        try:
            loaded = load_study(out, surveys="lazy")
        except StudyError as e:
            path.unlink()
            typer.echo(f"the runs do not make a valid study ({len(e.problems)} problem(s)); "
                       f"{path} was not kept:", err=True)
            for problem in e.problems:
                typer.echo(f"  - {problem}", err=True)
            raise typer.Exit(code=1) from None
        except HrcStatsError:
            path.unlink()
            raise
    typer.echo(loaded.summary())
    typer.echo(f"wrote {path}; it validates (hrcstats validate {out} checks it again)")

MAX_POWER_DRAWS = 100_000
"""Most designs per n ``hrcstats power`` draws (each runs the robust ANOVA, about 10 ms)."""


def _numbers(text: str, option: str, kind: type[int] | type[float]) -> list:
    try:
        return [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        shown = repr(text) if len(text) <= 80 else repr(text[:80] + "...")
        what = "whole numbers" if kind is int else "numbers"
        raise HrcStatsError(f"{option} must be {what} separated by commas, got {shown}") from None


@app.command()
def power(
    studies: Annotated[list[Path], typer.Argument(
        help="Study folders, or folders holding study folders (a sweep's), with one design.",
        show_default=False)],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write power.csv, "
                                      "effects.csv, effect_sizes.csv, pool_tests.csv and the "
                                      "figure into (new, empty, or an earlier analysis).")],
    n: Annotated[str, typer.Option("--n", help="Participants per group of the designs, e.g. "
                                   "4,8,12,16.")],
    groups: Annotated[str | None, typer.Option(
        help="The two groups to compare, e.g. NoTL,TL (default: the studies' two).")] = None,
    draws: Annotated[int, typer.Option(help=f"Designs drawn per n (at most "
                                       f"{MAX_POWER_DRAWS:,}).")] = 1000,
    alpha: Annotated[str, typer.Option(help="Significance levels, e.g. 0.05,0.01 (all from "
                                       "the same designs).")] = "0.05",
    seed: Annotated[int, typer.Option(help="Seed of the draws; the same seed gives the same "
                                      "files.")] = 0,
) -> None:
    """Power of the report's tests (last-block Mann-Whitney U, robust mixed ANOVA) for designs
    of n participants per group, by drawing designs from the participants of finished studies:
    a pilot study, or simulated ones. See hrcstats.power for the method and its assumptions.

    Example: hrcstats power pilot/ --n 8,12,16 --out power/
    """
    from hrcstats.power import check_power_folder, pool_from_studies, power_analysis, write_power

    with _user_errors():
        ns = _numbers(n, "--n", int)
        alphas = _numbers(alpha, "--alpha", float)
        if draws > MAX_POWER_DRAWS:
            raise HrcStatsError(f"--draws {draws:,} is above {MAX_POWER_DRAWS:,}; each design "
                                "runs the robust ANOVA (about 10 ms)")
        chosen = None
        if groups is not None:
            chosen = [g.strip() for g in groups.split(",") if g.strip()]
        check_power_folder(out, studies)  # before any work
        pool = pool_from_studies(studies, groups=chosen)
        typer.echo(f"pool: {pool.summary()}")
        result = power_analysis(pool, n_per_group=ns, draws=draws, alphas=alphas, seed=seed)
        written = write_power(result, out, inputs=studies)
    for line in result.summary_lines():
        typer.echo(line)
    typer.echo(f"wrote {', '.join(p.name for p in written)} to {out}")


@app.command()
def version() -> None:
    """Print the version of hrcstats."""
    typer.echo(__version__)


# ---- questionnaires (issue 4): hrcstats score -------------------------------------------------
from hrcstats.cli_score import register as _register_score  # noqa: E402

_register_score(app)
# ---- end of questionnaires ------------------------------------------------------------------


def main() -> None:
    """Entry point of the ``hrcstats`` console script."""
    app()
