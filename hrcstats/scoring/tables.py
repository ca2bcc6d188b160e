"""The tidy tables scoring returns: their columns, and empty ones."""

from __future__ import annotations

import pandas as pd

__all__ = ["RESPONSE_COLUMNS", "SCORE_COLUMNS", "empty_responses", "empty_scores"]

SCORE_COLUMNS: tuple[str, ...] = (
    "participant", "group", "occasion", "instrument", "subscale", "score", "n_items",
    "n_answered",
)
"""Columns of the tidy scores table (one row per participant, occasion and subscale)."""

RESPONSE_COLUMNS: tuple[str, ...] = (
    "participant", "group", "occasion", "instrument", "item", "answer", "value", "column", "row",
)
"""Columns of the tidy responses table (one row per participant, occasion and item)."""


def empty_scores() -> pd.DataFrame:
    """An empty tidy scores table."""
    return pd.DataFrame({c: pd.Series(dtype=float if c == "score" else
                                      int if c.startswith("n_") else str)
                         for c in SCORE_COLUMNS})


def empty_responses() -> pd.DataFrame:
    """An empty tidy responses table."""
    return pd.DataFrame({c: pd.Series(dtype=float if c == "value" else
                                      int if c == "row" else str)
                         for c in RESPONSE_COLUMNS})
