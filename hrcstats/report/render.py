"""Render a report context to HTML and write the report folder atomically.

The one jinja2 environment of the report lives here (:func:`environment`): templates come from
the report kind's folder first and from ``reports/_shared`` second (so
``"_shared/base.html.j2"`` is found by every kind), autoescaping is on for every template, an
undefined variable is an error, and numbers are printed by the filters of
:mod:`hrcstats.report.formatting`.

A report kind may come from anywhere (a lab's folder, a shared drive), so its templates are
data, never code: they render in an immutable sandbox (:class:`TemplateSandbox`), whose loader
reads only files inside the kind's folder and ``reports/_shared`` (every path resolved, symbolic
links included), and which refuses what could take unbounded time or memory.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from datetime import datetime
from functools import lru_cache
from pathlib import Path
from typing import Any

import jinja2
import jinja2.runtime
from jinja2.sandbox import ImmutableSandboxedEnvironment, SecurityError

from hrcstats.errors import HrcStatsError
from hrcstats.outputs import check_output_folder, replace_output, write_csv
from hrcstats.report.context import build_context
from hrcstats.report.figures import FIGURE_FORMATS
from hrcstats.report.formatting import FILTERS
from hrcstats.report.kinds import ReportKind, SectionSpec, check_kind_for_study, load_kind
from hrcstats.report.paste import docx_document, latex_document
from hrcstats.report.views import ReportContext
from hrcstats.resources import reports_dir
from hrcstats.study import Study, load_study

__all__ = ["WRITER", "ReportError", "TemplateSandbox", "build_report", "environment",
           "render_report", "write_report"]

CSV_FLOAT_FORMAT = "%.10g"
"""How floats are written to the CSV tables (fixed, so reruns are byte-identical)."""

WRITER = "hrcstats report"
"""The writer named in a report folder's marker (:mod:`hrcstats.outputs`)."""

_MAX_SIZE = 100_000
"""Longest text or list a template expression may build (characters or items)."""
_MAX_CALLS = 100_000
"""Macro calls one rendering may make (a recursive macro cannot run for ever)."""
_UNSAFE_FILTERS = ("center", "indent", "format", "slice", "wordwrap", "filesizeformat")
"""jinja2's filters that a report page does not need and that can build unbounded text."""
_UNUSED_GLOBALS = ("lipsum", "cycler", "joiner")


class ReportError(HrcStatsError, ValueError):
    """The report cannot be written (for example a template of the kind is invalid)."""


class _KindLoader(jinja2.BaseLoader):
    """Templates of a kind's folder, then of ``reports/_shared``; a name that resolves (through
    ``..`` or a symbolic link) outside those folders is refused."""

    def __init__(self, kind_folder: Path | None) -> None:
        shared = reports_dir() / "_shared"
        self.roots: list[tuple[Path, Path]] = [(shared.parent, shared.resolve())]
        if kind_folder is not None:
            self.roots.insert(0, (kind_folder, kind_folder.resolve()))

    def get_source(self, environment: jinja2.Environment, template: str
                   ) -> tuple[str, str, Callable[[], bool]]:
        pieces = jinja2.loaders.split_template_path(template)  # refuses ".."
        for root, allowed in self.roots:
            candidate = root.joinpath(*pieces)
            if not (candidate.exists() or candidate.is_symlink()):
                continue
            resolved = candidate.resolve()
            if not resolved.is_relative_to(allowed):
                if allowed.name == "_shared" and not pieces[0] == "_shared":
                    continue  # a kind's own template name, absent from the kind's folder
                raise SecurityError(
                    f"template {template!r} is {resolved}, outside the report kind's folder "
                    f"{allowed}; templates may only be files inside it (symbolic links leaving "
                    "it are refused)")
            if not resolved.is_file():
                continue
            try:
                source = resolved.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                raise jinja2.TemplateError(f"template {template!r} is not UTF-8 text") from None
            return source, str(resolved), _unchanged(resolved)
        raise jinja2.TemplateNotFound(template)


def _unchanged(path: Path) -> Callable[[], bool]:
    """Whether ``path`` is still the file it was (for jinja2's template cache)."""
    mtime = path.stat().st_mtime

    def check() -> bool:
        try:
            return path.stat().st_mtime == mtime
        except OSError:
            return False

    return check


class TemplateSandbox(ImmutableSandboxedEnvironment):
    """The jinja2 environment of report templates: an immutable sandbox.

    On top of jinja2's :class:`~jinja2.sandbox.ImmutableSandboxedEnvironment` (no access to
    ``__globals__``, ``__class__`` and the like, no changing of lists and dicts, ``range``
    limited to 100,000 items), a template may call only macros, blocks and ``loop`` helpers
    (not the methods of values: use the filters); ``*`` and ``**`` may not build texts, lists
    or numbers beyond :data:`_MAX_SIZE` items or digits, ``%`` may not format text, and a
    rendering makes at most :data:`_MAX_CALLS` macro calls. Each refusal is a
    :class:`jinja2.sandbox.SecurityError`.
    """

    intercepted_binops = frozenset({"*", "**", "%"})
    calls = 0
    """Macro calls of the current rendering (reset by :func:`render_report`)."""

    def is_safe_callable(self, obj: Any) -> bool:
        if isinstance(obj, jinja2.runtime.Macro | jinja2.runtime.BlockReference):
            return True
        owner = getattr(obj, "__self__", None)
        if isinstance(owner, jinja2.runtime.LoopContext):
            return True
        return any(obj is self.globals.get(name) for name in ("range", "dict", "namespace"))

    def call(self, context: jinja2.runtime.Context, obj: Any, /, *args: Any,
             **kwargs: Any) -> Any:
        if isinstance(obj, jinja2.runtime.Macro):
            self.calls += 1
            if self.calls > _MAX_CALLS:
                raise SecurityError(f"the template calls macros more than {_MAX_CALLS:,} times"
                                    " (a macro that calls itself without end?)")
        return super().call(context, obj, *args, **kwargs)

    def call_binop(self, context: jinja2.runtime.Context, operator: str, left: Any,
                   right: Any) -> Any:
        if operator == "%" and isinstance(left, str):
            raise SecurityError("text formatting with % is not available in report templates; "
                                "use the fmt_* filters")
        if operator == "*":
            for seq, times in ((left, right), (right, left)):
                if (isinstance(seq, str | list | tuple) and isinstance(times, int)
                        and len(seq) * times > _MAX_SIZE):
                    raise SecurityError(f"the template builds a text or list longer than "
                                        f"{_MAX_SIZE:,} (with *)")
        if (operator == "**" and isinstance(left, int) and isinstance(right, int)
                and abs(left) > 1 and right > 0
                and right * math.log10(abs(left)) > _MAX_SIZE):
            raise SecurityError(f"the template computes a number of more than {_MAX_SIZE:,} "
                                "digits (with **)")
        return super().call_binop(context, operator, left, right)


@lru_cache(maxsize=8)
def environment(kind_folder: Path | None = None) -> TemplateSandbox:
    """The jinja2 environment of the report templates.

    Parameters
    ----------
    kind_folder
        The report kind's folder, searched before ``reports/_shared``.
    """
    env = TemplateSandbox(
        loader=_KindLoader(kind_folder),
        autoescape=jinja2.select_autoescape(default=True, default_for_string=True),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    for name in _UNSAFE_FILTERS:
        del env.filters[name]
    for name in _UNUSED_GLOBALS:
        del env.globals[name]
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
    """The report page as one HTML string (figures embedded; no network access needed).

    Raises
    ------
    ReportError
        A template of the kind is missing, invalid, leaves the kind's folder, or does what the
        sandbox refuses (:class:`TemplateSandbox`); the message names the kind and the template.
    """
    env = environment(kind.folder)
    env.calls = 0
    try:
        return env.get_template(kind.template).render(report=context)
    except jinja2.TemplateError as e:
        where = getattr(e, "filename", None) or getattr(e, "name", None) or kind.template
        raise ReportError(f"report kind {kind.name!r}: template {where}: {e}") from None
    except (ArithmeticError, LookupError, TypeError, ValueError, AttributeError,
            RecursionError) as e:
        # an expression of the template that Python refuses (1 + "a", a range too large ...)
        raise ReportError(f"report kind {kind.name!r}: template {kind.template} (or one it "
                          f"includes) cannot be rendered: {type(e).__name__}: {e}") from None


def _write_csv(frame: Any, path: Path) -> None:
    write_csv(frame, path, index=False, float_format=CSV_FLOAT_FORMAT)


def write_report(context: ReportContext, kind: ReportKind, out_dir: str | os.PathLike[str],
                 *, inputs: Sequence[str | os.PathLike[str]] = ()) -> Path:
    """Write ``index.html``, ``tables/*.csv`` and ``figures/*`` into ``out_dir``.

    The report is written into a temporary folder beside ``out_dir`` and replaces an earlier
    report only when it is complete (:func:`hrcstats.outputs.replace_output`, writer
    :data:`WRITER`). A folder holding anything this command did not write, or one of
    ``inputs``, is never replaced. The CSV tables are spreadsheet-safe
    (:func:`hrcstats.outputs.write_csv`; read them back with :func:`hrcstats.outputs.read_csv`).

    Returns
    -------
    pathlib.Path
        The path of ``index.html``.

    Raises
    ------
    hrcstats.outputs.OutputError
        ``out_dir`` may not be written (see :func:`hrcstats.outputs.check_output_folder`),
        another command is writing it, or the disk refuses.
    """
    out = check_output_folder(out_dir, writer=WRITER, inputs=inputs)
    html = render_report(context, kind)
    with replace_output(out, writer=WRITER, inputs=inputs) as tmp:
        (tmp / "tables").mkdir()
        (tmp / "figures").mkdir()
        for name, frame in sorted(context.csv_tables.items()):
            if len(frame.columns):  # a test that could not run leaves no table, not a blank file
                _write_csv(frame, tmp / "tables" / f"{name}.csv")
        views = [t for s in context.sections for t in s.tables]
        title = f"{context.title}: {context.study_title}"
        (tmp / "tables" / "tables.tex").write_text(latex_document(views, title),
                                                   encoding="utf-8", newline="\n")
        (tmp / "tables" / "tables.docx").write_bytes(docx_document(views, title))
        for fig in context.figures:
            for fmt, data in (("svg", fig.svg), ("png", fig.png), ("pdf", fig.pdf)):
                if fmt in context.figure_formats:
                    (tmp / f"figures/{fig.name}.{fmt}").write_bytes(data)
        (tmp / "index.html").write_text(html, encoding="utf-8", newline="")
    return out / "index.html"


def build_report(
    study: Study | str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    kind: str | os.PathLike[str] = "thesis",
    compare: Study | str | os.PathLike[str] | None = None,
    generated_at: datetime | None = None,
    progress: Callable[[str], None] | None = None,
    figures: Sequence[str] = ("svg", "png"),
) -> Path:
    """Compute, render and write the report of a study.

    Parameters
    ----------
    study
        A loaded :class:`~hrcstats.study.Study` or the path of a study folder.
    out_dir
        The output folder (default ``STUDY/report``). An earlier report there is replaced only
        when the new one is complete; a folder holding anything else (or the study itself) is
        refused (:func:`hrcstats.outputs.check_output_folder`).
    kind
        A report kind: ``"thesis"`` (every section of the thesis's results chapter),
        ``"summary"``, or the path of a folder with a ``report.toml`` (a
        :class:`~pathlib.Path`, or a text with a path separator or a leading ``.``).
    compare
        A second study (or its folder) shown side by side in a comparison section.
    generated_at
        Printed in the report if given; by default no time is printed and reruns on the same
        study give byte-identical files.
    progress
        Called with a short message at each long step.
    figures
        The formats the figures are written in, of ``svg`` (text as text), ``png`` (300 dpi)
        and ``pdf`` (embedded TrueType fonts); the page embeds the SVG whatever is chosen.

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
    formats = tuple(dict.fromkeys(str(f).strip().lower() for f in figures))
    unknown = [f for f in formats if f not in FIGURE_FORMATS]
    if unknown or not formats:
        raise ReportError(f"figure formats {list(figures)}: choose from "
                          f"{', '.join(FIGURE_FORMATS)} (e.g. --figures pdf,svg,png)")
    say = progress or (lambda message: None)
    report_kind = load_kind(Path(kind) if not isinstance(kind, str) else kind)
    if not isinstance(study, Study):
        say("reading the study")
        study = load_study(study)
    if compare is not None and not isinstance(compare, Study):
        say("reading the study to compare")
        compare = load_study(compare)
    check_kind_for_study(report_kind, study, compare)
    target = Path(out_dir) if out_dir is not None else study.root / "report"
    inputs = [study.root, report_kind.folder, *([compare.root] if compare is not None else [])]
    check_output_folder(target, writer=WRITER, inputs=inputs)  # fail at once, before the work
    css_path = reports_dir() / "_shared" / "report.css"
    css = css_path.read_text(encoding="utf-8") if css_path.is_file() else ""
    context = build_context(study, report_kind, compare=compare, generated_at=generated_at,
                            css=css, progress=say, template_for=_template_chooser(report_kind),
                            figure_formats=formats)
    say("writing the report")
    return write_report(context, report_kind, target, inputs=inputs)
