"""Render a report context to HTML and write the report folder atomically.

The one jinja2 environment of the report lives here (:func:`environment`): templates come from
the report kind's folder first and from ``reports/`` second (so ``"_shared/base.html.j2"`` is
found by every kind), autoescaping is on for every template, an undefined variable is an error,
and numbers are printed by the filters of :mod:`hrcstats.report.formatting`.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from datetime import datetime
from functools import lru_cache
from pathlib import Path

import jinja2

from hrcstats.errors import HrcStatsError
from hrcstats.report.context import build_context
from hrcstats.report.formatting import FILTERS
from hrcstats.report.kinds import ReportKind, SectionSpec, load_kind
from hrcstats.report.views import ReportContext
from hrcstats.resources import reports_dir
from hrcstats.study import Study, load_study

__all__ = ["ReportError", "build_report", "environment", "render_report", "write_report"]

CSV_FLOAT_FORMAT = "%.10g"
"""How floats are written to the CSV tables (fixed, so reruns are byte-identical)."""


class ReportError(HrcStatsError, ValueError):
    """The report cannot be written (for example the output folder is not a report folder)."""


@lru_cache(maxsize=8)
def environment(kind_folder: Path | None = None) -> jinja2.Environment:
    """The jinja2 environment of the report templates.

    Parameters
    ----------
    kind_folder
        The report kind's folder, searched before ``reports/``.
    """
    search = [str(kind_folder)] if kind_folder is not None else []
    search.append(str(reports_dir()))
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(search),
        autoescape=jinja2.select_autoescape(default=True, default_for_string=True),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.filters.update(FILTERS)
    return env


def _template_chooser(kind: ReportKind) -> Callable[[SectionSpec], str]:
    def choose(spec: SectionSpec) -> str:
        if spec.template:
            return spec.template
        for name in (f"sections/{spec.id}.html.j2", f"_shared/sections/{spec.id}.html.j2"):
            if (kind.folder / name).is_file() or (reports_dir() / name).is_file():
                return name
        return "_shared/sections/generic.html.j2"

    return choose


def render_report(context: ReportContext, kind: ReportKind) -> str:
    """The report page as one HTML string (figures embedded; no network access needed)."""
    try:
        template = environment(kind.folder).get_template(kind.template)
        return template.render(report=context)
    except jinja2.TemplateError as e:
        where = getattr(e, "filename", None) or getattr(e, "name", None) or kind.template
        raise ReportError(f"report kind {kind.name!r}: template {where}: {e}") from None


def _write_csv(frame, path: Path) -> None:
    path.write_text(frame.to_csv(index=False, float_format=CSV_FLOAT_FORMAT, lineterminator="\n"),
                    encoding="utf-8", newline="")


def _check_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    out = Path(out_dir).absolute()
    if out.exists() and not out.is_dir():
        raise ReportError(f"{out} exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()) and not (out / "index.html").is_file():
        raise ReportError(
            f"{out} is not empty and holds no report (no index.html); refusing to replace it. "
            "Choose an empty or new folder with --out"
        )
    return out


def write_report(context: ReportContext, kind: ReportKind, out_dir: str | os.PathLike[str]) -> Path:
    """Write ``index.html``, ``tables/*.csv`` and ``figures/*`` into ``out_dir``.

    The report is first written into a temporary folder beside ``out_dir`` and only replaces an
    earlier report when it is complete; a folder that holds other files than a report is never
    replaced.

    Returns
    -------
    pathlib.Path
        The path of ``index.html``.
    """
    out = _check_out_dir(out_dir)
    html = render_report(context, kind)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        (tmp / "tables").mkdir()
        (tmp / "figures").mkdir()
        for name, frame in sorted(context.csv_tables.items()):
            _write_csv(frame, tmp / "tables" / f"{name}.csv")
        for fig in context.figures:
            (tmp / fig.svg_path).write_bytes(fig.svg)
            (tmp / fig.png_path).write_bytes(fig.png)
        (tmp / "index.html").write_text(html, encoding="utf-8", newline="")
        umask = os.umask(0)
        os.umask(umask)
        for path in (tmp, *tmp.rglob("*")):
            path.chmod((0o777 if path.is_dir() else 0o666) & ~umask)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            old.rmdir()
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out / "index.html"


def build_report(
    study: Study | str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    kind: str | os.PathLike[str] = "thesis",
    compare: Study | str | os.PathLike[str] | None = None,
    generated_at: datetime | None = None,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Compute, render and write the report of a study.

    Parameters
    ----------
    study
        A loaded :class:`~hrcstats.study.Study` or the path of a study folder.
    out_dir
        The output folder (default ``STUDY/report``). An earlier report there is replaced only
        when the new one is complete.
    kind
        A report kind: ``"thesis"`` (every section of the thesis's results chapter),
        ``"summary"``, or the path of a folder with a ``report.toml``.
    compare
        A second study (or its folder) shown side by side in a comparison section.
    generated_at
        Printed in the report if given; by default no time is printed and reruns on the same
        study give byte-identical files.
    progress
        Called with a short message at each long step.

    Returns
    -------
    pathlib.Path
        The path of ``index.html``.

    Examples
    --------
    >>> from hrcstats.datasets import example_study_path
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "report"
    >>> build_report(example_study_path(), out_dir=out).name
    'index.html'
    """
    say = progress or (lambda message: None)
    if not isinstance(study, Study):
        say("reading the study")
        study = load_study(study)
    if compare is not None and not isinstance(compare, Study):
        say("reading the study to compare")
        compare = load_study(compare)
    target = Path(out_dir) if out_dir is not None else study.root / "report"
    _check_out_dir(target)  # before the work, so a wrong --out fails at once
    report_kind = load_kind(Path(kind) if not isinstance(kind, str) else kind)
    css_path = reports_dir() / "_shared" / "report.css"
    css = css_path.read_text(encoding="utf-8") if css_path.is_file() else ""
    context = build_context(study, report_kind, compare=compare, generated_at=generated_at,
                            css=css, progress=say, template_for=_template_chooser(report_kind))
    say("writing the report")
    return write_report(context, report_kind, target)
