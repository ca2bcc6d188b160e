"""Reliability: Cronbach's alpha and McDonald's omega (as R's psych computes them), and the
table of every item-based subscale beside its published value, per occasion."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize, stats

from hrcstats.errors import DesignError, HrcStatsError
from hrcstats.instruments import Instrument, Subscale, load_instrument
from hrcstats.scoring.keyed import keyed

__all__ = ["AlphaResult", "OmegaResult", "cronbach_alpha", "mcdonald_omega", "reliability"]


@dataclass(frozen=True, slots=True)
class AlphaResult:
    """Cronbach's alpha of a set of items, as :func:`psych::alpha` reports it.

    Attributes
    ----------
    alpha
        Raw alpha from the (pairwise) covariance matrix: ``k/(k-1) (1 - tr C / sum C)``.
    std_alpha
        Standardised alpha from the correlation matrix ``cov2cor(C)``.
    average_r
        Mean inter-item correlation.
    ci_low, ci_high
        Feldt et al. (1987) confidence interval of the raw alpha (``psych::alpha.ci``).
    ase
        Duhachek & Iacobucci's asymptotic standard error.
    duhachek_low, duhachek_high
        ``alpha -/+ z * ase``.
    n, k
        Rows and items used.
    confidence
        The confidence level of both intervals.
    """

    alpha: float
    std_alpha: float
    average_r: float
    ci_low: float
    ci_high: float
    ase: float
    duhachek_low: float
    duhachek_high: float
    n: int
    k: int
    confidence: float

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame([{f: getattr(self, f) for f in self.__slots__}])


@dataclass(frozen=True, slots=True)
class OmegaResult:
    """McDonald's omega total from a one-factor minimum-residual model.

    Attributes
    ----------
    omega_total
        ``(V - sum u2) / V`` with ``V`` the sum of the correlation matrix and ``u2`` the
        uniquenesses (``psych::omega(x, nfactors = 1)$omega.tot``).
    loadings, uniquenesses
        Of the one-factor model, per item (signs as fitted; items loading negatively are
        flipped for ``omega_total`` as psych does).
    n, k
        Rows and items used.
    """

    omega_total: float
    loadings: pd.Series
    uniquenesses: pd.Series
    n: int
    k: int

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame({"loading": self.loadings, "uniqueness": self.uniquenesses})


def _numeric_items(responses: pd.DataFrame, items: Sequence[str] | None, what: str) -> pd.DataFrame:
    if not isinstance(responses, pd.DataFrame):
        raise DesignError(f"{what} needs a DataFrame with one column per item, got "
                          f"{type(responses).__name__}")
    cols = list(responses.columns) if items is None else list(items)
    missing = [c for c in cols if c not in responses.columns]
    if missing:
        raise DesignError(f"items {missing} are not columns of the responses; columns are "
                          f"{list(responses.columns)}")
    sub = responses[cols]
    if all(pd.api.types.is_numeric_dtype(t) for t in sub.dtypes):
        x = sub.astype(float)
    else:
        try:
            x = sub.apply(pd.to_numeric, errors="raise").astype(float)
        except (ValueError, TypeError) as e:
            raise DesignError(f"{what}: every item column must be numeric ({e})") from None
    if len(cols) < 2:
        raise DesignError(f"{what} needs at least 2 items, got {len(cols)}")
    return x


def cronbach_alpha(
    responses: pd.DataFrame, *, items: Sequence[str] | None = None, confidence: float = 0.95
) -> AlphaResult:
    """Cronbach's alpha, standardised alpha and their confidence intervals.

    Parameters
    ----------
    responses
        Wide table, one row per participant, one column per item, already keyed (reverse
        items reversed). Missing answers are NaN.
    items
        Item columns to include (default: all columns).
    confidence
        Level of the confidence intervals.

    Returns
    -------
    AlphaResult

    Notes
    -----
    Matches ``psych::alpha(x)`` (psych 2.2.9) with its defaults ``use = "pairwise"``: the
    covariance matrix uses every pair of answers available, the correlation matrix is
    ``cov2cor`` of it, and ``n`` in the intervals is the number of rows (also rows with missing
    answers), as psych does. Feldt interval: ``1 - (1 - alpha) F_{1-p/2, n-1, (n-1)(k-1)}``
    and ``1 - (1 - alpha) F_{p/2, ...}``; Duhachek: ``alpha -/+ z ase``. Reference values:
    ``tests/reference/scoring/alpha_omega.R``.

    References
    ----------
    Feldt, Woodruff & Salih (1987), Applied Psychological Measurement 11, 93-103.
    Duhachek & Iacobucci (2004), Journal of Applied Psychology 89, 792-808.

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.scoring import cronbach_alpha
    >>> x = pd.DataFrame({"a": [1, 2, 3, 4, 5, 3], "b": [2, 2, 3, 5, 4, 3],
    ...                   "c": [1, 3, 3, 4, 5, 2]})
    >>> round(cronbach_alpha(x).alpha, 3)
    0.932
    """
    if not 0 < confidence < 1:
        raise DesignError(f"confidence must be between 0 and 1, got {confidence!r}")
    x = _numeric_items(responses, items, "cronbach_alpha")
    n, k = x.shape
    c = x.cov().to_numpy()
    if np.isnan(c).any():
        raise DesignError("cronbach_alpha: some pair of items has fewer than 2 joint answers; "
                          "drop the item or collect more data")
    d = np.sqrt(np.diag(c))
    if (d <= 0).any():
        flat = [col for col, s in zip(x.columns, d, strict=True) if s <= 0]
        raise DesignError(f"cronbach_alpha: items {flat} have no variance; alpha is undefined")
    r = c / np.outer(d, d)
    total = c.sum()
    if total <= 1e-12 * np.trace(c):  # the items cancel out: the sum score does not vary
        raise DesignError("cronbach_alpha: the sum of the items has no variance across "
                          "participants; alpha is undefined")
    alpha = (1 - np.trace(c) / total) * k / (k - 1)
    sum_r = r.sum()
    # correlations that sum to zero (possible with 3 people): no standardised alpha
    std_alpha = (1 - k / sum_r) * k / (k - 1) if sum_r != 0 else float("nan")
    average_r = (sum_r - k) / (k * (k - 1))
    cc = c @ c
    q = (2 * k**2 / ((k - 1) ** 2 * total**3)) * (
        total * (np.trace(cc) + np.trace(c) ** 2) - 2 * np.trace(c) * cc.sum()
    )
    ase = math.sqrt(q / n) if q > 0 else float("nan")
    p = 1 - confidence
    df1, df2 = n - 1, (n - 1) * (k - 1)
    ci_high = 1 - (1 - alpha) * stats.f.ppf(p / 2, df1, df2)
    ci_low = 1 - (1 - alpha) * stats.f.ppf(1 - p / 2, df1, df2)
    z = stats.norm.ppf(1 - p / 2)
    return AlphaResult(
        alpha=float(alpha), std_alpha=float(std_alpha), average_r=float(average_r),
        ci_low=float(ci_low), ci_high=float(ci_high), ase=float(ase),
        duhachek_low=float(alpha - z * ase), duhachek_high=float(alpha + z * ase),
        n=int(n), k=int(k), confidence=float(confidence),
    )


def _minres_one_factor(r: np.ndarray) -> np.ndarray:
    """Loadings of a one-factor minimum-residual (unweighted least squares) model."""
    k = r.shape[0]
    iu = np.triu_indices(k, 1)
    target = r[iu]

    def resid(lam: np.ndarray) -> np.ndarray:
        return np.outer(lam, lam)[iu] - target

    def jac(lam: np.ndarray) -> np.ndarray:
        j = np.zeros((len(target), k))
        rows = np.arange(len(target))
        j[rows, iu[0]] = lam[iu[1]]
        j[rows, iu[1]] = lam[iu[0]]
        return j

    vals, vecs = np.linalg.eigh(r)
    start = vecs[:, -1] * math.sqrt(max(vals[-1], 1e-6))
    start = start if start.sum() >= 0 else -start
    bound = math.sqrt(0.995)  # psych bounds uniquenesses below at 0.005
    start = np.clip(start, -bound + 1e-9, bound - 1e-9)
    fit = optimize.least_squares(resid, start, jac=jac, xtol=1e-13, ftol=1e-13, gtol=1e-13,
                                 method="lm")
    lam = fit.x
    if np.abs(lam).max() > bound:  # Heywood case: refit inside psych's bounds
        fit = optimize.least_squares(resid, np.clip(lam, -bound + 1e-9, bound - 1e-9), jac=jac,
                                     bounds=(-bound, bound), xtol=1e-12, ftol=1e-12,
                                     gtol=1e-12, method="trf", max_nfev=500)
        lam = fit.x
    return lam if lam.sum() >= 0 else -lam


def mcdonald_omega(responses: pd.DataFrame, *, items: Sequence[str] | None = None) -> OmegaResult:
    """McDonald's omega total of a set of items (one-factor model).

    Parameters
    ----------
    responses
        Wide table, one row per participant, one column per item (keyed); NaN = missing.
    items
        Item columns to include (default: all columns).

    Returns
    -------
    OmegaResult

    Notes
    -----
    Matches ``psych::omega(x, nfactors = 1, fm = "minres")$omega.tot`` (psych 2.2.9): the
    pairwise correlation matrix ``R``, a one-factor minimum-residual fit (uniquenesses at
    least 0.005), items with negative loadings flipped, and ``omega = (sum R - sum u2) /
    sum R``. Needs at least 3 items.

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.scoring import mcdonald_omega
    >>> x = pd.DataFrame({"a": [1, 2, 3, 4, 5, 3], "b": [2, 2, 3, 5, 4, 3],
    ...                   "c": [1, 3, 3, 4, 5, 2]})
    >>> round(mcdonald_omega(x).omega_total, 3)
    0.935
    """
    x = _numeric_items(responses, items, "mcdonald_omega")
    n, k = x.shape
    if k < 3:
        raise DesignError(f"mcdonald_omega needs at least 3 items (a one-factor model of {k} "
                          "items is not identified); report alpha or the inter-item r instead")
    r = x.corr().to_numpy()
    if np.isnan(r).any():
        raise DesignError("mcdonald_omega: some pair of items has no joint variance; drop the "
                          "item or collect more data")
    lam = _minres_one_factor(r)
    u2 = 1 - lam**2
    key = np.where(lam < 0, -1.0, 1.0)
    rk = r * np.outer(key, key)
    vt = rk.sum()
    omega = (vt - u2.sum()) / vt
    return OmegaResult(float(omega), pd.Series(lam, index=x.columns, name="loading"),
                       pd.Series(u2, index=x.columns, name="uniqueness"), int(n), int(k))



_NAN_COLUMNS = ("alpha", "std_alpha", "alpha_ci_low", "alpha_ci_high", "omega", "inter_item_r")


def _consistency(x: pd.DataFrame, k: int) -> tuple[dict[str, float], list[str]]:
    """Alpha (and the inter-item r of two items) and omega of keyed answers, with a note for
    each that cannot be computed."""
    out: dict[str, float] = {}
    notes: list[str] = []
    if k < 2:
        return out, ["single item: no internal consistency"]
    if len(x) < 3:
        return out, ["fewer than 3 responses"]
    try:
        a = cronbach_alpha(x)
        out.update(alpha=a.alpha, std_alpha=a.std_alpha, alpha_ci_low=a.ci_low,
                   alpha_ci_high=a.ci_high)
        if k == 2:
            out["inter_item_r"] = a.average_r
    except HrcStatsError as e:
        notes.append(f"alpha not computed: {e}")
    if k < 3:
        notes.append("omega needs 3 or more items")
        return out, notes
    try:
        out["omega"] = mcdonald_omega(x).omega_total
    except HrcStatsError as e:
        notes.append(f"omega not computed: {e}")
    return out, notes


def _published(sub: Subscale) -> dict[str, Any]:
    pub = sub.published[0] if sub.published else None
    return {
        "published": pub.describe() if pub else "",
        "published_alpha": pub.alpha if pub and pub.alpha is not None else np.nan,
        "published_omega": pub.omega if pub and pub.omega is not None else np.nan,
        "published_verified": bool(pub.verified) if pub else False,
        "published_source": pub.source if pub else "",
    }


def _subscale_record(values: pd.DataFrame, inst: Instrument, sub: Subscale, occasion: str
                     ) -> dict[str, Any]:
    ids = list(sub.items)
    x = pd.DataFrame({i: values[i] if i in values else np.nan for i in ids}, dtype=float)
    keys = np.array([inst.item(i).key for i in ids], dtype=float)
    x = pd.DataFrame(keyed(x.to_numpy(), keys, inst.scale.min, inst.scale.max), columns=ids)
    x = x[x.notna().any(axis=1)]
    found, notes = _consistency(x, len(ids))
    rec: dict[str, Any] = {"instrument": inst.id, "occasion": occasion, "subscale": sub.id,
                           "n": len(x), "k": len(ids),
                           **{c: found.get(c, np.nan) for c in _NAN_COLUMNS}, "note": ""}
    rec.update(_published(sub))
    rec["note"] = "; ".join(notes)
    return rec


def _tidy_reliability(tidy: pd.DataFrame, inst: Instrument, occasion: str) -> pd.DataFrame:
    """A tidy responses table: the instrument's answers, per occasion."""
    if "instrument" in tidy:
        tidy = tidy[tidy["instrument"] == inst.id]
    occ_col = tidy["occasion"] if "occasion" in tidy else pd.Series("", index=tidy.index)
    frames = []
    for occ in dict.fromkeys(occ_col.astype(str)):
        part = tidy[occ_col.astype(str) == occ]
        wide = part.pivot_table(index="participant", columns="item", values="value",
                                aggfunc="first", dropna=False)
        frames.append(reliability(wide.reset_index(drop=True), inst, occasion=occ))
    return (pd.concat(frames, ignore_index=True) if frames
            else reliability(pd.DataFrame(), inst, occasion=occasion))


def reliability(values: pd.DataFrame, instrument: Instrument | str, *, occasion: str = ""
                ) -> pd.DataFrame:
    """Cronbach's alpha and McDonald's omega of every item-based subscale, beside the
    published values.

    Parameters
    ----------
    values
        One row per response, one column per item id (as answered, not reversed); or a tidy
        responses table (:data:`RESPONSE_COLUMNS`, e.g. ``Study.responses``), which is
        filtered to the instrument and analysed per occasion.
    instrument
        The instrument or its id.
    occasion
        Written to the ``occasion`` column (wide input only).

    Returns
    -------
    pandas.DataFrame
        ``instrument, occasion, subscale, n, k, alpha, std_alpha, alpha_ci_low,
        alpha_ci_high, omega, inter_item_r, published, published_alpha, published_omega,
        published_verified, published_source, note``. Alpha and omega are NaN (with a note)
        when they cannot be computed (fewer than 2 or 3 items, too few responses, no
        variance). Rows with no answer to the subscale are left out.
    """
    inst = load_instrument(instrument) if isinstance(instrument, str) else instrument
    if {"item", "value", "participant"} <= set(values.columns):
        return _tidy_reliability(values, inst, occasion)
    records = [_subscale_record(values, inst, sub, occasion) for sub in inst.subscales
               if sub.items and not sub.optional]
    return pd.DataFrame.from_records(records)
