"""Rank tests and normality checks: Mann-Whitney U with effect sizes, Shapiro-Wilk per cell."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from functools import lru_cache
from typing import Any, Literal

import numpy as np
import pandas as pd
from scipy import stats

from hrcstats.columns import RESULT_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.stats._design import factor_codes, numeric_values, require_columns

__all__ = ["Alternative", "MannWhitneyMethod", "mann_whitney", "normality"]

Alternative = Literal["two-sided", "less", "greater"]
"""Alternative hypothesis, for the first group relative to the second."""

MannWhitneyMethod = Literal["auto", "exact", "asymptotic"]
"""How the p-value of the Mann-Whitney test is computed.

``"auto"``
    as scipy (and the thesis): the exact distribution when there are no ties and at least one
    group has at most 8 values, otherwise the normal approximation with tie correction (and
    continuity correction unless ``continuity=False``). R's ``wilcox.test`` instead uses the
    exact distribution when both groups have fewer than 50 values and there are no ties; pass
    ``method="exact"`` to get R's choice for such data.
``"exact"``
    the exact null distribution of U (no ties allowed).
``"asymptotic"``
    the normal approximation with tie correction.
"""


def _two_groups(
    data: pd.DataFrame, dv: str, between: str, order: Sequence[Any], what: str
) -> tuple[np.ndarray, np.ndarray, list[Any]]:
    require_columns(data, {"dv": dv, "between": between}, what)
    values = numeric_values(data, dv)
    codes, levels = factor_codes(data, between, "between", order)
    if len(levels) != 2:
        raise DesignError(
            f"{what} compares two groups, but between={between!r} has {len(levels)} levels "
            f"{levels}; select two (e.g. data[data[{between!r}].isin([...])]) or pass order="
        )
    finite = ~np.isnan(values)
    x = values[(codes == 0) & finite]
    y = values[(codes == 1) & finite]
    for lv, arr in zip(levels, (x, y), strict=True):
        if arr.size == 0:
            raise DesignError(f"group {lv!r} of {between!r} has no non-missing {dv!r} values")
    return x, y, levels


@lru_cache(maxsize=256)
def _u_cdf(n1: int, n2: int) -> np.ndarray:
    """P(U <= u), u = 0..n1*n2, under the exact null distribution of the Mann-Whitney U.

    The counts are the coefficients of the Gaussian binomial coefficient
    prod_{i=1..n1} (1 - q^(n2+i)) / (1 - q^i).
    """
    size = n1 * n2 + 1
    poly = np.zeros(size + n1 + n2 + 1)
    poly[0] = 1.0
    for i in range(1, n1 + 1):
        shifted = np.zeros_like(poly)
        shifted[n2 + i :] = poly[: len(poly) - n2 - i]
        poly = poly - shifted
        for k in range(i, len(poly)):  # divide by (1 - q^i)
            poly[k] += poly[k - i]
    pmf = poly[:size]
    return np.cumsum(pmf) / pmf.sum()


def _hodges_lehmann(
    x: np.ndarray, y: np.ndarray, confidence: float, exact: bool, sigma_u: float,
    alternative: str,
) -> tuple[float, float, float]:
    """Median of the differences x_i - y_j and its order-statistic confidence interval."""
    diffs = np.sort(np.subtract.outer(x, y).ravel())
    estimate = float(np.median(diffs))
    n1, n2 = len(x), len(y)
    alpha = 1 - confidence
    tail = alpha / 2 if alternative == "two-sided" else alpha
    if exact:
        cdf = _u_cdf(n1, n2)
        # R's qwilcox: the smallest q with P(U <= q) >= tail (minus R's 10 eps fuzz)
        qu = int(np.flatnonzero(cdf >= tail - 10 * np.finfo(float).eps)[0])
    else:
        qu = int(np.floor(n1 * n2 / 2 - stats.norm.ppf(1 - tail) * sigma_u))
    qu = min(max(qu, 1), n1 * n2)
    ql = n1 * n2 - qu
    low = float(diffs[qu - 1]) if alternative != "less" else -np.inf
    high = float(diffs[ql]) if alternative != "greater" else np.inf
    return estimate, low, high


def _rank_biserial_interval(r: float, n1: int, n2: int, confidence: float,
                            alternative: str) -> tuple[float, float]:
    """The Fisher-z interval of the rank-biserial correlation (``effectsize::rank_biserial``)."""
    level = confidence if alternative == "two-sided" else 2 * confidence - 1
    half = stats.norm.ppf(1 - (1 - level) / 2) * np.sqrt((n1 + n2 + 1) / (3 * n1 * n2))
    with np.errstate(divide="ignore"):
        z = np.arctanh(r)
    low, high = float(np.tanh(z - half)), float(np.tanh(z + half))
    if alternative == "less":
        low = -1.0
    elif alternative == "greater":
        high = 1.0
    return low, high


class RepeatedSubjectsWarning(UserWarning):
    """A between-subjects test got several rows of one subject, which it counts as
    independent subjects."""


def _warn_repeated_subjects(data: pd.DataFrame, dv: str, subject: str | None,
                            test: str) -> None:
    if subject is None or subject not in data.columns or dv not in data.columns:
        return
    used = data.loc[data[dv].notna(), subject]
    counts = used.value_counts()
    repeated = counts[counts > 1]
    if len(repeated):
        warnings.warn(
            f"{test}: {len(used)} rows of {len(counts)} subjects ({subject!r}), e.g. "
            f"{repeated.index[0]!r} {int(repeated.iloc[0])} times; the test treats every row as "
            "an independent subject, which inflates its n and understates p. Aggregate to one "
            "row per subject first (e.g. one block, or each participant's mean), or pass "
            "subject=None if the rows are independent.",
            RepeatedSubjectsWarning, stacklevel=3)


def mann_whitney(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    alternative: Alternative = "two-sided",
    method: MannWhitneyMethod = "auto",
    continuity: bool = True,
    order: Sequence[Any] = (),
    confidence: float = 0.95,
    subject: str | None = "participant",
) -> pd.DataFrame:
    """Mann-Whitney U test (Wilcoxon rank-sum test) with effect sizes.

    Parameters
    ----------
    data
        One row per observation (e.g. per participant).
    dv
        The numeric column to compare; missing values are dropped.
    between
        The grouping column with exactly two levels.
    alternative
        ``"two-sided"``, ``"less"`` or ``"greater"``: the first group's values tend to be
        smaller (``"less"``) or larger (``"greater"``) than the second's.
    method
        ``"auto"`` (scipy's rule), ``"exact"`` or ``"asymptotic"``; see
        :data:`MannWhitneyMethod`.
    continuity
        Continuity correction of the normal approximation (default True, as scipy and R).
    order
        The two groups in the order to compare (default: categorical order, else sorted).
        The reported U is the first group's.
    confidence
        Confidence level of the Hodges-Lehmann interval and of the rank-biserial
        correlation's (one-sided for a one-sided ``alternative``, as R).
    subject
        The column that identifies a subject (default ``"participant"``, when ``data`` has
        it; None: no check). The test treats every row as an independent subject, so rows
        that repeat a subject (every block of every participant) give a
        :class:`RepeatedSubjectsWarning`: aggregate to one row per subject first.

    Returns
    -------
    pandas.DataFrame
        One row with the :data:`~hrcstats.columns.RESULT_COLUMNS` (``statistic`` = U of the
        first group, ``df1``/``df2`` NaN, ``effect_size`` = rank-biserial correlation, ``ci_low``
        /``ci_high`` its interval at ``confidence``, one-sided for a one-sided ``alternative``)
        and ``effect_size_ci_method`` (``"fisher_z"``), ``u_group``, ``method``,
        ``alternative``, ``z``, ``r`` (= Z / sqrt(N)), ``cles`` (common-language effect size
        P(X > Y) + P(X = Y) / 2), ``hodges_lehmann`` (median of all differences first -
        second) with its interval ``hl_ci_low, hl_ci_high`` at ``confidence``, ``n1, n2,
        median1, median2, mean_rank1, mean_rank2``.

    Raises
    ------
    DesignError
        ``between`` does not have exactly two levels, a group is empty, or the exact method is
        asked for with ties.

    Notes
    -----
    U and the p-value come from :func:`scipy.stats.mannwhitneyu` and equal R's
    ``wilcox.test(x, y, exact=, correct=)`` (W = U of x) for the same choice of method.
    Z is the tie-corrected normal deviate of U without continuity correction. The rank-biserial
    correlation is 2 U / (n1 n2) - 1 (positive when the first group tends to be larger, as
    pingouin 0.7's ``RBC``). Its interval is that of ``effectsize::rank_biserial``: normal on
    Fisher's z, tanh(atanh(r) -/+ z_(1 - alpha/2) sqrt((n1 + n2 + 1) / (3 n1 n2))), with the
    bound on the side of a one-sided ``alternative`` set to -1 or 1 (its z then at
    ``confidence``); r = -1 or 1 gives the degenerate interval [r, r], as effectsize. The
    Hodges-Lehmann confidence interval uses order
    statistics of the n1 n2 differences: with the exact method the critical value of the exact
    U distribution (identical to R's ``wilcox.test(conf.int=TRUE)``), otherwise the normal
    approximation (R then inverts the asymptotic test numerically and can differ slightly).

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.stats import mann_whitney
    >>> d = pd.DataFrame({"g": ["a"] * 4 + ["b"] * 4, "y": [1., 2, 3, 4, 5, 6, 7, 8]})
    >>> float(mann_whitney(d, dv="y", between="g").at[0, "statistic"])
    0.0
    """
    if alternative not in ("two-sided", "less", "greater"):
        raise DesignError(
            f"alternative must be 'two-sided', 'less' or 'greater', got {alternative!r}"
        )
    if method not in ("auto", "exact", "asymptotic"):
        raise DesignError(f"method must be 'auto', 'exact' or 'asymptotic', got {method!r}")
    if not 0 < confidence < 1:
        raise DesignError(f"confidence must be between 0 and 1, got {confidence!r}")
    _warn_repeated_subjects(data, dv, subject, "mann_whitney")
    x, y, levels = _two_groups(data, dv, between, order, "mann_whitney")
    n1, n2 = len(x), len(y)
    pooled = np.concatenate([x, y])
    ranks = stats.rankdata(pooled)
    _, tie_counts = np.unique(pooled, return_counts=True)
    has_ties = bool((tie_counts > 1).any())
    if method == "exact" and has_ties:
        raise DesignError(
            f"method='exact' needs data without ties, but {dv!r} has tied values; the exact "
            "distribution of U is only valid without ties. Use method='asymptotic' (R's "
            "wilcox.test falls back to it with a warning)"
        )
    if method == "auto":
        used = "asymptotic" if (n1 > 8 and n2 > 8) or has_ties else "exact"
    else:
        used = method
    res = stats.mannwhitneyu(x, y, use_continuity=continuity, alternative=alternative,
                             method=used)
    u1 = float(res.statistic)
    n = n1 + n2
    tie_term = float(np.sum(tie_counts**3 - tie_counts)) / (n * (n - 1))
    sigma = np.sqrt(n1 * n2 / 12 * ((n + 1) - tie_term))
    z = (u1 - n1 * n2 / 2) / sigma if sigma > 0 else np.nan
    hl, lo, hi = _hodges_lehmann(x, y, confidence, used == "exact", sigma, alternative)
    rank_biserial = 2 * u1 / (n1 * n2) - 1
    rb_low, rb_high = _rank_biserial_interval(rank_biserial, n1, n2, confidence, alternative)
    row = {
        "source": str(between),
        "statistic": u1,
        "df1": np.nan,
        "df2": np.nan,
        "p_value": float(res.pvalue),
        "effect_size": rank_biserial,
        "effect_size_kind": "rank_biserial",
        "ci_low": rb_low,
        "ci_high": rb_high,
        "n": n,
        "effect_size_ci_method": "fisher_z",
        "u_group": levels[0],
        "versus": levels[1],
        "method": used + ("" if used == "exact" or not continuity else "+continuity"),
        "alternative": alternative,
        "z": z,
        "r": z / np.sqrt(n),
        "cles": u1 / (n1 * n2),
        "hodges_lehmann": hl,
        "hl_ci_low": lo,
        "hl_ci_high": hi,
        "confidence": confidence,
        "n1": n1,
        "n2": n2,
        "median1": float(np.median(x)),
        "median2": float(np.median(y)),
        "mean_rank1": float(ranks[:n1].mean()),
        "mean_rank2": float(ranks[n1:].mean()),
    }
    return pd.DataFrame([row], columns=[*RESULT_COLUMNS, *list(row)[len(RESULT_COLUMNS):]])


def normality(
    data: pd.DataFrame, *, dv: str, by: str | Sequence[str] = ()
) -> pd.DataFrame:
    """Shapiro-Wilk test of normality in every cell.

    Parameters
    ----------
    data
        Long-format table.
    dv
        The numeric column to test; missing values are dropped.
    by
        Column(s) defining the cells (e.g. ``["group", "block"]``); empty: one test of all
        values.

    Returns
    -------
    pandas.DataFrame
        One row per cell: the ``by`` columns, then the
        :data:`~hrcstats.columns.RESULT_COLUMNS` (``source`` = the cell as
        ``"col=value, ..."``, ``statistic`` = W, ``p_value``, ``n``) and ``normal`` (p >= .05).

    Notes
    -----
    :func:`scipy.stats.shapiro` (Royston's algorithm, as R's ``shapiro.test``). A cell needs
    3 to 5000 values; a constant cell is reported with NaN W and p.

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.stats import normality
    >>> d = pd.DataFrame({"g": ["a"] * 5 + ["b"] * 5, "y": [1., 2, 4, 3, 5, 2, 9, 4, 4, 5]})
    >>> list(normality(d, dv="y", by="g")["n"])
    [5, 5]
    """
    by_cols = [by] if isinstance(by, str) else list(by)
    require_columns(data, {"dv": dv, **{f"by[{i}]": c for i, c in enumerate(by_cols)}},
                    "normality")
    values = numeric_values(data, dv)
    frame = data[by_cols].copy() if by_cols else pd.DataFrame(index=data.index)
    frame["_v"] = values
    groups = (frame.groupby(by_cols, observed=True, sort=True) if by_cols
              else [((), frame)])
    rows = []
    for key, part in groups:
        key = key if isinstance(key, tuple) else (key,)
        v = part["_v"].to_numpy()
        v = v[~np.isnan(v)]
        label = ", ".join(f"{c}={k}" for c, k in zip(by_cols, key, strict=True)) or "all"
        if len(v) < 3:
            raise DesignError(
                f"Shapiro-Wilk needs at least 3 values per cell, but cell {label} has {len(v)}"
            )
        if np.ptp(v) == 0:
            w, p = np.nan, np.nan
        else:
            w, p = stats.shapiro(v)
        rows.append({
            **dict(zip(by_cols, key, strict=True)),
            "source": label, "statistic": float(w), "df1": np.nan, "df2": np.nan,
            "p_value": float(p), "effect_size": np.nan, "effect_size_kind": "",
            "ci_low": np.nan, "ci_high": np.nan, "n": len(v),
            "normal": bool(p >= 0.05) if np.isfinite(p) else False,
        })
    return pd.DataFrame(rows, columns=[*by_cols, *RESULT_COLUMNS, "normal"])
