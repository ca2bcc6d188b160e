"""The prepared inputs of one study: the tables several sections share, each computed once.

:class:`StudyInputs` wraps a loaded :class:`~hrcstats.study.Study` with its test games (with the
report kind's distance normalisation), the block measures of the participants and of the
reference teams, the block labels, the questionnaire scores and the scoring's own results
(:class:`hrcstats.scoring.StudySurveys`: per-file problems, reliabilities, instruments).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import pandas as pd

from hrcstats import plots
from hrcstats.instruments import Instrument
from hrcstats.measures import (
    DistanceNormalization,
    block_measures,
    interaction_time,
    normalized_distance,
)
from hrcstats.report.figures import FigureMaker
from hrcstats.report.options import ReportOptions
from hrcstats.scoring import StudySurveys
from hrcstats.study import Study

__all__ = ["NORMALIZATION_TEXT", "ReportRun", "StudyInputs"]

NORMALIZATION_TEXT: dict[str, str] = {
    "max_game": "distance \u00d7 duration / 30 s (the maximum game duration)",
    "block_max": "distance \u00d7 duration / longest game of the participant's block "
                 "(as the thesis's statistics script)",
    "run_max": "distance \u00d7 duration / longest game of the participant's test phase "
               "(as the thesis's plotting script)",
}
"""How the report describes each distance normalisation."""


class StudyInputs:
    """A study and the derived tables its sections share (each computed on first use).

    Parameters
    ----------
    study
        The loaded study.
    options
        The report-wide options of the kind.
    """

    def __init__(self, study: Study, options: ReportOptions) -> None:
        self.study = study
        self.design = study.design
        self.groups: tuple[str, ...] = study.groups or tuple(
            sorted(study.games["group"].unique())
        )
        self.colors = plots.group_colors(self.groups)
        self.normalization: DistanceNormalization = (
            options.distance_normalization or study.design.normalize_distance_by)
        self.participant_ids: tuple[str, ...] = tuple(p.id for p in study.participants)

    @property
    def normalization_text(self) -> str:
        """What a game's normalised distance is, in words."""
        return NORMALIZATION_TEXT[self.normalization]

    def _test(self, games: pd.DataFrame) -> pd.DataFrame:
        test = games[games["phase"] == "test"].copy()
        if len(test) and self.normalization != self.design.normalize_distance_by:
            test["normalized_distance"] = normalized_distance(
                test, by=self.normalization, max_game_s=self.design.max_game_s)
        return test

    @cached_property
    def test_games(self) -> pd.DataFrame:
        """The participants' test games."""
        return self._test(self.study.games)

    @cached_property
    def ref_test_games(self) -> pd.DataFrame:
        """The reference teams' test games."""
        return self._test(self.study.reference_games)

    @cached_property
    def blocks(self) -> pd.DataFrame:
        """:func:`~hrcstats.measures.block_measures` of the participants' test games."""
        return block_measures(self.test_games)

    @cached_property
    def ref_blocks(self) -> pd.DataFrame:
        """The same for the reference teams (``group`` is the team's id)."""
        return block_measures(self.ref_test_games)

    @cached_property
    def interaction(self) -> pd.DataFrame:
        """:func:`~hrcstats.measures.interaction_time` of the participants' test games."""
        return interaction_time(self.test_games)

    @cached_property
    def ref_interaction(self) -> pd.DataFrame:
        """The same for the reference teams."""
        return interaction_time(self.ref_test_games)

    @cached_property
    def block_labels(self) -> dict[int, str]:
        """``{block: label}`` of every test block played."""
        pairs = pd.concat([self.blocks, self.ref_blocks])[["block", "block_label"]]
        return dict(pairs.drop_duplicates("block").sort_values("block").itertuples(index=False))

    @property
    def first_block(self) -> int:
        return int(self.blocks["block"].min())

    @cached_property
    def last_block(self) -> int:
        """The last block that every participant completed."""
        return int(self.blocks.groupby("participant")["block"].max().min())

    def label(self, block: int) -> str:
        """A block's label (``"Baseline"``, ``"2"``, ...)."""
        return self.block_labels.get(block, str(block))

    @cached_property
    def surveys(self) -> StudySurveys | None:
        """The scoring's results of the study's surveys (the loader's own,
        :attr:`hrcstats.Study.survey_results`), or None when the study has no ``[[surveys]]``."""
        if not self.study.surveys:
            return None
        return self.study.survey_results

    @cached_property
    def instruments(self) -> dict[str, Instrument]:
        """The instruments the scoring used, by id."""
        found: dict[str, Instrument] = {}
        for res in self.surveys.results if self.surveys is not None else ():
            for inst_id, inst in res.instruments.items():
                found.setdefault(inst_id, inst)
        return found

    def instrument_scores(self, instrument: str) -> pd.DataFrame | None:
        """The study participants' scores of one instrument, or None when there are none."""
        scores = self.study.scores
        part = scores[(scores["instrument"] == instrument)
                      & scores["participant"].isin(self.participant_ids)]
        return part if len(part) else None

    def reliability(self, instrument: str) -> pd.DataFrame:
        """The scoring's reliability table of one instrument (one row per subscale, occasion
        and survey file; the ``file`` column names the file)."""
        table = self.surveys.reliability if self.surveys is not None else pd.DataFrame()
        if table.empty:
            return table
        return table[table["instrument"] == instrument].reset_index(drop=True)


@dataclass(frozen=True, slots=True)
class ReportRun:
    """What every section of one report run is given.

    Attributes
    ----------
    inputs
        The study's prepared inputs.
    figures
        The figure maker (it keeps the figure names unique across the report).
    compare
        The prepared inputs of the study to compare with (``--compare``), or None.
    """

    inputs: StudyInputs
    figures: FigureMaker
    compare: StudyInputs | None = None
