"""Linear mixed model of a between x within design with a random intercept per subject.

The model HRC reviewers ask for beside the robust mixed ANOVA: ``dv ~ between * within +
(1 | subject)`` fitted by (restricted) maximum likelihood with statsmodels' ``MixedLM``, the
estimates equal to ``lme4::lmer`` on the same data (``tests/reference/stats/lmm_lme4.R``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from hrcstats.columns import COEFFICIENT_COLUMNS, RESULT_COLUMNS, VARIANCE_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.stats._design import factor_codes, numeric_values, require_columns

__all__ = ["MixedModelResult", "linear_mixed_model"]

@dataclass(frozen=True, slots=True)
class MixedModelResult:
    """Result of :func:`linear_mixed_model`.

    Attributes
    ----------
    effects
        One row per effect (between, within, interaction): the
        :data:`~hrcstats.columns.RESULT_COLUMNS` with ``statistic`` the type 3 Wald
        chi-square (sum-to-zero coding), ``df1`` its degrees of freedom, ``df2`` NaN,
        ``p_value`` from the chi-square distribution, ``n`` the number of observations.
    coefficients
        :data:`~hrcstats.columns.COEFFICIENT_COLUMNS`: one row per fixed-effect coefficient in
        treatment coding (the first level of each factor is the reference): ``source``
        (``"Intercept"``, ``"group[TL]"``, ``"block[2]"``, ``"group[TL]:block[2]"``, ...),
        ``estimate``, ``std_error``,
        ``statistic`` (Wald z = estimate / std_error), ``p_value`` (two-sided, normal),
        ``ci_low`` / ``ci_high`` (the Wald interval at ``confidence``, lme4's
        ``confint(fit, method = "Wald")``) and ``n``.
    variance
        :data:`~hrcstats.columns.VARIANCE_COLUMNS`: ``component`` (the subject column's name
        for the random intercept, ``"residual"``), ``variance`` and ``std``.
    log_likelihood
        The maximised log-likelihood (restricted when ``reml``), as lme4's ``logLik``.
    reml
        True for a REML fit, False for maximum likelihood.
    n_subjects
        Number of subjects.
    singular
        True when the random-intercept variance is estimated at zero (lme4's "boundary
        (singular) fit"): the model then equals an ordinary regression.
    r2_marginal, r2_conditional
        Nakagawa's R^2 (``performance::r2_nakagawa``): the share of the variance explained by
        the fixed effects, and by the fixed effects and the participants' intercepts together,
        var_f / (var_f + tau^2 + sigma^2) and (var_f + tau^2) / (var_f + tau^2 + sigma^2), with
        var_f the variance (divisor n - 1) of the fitted fixed part X b.
    confidence
        Confidence level of the coefficients' Wald intervals.
    """

    effects: pd.DataFrame
    coefficients: pd.DataFrame
    variance: pd.DataFrame
    log_likelihood: float
    reml: bool
    n_subjects: int
    singular: bool
    r2_marginal: float
    r2_conditional: float
    confidence: float

    def to_frame(self) -> pd.DataFrame:
        """The tidy effects table."""
        return self.effects


def _design_matrix(
    a: np.ndarray, b: np.ndarray, a_levels: list[Any], b_levels: list[Any], between: str,
    within: str, coding: str,
) -> tuple[np.ndarray, list[str], list[str]]:
    """The fixed-effects design ``1 + A + B + A:B``; returns (X, column names, their terms)."""

    def contrasts(codes: np.ndarray, n_levels: int) -> np.ndarray:
        if coding == "treatment":
            return np.eye(n_levels)[codes][:, 1:]
        c = np.vstack([np.eye(n_levels - 1), -np.ones(n_levels - 1)])  # R's contr.sum
        return c[codes]

    ca, cb = contrasts(a, len(a_levels)), contrasts(b, len(b_levels))
    names_a = [f"{between}[{lv}]" for lv in a_levels[1:]]
    names_b = [f"{within}[{lv}]" for lv in b_levels[1:]]
    inter = np.einsum("ni,nj->nij", ca, cb).reshape(len(a), -1)
    columns = [np.ones((len(a), 1)), ca, cb, inter]
    names = ["Intercept", *names_a, *names_b, *[f"{x}:{y}" for x in names_a for y in names_b]]
    terms = ["Intercept", *[between] * len(names_a), *[within] * len(names_b),
             *[f"{between}:{within}"] * (len(names_a) * len(names_b))]
    return np.hstack(columns), names, terms


def linear_mixed_model(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    within: str,
    subject: str,
    reml: bool = True,
    between_order: Sequence[Any] = (),
    within_order: Sequence[Any] = (),
    confidence: float = 0.95,
) -> MixedModelResult:
    """Linear mixed model ``dv ~ between * within + (1 | subject)``.

    Parameters
    ----------
    data
        Long format: one row per observation (for the study's blocks: one row per participant
        and block). Rows whose ``dv`` is missing are left out; subjects may have unequal
        numbers of rows.
    dv
        The dependent variable (for example ``mean_score`` or ``mean_normalized_distance`` of
        :func:`hrcstats.measures.block_measures`).
    between, within, subject
        Column names: the between-subjects factor, the within-subjects factor (both treated as
        categorical) and the subject, which gets a random intercept.
    reml
        Restricted maximum likelihood (default, lme4's ``REML = TRUE``) or maximum likelihood.
    between_order, within_order
        Level orders (default: categorical order, else sorted); the first level is the
        reference of the treatment-coded coefficients.
    confidence
        Confidence level of the coefficients' Wald intervals (0.95, as lme4's ``confint``).

    Returns
    -------
    MixedModelResult
        ``effects`` (type 3 Wald chi-square tests), ``coefficients`` (treatment coding, with
        Wald intervals), ``variance`` (random intercept and residual variance) and Nakagawa's
        marginal and conditional R^2.

    Raises
    ------
    DesignError
        A column is missing or not numeric, a factor has fewer than two levels, there are
        fewer than three subjects, the fixed effects are not estimable (a between x within
        cell without data), or the fit does not converge.

    See Also
    --------
    robust_mixed_anova : the robust (trimmed means) mixed ANOVA.
    mixed_anova : the classical type 3 mixed ANOVA.

    Notes
    -----
    The model is ``y_ij = x_ij' beta + u_i + e_ij`` with ``u_i ~ N(0, tau^2)`` per subject
    and ``e_ij ~ N(0, sigma^2)``, all independent. Its assumptions: observations of one
    subject are correlated only through the shared intercept (compound symmetry: every pair of
    blocks is equally correlated, which learning curves may violate), residuals are normal
    with one variance in every group and block, and missing observations are missing at
    random. Fitted by statsmodels' ``MixedLM`` (BFGS); the standard errors are lme4's,
    ``sigma^2 (X' V^-1 X)^-1`` at the estimated variances. Checked against ``lme4::lmer``:
    coefficients, standard errors, variance components, log-likelihood and Wald tests agree to
    1e-6, balanced or not.

    ``coefficients`` use treatment coding as R does by default. The ``effects`` rows are
    type 3 Wald chi-square tests of the model reparametrised to sum-to-zero coding
    (``contr.sum``, as ``car::Anova(type = 3)`` requires): ``chi2 = b' V^-1 b`` over the
    effect's coefficients. lme4 prints no p-values; the z and chi-square p-values here ignore
    the uncertainty of the variance components and are anti-conservative with few subjects
    (Satterthwaite or Kenward-Roger denominator degrees of freedom, as in lmerTest, are not
    computed); so are the Wald intervals, estimate -/+ z_(1 - alpha/2) SE, which equal lme4's
    ``confint(fit, method = "Wald")`` (its profile intervals are not computed).

    The R^2 of Nakagawa, Johnson & Schielzeth (2017) equal ``performance::r2_nakagawa`` for
    this random-intercept model, computed from the variance components of the fit (REML or
    ML, as ``reml``). Like the variance components, they are point estimates without
    intervals.

    References
    ----------
    Bates, D., Maechler, M., Bolker, B. & Walker, S. (2015). Fitting linear mixed-effects
    models using lme4. Journal of Statistical Software, 67(1), 1-48.
    Nakagawa, S., Johnson, P. C. D. & Schielzeth, H. (2017). The coefficient of determination
    R^2 and intra-class correlation coefficient from generalized linear mixed-effects models
    revisited and expanded. Journal of the Royal Society Interface, 14(134), 20170213.

    Examples
    --------
    >>> from hrcstats import load_study
    >>> from hrcstats.datasets import example_study_path
    >>> from hrcstats.measures import block_measures
    >>> from hrcstats.stats import linear_mixed_model
    >>> blocks = block_measures(load_study(example_study_path()).games.query("phase == 'test'"))
    >>> res = linear_mixed_model(blocks, dv="mean_score", between="group", within="block",
    ...                          subject="participant")
    >>> res.effects["source"].tolist()
    ['group', 'block', 'group:block']
    >>> res.variance["component"].tolist()
    ['participant', 'residual']
    """
    require_columns(data, {"dv": dv, "between": between, "within": within, "subject": subject},
                    "linear_mixed_model")
    if not 0 < confidence < 1:
        raise DesignError(f"confidence must be between 0 and 1, got {confidence!r}")
    y_all = numeric_values(data, dv)
    keep = ~np.isnan(y_all)
    rows = data.loc[keep]
    y = y_all[keep]
    if len(rows) == 0:
        raise DesignError(f"dv={dv!r} has no non-missing values")
    a, a_levels = factor_codes(rows, between, "between", between_order)
    b, b_levels = factor_codes(rows, within, "within", within_order)
    s, s_levels = factor_codes(rows, subject, "subject")
    for role, column, levels in (("between", between, a_levels), ("within", within, b_levels)):
        if len(levels) < 2:
            raise DesignError(
                f"{role}={column!r} has {len(levels)} level ({levels}); the mixed model needs "
                "at least two"
            )
    groups_of_subject = pd.Series(a).groupby(s).nunique()
    if (groups_of_subject > 1).any():
        bad = s_levels[int(groups_of_subject.index[np.argmax(groups_of_subject > 1)])]
        raise DesignError(
            f"subject {bad!r} appears in more than one level of between={between!r}; a subject "
            "belongs to one group (give subjects of different groups different ids)"
        )
    if len(s_levels) < 3:
        raise DesignError(f"linear_mixed_model needs at least 3 subjects, got {len(s_levels)}")
    x, names, _ = _design_matrix(a, b, a_levels, b_levels, between, within, "treatment")
    if np.linalg.matrix_rank(x) < x.shape[1]:
        cells = pd.crosstab(pd.Categorical(a), pd.Categorical(b)).to_numpy()
        empty = np.argwhere(cells == 0)
        where = (f"the cell {between}={a_levels[empty[0][0]]!r}, {within}={b_levels[empty[0][1]]!r}"
                 " has no observations" if len(empty) else "the design matrix is rank deficient")
        raise DesignError(f"linear_mixed_model: the fixed effects are not estimable: {where}; "
                          "drop that level or fill in the data")
    if len(y) <= x.shape[1] + 1:
        raise DesignError(f"linear_mixed_model: {len(y)} observations cannot estimate "
                          f"{x.shape[1]} coefficients and two variances")
    beta, cov, tau2, sigma2, llf = _fit(y, x, s, reml)
    se = np.sqrt(np.diag(cov))
    z = beta / se
    q = stats.norm.ppf((1 + confidence) / 2)
    n = len(y)
    coefficients = pd.DataFrame({
        "source": names, "statistic": z, "df1": np.nan, "df2": np.nan,
        "p_value": 2 * stats.norm.sf(np.abs(z)), "effect_size": np.nan,
        "effect_size_kind": "", "ci_low": beta - q * se, "ci_high": beta + q * se, "n": n,
        "estimate": beta, "std_error": se,
    }, columns=list(COEFFICIENT_COLUMNS))
    # Type 3 Wald tests: the same fit in sum-to-zero coding (X_sum @ T = X_trt spans the same
    # space, so beta_sum = T @ beta and V_sum = T V T').
    x_sum, _, sum_terms = _design_matrix(a, b, a_levels, b_levels, between, within, "sum")
    t = np.linalg.lstsq(x_sum, x, rcond=None)[0]
    beta_sum, cov_sum = t @ beta, t @ cov @ t.T
    effect_rows = []
    for term in (between, within, f"{between}:{within}"):
        idx = [i for i, tm in enumerate(sum_terms) if tm == term]
        sub = beta_sum[idx]
        chi2 = float(sub @ np.linalg.solve(cov_sum[np.ix_(idx, idx)], sub))
        effect_rows.append({
            "source": term, "statistic": chi2, "df1": float(len(idx)), "df2": np.nan,
            "p_value": float(stats.chi2.sf(chi2, len(idx))), "effect_size": np.nan,
            "effect_size_kind": "", "ci_low": np.nan, "ci_high": np.nan, "n": n,
        })
    effects = pd.DataFrame(effect_rows, columns=list(RESULT_COLUMNS))
    variance = pd.DataFrame({"component": [subject, "residual"], "variance": [tau2, sigma2],
                             "std": [np.sqrt(tau2), np.sqrt(sigma2)]},
                            columns=list(VARIANCE_COLUMNS))
    fixed_variance = float(np.var(x @ beta, ddof=1))
    total = fixed_variance + tau2 + sigma2
    return MixedModelResult(effects=effects, coefficients=coefficients, variance=variance,
                            log_likelihood=llf, reml=reml,
                            n_subjects=len(s_levels), singular=tau2 <= 1e-10 * sigma2,
                            r2_marginal=fixed_variance / total,
                            r2_conditional=(fixed_variance + tau2) / total,
                            confidence=float(confidence))


def _fit(y: np.ndarray, x: np.ndarray, subjects: np.ndarray,
         reml: bool) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """Fit ``MixedLM``; returns the fixed effects, their covariance, the two variances and the
    log-likelihood.

    BFGS to a gradient norm of 1e-10 reaches lme4's optimum (variances within 4e-8 relative on
    the reference data); statsmodels' default L-BFGS stops earlier (5e-7) and can step onto the
    boundary, where the Hessian is singular.
    """
    from statsmodels.regression.mixed_linear_model import MixedLM
    from statsmodels.tools.sm_exceptions import ConvergenceWarning, SingularMatrixWarning

    model = MixedLM(y, x, groups=subjects)
    with warnings.catch_warnings():
        # the optimiser's trial steps may warn; the result is judged below
        for category in (ConvergenceWarning, SingularMatrixWarning, RuntimeWarning):
            warnings.simplefilter("ignore", category)
        try:
            fit = model.fit(reml=reml, method=["bfgs"], gtol=1e-10, maxiter=5000)
        except np.linalg.LinAlgError:
            fit = None
    if fit is None or not fit.converged or not np.isfinite(fit.llf):
        raise DesignError(
            "linear_mixed_model: the fit did not converge; the subjects' intercept variance is "
            "probably zero (a singular fit, where the model is an ordinary regression) or the "
            "dependent variable is constant. Use mixed_anova or robust_mixed_anova instead"
        )
    beta = np.asarray(fit.fe_params, dtype=float)
    tau2, sigma2 = float(np.asarray(fit.cov_re)[0, 0]), float(fit.scale)
    # cov(beta) = sigma^2 (X' V^-1 X)^-1 with V = I + (tau^2 / sigma^2) Z Z', as lme4's vcov();
    # MixedLM's cov_params() (the inverse of the full observed Hessian) differs from it when
    # subjects have unequal numbers of observations
    psi = tau2 / sigma2
    n_i = np.bincount(subjects).astype(float)
    sums = np.zeros((len(n_i), x.shape[1]))
    np.add.at(sums, subjects, x)
    xtvx = x.T @ x - (sums.T * (psi / (1.0 + psi * n_i))) @ sums
    cov = sigma2 * np.linalg.inv(xtvx)
    return beta, cov, tau2, sigma2, float(fit.llf)
