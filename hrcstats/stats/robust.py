"""Robust two-way mixed ANOVA on trimmed means (R's ``WRS2::bwtrim``) and its bootstrap
companions (``sppba``, ``sppbb``, ``sppbi``).

The algorithm is described in ``shared/reference/bwtrim.md``: 20 % trimmed cell means,
winsorized covariance matrices per group, and a Johansen-type (Welch-James) test for each
effect. The Python code reproduces WRS2 1.1-7 to rounding error, but pairs repeated measures by
subject id and checks the design (R silently misreads several mistakes).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Literal

import numpy as np
import pandas as pd
from scipy import special
from scipy.linalg import lapack

from hrcstats.columns import RESULT_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.stats._design import Incomplete, MixedLayout, mixed_layout

__all__ = [
    "BootstrapTestResult",
    "DfCorrection",
    "Estimator",
    "RobustAnovaResult",
    "robust_mixed_anova",
    "sppba",
    "sppbb",
    "sppbi",
]

DfCorrection = Literal["wrs2", "per_group"]
"""How the effective sample sizes enter the degrees-of-freedom correction.

``"wrs2"``
    exactly as WRS2 1.1-7 (and Wilcox's ``bwtrim``): the h of the first J *cells* of the
    group-major cell list, i.e. group 1's h for every group when J <= K. Identical to
    ``"per_group"`` in balanced designs; in unbalanced ones the df2 (and p) depend on which
    group is the first level.
``"per_group"``
    each group's own h_j (the correct Johansen correction).
"""

Estimator = Literal["mom", "onestep", "median"]
"""Location estimator of the bootstrap tests: ``"mom"`` (modified one-step M-estimator,
WRS2's default), ``"onestep"`` (one-step M-estimator, Huber's psi with bend 1.28) or
``"median"``."""

_EPS = np.finfo(np.float64).eps


@dataclass(frozen=True, slots=True)
class RobustAnovaResult:
    """Result of :func:`robust_mixed_anova`.

    Attributes
    ----------
    table
        One row per effect (between, within, interaction) with the columns of
        :data:`hrcstats.columns.RESULT_COLUMNS`: ``statistic`` is WRS2's reported value
        (the Johansen F = Q / c), ``df1``, ``df2`` and ``p_value`` as WRS2; plus ``q`` (the
        quadratic form before scaling), ``df_correction`` and ``tr``. ``effect_size`` is not
        defined for this test (NaN); ``n`` is the number of subjects.
    trimmed_means
        Trimmed cell means, one row per between level, one column per within level.
    n_per_group
        Subjects per between level (a Series indexed by level).
    between, within
        The factor names.
    tr
        Trimming proportion.
    df_correction
        ``"wrs2"`` or ``"per_group"``; see :data:`DfCorrection`.
    h_used
        The effective sample sizes used in the df correction, one per group.
    dropped_subjects
        Subjects left out because of missing repeated measures (``incomplete="drop"``).
    effects
        The raw numbers behind ``table``: a (3, 5) array of Q, F, df1, df2, p.

    Notes
    -----
    ``table``, ``trimmed_means`` and ``n_per_group`` are built from the arrays on first access
    (building DataFrames costs more than the test itself) and then cached.
    """

    between: str
    within: str
    tr: float
    df_correction: DfCorrection
    h_used: tuple[int, ...]
    dropped_subjects: tuple[Any, ...]
    effects: np.ndarray
    between_levels: tuple[Any, ...]
    within_levels: tuple[Any, ...]
    trimmed: np.ndarray
    group_sizes: np.ndarray
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def table(self) -> pd.DataFrame:
        if "table" not in self._cache:
            e = self.effects
            nan = np.full(3, np.nan)
            self._cache["table"] = pd.DataFrame(
                {
                    "source": [self.between, self.within, f"{self.between}:{self.within}"],
                    "statistic": e[:, 1],
                    "df1": e[:, 2],
                    "df2": e[:, 3],
                    "p_value": e[:, 4],
                    "effect_size": nan,
                    "effect_size_kind": ["", "", ""],
                    "ci_low": nan,
                    "ci_high": nan,
                    "n": np.full(3, int(self.group_sizes.sum())),
                    "q": e[:, 0],
                    "df_correction": [self.df_correction] * 3,
                    "tr": np.full(3, self.tr),
                }
            )
        return self._cache["table"].copy()

    @property
    def trimmed_means(self) -> pd.DataFrame:
        return pd.DataFrame(
            self.trimmed,
            index=pd.Index(list(self.between_levels), name=self.between),
            columns=pd.Index(list(self.within_levels), name=self.within),
        )

    @property
    def n_per_group(self) -> pd.Series:
        return pd.Series(self.group_sizes, index=pd.Index(list(self.between_levels),
                                                          name=self.between), name="n")

    def to_frame(self) -> pd.DataFrame:
        """The tidy effects table."""
        return self.table


# --------------------------------------------------------------------------------------------
# numerical core (arrays in, arrays out)


@lru_cache(maxsize=64)
def _contrasts(J: int, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    def diff(m: int) -> np.ndarray:
        d = np.zeros((m - 1, m))
        idx = np.arange(m - 1)
        d[idx, idx] = 1.0
        d[idx, idx + 1] = -1.0
        return d

    dj, dk = diff(J), diff(K)
    cA = np.kron(dj, np.ones((1, K)))
    cB = np.kron(np.ones((1, J)), dk)
    cAB = np.kron(dj, dk)
    return cA, cB, cAB


def _trim_winsor(x: np.ndarray, tr: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Trimmed means and winsorized cross products of the columns of x, over axis -2.

    ``x`` is (n, K) or a stack (J, n, K) of equally sized groups.
    """
    n = x.shape[-2]
    g = int(np.floor(tr * n))
    h = n - 2 * g
    s = np.sort(x, axis=-2)
    tm = np.add.reduce(s[..., g : n - g, :], axis=-2) / h
    if g > 0:
        w = np.minimum(np.maximum(x, s[..., g : g + 1, :]), s[..., n - g - 1 : n - g, :])
    else:
        w = x
    wc = w - np.add.reduce(w, axis=-2, keepdims=True) / n
    return tm, np.matmul(np.swapaxes(wc, -1, -2), wc), h


class _Singular(Exception):
    def __init__(self, rcond: float, effects: tuple[int, ...] = ()) -> None:
        self.rcond = rcond
        self.effects = effects


def _johansen(
    c: np.ndarray, means: np.ndarray, v: np.ndarray, h: np.ndarray, J: int, K: int,
    wrs2_p: bool,
) -> tuple[float, float, float, float, float]:
    """Q, F, df1, df2, p of WRS2's ``johansp`` for contrast matrix c."""
    cv = c @ v
    if c.shape[0] == 1:  # one contrast (two groups, between effect): scalars
        m = float(cv[0] @ c[0])
        if not m > 0:  # a 1 x 1 matrix is singular only when it is 0
            raise _Singular(0.0)
        cm = float(c[0] @ means)
        q = cm * cm / m
        p_mat = np.outer(cv[0], c[0]) / m
    else:
        m = cv.dot(c.T)
        # as R's solve(): LU factorisation (dgetrf), then LAPACK's estimate of the reciprocal
        # 1-norm condition number (dgecon); refuse the matrix when it is below eps
        lu, piv, info = lapack.dgetrf(m)
        if info != 0:
            raise _Singular(0.0)
        rcond, _ = lapack.dgecon(lu, lapack.dlange("1", m), norm="1")
        if not rcond >= _EPS:
            raise _Singular(float(rcond))
        inv, _ = lapack.dgetri(lu, piv)
        cm = c.dot(means)
        q = float(cm.dot(inv).dot(cm))
        p_mat = cv.T.dot(inv).dot(c)  # V C' (C V C')^-1 C
    idx = np.arange(J)
    blocks = p_mat.reshape(J, K, J, K)[idx, :, idx, :]  # (J, K, K) diagonal blocks
    tr_mm = np.einsum("jab,jba->j", blocks, blocks)
    tr_m = np.einsum("jaa->j", blocks)
    a = 0.5 * float(np.sum((tr_mm + tr_m * tr_m) / (h - 1)))
    k = c.shape[0]
    cval = k + 2 * a - 6 * a / (k + 2)
    f = q / cval
    df2 = k * (k + 2) / (3 * a)
    if wrs2_p:
        p = 1.0 - float(special.fdtr(k, df2, f))  # as WRS2: 1 - pf(F, df1, df2)
    else:
        p = float(special.fdtrc(k, df2, f))  # the accurate upper tail
    return q, f, float(k), df2, p


def _bwtrim_core(
    y: np.ndarray, n_per_group: np.ndarray, tr: float, df_correction: DfCorrection
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, float, float, float, float]]]:
    """Trimmed means (J, K), h, h used in the df correction, and (Q, F, df1, df2, p) of the
    between, within and interaction effects. ``y`` holds the groups' rows one after another."""
    J = len(n_per_group)
    K = y.shape[1]
    p = J * K
    n0 = int(n_per_group[0])
    if (n_per_group == n0).all():
        tm, cp, h0 = _trim_winsor(y.reshape(J, n0, K), tr)
        h = np.full(J, float(h0))
    else:
        parts = []
        start = 0
        for n in n_per_group:
            parts.append(_trim_winsor(y[start : start + n], tr))
            start += n
        tm = np.stack([t[0] for t in parts])
        cp = np.stack([t[1] for t in parts])
        h = np.array([float(t[2]) for t in parts])
    if (h < 2).any():
        j = int(np.flatnonzero(h < 2)[0])
        raise DesignError(
            f"group {j + 1} has an effective sample size h = n - 2*floor(tr*n) = {int(h[j])} "
            f"(n = {n_per_group[j]}, tr = {tr}); the test needs h >= 2. Use more subjects or a "
            "smaller tr"
        )
    blocks = cp / (h * (h - 1))[:, None, None]
    v = np.zeros((p, p))
    for j in range(J):
        v[j * K : (j + 1) * K, j * K : (j + 1) * K] = blocks[j]
    means = tm.reshape(p)
    if df_correction == "wrs2":
        # WRS2 takes h from cells 1..J of the group-major cell list
        h_used = h[np.arange(J) // K]
    else:
        h_used = h
    results = []
    singular: list[tuple[int, float]] = []
    for i, c in enumerate(_contrasts(J, K)):
        try:
            results.append(_johansen(c, means, v, h_used, J, K, df_correction == "wrs2"))
        except _Singular as e:
            singular.append((i, e.rcond))
    if singular:
        raise _Singular(min(r for _, r in singular), tuple(i for i, _ in singular))
    return tm, h, h_used, results


# --------------------------------------------------------------------------------------------
# public API


def _check_tr(tr: float) -> float:
    try:
        tr = float(tr)
    except (TypeError, ValueError):
        raise DesignError(f"tr must be a number in [0, 0.5), got {tr!r}") from None
    if not 0.0 <= tr < 0.5:
        raise DesignError(
            f"tr must be in [0, 0.5), got {tr!r} (tr = 0.5 would be the median, for which the "
            "test's effective sample size h is 0 or 1)"
        )
    return tr


def robust_mixed_anova(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    within: str,
    subject: str,
    tr: float = 0.2,
    df_correction: DfCorrection = "wrs2",
    incomplete: Incomplete = "raise",
    between_order: Sequence[Any] = (),
    within_order: Sequence[Any] = (),
) -> RobustAnovaResult:
    """Robust two-way mixed ANOVA on trimmed means (WRS2 ``bwtrim``).

    Parameters
    ----------
    data
        Long format: one row per subject and within level.
    dv
        The dependent variable (numeric).
    between
        The between-subjects factor (each subject in exactly one level).
    within
        The within-subjects factor (repeated measures).
    subject
        Subject id; repeated measures are paired by this id (not by row order).
    tr
        Trimming proportion in [0, 0.5); 0.2 as WRS2.
    df_correction
        ``"wrs2"`` (default, WRS2 1.1-7 exactly, including its choice of h in unbalanced
        designs) or ``"per_group"`` (each group's own h); see :data:`DfCorrection`.
    incomplete
        ``"raise"`` (default) or ``"drop"`` subjects with missing repeated measures (NaN in
        ``dv`` or a missing row); dropped subjects are listed in the result.
    between_order, within_order
        Level orders (default: categorical order, else sorted, as R's ``factor()``). The order
        of the between levels matters for ``df_correction="wrs2"`` in unbalanced designs.

    Returns
    -------
    RobustAnovaResult
        ``table`` has one row per effect (``source`` = between, within, ``between:within``)
        with ``statistic`` (the test value WRS2 prints), ``df1``, ``df2``, ``p_value``, ``n``
        and the extra columns ``q``, ``df_correction``, ``tr``.

    Raises
    ------
    DesignError
        A subject id in more than one group, missing repeated measures, levels without data,
        a group with too few subjects, or a computationally singular covariance matrix.

    See Also
    --------
    sppba, sppbb, sppbi : bootstrap tests that work when this test's matrix is singular.
    hrcstats.stats.mixed_anova : the parametric (type 3) mixed ANOVA.

    Notes
    -----
    For each group j the K columns are winsorized separately (g = floor(tr n_j) values at each
    end), giving V_j = (n_j - 1) S_w / (h_j (h_j - 1)) with h_j = n_j - 2 g_j. For a contrast
    matrix C (between: D_J x 1_K, within: 1_J x D_K, interaction: D_J x D_K) the statistic is
    F = Q / c with Q = m'C'(CVC')^-1 Cm, c = k + 2A - 6A/(k+2), df = (k, k(k+2)/(3A)) and
    p = 1 - pf(F, df1, df2), as WRS2 computes it (so p below ~1e-16 is reported as 0); with
    ``df_correction="per_group"`` p is the accurate upper tail instead.

    Differences from R: subjects are paired by ``subject`` (WRS2 pairs by row order within
    each cell and uses the id only to guess which factor is within); ids reused across groups,
    missing rows and unused levels are errors here (WRS2 silently swaps the factors or fails
    later). Like R's ``solve()``, a matrix C V C' whose reciprocal condition number (LAPACK's
    1-norm estimate ``dgecon``, as R) is below machine epsilon is an error; the message explains
    what to do.

    References
    ----------
    Wilcox, R. R. (2017). *Introduction to Robust Estimation and Hypothesis Testing* (4th ed.),
    section 8.6.1. Mair, P. & Wilcox, R. R. (2020). Robust statistical methods in R using the
    WRS2 package. *Behavior Research Methods* 52, 464-488.

    Examples
    --------
    >>> import pandas as pd
    >>> from hrcstats.stats import robust_mixed_anova
    >>> d = pd.DataFrame({
    ...     "id": [f"s{i}" for i in range(10) for _ in range(3)],
    ...     "group": ["a"] * 15 + ["b"] * 15,
    ...     "block": [1, 2, 3] * 10,
    ...     "y": [3., 4, 6, 2, 5, 5, 4, 4, 7, 3, 6, 6, 2, 3, 5,
    ...           5, 7, 9, 6, 6, 8, 4, 8, 9, 6, 7, 10, 5, 8, 8]})
    >>> res = robust_mixed_anova(d, dv="y", between="group", within="block", subject="id")
    >>> list(res.table["source"])
    ['group', 'block', 'group:block']
    """
    tr = _check_tr(tr)
    if df_correction not in ("wrs2", "per_group"):
        raise DesignError(
            f"df_correction must be 'wrs2' or 'per_group', got {df_correction!r}"
        )
    layout = mixed_layout(
        data, dv=dv, between=between, within=within, subject=subject, incomplete=incomplete,
        between_order=between_order, within_order=within_order,
    )
    try:
        tmeans, _h, h_used, results = _bwtrim_core(
            layout.y, layout.n_per_group, tr, df_correction
        )
    except _Singular as e:
        raise _singular_error(layout, tr, e.rcond, e.effects, between, within) from None
    return RobustAnovaResult(
        between=between,
        within=within,
        tr=tr,
        df_correction=df_correction,
        h_used=tuple(int(x) for x in h_used),
        dropped_subjects=layout.dropped,
        effects=np.array(results),
        between_levels=tuple(layout.between_levels),
        within_levels=tuple(layout.within_levels),
        trimmed=tmeans,
        group_sizes=layout.n_per_group,
    )


def _singular_error(
    layout: MixedLayout, tr: float, rcond: float, effects: tuple[int, ...], between: str,
    within: str,
) -> DesignError:
    n = layout.n_per_group
    K = len(layout.within_levels)
    g = np.floor(tr * n).astype(int)
    h = n - 2 * g
    names = [f"{between} (between)", f"{within} (within)", f"{between}:{within} (interaction)"]
    failed = ", ".join(names[i] for i in effects)
    sizes = ", ".join(f"{lv}: {m}" for lv, m in zip(layout.between_levels, n, strict=True))
    rank = int(np.minimum(K, n - 1).sum())
    if (g == 0).all():
        tr_hint = (f"another tr will not help here (with these group sizes tr={tr} trims "
                   "nothing already)")
    else:
        tr_hint = "a smaller tr (less Winsorizing keeps more distinct values)"
    return DesignError(
        f"the covariance matrix of the trimmed means is computationally singular for "
        f"{failed} (reciprocal condition number {rcond:.3g} < machine epsilon {_EPS:.3g}), "
        f"so the robust mixed ANOVA cannot be computed. There are too few subjects for this "
        f"many within levels at this trimming: {sizes} subjects (effective sizes h = "
        f"{[int(x) for x in h]} at tr={tr}) against {K} levels of {within!r}. Each group's "
        f"winsorized covariance matrix has rank at most n_j - 1 (here {rank} in total, less "
        f"when Winsorizing ties values), while the within-subject contrasts need {K - 1} "
        f"dimensions. What to try: fewer within levels (e.g. average adjacent blocks, or "
        f"compare the first and the last block), more subjects, {tr_hint}, or the bootstrap "
        f"tests sppba/sppbb/sppbi, which do not invert this matrix. (R's WRS2::bwtrim stops "
        f"with 'system is computationally singular' for such data.)"
    )


# --------------------------------------------------------------------------------------------
# bootstrap companions


@dataclass(frozen=True, slots=True)
class BootstrapTestResult:
    """Result of :func:`sppba`, :func:`sppbb` and :func:`sppbi`.

    Attributes
    ----------
    test
        ``"sppba"``, ``"sppbb"`` or ``"sppbi"``.
    source
        The effect tested (between, within or ``between:within``).
    estimates
        One row per contrast: ``contrast`` (WRS2's row name) and ``estimate``.
    p_value
        Bootstrap p-value.
    distance
        Distance of the null (zero) vector from the estimates (projection distance or
        Mahalanobis distance, as the test uses).
    est
        The location estimator.
    nboot
        Number of bootstrap samples.
    n
        Number of subjects.
    dropped_subjects
        Subjects left out because of missing repeated measures.
    """

    test: str
    source: str
    estimates: pd.DataFrame
    p_value: float
    distance: float
    est: Estimator
    nboot: int
    n: int
    dropped_subjects: tuple[Any, ...]

    def to_frame(self) -> pd.DataFrame:
        """One tidy row (:data:`~hrcstats.columns.RESULT_COLUMNS` plus ``test``, ``est``,
        ``nboot``): ``statistic`` is the distance of the null vector."""
        row = {
            "source": self.source, "statistic": self.distance, "df1": np.nan, "df2": np.nan,
            "p_value": self.p_value, "effect_size": np.nan, "effect_size_kind": "",
            "ci_low": np.nan, "ci_high": np.nan, "n": self.n, "test": self.test,
            "est": self.est, "nboot": self.nboot,
        }
        return pd.DataFrame([row], columns=[*RESULT_COLUMNS, "test", "est", "nboot"])


def _median(x: np.ndarray) -> np.ndarray:
    return np.median(x, axis=-1)


def _mad(x: np.ndarray, med: np.ndarray) -> np.ndarray:
    return 1.4826 * np.median(np.abs(x - med[..., None]), axis=-1)


def _mom(x: np.ndarray) -> np.ndarray:
    med = _median(x)
    mad = _mad(x, med)
    lim = 2.24 * mad
    keep = ~((x > (med + lim)[..., None]) | (x < (med - lim)[..., None]))
    return np.sum(np.where(keep, x, 0.0), axis=-1) / np.sum(keep, axis=-1)


def _onestep(x: np.ndarray) -> np.ndarray:
    med = _median(x)
    mad = _mad(x, med)
    with np.errstate(divide="ignore", invalid="ignore"):
        yy = (x - med[..., None]) / mad[..., None]
        a = np.sum(np.clip(yy, -1.28, 1.28), axis=-1)
        b = np.sum(np.abs(yy) <= 1.28, axis=-1)
        return med + mad * a / b


_ESTIMATORS = {"mom": _mom, "onestep": _onestep, "median": _median}


def _estimator(est: str) -> Any:
    if est not in _ESTIMATORS:
        raise DesignError(f"est must be 'mom', 'onestep' or 'median', got {est!r}")
    return _ESTIMATORS[est]


def _check_nboot(nboot: int) -> int:
    if isinstance(nboot, bool) or not isinstance(nboot, (int, np.integer)) or nboot < 2:
        raise DesignError(f"nboot must be an integer >= 2, got {nboot!r}")
    return int(nboot)


def _rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise DesignError(f"rng must be a numpy Generator or an int seed, got {type(rng).__name__}")


def _boot_estimates(
    x: np.ndarray, nboot: int, fn: Any, gen: np.random.Generator
) -> np.ndarray:
    """(nboot, columns) bootstrap estimates, resampling rows of x (same rows for all columns)."""
    n = x.shape[0]
    idx = gen.integers(0, n, size=(nboot, n))
    samples = x[idx]  # (nboot, n, c)
    return fn(np.moveaxis(samples, 2, 1))  # (nboot, c)


def _idealf_spread(d: np.ndarray) -> np.ndarray:
    """qu - ql of Wilcox's ideal fourths along axis 0."""
    n = d.shape[0]
    s = np.sort(d, axis=0)
    j = int(np.floor(n / 4 + 5 / 12))
    g = n / 4 - j + 5 / 12
    ql = (1 - g) * s[j - 1] + g * s[j]
    k = n - j + 1
    qu = (1 - g) * s[k - 1] + g * s[k - 2]
    return qu - ql


def _pdis(m: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Wilcox's projection distances of the rows of m from center."""
    a = m - center
    if a.shape[1] == 1:
        d = np.abs(a[:, 0])
        return d / _idealf_spread(d)
    dots = a @ a.T  # dots[j, i] = <A_j, B_i>
    bot = np.einsum("ij,ij->i", a, a)
    ok = bot != 0
    with np.errstate(divide="ignore", invalid="ignore"):
        dis = np.abs(dots[:, ok]) / np.sqrt(bot[ok])[None, :]
        scaled = dis / _idealf_spread(dis)[None, :]
    return np.nanmax(scaled, axis=1)


def _mahalanobis(m: np.ndarray, center: np.ndarray, cov: np.ndarray, *, ginv: bool) -> np.ndarray:
    a = m - center
    if ginv:
        inv = np.linalg.pinv(cov, rcond=np.sqrt(_EPS))
    else:
        inv = np.linalg.inv(cov)
    return np.einsum("ij,jk,ik->i", a, inv, a)


def _rank_r(s: np.ndarray) -> int:
    """Numerical rank as R's qr() (tolerance 1e-7)."""
    r = np.linalg.qr(s, mode="r")
    d = np.abs(np.diag(r))
    return int(np.sum(d > 1e-7 * (d.max() if d.size else 0.0)))


def _mdis_cloud(boot: np.ndarray, tvec: np.ndarray) -> tuple[np.ndarray, float]:
    """Mahalanobis distances of the bootstrap points and of zero (appended) from tvec."""
    smat = np.atleast_2d(np.cov(boot, rowvar=False))
    if not np.isfinite(smat).all():
        raise DesignError("not enough data to compute the bootstrap covariance matrix")
    full = _rank_r(smat) == smat.shape[0]
    cloud = np.vstack([boot, np.zeros(boot.shape[1])])
    d = _mahalanobis(cloud, tvec, smat, ginv=not full)
    return d[:-1], float(d[-1])


def _pairs(levels: Sequence[Any]) -> list[tuple[int, int]]:
    n = len(levels)
    return [(a, b) for a in range(n) for b in range(a + 1, n)]


def _check_finite(values: np.ndarray, est: str, what: str) -> None:
    if not np.isfinite(values).all():
        raise DesignError(
            f"the {est!r} estimator is undefined for some {what} (the median absolute "
            f"deviation is 0, e.g. because most values are equal); WRS2 returns NA or fails "
            f"here. Use est='mom' or est='median'"
        )


def _bootstrap_setup(
    data: pd.DataFrame, dv: str, between: str, within: str, subject: str,
    est: str, nboot: int, incomplete: Incomplete, between_order: Sequence[Any],
    within_order: Sequence[Any], what: str,
) -> tuple[MixedLayout, Any, int]:
    fn = _estimator(est)
    nboot = _check_nboot(nboot)
    layout = mixed_layout(
        data, dv=dv, between=between, within=within, subject=subject, incomplete=incomplete,
        between_order=between_order, within_order=within_order, what=what,
    )
    small = [f"{g!r} has {int(n)}" for g, n in zip(layout.between_levels, layout.n_per_group,
                                                    strict=True) if n < 2]
    if small:
        raise DesignError(
            f"{what} needs at least 2 subjects in every group ({', '.join(small)}): a group of "
            "one subject resamples to itself, so its bootstrap distribution has no spread and "
            "the test's statistic and p are meaningless (the statistic comes out infinite, p = 0)")
    return layout, fn, nboot


def _group_slices(n_per_group: np.ndarray) -> list[slice]:
    ends = np.cumsum(n_per_group)
    return [slice(int(e - n), int(e)) for n, e in zip(n_per_group, ends, strict=True)]


def sppba(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    within: str,
    subject: str,
    est: Estimator = "mom",
    avg: bool = True,
    nboot: int = 500,
    mdis: bool = False,
    rng: np.random.Generator | int | None = None,
    incomplete: Incomplete = "raise",
    between_order: Sequence[Any] = (),
    within_order: Sequence[Any] = (),
) -> BootstrapTestResult:
    """Bootstrap test of the between-subjects effect (WRS2 ``sppba``).

    Parameters
    ----------
    data, dv, between, within, subject
        As :func:`robust_mixed_anova`.
    est
        Location estimator; see :data:`Estimator`.
    avg
        True (default): compare the groups' estimates averaged over the within levels
        (J(J-1)/2 contrasts); False: compare the groups at every within level.
    nboot
        Bootstrap samples.
    mdis
        True: Mahalanobis distance instead of the projection distance.
    rng
        A numpy Generator or a seed (results are reproducible for a given seed).
    incomplete, between_order, within_order
        As :func:`robust_mixed_anova`.

    Returns
    -------
    BootstrapTestResult
        ``estimates`` has WRS2's contrasts (e.g. ``"TL-NoTL"`` or ``"1 TL-NoTL"``).

    Notes
    -----
    Subjects are resampled within each group (all within levels together). The p-value is the
    share of bootstrap contrast vectors farther from the estimates than the zero vector. The
    estimates are identical to WRS2's; the p-values agree in distribution only, since exact
    agreement would need R's random number generator (Mersenne-Twister with R's ``sample``).
    """
    layout, fn, nboot = _bootstrap_setup(data, dv, between, within, subject, est, nboot,
                                         incomplete, between_order, within_order, "sppba")
    gen = _rng(rng)
    J = len(layout.between_levels)
    K = len(layout.within_levels)
    cells = []
    boots = []
    for sl in _group_slices(layout.n_per_group):
        x = layout.y[sl]
        theta = fn(x.T)  # (K,)
        _check_finite(theta, est, "cells")
        boot = _boot_estimates(x, nboot, fn, gen)
        _check_finite(boot, est, "bootstrap samples")
        cells.append(theta)
        boots.append(boot)
    pairs = _pairs(layout.between_levels)
    glv = layout.between_levels
    if avg:
        mvec = np.array([t.mean() for t in cells])
        bloc = np.column_stack([bt.mean(axis=1) for bt in boots])  # (nboot, J)
        con = np.zeros((J, len(pairs)))
        for col, (a, b) in enumerate(pairs):
            con[a, col], con[b, col] = 1.0, -1.0
        labels = [f"{glv[a]}-{glv[b]}" for a, b in pairs]
    else:
        mvec = np.concatenate(cells)
        bloc = np.hstack(boots)  # (nboot, J*K) group-major
        con = np.zeros((J * K, K * len(pairs)))
        labels = []
        col = 0
        for k in range(K):
            for a, b in pairs:
                con[a * K + k, col], con[b * K + k, col] = 1.0, -1.0
                labels.append(f"{layout.within_levels[k]} {glv[a]}-{glv[b]}")
                col += 1
    tvec = mvec @ con
    bcon = bloc @ con
    if mdis:
        d_boot, d0 = _mdis_cloud(bcon, tvec)
    else:
        d = _pdis(np.vstack([bcon, np.zeros(con.shape[1])]), tvec)
        d_boot, d0 = d[:-1], float(d[-1])
    p = 1.0 - np.sum(d0 >= d_boot) / nboot
    return BootstrapTestResult(
        test="sppba", source=between,
        estimates=pd.DataFrame({"contrast": labels, "estimate": tvec}),
        p_value=float(p), distance=d0, est=est, nboot=nboot,
        n=int(layout.n_per_group.sum()), dropped_subjects=layout.dropped,
    )


def sppbb(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    within: str,
    subject: str,
    est: Estimator = "mom",
    nboot: int = 500,
    rng: np.random.Generator | int | None = None,
    incomplete: Incomplete = "raise",
    between_order: Sequence[Any] = (),
    within_order: Sequence[Any] = (),
) -> BootstrapTestResult:
    """Bootstrap test of the within-subjects effect (WRS2 ``sppbb``).

    Parameters
    ----------
    data, dv, between, within, subject, incomplete, between_order, within_order
        As :func:`robust_mixed_anova`.
    est
        Location estimator; see :data:`Estimator`.
    nboot
        Bootstrap samples.
    rng
        A numpy Generator or a seed.

    Returns
    -------
    BootstrapTestResult
        ``estimates``: the estimator of every pairwise difference score (``"1-2"``, ...).

    Notes
    -----
    The groups are pooled; for every pair of within levels the difference scores are formed
    and their location estimated. Subjects are resampled from the pooled sample and the p-value
    is the share of bootstrap vectors at least as far (Mahalanobis distance) from the estimates
    as the zero vector. As WRS2 (``rmdzero``), the covariance is that of ``bvec - bcen +
    center`` with R's recycling of the two vectors down the columns of the nboot x C matrix
    (not exactly the covariance of the bootstrap estimates when K > 2). Estimates equal WRS2's;
    p-values agree in distribution (bitwise agreement would need R's RNG).
    """
    layout, fn, nboot = _bootstrap_setup(data, dv, between, within, subject, est, nboot,
                                         incomplete, between_order, within_order, "sppbb")
    gen = _rng(rng)
    wl = layout.within_levels
    pairs = _pairs(wl)
    y = layout.y
    dif = np.column_stack([y[:, a] - y[:, b] for a, b in pairs])
    center = fn(dif.T)
    _check_finite(center, est, "difference scores")
    bvec = _boot_estimates(dif, nboot, fn, gen)
    _check_finite(bvec, est, "bootstrap samples")
    c = len(pairs)
    bcen = bvec.mean(axis=0)
    # R: var(bvec - bcen + center), vectors recycled column-major down the matrix
    lin = (np.arange(c)[None, :] * nboot + np.arange(nboot)[:, None]) % c
    shifted = bvec - bcen[lin] + center[lin]
    cmat = np.atleast_2d(np.cov(shifted, rowvar=False))
    cloud = np.vstack([bvec, np.zeros(c)])
    try:
        d = _mahalanobis(cloud, center, cmat, ginv=False)
        if not np.isfinite(d).all() or np.linalg.cond(cmat, 1) > 1 / _EPS:
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        raise DesignError(
            "the covariance matrix of the bootstrap estimates is singular (R's sppbb stops "
            "here too); try est='mom', more subjects or fewer within levels"
        ) from None
    d0 = float(d[-1])
    p = np.sum(d0 <= d[:-1]) / nboot
    return BootstrapTestResult(
        test="sppbb", source=within,
        estimates=pd.DataFrame({"contrast": [f"{wl[a]}-{wl[b]}" for a, b in pairs],
                                "estimate": center}),
        p_value=float(p), distance=d0, est=est, nboot=nboot,
        n=int(layout.n_per_group.sum()), dropped_subjects=layout.dropped,
    )


def sppbi(
    data: pd.DataFrame,
    *,
    dv: str,
    between: str,
    within: str,
    subject: str,
    est: Estimator = "mom",
    nboot: int = 500,
    rng: np.random.Generator | int | None = None,
    incomplete: Incomplete = "raise",
    between_order: Sequence[Any] = (),
    within_order: Sequence[Any] = (),
) -> BootstrapTestResult:
    """Bootstrap test of the between x within interaction (WRS2 ``sppbi``).

    Parameters
    ----------
    data, dv, between, within, subject, incomplete, between_order, within_order
        As :func:`robust_mixed_anova`.
    est
        Location estimator; see :data:`Estimator`.
    nboot
        Bootstrap samples.
    rng
        A numpy Generator or a seed.

    Returns
    -------
    BootstrapTestResult
        ``estimates``: for every pair of within levels and every pair of groups, the
        difference between the groups' estimates of the difference scores
        (``"1-2 TL-NoTL"``, ...), in WRS2's order (within pair first).

    Notes
    -----
    Within each group the difference scores of every pair of within levels are estimated and
    bootstrapped (subjects resampled within the group); the contrasts compare the groups. The
    p-value uses the Mahalanobis distance with the bootstrap covariance (a generalised inverse
    when it is rank deficient). Estimates equal WRS2's; p-values agree in distribution.
    """
    layout, fn, nboot = _bootstrap_setup(data, dv, between, within, subject, est, nboot,
                                         incomplete, between_order, within_order, "sppbi")
    gen = _rng(rng)
    wl, glv = layout.within_levels, layout.between_levels
    wpairs = _pairs(wl)
    gpairs = _pairs(glv)
    mk = len(wpairs)
    J = len(glv)
    mvec_parts = []
    boots = []
    for sl in _group_slices(layout.n_per_group):
        x = layout.y[sl]
        dif = np.column_stack([x[:, a] - x[:, b] for a, b in wpairs])
        theta = fn(dif.T)
        _check_finite(theta, est, "difference scores")
        boot = _boot_estimates(dif, nboot, fn, gen)
        _check_finite(boot, est, "bootstrap samples")
        mvec_parts.append(theta)
        boots.append(boot)
    mvec = np.concatenate(mvec_parts)  # group-major, then within pair
    bloc = np.hstack(boots)
    con = np.zeros((J * mk, mk * len(gpairs)))
    labels = []
    col = 0
    for m in range(mk):
        for a, b in gpairs:
            con[a * mk + m, col], con[b * mk + m, col] = 1.0, -1.0
            labels.append(f"{wl[wpairs[m][0]]}-{wl[wpairs[m][1]]} {glv[a]}-{glv[b]}")
            col += 1
    tvec = mvec @ con
    bcon = bloc @ con
    d_boot, d0 = _mdis_cloud(bcon, tvec)
    p = 1.0 - np.sum(d0 >= d_boot) / nboot
    return BootstrapTestResult(
        test="sppbi", source=f"{between}:{within}",
        estimates=pd.DataFrame({"contrast": labels, "estimate": tvec}),
        p_value=float(p), distance=d0, est=est, nboot=nboot,
        n=int(layout.n_per_group.sum()), dropped_subjects=layout.dropped,
    )
