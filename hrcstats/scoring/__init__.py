"""Score questionnaires: answers to numbers, validation, subscale scores and reliability.

:func:`score_survey` runs small stages over one :class:`ItemMatrix` per instrument (a frozen
table of the answers, their values and an :class:`AnswerStatus` per cell):

1. read the export through its survey tool's dialect
   (:func:`hrcstats.sources.surveys.read_survey`; the tool's conventions are the dialect's),
2. match columns to items (explicit mapping, item id, or item text in either language),
3. who answered (:mod:`~hrcstats.scoring.checks`: participant codes, duplicates),
4. code the answers through the instrument's scale (:mod:`~hrcstats.scoring.coding`: labels in
   English or Greek, bare numbers, with the coding direction where the scale needs one),
5. check each matrix, one function per check (:mod:`~hrcstats.scoring.checks`: out-of-range
   and unknown answers, unanswered items, attention checks, screening rules), reporting every
   problem once, with row and column,
6. keyed scoring (:mod:`~hrcstats.scoring.keyed`: keys applied with the declared
   ``min + max - x``, the instrument's minimum-answered rule, sums prorated, derived scores),
7. reliability of every item-based subscale per occasion
   (:mod:`~hrcstats.scoring.consistency`: :func:`cronbach_alpha`, :func:`mcdonald_omega`)
   beside the published value.
"""

from hrcstats.scoring.checks import (
    check_answers,
    check_attention,
    check_duplicates,
    check_identical,
    check_missing,
    check_participant_ids,
    check_study_participants,
    screening_rule,
)
from hrcstats.scoring.coding import AnswerCoder, CodedColumn, code_answers
from hrcstats.scoring.consistency import (
    AlphaResult,
    OmegaResult,
    cronbach_alpha,
    mcdonald_omega,
    reliability,
)
from hrcstats.scoring.keyed import ScoreMethod, keyed, score_items
from hrcstats.scoring.matrix import AnswerStatus, ItemMatrix
from hrcstats.scoring.problems import ProblemKind, SurveyError, SurveyProblem
from hrcstats.scoring.results import SurveyScores
from hrcstats.scoring.study_surveys import StudySurveys, score_study_surveys
from hrcstats.scoring.survey import score_survey
from hrcstats.scoring.tables import (
    RESPONSE_COLUMNS,
    SCORE_COLUMNS,
    empty_responses,
    empty_scores,
)

__all__ = [
    "RESPONSE_COLUMNS",
    "SCORE_COLUMNS",
    "AlphaResult",
    "AnswerCoder",
    "AnswerStatus",
    "CodedColumn",
    "ItemMatrix",
    "OmegaResult",
    "ProblemKind",
    "ScoreMethod",
    "StudySurveys",
    "SurveyError",
    "SurveyProblem",
    "SurveyScores",
    "check_answers",
    "check_attention",
    "check_duplicates",
    "check_identical",
    "check_missing",
    "check_participant_ids",
    "check_study_participants",
    "code_answers",
    "cronbach_alpha",
    "empty_responses",
    "empty_scores",
    "keyed",
    "mcdonald_omega",
    "reliability",
    "score_items",
    "score_study_surveys",
    "score_survey",
    "screening_rule",
]
