"""The section builders of the report, one module per family.

- :mod:`~hrcstats.report.sections.study`: ``overview``, ``participants``, ``data_notes``
- :mod:`~hrcstats.report.sections.games`: ``interaction_time``, ``learning_curves``,
  ``distance``, ``heatmaps``
- :mod:`~hrcstats.report.sections.agents`: ``agents``
- :mod:`~hrcstats.report.sections.questionnaires`: ``personality``, ``attitudes``,
  ``collaboration``, ``judgement_of_control``
- :mod:`~hrcstats.report.sections.tests`: ``normality``, ``mann_whitney``, ``robust_anova``,
  ``mixed_model``
- :mod:`~hrcstats.report.sections.comparison`: ``comparison``

A builder takes the :class:`~hrcstats.report.inputs.ReportRun`, the section's options (the
frozen dataclass of :data:`hrcstats.report.options.SECTION_OPTIONS`) and its title ("" for the
default) and returns a :class:`~hrcstats.report.views.Section`. When a section's data are
absent the section carries a one-line ``note`` instead of content; when a test cannot be
computed for the design, it says why and what would work.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hrcstats.report.inputs import ReportRun
from hrcstats.report.sections import agents, comparison, games, questionnaires, study, tests
from hrcstats.report.views import Section

__all__ = ["SECTION_BUILDERS", "Builder"]

Builder = Callable[[ReportRun, Any, str], Section]
"""``builder(run, options, title) -> Section``."""

SECTION_BUILDERS: dict[str, Builder] = {
    "overview": study.overview,
    "participants": study.participants,
    "personality": questionnaires.personality,
    "attitudes": questionnaires.attitudes,
    "interaction_time": games.interaction_time,
    "learning_curves": games.learning_curves,
    "distance": games.distance,
    "heatmaps": games.heatmaps,
    "agents": agents.agents,
    "normality": tests.normality_section,
    "mann_whitney": tests.mann_whitney_section,
    "robust_anova": tests.robust_anova_section,
    "mixed_model": tests.mixed_model_section,
    "judgement_of_control": questionnaires.judgement_of_control,
    "collaboration": questionnaires.collaboration,
    "comparison": comparison.comparison,
    "data_notes": study.data_notes,
}
"""Section id -> builder, in the order of :data:`hrcstats.report.options.SECTION_OPTIONS`."""
