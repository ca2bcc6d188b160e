"""The HTML report of a study: ``build_report(study)`` writes ``index.html``, tables and figures.

Modules: :mod:`~hrcstats.report.kinds` reads the report kinds in ``reports/`` and checks their
options (:mod:`~hrcstats.report.options`, one frozen dataclass per section);
:mod:`~hrcstats.report.inputs` prepares a study's shared tables once;
:mod:`~hrcstats.report.sections` computes each section (one module per family) as the plain
views of :mod:`~hrcstats.report.views`, with figures from :mod:`~hrcstats.report.figures`;
:mod:`~hrcstats.report.context` assembles them; :mod:`~hrcstats.report.formatting` prints
numbers in APA style and :mod:`~hrcstats.report.render` renders the templates and writes the
report folder atomically.
"""

from hrcstats.report.context import build_context
from hrcstats.report.kinds import (
    SECTION_IDS,
    KindError,
    ReportKind,
    available_kinds,
    check_kind_for_study,
    load_kind,
)
from hrcstats.report.options import OptionError
from hrcstats.report.render import (
    ReportError,
    TemplateSandbox,
    build_report,
    render_report,
    write_report,
)
from hrcstats.report.views import Cell, FigureView, ReportContext, Section, TableView

__all__ = [
    "SECTION_IDS",
    "Cell",
    "FigureView",
    "KindError",
    "OptionError",
    "ReportContext",
    "ReportError",
    "ReportKind",
    "Section",
    "TableView",
    "TemplateSandbox",
    "available_kinds",
    "build_context",
    "build_report",
    "check_kind_for_study",
    "load_kind",
    "render_report",
    "write_report",
]
