"""The ``hrcstats score`` command (registered on the main typer app by :func:`register`).

Kept in its own module so that ``cli.py`` only has to call ``register(app)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import pandas as pd
import typer

from hrcstats.errors import HrcStatsError
from hrcstats.outputs import OutputError, check_output_file, write_csv

__all__ = ["register", "score"]


def _check_outputs(file: Path, out: Path | None, reliability: Path | None) -> None:
    """Refuse, before the work, output files that are folders, the export itself, or one
    file given twice."""
    targets = {option: check_output_file(path, inputs=(file,))
               for option, path in (("--out", out), ("--reliability", reliability))
               if path is not None}
    if len(targets) == 2 and targets["--out"].resolve() == targets["--reliability"].resolve():
        raise OutputError(f"--out and --reliability name the same file {targets['--out']}; "
                          "give two files")


def _pairs(values: list[str] | None, option: str, sep: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for v in values or []:
        key, found, value = v.partition(sep)
        if not found or not key or not value:
            raise typer.BadParameter(f"{v!r} is not KEY{sep}VALUE", param_hint=option)
        out[key] = value
    return out


# ---- hrcstats score ---------------------------------------------------------------------------
def _reliability_lines(table: pd.DataFrame) -> list[str]:
    """One line per item-based subscale: Cronbach's alpha with its interval, McDonald's omega,
    n, k and the published value (the full table: ``--reliability FILE``)."""
    lines = []
    for r in table.itertuples():
        occasion = f" ({r.occasion})" if getattr(r, "occasion", "") else ""
        parts = [f"alpha {_num(r.alpha)} [{_num(r.alpha_ci_low)}, {_num(r.alpha_ci_high)}]",
                 f"omega {_num(r.omega)}", f"n {r.n}, {r.k} items"]
        if getattr(r, "published", ""):
            parts.append(f"published {r.published}")
        lines.append(f"{r.instrument} {r.subscale}{occasion}: " + "; ".join(parts))
    return lines


def _num(value: object) -> str:
    v = pd.to_numeric(pd.Series([value]), errors="coerce").iloc[0]
    return "-" if pd.isna(v) else f"{float(v):.2f}"


def score(
    file: Annotated[Path, typer.Argument(help="Survey export (CSV, TSV or XLSX).")],
    instrument: Annotated[list[str] | None, typer.Option(
        "--instrument", "-i",
        help="Instrument id (ipip50, pvq21, gaais, ...) or instrument file; repeat for more. "
             "Default: the form's instruments.")] = None,
    form: Annotated[str | None, typer.Option(
        "--form", "-f",
        help="The form the export comes from (thesis-q1, thesis-joc, thesis-q2, or a form "
             "file): instruments, participant column, occasion and coding in one step. Default: "
             "detected from the headers when no --instrument is given.")] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Write the scores CSV to this file (default: standard output); "
        "cells a spreadsheet would run as formulas start with a quote.")] = None,
    strict: Annotated[bool, typer.Option(
        help="Treat every problem found in the export as an error (exit code 1).")] = False,
    dialect: Annotated[str, typer.Option(
        "--dialect", "--format",
        help="Export dialect: auto, google-forms, qualtrics, qualtrics-legacy, limesurvey, "
             "sosci, redcap, wide, long, or one added with "
             "hrcstats.sources.surveys.register_dialect.")] = "auto",
    encoding: Annotated[str | None, typer.Option(
        help="Force the text encoding (default: detect UTF-8, UTF-16, cp1253).")] = None,
    delimiter: Annotated[str | None, typer.Option(
        help="Force the field separator: ',', ';', '|' or a tab ('\\t' or 'tab'; default: "
             "sniffed).")] = None,
    sheet: Annotated[str | None, typer.Option(help="XLSX sheet to read.")] = None,
    participant_column: Annotated[str | None, typer.Option(
        help="Column of the participant codes (default: detected).")] = None,
    occasion: Annotated[str, typer.Option(
        help="Occasion of every response in the file (pre, post, a block label).")] = "",
    occasion_column: Annotated[str | None, typer.Option(
        help="Column holding each row's occasion.")] = None,
    map_column: Annotated[list[str] | None, typer.Option(
        "--map", help="Map a column to an item: 'COLUMN=instrument:item'; repeatable.")] = None,
    coding: Annotated[list[str] | None, typer.Option(
        help="Numeric coding of a scale whose direction varies: 'pvq21=ess'; repeatable.")
    ] = None,
    optional: Annotated[list[str] | None, typer.Option(
        help="Optional subscale to add: 'ipip50:N', 'gaais:thesis_difference'; repeatable.")
    ] = None,
    method: Annotated[str, typer.Option(
        help="instrument (default), mean or sum.")] = "instrument",
    duplicates: Annotated[str, typer.Option(
        help="A participant answering twice: keep the last (default) or first response, or "
             "'error'. Always reported.")] = "last",
    exclude_failed_attention: Annotated[bool, typer.Option(
        help="Leave scores empty for participants who fail an attention check.")] = False,
    reliability: Annotated[Path | None, typer.Option(
        help="Also write the reliability table (alpha, omega, published) to this CSV.")
    ] = None,
) -> None:
    """Score a questionnaire export: one row per participant, one column per subscale.

    Every problem found (duplicates, out-of-range answers, unanswered items, failed attention
    checks ...) is listed on standard error. Examples:
    hrcstats score q1.csv --form thesis-q1 --out scores.csv;
    hrcstats score export.csv -i ipip50 -i gaais --coding pvq21=ess
    """
    from hrcstats.scoring import SurveyError, score_survey

    try:
        _check_outputs(file, out, reliability)
        result = score_survey(
            file, tuple(instrument or ()), form=form,
            dialect=dialect, encoding=encoding,
            delimiter=delimiter, sheet=sheet, participant_column=participant_column,
            occasion=occasion, occasion_column=occasion_column,
            columns=_pairs(map_column, "--map", "="), coding=_pairs(coding, "--coding", "="),
            optional=tuple(optional or ()), method=method,  # type: ignore[arg-type]
            duplicates=duplicates,  # type: ignore[arg-type]
            exclude_failed_attention=exclude_failed_attention, strict=strict,
        )
        text = result.to_csv(out)
        if reliability is not None:
            write_csv(result.reliability, reliability, index=False)
    except SurveyError as e:
        for p in e.problems:
            typer.echo(f"problem: {p.message}", err=True)
        typer.echo(f"error: {len(e.problems)} problem(s) in {file.name} (--strict)", err=True)
        raise typer.Exit(code=1) from None
    except HrcStatsError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(code=1) from None
    for note in result.notes:
        typer.echo(f"note: {note}", err=True)
    for line in _reliability_lines(result.reliability):
        typer.echo(f"reliability: {line}", err=True)
    for p in result.problems:
        typer.echo(f"problem: {p.message}", err=True)
    if out is None:
        typer.echo(text, nl=False)
    else:
        typer.echo(f"wrote {out} ({len(result.wide())} rows, {len(result.problems)} problem(s))",
                   err=True)


def register(app: typer.Typer) -> None:
    """Add the ``score`` command to ``app``."""
    app.command("score")(score)
# ---- end of hrcstats score --------------------------------------------------------------------
