"""Statistics: robust and parametric mixed ANOVA, linear mixed model, Mann-Whitney U, normality,
corrections, robust effect sizes.

Every public function takes a long DataFrame plus column names (``data, *, dv, between,
within, subject``) and returns a tidy DataFrame (columns from
:data:`hrcstats.columns.RESULT_COLUMNS`) or a frozen result dataclass with ``to_frame()``.
"""

from hrcstats.stats.effect_sizes import (
    AKP_CI_METHOD,
    akp_constant,
    akp_effect,
    robust_between_effects,
)
from hrcstats.stats.mixed_model import MixedModelResult, linear_mixed_model
from hrcstats.stats.multiple import adjust_pvalues
from hrcstats.stats.nonparametric import RepeatedSubjectsWarning, mann_whitney, normality
from hrcstats.stats.parametric import MixedAnovaResult, mixed_anova, pairwise_tests, welch_t_test
from hrcstats.stats.robust import (
    BootstrapTestResult,
    RobustAnovaResult,
    robust_mixed_anova,
    sppba,
    sppbb,
    sppbi,
)

__all__ = [
    "AKP_CI_METHOD",
    "BootstrapTestResult",
    "MixedAnovaResult",
    "MixedModelResult",
    "RepeatedSubjectsWarning",
    "RobustAnovaResult",
    "adjust_pvalues",
    "akp_constant",
    "akp_effect",
    "linear_mixed_model",
    "mann_whitney",
    "mixed_anova",
    "normality",
    "pairwise_tests",
    "robust_between_effects",
    "robust_mixed_anova",
    "sppba",
    "sppbb",
    "sppbi",
    "welch_t_test",
]
