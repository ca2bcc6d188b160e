"""Build the report's context: every section of a report kind, computed for one study.

:func:`build_context` prepares the study's inputs once (:mod:`hrcstats.report.inputs`), runs the
section builders of :mod:`hrcstats.report.sections` with their options, and numbers the
sections, figures and tables. Nothing here writes files or renders HTML (see
:mod:`hrcstats.report.render`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from datetime import datetime
from typing import Any

from markupsafe import Markup

from hrcstats import __version__
from hrcstats.report.figures import FigureMaker
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.kinds import ReportKind, SectionSpec
from hrcstats.report.sections import SECTION_BUILDERS
from hrcstats.report.views import ReportContext, number_sections
from hrcstats.study import Study

__all__ = ["build_context"]

ProgressFn = Callable[[str], None]


def build_context(
    study: Study,
    kind: ReportKind,
    *,
    compare: Study | None = None,
    generated_at: datetime | None = None,
    css: str = "",
    progress: ProgressFn | None = None,
    template_for: Callable[[SectionSpec], str] | None = None,
    figure_formats: Sequence[str] = ("svg", "png"),
) -> ReportContext:
    """Compute every section of ``kind`` for ``study``.

    Parameters
    ----------
    study
        The loaded :class:`~hrcstats.study.Study`.
    kind
        The report kind (its sections and options).
    compare
        A second loaded study for the ``comparison`` section (added before ``data_notes``, or
        at the end, when the kind does not list it).
    generated_at
        A timestamp to print; None (the default) prints none, so reruns are byte-identical.
    css
        The stylesheet to embed.
    progress
        Called with a short message before each section (for a progress display).
    template_for
        Chooses the template of a section (set by :mod:`hrcstats.report.render`).

    Returns
    -------
    ReportContext
    """
    specs = list(kind.sections)
    if compare is not None and not any(s.id == "comparison" for s in specs):
        notes_at = next((i for i, s in enumerate(specs) if s.id == "data_notes"), len(specs))
        specs.insert(notes_at, kind.spec("comparison"))
    figures = FigureMaker(pdf="pdf" in figure_formats)
    run = ReportRun(StudyInputs(study, kind.options), figures,
                    StudyInputs(compare, kind.options) if compare is not None else None)
    sections = []
    for spec in specs:
        if progress is not None:
            progress(spec.title or spec.id.replace("_", " "))
        section = SECTION_BUILDERS[spec.id](run, spec.resolved_options(), spec.title)
        intro = (spec.intro,) if spec.intro else ()
        sections.append(replace(section, paragraphs=intro + tuple(section.paragraphs),
                                template=template_for(spec) if template_for is not None else ""))
    if progress is not None:
        progress("drawing the figures")
    sections = figures.render(sections)
    facts: tuple[tuple[str, Any], ...] = (
        ("Study", study.title or study.root.name),
        ("Folder", study.root.name),
        ("Report kind", kind.name),
        ("hrcstats", __version__),
    )
    if generated_at is not None:
        facts += (("Generated", generated_at.isoformat(timespec="seconds")),)
    return ReportContext(
        title=kind.title,
        study_title=study.title or study.root.name,
        description=kind.description,
        kind=kind.name,
        facts=facts,
        sections=number_sections(sections),
        version=__version__,
        generated_at=generated_at.isoformat(timespec="seconds") if generated_at else "",
        css=Markup(css),
        figure_formats=tuple(figure_formats),
    )
