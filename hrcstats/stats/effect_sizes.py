"""Robust effect sizes with bootstrap intervals: the Algina-Keselman-Penfield robust Cohen's d
(WRS2's ``akp.effect``), for two independent groups and for the between-subjects factor of a
two-group mixed design (the companion of :func:`~hrcstats.stats.robust_mixed_anova`).

The point estimates equal WRS2 1.1-7 to rounding error, including its numerical integral of
the normalising constant (``MASS::area``); the intervals are WRS2's percentile bootstrap, equal
to it given the same resamples (``tests/reference/stats/effect_sizes.R``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
import pandas as pd
from scipy import special

from hrcstats.columns import RESULT_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.stats._design import Incomplete, mixed_layout
from hrcstats.stats.nonparametric import _two_groups
from hrcstats.stats.robust import _check_nboot, _check_tr, _group_slices, _rng, _trim_winsor

__all__ = ["AKP_CI_METHOD", "akp_constant", "akp_effect", "robust_between_effects"]

AKP_CI_METHOD = "percentile bootstrap"
"""How the intervals of :func:`akp_effect` and :func:`robust_between_effects` are computed:
WRS2's percentile bootstrap (resampling within each group)."""

_AKP_COLUMNS = (*RESULT_COLUMNS, "first", "second", "n1", "n2", "trimmed_mean1",
                "trimmed_mean2", "winsorized_var1", "winsorized_var2", "tr", "confidence",
                "nboot", "ci_method", "boot_undefined")


def _simpson_area(f: Any, a: float, b: float, fa: float, fb: float, limit: int,
                  eps: float) -> float:
    """Adaptive Simpson integral of f over [a, b], as ``MASS::area`` (limit 10, eps 1e-5):
    accept Simpson's rule where it agrees with the trapezoid rule to ``eps``, else halve."""
    h = b - a
    d = (a + b) / 2
    fd = f(d)
    trapezoid = ((fa + fb) * h) / 2
    simpson = ((fa + 4 * fd + fb) * h) / 6
    if abs(trapezoid - simpson) < eps or limit == 0:
        return simpson
    return (_simpson_area(f, a, d, fa, fd, limit - 1, eps)
            + _simpson_area(f, d, b, fd, fb, limit - 1, eps))


def _x2_normal_density(x: float) -> float:
    return x * x * (math.exp(-0.5 * x * x) / math.sqrt(2 * math.pi))


@lru_cache(maxsize=32)
def akp_constant(tr: float) -> float:
    """The factor that makes the AKP d estimate Cohen's d under normality: the square root of
    the ``tr``-winsorized variance of the standard normal distribution (1 for ``tr = 0``).

    As WRS2, the integral of x^2 phi(x) between the ``tr`` and ``1 - tr`` quantiles is
    computed by ``MASS::area``'s adaptive Simpson rule (at ``tr = 0.2`` it is 0.64193981626,
    1.2e-9 relative above the exact 0.64193981549), so that the estimates equal WRS2's.
    """
    if tr == 0:
        return 1.0
    z = float(special.ndtri(tr))
    area = _simpson_area(_x2_normal_density, z, -z, _x2_normal_density(z),
                         _x2_normal_density(-z), 10, 1e-5)
    return math.sqrt(area + 2 * z * z * tr)


def _trimmed_mean_winsorized_var(x: np.ndarray, tr: float) -> tuple[np.ndarray, np.ndarray]:
    """Trimmed mean and winsorized variance (divisor n - 1) of the columns of x along axis -2
    (WRS2's ``tmean`` and ``winvar``), from bwtrim's trimming and winsorizing."""
    trimmed, cross_products, _ = _trim_winsor(x, tr)
    return trimmed, np.diagonal(cross_products, axis1=-2, axis2=-1) / (x.shape[-2] - 1)


def _akp_d(x: np.ndarray, y: np.ndarray, tr: float) -> tuple[np.ndarray, ...]:
    """AKP d of every column of x (n1, C) against y (n2, C), along axis -2 (leading axes are
    bootstrap samples); also the trimmed means and winsorized variances."""
    n1, n2 = x.shape[-2], y.shape[-2]
    t1, v1 = _trimmed_mean_winsorized_var(x, tr)
    t2, v2 = _trimmed_mean_winsorized_var(y, tr)
    pooled = np.sqrt(((n1 - 1) * v1 + (n2 - 1) * v2) / (n1 + n2 - 2))
    with np.errstate(divide="ignore", invalid="ignore"):
        d = akp_constant(tr) * (t1 - t2) / pooled
    return d, t1, t2, v1, v2


def _percentile_interval(boot: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """WRS2's percentile interval of each column of ``boot`` (nboot, C): with L = alpha B / 2,
    the sorted values at (1-based) positions L + 1 and B - L, fractional positions truncated
    as R's indexing does. Undefined (NaN) resamples are left out, as R's ``sort`` does, and B
    is the number of defined ones; returns the bounds and the number left out."""
    alpha = 1 - confidence
    low, high, undefined = [], [], []
    for column in boot.T:
        values = np.sort(column[~np.isnan(column)])
        b = len(values)
        undefined.append(len(column) - b)
        half = round(alpha * b / 2, 9)  # 0.05 * 200 / 2 is 5, not 4.999...
        lo, hi = int(np.floor(half + 1)), int(np.floor(b - half))
        if b == 0 or lo > b or hi < 1:
            low.append(np.nan)
            high.append(np.nan)
            continue
        low.append(values[lo - 1])
        high.append(values[hi - 1])
    return np.array(low), np.array(high), np.array(undefined)


def _akp_with_interval(x: np.ndarray, y: np.ndarray, x_index: np.ndarray, y_index: np.ndarray,
                       tr: float, confidence: float) -> dict[str, np.ndarray]:
    """AKP d of the columns of x (n1, C) against y (n2, C) and its percentile interval from the
    resamples ``x[x_index[b]]``, ``y[y_index[b]]`` (index arrays (nboot, n1), (nboot, n2))."""
    d, t1, t2, v1, v2 = _akp_d(x, y, tr)
    boot = _akp_d(x[x_index], y[y_index], tr)[0]  # (nboot, C)
    low, high, undefined = _percentile_interval(boot, confidence)
    return {"d": d, "low": low, "high": high, "undefined": undefined, "t1": t1, "t2": t2,
            "v1": v1, "v2": v2}


def _check_confidence(confidence: float) -> float:
    if not 0 < confidence < 1:
        raise DesignError(f"confidence must be between 0 and 1, got {confidence!r}")
    return float(confidence)


def _check_spread(v1: float, v2: float, levels: Sequence[Any], what: str) -> None:
    if not v1 + v2 > 0:
        raise DesignError(
            f"the AKP effect size of {what} is undefined: the winsorized values of both groups "
            f"({levels[0]!r}, {levels[1]!r}) are constant, so their pooled winsorized standard "
            "deviation is 0. Use a smaller tr (tr=0 is Cohen's d) or report the difference of "
            "the trimmed means")


def _rows(result: dict[str, np.ndarray], sources: list[str], levels: Sequence[Any],
          n1: int, n2: int, tr: float, confidence: float, nboot: int) -> pd.DataFrame:
    nan = np.full(len(sources), np.nan)
    return pd.DataFrame({
        "source": sources, "statistic": nan, "df1": nan, "df2": nan, "p_value": nan,
        "effect_size": result["d"], "effect_size_kind": "akp_robust_d",
        "ci_low": result["low"], "ci_high": result["high"], "n": n1 + n2,
        "first": levels[0], "second": levels[1], "n1": n1, "n2": n2,
        "trimmed_mean1": result["t1"], "trimmed_mean2": result["t2"],
        "winsorized_var1": result["v1"], "winsorized_var2": result["v2"], "tr": tr,
        "confidence": confidence, "nboot": nboot, "ci_method": AKP_CI_METHOD,
        "boot_undefined": result["undefined"].astype(int),
    }, columns=list(_AKP_COLUMNS))


def akp_effect(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    tr: float = 0.2,
    nboot: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int | None = None,
    order: Sequence[Any] = (),
) -> pd.DataFrame:
    """Robust Cohen's d of Algina, Keselman & Penfield for two independent groups (WRS2
    ``akp.effect``), with its percentile bootstrap interval.

    Parameters
    ----------
    data
        One row per observation (e.g. per participant).
    dv
        The numeric column to compare; missing values are dropped.
    between
        The grouping column with exactly two levels.
    tr
        Trimming proportion in [0, 0.5) (0.2 as WRS2); ``tr = 0`` gives Cohen's d with the
        pooled standard deviation.
    nboot
        Bootstrap resamples of the interval (WRS2's default is 200; more give a steadier
        interval).
    confidence
        Confidence level of the two-sided interval.
    rng
        A numpy Generator or a seed; the same seed gives the same interval.
    order
        The two groups in the order to compare (default: categorical order, else sorted);
        d > 0 when the first group's trimmed mean is the larger.

    Returns
    -------
    pandas.DataFrame
        One row: the :data:`~hrcstats.columns.RESULT_COLUMNS` (``effect_size`` = d,
        ``effect_size_kind`` = ``"akp_robust_d"``, ``ci_low`` / ``ci_high`` its interval;
        ``statistic``, ``df1``, ``df2``, ``p_value`` NaN: no test), and ``first``, ``second``
        (the groups), ``n1``, ``n2``, ``trimmed_mean1``, ``trimmed_mean2``,
        ``winsorized_var1``, ``winsorized_var2``, ``tr``, ``confidence``, ``nboot``,
        ``ci_method`` (:data:`AKP_CI_METHOD`) and ``boot_undefined`` (resamples left out of
        the interval because both resampled groups were constant after winsorizing).

    Raises
    ------
    DesignError
        ``between`` does not have two levels, a group has fewer than two values, or both
        groups' winsorized values are constant.

    See Also
    --------
    robust_between_effects : the same for the between factor of a mixed design.

    Notes
    -----
    d = c (m_t1 - m_t2) / s_w with the ``tr``-trimmed means m_t, the pooled winsorized
    standard deviation s_w^2 = ((n1 - 1) s_w1^2 + (n2 - 1) s_w2^2) / (n1 + n2 - 2) and c
    the square root of the winsorized variance of the standard normal distribution
    (:func:`akp_constant`; c = 0.642 at tr = 0.2), so that d estimates Cohen's d when the
    data are normal with equal variances (WRS2's ``EQVAR = TRUE``). The interval resamples
    each group with replacement ``nboot`` times and takes the sorted bootstrap values at
    positions L + 1 and B - L, L = (1 - confidence) B / 2 (WRS2's percentile interval).

    References
    ----------
    Algina, J., Keselman, H. J. & Penfield, R. D. (2005). An alternative to Cohen's standardized
    mean difference effect size: a robust parameter and confidence interval in the two
    independent groups case. *Psychological Methods* 10(3), 317-328.

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.stats import akp_effect
    >>> d = pd.DataFrame({"g": ["a"] * 6 + ["b"] * 6,
    ...                   "y": [3., 5, 4, 6, 5, 9, 1, 2, 3, 2, 4, 1]})
    >>> round(float(akp_effect(d, dv="y", between="g", rng=1).at[0, "effect_size"]), 3)
    2.153
    """
    tr = _check_tr(tr)
    nboot = _check_nboot(nboot)
    confidence = _check_confidence(confidence)
    x, y, levels = _two_groups(data, dv, between, order, "akp_effect")
    small = [f"{lv!r} has {len(v)}" for lv, v in zip(levels, (x, y), strict=True) if len(v) < 2]
    if small:
        raise DesignError(f"akp_effect needs at least 2 values in each group ({', '.join(small)})")
    gen = _rng(rng)
    x_index = gen.integers(0, len(x), size=(nboot, len(x)))
    y_index = gen.integers(0, len(y), size=(nboot, len(y)))
    result = _akp_with_interval(x[:, None], y[:, None], x_index, y_index, tr, confidence)
    _check_spread(float(result["v1"][0]), float(result["v2"][0]), levels, repr(dv))
    return _rows(result, [str(between)], levels, len(x), len(y), tr, confidence, nboot)


def robust_between_effects(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    within: str,
    subject: str,
    tr: float = 0.2,
    nboot: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int | None = None,
    incomplete: Incomplete = "raise",
    between_order: Sequence[Any] = (),
    within_order: Sequence[Any] = (),
) -> pd.DataFrame:
    """The AKP robust d of the between-subjects factor of a two-group mixed design, on the
    subjects' means and at every within level, with percentile bootstrap intervals.

    The effect size to read beside :func:`~hrcstats.stats.robust_mixed_anova` (WRS2's
    ``bwtrim`` reports none): its between effect compares the groups over all within levels,
    so the first row is :func:`akp_effect` on each subject's mean over the within levels (one
    value per subject, as the classical mixed ANOVA tests the between effect); the other rows
    are the groups' AKP d at each within level (e.g. the first and the last block).

    Parameters
    ----------
    data, dv, between, within, subject, incomplete, between_order, within_order
        As :func:`~hrcstats.stats.robust_mixed_anova`; ``between`` must have two levels.
    tr
        Trimming proportion in [0, 0.5) (0.2, as bwtrim's default).
    nboot
        Bootstrap resamples.
    confidence
        Confidence level of the two-sided intervals.
    rng
        A numpy Generator or a seed; the same seed gives the same intervals.

    Returns
    -------
    pandas.DataFrame
        One row per estimate, the columns of :func:`akp_effect` plus ``within_level`` (None
        for the subject means). ``source`` is ``between`` for the subject means and
        ``"between at within=level"`` for the within levels. d > 0 when the first group (of
        ``between_order``) has the larger trimmed mean.

    Raises
    ------
    DesignError
        As :func:`~hrcstats.stats.robust_mixed_anova`; also when ``between`` does not have two
        levels, a group has fewer than two subjects, or an estimate is undefined (both groups
        constant after winsorizing).

    Notes
    -----
    Subjects are resampled with replacement within each group, all their within levels
    together, so the rows' intervals come from the same resamples. Each estimate and interval
    is that of WRS2's ``akp.effect`` on the corresponding values (see :func:`akp_effect`).

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.stats import robust_between_effects
    >>> d = pd.DataFrame({
    ...     "id": [f"s{i}" for i in range(10) for _ in range(2)],
    ...     "group": ["a"] * 10 + ["b"] * 10, "block": [1, 2] * 10,
    ...     "y": [3., 4, 2, 5, 4, 4, 3, 6, 2, 3, 5, 7, 6, 6, 4, 8, 6, 7, 5, 8]})
    >>> res = robust_between_effects(d, dv="y", between="group", within="block",
    ...                              subject="id", rng=1)
    >>> res["source"].tolist()
    ['group', 'group at block=1', 'group at block=2']
    """
    tr = _check_tr(tr)
    nboot = _check_nboot(nboot)
    confidence = _check_confidence(confidence)
    layout = mixed_layout(data, dv=dv, between=between, within=within, subject=subject,
                          incomplete=incomplete, between_order=between_order,
                          within_order=within_order, what="robust_between_effects")
    levels = layout.between_levels
    if len(levels) != 2:
        raise DesignError(
            f"robust_between_effects compares two groups, but between={between!r} has "
            f"{len(levels)} levels {levels}; select two (e.g. data[data[{between!r}].isin([...])])"
            " or pass between_order with two levels")
    first, second = (layout.y[sl] for sl in _group_slices(layout.n_per_group))
    small = [f"{lv!r} has {len(v)}" for lv, v in zip(levels, (first, second), strict=True)
             if len(v) < 2]
    if small:
        raise DesignError(f"robust_between_effects needs at least 2 subjects in each group "
                          f"({', '.join(small)})")
    x = np.column_stack([first.mean(axis=1), first])
    y = np.column_stack([second.mean(axis=1), second])
    gen = _rng(rng)
    x_index = gen.integers(0, len(x), size=(nboot, len(x)))
    y_index = gen.integers(0, len(y), size=(nboot, len(y)))
    result = _akp_with_interval(x, y, x_index, y_index, tr, confidence)
    sources = [str(between), *[f"{between} at {within}={lv}" for lv in layout.within_levels]]
    for column, source in enumerate(sources):
        _check_spread(float(result["v1"][column]), float(result["v2"][column]), levels,
                      f"{dv!r}, {source}")
    frame = _rows(result, sources, levels, len(x), len(y), tr, confidence, nboot)
    frame.insert(len(RESULT_COLUMNS), "within_level",
                 pd.Series([None, *layout.within_levels], dtype=object))
    return frame
