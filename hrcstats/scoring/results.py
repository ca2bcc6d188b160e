"""The result of scoring one survey export."""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from hrcstats.instruments import Instrument
from hrcstats.outputs import write_csv
from hrcstats.scoring.problems import SurveyProblem

__all__ = ["SurveyScores"]


@dataclass(frozen=True)
class SurveyScores:
    """Scores of one survey export, with everything found on the way.

    Attributes
    ----------
    source
        The file scored.
    dialect, encoding
        How it was read.
    instruments
        The instruments scored, by id.
    responses
        Tidy answers: :data:`RESPONSE_COLUMNS` (``answer`` as given; ``value`` the number on
        the scale as answered, before reversal; categorical items carry their code in
        ``answer`` and NaN in ``value``).
    scores
        Tidy scores: :data:`SCORE_COLUMNS`.
    reliability
        One row per instrument, occasion and item-based subscale: ``n, k, alpha, std_alpha,
        alpha_ci_low, alpha_ci_high, omega, inter_item_r`` and the published values
        (``published``, ``published_source``, ``published_verified``).
    problems
        Every :class:`SurveyProblem`, in file order.
    notes
        Things done that are not problems (encoding, ignored rows, unmatched columns).
    """

    source: Path | None
    dialect: str
    encoding: str
    instruments: dict[str, Instrument]
    responses: pd.DataFrame
    scores: pd.DataFrame
    reliability: pd.DataFrame
    problems: tuple[SurveyProblem, ...]
    notes: tuple[str, ...]

    def wide(self) -> pd.DataFrame:
        """One row per participant (and occasion), one column ``<instrument>_<subscale>``;
        then, for every instrument without scores (the demographics), one column
        ``<instrument>_<item>`` of its answers (the category code, or the number of a numeric
        item), so that characteristics such as age and gender export as covariates."""
        s = self.scores
        extra = self._unscored_columns()
        if s.empty and extra is None:
            return pd.DataFrame(columns=["participant"])
        index = ["participant", "group", "occasion"]
        if s.empty:
            assert extra is not None
            wide = extra
            order: list[str] = []
        else:
            s = s.assign(column=s["instrument"] + "_" + s["subscale"])
            order = list(dict.fromkeys(s["column"]))
            wide = s.pivot_table(index=index, columns="column", values="score",
                                 aggfunc="first", dropna=False, sort=False)
            wide = wide.reindex(columns=order).reset_index()
            wide.columns.name = None
            first_row = s.drop_duplicates(["participant", "occasion"])
            wide = wide.set_index(["participant", "occasion"]).loc[
                list(zip(first_row["participant"], first_row["occasion"], strict=True))
            ].reset_index()
            wide = wide[["participant", "group", "occasion", *order]]
            if extra is not None:  # the scores' rows in their order, then rows without scores
                keys = pd.MultiIndex.from_frame(wide[index])
                rest = extra[~pd.MultiIndex.from_frame(extra[index]).isin(keys)]
                wide = pd.concat([wide.merge(extra, on=index, how="left", sort=False), rest],
                                 ignore_index=True)
        if (wide["group"] == "").all():
            wide = wide.drop(columns="group")
        if (wide["occasion"] == "").all():
            wide = wide.drop(columns="occasion")
        return wide.reset_index(drop=True)

    def _unscored_columns(self) -> pd.DataFrame | None:
        r = self.responses
        if r.empty:
            return None
        scored = set(self.scores["instrument"]) if not self.scores.empty else set()
        r = r[~r["instrument"].isin(scored)]
        if r.empty:
            return None
        r = r.assign(column=r["instrument"] + "_" + r["item"],
                     cell=r["value"].astype(object).where(r["value"].notna(), r["answer"]))
        order = list(dict.fromkeys(r["column"]))
        index = ["participant", "group", "occasion"]
        table = r.pivot_table(index=index, columns="column", values="cell", aggfunc="first",
                              dropna=False, sort=False)
        table = table.reindex(columns=order).reset_index()
        table.columns.name = None
        return table

    def to_frame(self) -> pd.DataFrame:
        return self.wide()

    def to_csv(self, path: str | os.PathLike[str] | None = None) -> str:
        """Write :meth:`wide` as CSV (to ``path`` if given) and return the text; floats with up
        to 10 significant digits, ``\\n`` line ends, so the output is byte-stable. Text cells
        a spreadsheet would run as formulas get a leading quote
        (:func:`hrcstats.outputs.write_csv`; :func:`hrcstats.outputs.read_csv` reads them
        back unchanged)."""
        wide = self.wide()
        buffer = io.StringIO()
        write_csv(wide, buffer, index=False, float_format="%.10g")
        if path is not None:
            write_csv(wide, path, index=False, float_format="%.10g")
        return buffer.getvalue()
