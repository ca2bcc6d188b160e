"""Keyed scoring: reverse keys, the minimum-answered rule, prorated sums, derived scores."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
import pandas as pd

from hrcstats.errors import DesignError
from hrcstats.instruments import Instrument, Subscale, load_instrument

__all__ = ["ScoreMethod", "keyed", "score_items"]

ScoreMethod = Literal["instrument", "mean", "sum"]

Column = Callable[[str], np.ndarray]
Scored = tuple[np.ndarray, np.ndarray, int]
"""(score, items answered, items) of one subscale, per response."""


def keyed(values: np.ndarray, keys: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Answers with reverse-keyed items (``key < 0``) as ``lo + hi - x``."""
    return np.where(keys < 0, lo + hi - values, values)


def _check_method(method: str) -> None:
    if method not in ("instrument", "mean", "sum"):
        raise DesignError(f"method must be 'instrument', 'mean' or 'sum', got {method!r}")


def _item_score(inst: Instrument, sub: Subscale, column: Column, n: int, method: ScoreMethod,
                flip: bool) -> Scored:
    """A subscale from its items: keyed, the mean of the answered ones (times the number of
    items for a sum), NaN below the minimum answered, then the subscale's transform."""
    ids = list(sub.items)
    x = np.column_stack([column(i) for i in ids]) if ids else np.empty((n, 0))
    keys = np.array([inst.item(i).key for i in ids], dtype=float) * (-1 if flip else 1)
    x = keyed(x, keys, inst.scale.min, inst.scale.max)
    answered = (~np.isnan(x)).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.nansum(x, axis=1) / answered
    m = sub.method or inst.method
    if method != "instrument" and sub.transform is None:
        m = method
    score = mean * len(ids) if m == "sum" else mean
    score = np.where(answered >= inst.required_answers(sub), score, np.nan)
    if sub.transform is not None:
        offset, mult = sub.transform
        score = (score + offset) * mult
    return score, answered, len(ids)


def _derived_score(inst: Instrument, sub: Subscale, done: dict[str, np.ndarray],
                   column: Column, n: int, method: ScoreMethod) -> Scored:
    """A weighted sum of other subscales (NaN when one of them is NaN)."""
    score = np.zeros(n)
    for term, weight in sub.terms.items():
        score_t = (done[term] if term in done else
                   _item_score(inst, inst.subscale(term), column, n, method, False)[0])
        score = score + weight * score_t
    answered = np.zeros(n, dtype=int)
    k = 0
    for term in sub.terms:
        base = inst.subscale(term)
        k += len(base.items)
        answered = answered + np.sum(
            [~np.isnan(column(i)) for i in base.items], axis=0).astype(int)
    return score, answered, k


def score_items(
    values: pd.DataFrame,
    instrument: Instrument | str,
    *,
    method: ScoreMethod = "instrument",
    optional: Sequence[str] = (),
) -> pd.DataFrame:
    """Score a numeric item table with an instrument's key (the vectorised core).

    Parameters
    ----------
    values
        One row per response, one column per item id (numbers on the instrument's scale, as
        answered, NOT yet reversed; NaN = unanswered). Items that are absent count as
        unanswered.
    instrument
        The instrument or its id.
    method
        ``"instrument"`` (default: the instrument's rule), or force ``"mean"`` / ``"sum"`` for
        subscales without a transform.
    optional
        Ids of optional subscales to compute as well (``"N"``, ``"thesis_difference"``).

    Returns
    -------
    pandas.DataFrame
        Same index as ``values``; for every subscale ``s`` the columns ``s`` (score),
        ``s__n_answered`` and ``s__n_items``.

    Notes
    -----
    Reverse-keyed items are ``min + max - x`` with the declared scale ends. A subscale needs
    ``Instrument.required_answers`` answered items, else its score is NaN; a sum is prorated
    (``n_items x`` the mean of the answered items). A ``reverse_of`` score flips every key of
    its source subscale; ``terms`` scores are weighted sums of other scores (NaN when one is
    NaN).
    """
    inst = load_instrument(instrument) if isinstance(instrument, str) else instrument
    _check_method(method)
    wanted = set(optional)
    unknown = wanted - {s.id for s in inst.subscales}
    if unknown:
        raise DesignError(f"{inst.id} has no subscale {sorted(unknown)}; optional subscales "
                          f"are {[s.id for s in inst.subscales if s.optional]}")
    n = len(values)
    cache: dict[str, np.ndarray] = {}

    def column(item_id: str) -> np.ndarray:
        if item_id not in cache:
            cache[item_id] = (values[item_id].to_numpy(dtype=float) if item_id in values
                              else np.full(n, np.nan))
        return cache[item_id]

    wanted_subs = [s for s in inst.subscales if not (s.optional and s.id not in wanted)]
    scored: dict[str, Scored] = {}
    for sub in wanted_subs:
        if sub.items:
            scored[sub.id] = _item_score(inst, sub, column, n, method, False)
        elif sub.reverse_of:
            scored[sub.id] = _item_score(inst, inst.subscale(sub.reverse_of), column, n, method,
                                         True)
    done = {k: v[0] for k, v in scored.items()}
    for sub in wanted_subs:
        if sub.terms:
            scored[sub.id] = _derived_score(inst, sub, done, column, n, method)
    out: dict[str, np.ndarray] = {}
    for sub_id, (score, answered, k) in scored.items():
        out[sub_id], out[f"{sub_id}__n_answered"], out[f"{sub_id}__n_items"] = (
            score, answered, np.full(n, k))
    return pd.DataFrame(out, index=values.index)
