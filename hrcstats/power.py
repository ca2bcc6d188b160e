"""Power of the report's tests by resampling the participants of finished study folders, and
the per-study summary that sweeps of many studies gather.

The study folders may be simulated (``simstudy sweep`` writes them, and ``simstudy power``
simulates a pool, then calls :func:`power_analysis`) or real: a pilot study, or a finished
study whose follow-up is being planned (``hrcstats power STUDY... --n 4,8,16 --out power/``).

Method
------
1. **A pool of participants per condition.** One or more study folders with the same design.
   For every participant the per-block test measures are computed once, as the report computes
   them (:func:`hrcstats.measures.block_measures` of the test games): the mean score of the
   last test block every participant completed, and the block means of the normalised
   travelled distance over test blocks 1 to that block.
2. **Many designs per n.** A design of n per group draws n participants from each group's
   pool, independently, uniformly *with replacement*. On each design the report's tests run
   exactly as the report runs them: the two-sided Mann-Whitney U test of the last-block mean
   score (:func:`hrcstats.stats.mann_whitney`, groups in the design's order) and the robust
   mixed ANOVA on 20 % trimmed means (:func:`hrcstats.stats.robust_mixed_anova`, WRS2's
   ``bwtrim``) of the block mean normalised distance, whose group and group x block effects
   are kept. A participant drawn twice enters as two subjects.
3. **Power** of a test at level alpha is the share of designs with p < alpha, for every alpha
   from the same designs. Its interval is the Clopper-Pearson (exact binomial) interval of that
   share. A design on which ``bwtrim`` cannot be computed (with few participants per group the
   trimmed covariance matrix is singular) counts as *not significant*, as it would in a real
   study whose analysis cannot be run; the number of such designs is reported beside the power.

Assumptions, and what the draws cannot show
-------------------------------------------
- Participants are independent given their condition. In a simulated study this holds by
  construction (each simulated participant has their own random streams and profile, and
  each agent its own gradient). It does not model what makes real participants dependent (a
  shared experimenter, the day, word of mouth).
- The curve is the power under the *pool's* empirical distribution (the bootstrap principle),
  not under the population, and the interval covers only the Monte-Carlo error of the draws,
  not the error of the pool: another pool (other seeds, other people) gives another curve. A
  small real pilot is a noisy pool: its curve says what designs drawn from these very people
  would show.
- Resampling with replacement from m participants per group repeats participants: a design of
  n holds on average m (1 - (1 - 1/m)^n) distinct ones, 63 % when n = m and 88 % when
  m = 4 n. Repeats tie ranks and winsorized values, make designs more alike than independent
  samples are, and so make the curve too smooth and its interval too narrow when n approaches
  m. Use a pool of at least four times the largest n per condition; ``distinct_share`` in the
  power table gives the measured share, and a note warns when the pool is smaller.
- The draws cannot show effects, or kinds of participants, that are not in the pool: the tails
  of the distribution beyond the pool's extremes, or how power changes under another protocol
  or agent configuration.

Examples
--------
>>> from hrcstats.datasets import example_study_path
>>> from hrcstats.power import pool_from_studies, power_analysis
>>> pool = pool_from_studies([example_study_path()])
>>> pool.groups, pool.sizes
(('NoTL', 'TL'), (8, 8))
>>> result = power_analysis(pool, n_per_group=[4], draws=20, seed=0)
>>> print(result.power[["test", "n_per_group", "draws"]].head(1).to_string(index=False))
        test  n_per_group  draws
mann_whitney            4     20
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from hrcstats.errors import DesignError, HrcStatsError, StudyError
from hrcstats.machine import available_memory, format_size
from hrcstats.outputs import check_output_folder, replace_output, write_csv

if TYPE_CHECKING:
    from matplotlib.axes import Axes

# The statistics, the study loader and the figures are imported where they are used: a sweep
# that finds every study finished reads the kept rows and imports none of them (seconds).

__all__ = [
    "ANOVA_DV",
    "FILES",
    "MW_DV",
    "SUMMARY_TEST_COLUMNS",
    "TESTS",
    "TR",
    "WRITER",
    "Pool",
    "PowerResult",
    "check_power_folder",
    "check_power_settings",
    "clopper_pearson",
    "plot_effect_sizes",
    "plot_power_curve",
    "pool_from_studies",
    "power_analysis",
    "power_bytes",
    "study_blocks",
    "study_folders",
    "summarise_study",
    "write_power",
]

MW_DV = "mean_score"
"""The Mann-Whitney test compares the participants' mean score of the last test block, as the
report's "Group differences in the first and last test block"."""

ANOVA_DV = "mean_normalized_distance"
"""The robust mixed ANOVA analyses the block mean of the normalised travelled distance, as the
report's "Robust mixed ANOVA on normalised distance"."""

TR = 0.2
"""Trimming proportion of the robust mixed ANOVA (the report's default, WRS2's)."""

TESTS = {
    "mann_whitney": ("last-block Mann-Whitney U", MW_DV, "mw_p"),
    "bwtrim_group": ("robust ANOVA: group", ANOVA_DV, "anova_group_p"),
    "bwtrim_interaction": ("robust ANOVA: group x block", ANOVA_DV, "anova_interaction_p"),
}
"""The tests of every design: name -> (label, dependent variable, p-value column of the
effects table)."""

SUMMARY_TEST_COLUMNS = (
    "last_block", "mw_u_group", "mw_u", "mw_p", "mw_rank_biserial", "mw_method",
    "anova_group_f", "anova_group_df1", "anova_group_df2", "anova_group_p",
    "anova_interaction_f", "anova_interaction_df1", "anova_interaction_df2",
    "anova_interaction_p", "note",
)
"""The columns of :func:`summarise_study`'s rows after the block medians, in order."""

_EFFECT_COLUMNS = ("mw_u", "mw_p", "mw_rank_biserial", "mw_hodges_lehmann", "anova_computed",
                   "anova_group_f", "anova_group_p", "anova_interaction_f",
                   "anova_interaction_p")


# --------------------------------------------------------------------------------------------
# Finished study folders


def study_folders(paths: Sequence[str | os.PathLike[str]], *, use: str) -> list[Path]:
    """The study folders of ``paths``: study folders themselves, or folders holding study
    folders (a sweep's folder, its ``studies/`` folder), whose studies are taken in name order.
    ``use`` names what they are for in the errors ("the check", "the pool").

    Raises
    ------
    hrcstats.StudyError
        A path holds no study, none is given, or a study folder is given twice.
    """
    folders: list[Path] = []
    for p in map(Path, paths):
        if (p / "study.toml").is_file():
            folders.append(p)
            continue
        inner = p / "studies" if (p / "studies").is_dir() else p
        found = sorted(s.parent for s in inner.glob("*/study.toml"))
        if not found:
            raise StudyError(f"{p} is neither a study folder (with study.toml) nor a folder "
                             "of study folders (such as a simstudy sweep's folder)")
        folders.extend(found)
    if not folders:
        raise StudyError(f"give at least one study folder for {use}")
    seen: dict[Path, Path] = {}
    for f in folders:
        key = f.resolve()
        if key in seen:
            raise StudyError(f"the study {f} is given twice (also as {seen[key]}); each "
                             f"study may enter {use} once")
        seen[key] = f
    return folders


def study_blocks(path: str | os.PathLike[str]) -> tuple[pd.DataFrame, tuple[str, ...], int]:
    """The test blocks of a finished study, as the report derives them.

    Returns
    -------
    tuple
        The per-participant block table of the test games (:func:`hrcstats.measures.
        block_measures`), the study's groups in their design order, and the last test block
        that every participant completed.

    Raises
    ------
    hrcstats.HrcStatsError
        The folder cannot be read, or it has no test games.
    """
    from hrcstats.measures import block_measures
    from hrcstats.study import load_study

    study = load_study(path)
    test = study.games[study.games["phase"] == "test"]
    if test.empty:
        raise StudyError(f"{path} has no test games")
    blocks = block_measures(test)
    last = int(blocks.groupby("participant", observed=True)["block"].max().min())
    groups = tuple(study.groups) or tuple(sorted(blocks["group"].astype(str).unique()))
    return blocks, groups, last


def _groups_phrase(groups: Sequence[str]) -> str:
    """``"one group (NoTL)"``, ``"3 groups (NoTL, LfD, PPR)"``: for messages."""
    count = "one group" if len(groups) == 1 else f"{len(groups)} groups"
    return f"{count} ({', '.join(groups)})"


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return text or type(e).__name__


def summarise_study(path: str | os.PathLike[str]) -> pd.DataFrame:
    """The results-table rows of one finished study: one row per group.

    Parameters
    ----------
    path
        A study folder.

    Returns
    -------
    pandas.DataFrame
        Columns ``group, n`` (participants of the group), ``median_score_block_<b>`` for every
        test block b (median over the group's participants of their block mean score),
        ``last_block`` (the last test block every participant completed); on the row of every
        group but the first (the reference), the last-block Mann-Whitney test of the block mean
        score of the reference against this group (``mw_u_group``: the reference, whose U
        ``mw_u`` is, ``mw_p``, ``mw_rank_biserial``: positive when the reference scores
        higher, ``mw_method``); the robust mixed ANOVA (WRS2 ``bwtrim``, 20 % trimming) of the
        block mean normalised distance over blocks 1 to ``last_block``, all groups together,
        on every row (``anova_group_f, _df1, _df2, _p`` and the same for
        ``anova_interaction``); and ``note``: why a test could not be computed, empty
        otherwise.

    Raises
    ------
    hrcstats.HrcStatsError
        The study cannot be read.

    Notes
    -----
    The tests are called as :mod:`hrcstats.report` calls them: Mann-Whitney two-sided with the
    two groups in the design's order (U is the first group's; scipy's choice of the exact or
    the asymptotic p), ``robust_mixed_anova(dv, between="group", within="block",
    subject="participant", tr=0.2)``. A study with one group has nothing to compare.
    """
    from hrcstats.stats import mann_whitney, robust_mixed_anova

    blocks, groups, last = study_blocks(path)
    notes: list[str] = []
    anova: dict[str, Any] = {c: np.nan for c in SUMMARY_TEST_COLUMNS if c.startswith("anova_")}
    if len(groups) >= 2:
        d = blocks.loc[blocks["block"] <= last, ["participant", "group", "block", ANOVA_DV]]
        try:
            t = robust_mixed_anova(d, dv=ANOVA_DV, between="group", within="block",
                                   subject="participant", tr=TR).table
            for key, effect in (("group", t.iloc[0]), ("interaction", t.iloc[2])):
                for col, src in (("f", "statistic"), ("df1", "df1"), ("df2", "df2"),
                                 ("p", "p_value")):
                    anova[f"anova_{key}_{col}"] = float(effect[src])
        except HrcStatsError as e:
            notes.append(f"robust mixed ANOVA not computed: {_one_line(e)}")
    else:
        notes.append(f"no test computed: the study has {_groups_phrase(groups)}; the tests "
                     "compare groups")
    last_rows = blocks.loc[blocks["block"] == last, ["participant", "group", MW_DV]]
    medians = blocks.groupby(["group", "block"], observed=True)[MW_DV].median()
    n = blocks.groupby("group", observed=True)["participant"].nunique()
    rows = []
    for i, g in enumerate(groups):
        row: dict[str, Any] = {"group": g, "n": int(n.get(g, 0))}
        for b in sorted(blocks["block"].unique()):
            row[f"median_score_block_{int(b)}"] = float(medians.get((g, b), np.nan))
        mw: dict[str, Any] = {"mw_u_group": "", "mw_u": np.nan, "mw_p": np.nan,
                              "mw_rank_biserial": np.nan, "mw_method": ""}
        own = list(notes)
        if i > 0:
            pair = (groups[0], g)
            try:
                r = mann_whitney(last_rows[last_rows["group"].isin(pair)], dv=MW_DV,
                                 between="group", order=pair).iloc[0]
                mw.update(mw_u_group=str(r["u_group"]), mw_u=float(r["statistic"]),
                          mw_p=float(r["p_value"]), mw_rank_biserial=float(r["effect_size"]),
                          mw_method=str(r["method"]))
            except HrcStatsError as e:
                own.insert(0, f"Mann-Whitney test not computed: {_one_line(e)}")
        rows.append({**row, "last_block": last, **mw, **anova, "note": "; ".join(own)})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# The pool


@dataclass(frozen=True, eq=False)
class Pool:
    """Simulated participants per condition, with the measures the tests need.

    Build one with :func:`pool_from_studies` or :meth:`from_blocks`.
    """

    groups: tuple[str, str]
    """the two conditions, in the order of the tests (U is the first group's)"""
    participants: tuple[tuple[str, ...], tuple[str, ...]]
    """participant ids per group (``study/participant`` when from study folders)"""
    last_score: tuple[np.ndarray, np.ndarray]
    """per group: each participant's mean score in the last test block (the Mann-Whitney DV)"""
    distance: tuple[np.ndarray, np.ndarray]
    """per group: (participants, blocks) array of block mean normalised distances (bwtrim's
    DV), test blocks 1 to :attr:`last_block`"""
    last_block: int
    """the last test block that every participant of the pool completed"""

    @classmethod
    def from_blocks(cls, blocks: pd.DataFrame, *, groups: Sequence[str]) -> Pool:
        """A pool from a block table (one row per participant and test block).

        Parameters
        ----------
        blocks
            Columns ``participant, group, block, mean_score, mean_normalized_distance``
            (what :func:`hrcstats.measures.block_measures` returns for test games). Participant
            ids must be unique across the whole table.
        groups
            The two conditions to compare, in order.
        """
        missing = {"participant", "group", "block", MW_DV, ANOVA_DV} - set(blocks.columns)
        if missing:
            raise DesignError(f"the block table lacks the columns {sorted(missing)}")
        groups = tuple(str(g) for g in groups)
        if len(groups) != 2 or groups[0] == groups[1]:
            raise DesignError(f"a power analysis compares two groups, got {list(groups)}")
        b = blocks.assign(group=blocks["group"].astype(str),
                          participant=blocks["participant"].astype(str))
        per_participant = b.groupby("participant")["group"].nunique()
        if (per_participant > 1).any():
            pid = per_participant.index[per_participant > 1][0]
            raise DesignError(f"participant {pid!r} appears in more than one group; "
                              "participant ids must be unique across the pool")
        present = sorted(b["group"].unique())
        for g in groups:
            if g not in present:
                raise DesignError(f"the pool has no participants of group {g!r}; its groups "
                                  f"are {present}")
        b = b[b["group"].isin(groups)]
        last = int(b.groupby("participant")["block"].max().min())
        b = b[b["block"] <= last]
        counts = b.groupby("participant")["block"].nunique()
        if (counts != last).any():
            pid = counts.index[counts != last][0]
            raise DesignError(f"participant {pid!r} lacks some of test blocks 1 to {last}")
        ids, scores, dists = [], [], []
        for g in groups:
            part = b[b["group"] == g].sort_values(["participant", "block"], kind="stable")
            order = sorted(part["participant"].unique())
            ids.append(tuple(order))
            scores.append(part.loc[part["block"] == last, MW_DV].to_numpy(dtype=float))
            dists.append(part[ANOVA_DV].to_numpy(dtype=float).reshape(len(order), last))
        return cls(groups=(groups[0], groups[1]), participants=(ids[0], ids[1]),
                   last_score=(scores[0], scores[1]), distance=(dists[0], dists[1]),
                   last_block=last)

    @property
    def sizes(self) -> tuple[int, int]:
        """Participants per group."""
        return len(self.participants[0]), len(self.participants[1])

    def summary(self) -> str:
        """``"40 NoTL and 40 LfD participants, test blocks 1 to 6"``: for messages."""
        return (f"{self.sizes[0]} {self.groups[0]} and {self.sizes[1]} {self.groups[1]} "
                f"participants, test blocks 1 to {self.last_block}")

    def to_frame(self) -> pd.DataFrame:
        """One row per participant: ``participant, group, last_score`` and the block means of
        the normalised distance as ``distance_block_<b>``."""
        frames = []
        for g, ids, s, d in zip(self.groups, self.participants, self.last_score,
                                self.distance, strict=True):
            f = pd.DataFrame({"participant": ids, "group": g, "last_score": s})
            for k in range(self.last_block):
                f[f"distance_block_{k + 1}"] = d[:, k]
            frames.append(f)
        return pd.concat(frames, ignore_index=True)


def pool_from_studies(paths: Sequence[str | os.PathLike[str]], *,
                      groups: Sequence[str] | None = None) -> Pool:
    """A pool of the participants of study folders.

    Parameters
    ----------
    paths
        Study folders, or folders holding study folders (such as a sweep's ``studies/``
        folder or the sweep's folder itself); the studies of a folder are taken in name order.
    groups
        The two conditions to compare, in order (default: the studies' groups, when they have
        exactly two).

    Raises
    ------
    hrcstats.StudyError
        A path holds no study, the studies do not share one design, or the groups are not two.
    """
    folders = study_folders(paths, use="the pool")
    names = [f.name for f in folders]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise StudyError(f"two pool studies are both named {twice[0]!r}; the participants "
                         "are told apart by study folder name, so rename one")
    frames, designs = [], []
    labels: dict[tuple[str, ...], Path] = {}
    for f in folders:
        try:
            blocks, study_groups, _ = study_blocks(f)
        except StudyError as e:
            raise StudyError([f"pool study {f}: {p}" for p in e.problems]) from None
        except HrcStatsError as e:
            raise StudyError(f"pool study {f}: {' '.join(str(e).split())}") from None
        labels.setdefault(tuple(blocks.drop_duplicates("block")["block_label"].astype(str)), f)
        designs.append(study_groups)
        frames.append(blocks.assign(participant=f.name + "/" + blocks["participant"].astype(str)))
    if len(labels) > 1:
        (a, fa), (b, fb) = list(labels.items())[:2]
        raise StudyError(f"the pool's studies have different test blocks ({fa.name}: "
                         f"{list(a)}; {fb.name}: {list(b)}); pool studies of one design")
    if groups is None:
        seen: list[str] = []
        for d in designs:
            seen.extend(g for g in d if g not in seen)
        if len(seen) != 2:
            raise DesignError(
                f"the pool's studies have {_groups_phrase(seen)}; a power analysis compares "
                "two: " + ("choose them with groups=[A, B] (--groups A,B)" if len(seen) > 2
                           else "give studies with two groups"))
        groups = seen
    return Pool.from_blocks(pd.concat(frames, ignore_index=True), groups=groups)


# --------------------------------------------------------------------------------------------
# The draws


def clopper_pearson(successes: int, trials: int, confidence: float = 0.95
                    ) -> tuple[float, float]:
    """Clopper-Pearson (exact) confidence interval of a binomial proportion.

    The bounds are the alpha/2 quantile of Beta(k, n - k + 1) and the 1 - alpha/2 quantile of
    Beta(k + 1, n - k), with 0 when k = 0 and 1 when k = n (Clopper & Pearson, 1934).
    """
    if trials < 1 or not 0 <= successes <= trials:
        raise DesignError(f"need 0 <= successes <= trials and trials >= 1, got "
                          f"{successes} of {trials}")
    if not 0 < confidence < 1:
        raise DesignError(f"confidence must be between 0 and 1, got {confidence}")
    a = 1 - confidence
    from scipy.stats import beta

    lo = 0.0 if successes == 0 else float(beta.ppf(a / 2, successes,
                                                         trials - successes + 1))
    hi = 1.0 if successes == trials else float(beta.ppf(1 - a / 2, successes + 1,
                                                              trials - successes))
    return lo, hi


@dataclass(frozen=True, slots=True)
class PowerResult:
    """Result of :func:`power_analysis`.

    Attributes
    ----------
    power
        One row per test, n and alpha: ``test`` (a key of :data:`TESTS`), ``label``, ``dv``,
        ``n_per_group``, ``alpha``, ``draws``, ``significant`` (designs with p < alpha),
        ``not_computed`` (designs on which the test could not be computed, counted as not
        significant), ``power`` (= significant / draws), ``ci_low``, ``ci_high`` (Clopper-
        Pearson at ``confidence``), ``confidence``, ``distinct_share`` (mean share of distinct
        pool participants in a design's groups).
    effects
        One row per design: ``n_per_group, draw, distinct_share``, the Mann-Whitney test's
        ``mw_u, mw_p, mw_rank_biserial`` (positive when the first group tends to score higher),
        ``mw_hodges_lehmann`` (median score difference first - second), and the robust ANOVA's
        ``anova_computed, anova_group_f, anova_group_p, anova_interaction_f,
        anova_interaction_p`` (NaN when not computed).
    effect_sizes
        The distribution of the effect sizes per n: ``n_per_group, effect, computed, mean,
        q025, median, q975`` for the rank-biserial correlation, the Hodges-Lehmann shift and
        the two robust ANOVA F statistics.
    pool_tests
        The same tests on the whole pool (one row, columns of ``effects``): the effect the
        designs are drawn around.
    groups
        The two conditions compared.
    pool_sizes
        Participants per group in the pool.
    notes
        Sentences a reader must see: designs on which a test could not be computed and why, a
        pool too small for the largest n.
    seed, draws, alphas, confidence
        The analysis' settings.
    """

    power: pd.DataFrame
    effects: pd.DataFrame
    effect_sizes: pd.DataFrame
    pool_tests: pd.DataFrame
    groups: tuple[str, str]
    pool_sizes: tuple[int, int]
    notes: tuple[str, ...]
    seed: int
    draws: int
    alphas: tuple[float, ...]
    confidence: float

    def to_frame(self) -> pd.DataFrame:
        """The power table."""
        return self.power

    def summary_lines(self) -> list[str]:
        """What a command prints: every note, then per test the power at the first alpha for
        each n with its interval."""
        lines = [f"note: {note}" for note in self.notes]
        first = self.power[self.power["alpha"] == self.alphas[0]]
        for _, part in first.groupby("test", sort=False):
            lines.append(f"power of {part['label'].iloc[0]} at alpha {self.alphas[0]:g}: "
                         + ", ".join(f"n={r.n_per_group} {r.power:.2f} [{r.ci_low:.2f}, "
                                     f"{r.ci_high:.2f}]" for r in part.itertuples()))
        return lines


def _tests(groups: tuple[str, str], score: tuple[np.ndarray, np.ndarray],
           dist: tuple[np.ndarray, np.ndarray]) -> tuple[dict[str, Any], str]:
    """The report's tests on one design; returns the effects row and why bwtrim failed."""
    from hrcstats.stats import mann_whitney, robust_mixed_anova

    na, nb = len(score[0]), len(score[1])
    row: dict[str, Any] = dict.fromkeys(_EFFECT_COLUMNS, np.nan)
    mw = mann_whitney(pd.DataFrame({"group": [groups[0]] * na + [groups[1]] * nb,
                                    MW_DV: np.concatenate(score)}),
                      dv=MW_DV, between="group", order=groups).iloc[0]
    row.update(mw_u=float(mw["statistic"]), mw_p=float(mw["p_value"]),
               mw_rank_biserial=float(mw["effect_size"]),
               mw_hodges_lehmann=float(mw["hodges_lehmann"]))
    k = dist[0].shape[1]
    ids = np.repeat([f"d{i + 1:03d}" for i in range(na + nb)], k)
    long = pd.DataFrame({"participant": ids,
                         "group": np.repeat([groups[0]] * na + [groups[1]] * nb, k),
                         "block": np.tile(np.arange(1, k + 1), na + nb),
                         ANOVA_DV: np.concatenate([dist[0].ravel(), dist[1].ravel()])})
    try:
        t = robust_mixed_anova(long, dv=ANOVA_DV, between="group", within="block",
                               subject="participant", tr=TR).effects
    except HrcStatsError as e:
        row["anova_computed"] = False
        return row, " ".join(str(e).split())
    row.update(anova_computed=True, anova_group_f=float(t[0, 1]), anova_group_p=float(t[0, 4]),
               anova_interaction_f=float(t[2, 1]), anova_interaction_p=float(t[2, 4]))
    return row, ""


def check_power_settings(n_per_group: Sequence[int], draws: int, alphas: Sequence[float],
                         confidence: float = 0.95
                         ) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """Refuse settings :func:`power_analysis` cannot use, before any work: bad values, and
    designs whose robust ANOVA would need more memory than the machine has
    (:func:`power_bytes`); return the group sizes and significance levels."""
    ns = tuple(n_per_group)
    if not ns or any(isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2
                     for n in ns):
        raise DesignError(f"n per group must be whole numbers >= 2, got {list(ns)}")
    if len(set(ns)) != len(ns):
        raise DesignError(f"n per group lists a value twice: {list(ns)}")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise DesignError(f"draws must be a whole number >= 1, got {draws!r}")
    al = tuple(float(a) for a in alphas)
    if not al or any(not 0 < a < 1 for a in al) or len(set(al)) != len(al):
        raise DesignError(f"alphas must be distinct numbers between 0 and 1, got {list(al)}")
    if not 0 < confidence < 1:
        raise DesignError(f"confidence must be between 0 and 1, got {confidence}")
    ns = tuple(int(n) for n in ns)
    needed, have = power_bytes(ns, draws), available_memory()
    if have and needed > have:
        raise DesignError(f"a power analysis of {draws:,} designs per n for n up to {max(ns):,} "
                          f"needs about {format_size(needed)} of memory, more than the "
                          f"{format_size(have)} available on this machine; evaluate fewer "
                          "designs (--draws) or smaller n")
    return ns, al


def power_bytes(n_per_group: Sequence[int], draws: int) -> int:
    """An upper estimate of the memory of :func:`power_analysis`: one row of test results a
    design (about 1 KB) and the robust ANOVA of the largest design, whose matrices grow with
    the square of the participants (8 n^2 bytes each, a few at once)."""
    return 1_000 * draws * len(n_per_group) + 4 * 8 * (2 * max(n_per_group)) ** 2


def power_analysis(pool: Pool, *, n_per_group: Sequence[int], draws: int = 1000,
                   alphas: Sequence[float] = (0.05,), seed: int = 0,
                   confidence: float = 0.95) -> PowerResult:
    """Power of the report's tests for designs of n participants per group, from a pool.

    Parameters
    ----------
    pool
        The simulated participants (:func:`pool_from_studies`).
    n_per_group
        Group sizes to evaluate.
    draws
        Designs per n.
    alphas
        Significance levels; all from the same designs.
    seed
        Seed of the draws. The designs of one n depend only on the seed and that n, so adding
        another n leaves the others unchanged.
    confidence
        Level of the Clopper-Pearson intervals.

    Returns
    -------
    PowerResult
        Power per test, n and alpha; every design's test results; the distribution of the
        effect sizes.

    Raises
    ------
    hrcstats.DesignError
        Bad settings.

    Notes
    -----
    See the module documentation for the method and its assumptions. A test is significant
    when p < alpha; a design on which a test cannot be computed (or gives no p-value) is not
    significant and is counted in ``not_computed``.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise DesignError(f"the seed of the draws must be a whole number >= 0, got {seed!r}")
    ns, al = check_power_settings(n_per_group, draws, alphas, confidence)
    sizes = pool.sizes
    rows, failures = [], {}
    for n in ns:
        rng = np.random.default_rng([seed, n])
        first_failure = ""
        count = 0
        for d in range(draws):
            ia = rng.integers(sizes[0], size=n)
            ib = rng.integers(sizes[1], size=n)
            row, why = _tests(pool.groups, (pool.last_score[0][ia], pool.last_score[1][ib]),
                              (pool.distance[0][ia], pool.distance[1][ib]))
            if why:
                count += 1
                first_failure = first_failure or why
            share = (len(np.unique(ia)) + len(np.unique(ib))) / (2 * n)
            rows.append({"n_per_group": n, "draw": d + 1, "distinct_share": share, **row})
        if count:
            failures[n] = (count, first_failure)
    effects = pd.DataFrame(rows)
    effects["anova_computed"] = effects["anova_computed"].astype(bool)

    power_rows = []
    for test, (label, dv, pcol) in TESTS.items():
        for n in ns:
            e = effects[effects["n_per_group"] == n]
            p = e[pcol].to_numpy(dtype=float)
            not_computed = int(np.isnan(p).sum())
            for a in al:
                k = int((p < a).sum())  # NaN (not computed) compares False: not significant
                lo, hi = clopper_pearson(k, draws, confidence)
                power_rows.append({
                    "test": test, "label": label, "dv": dv, "n_per_group": n, "alpha": a,
                    "draws": draws, "significant": k, "not_computed": not_computed,
                    "power": k / draws, "ci_low": lo, "ci_high": hi, "confidence": confidence,
                    "distinct_share": float(e["distinct_share"].mean())})
    power = pd.DataFrame(power_rows)

    summary_rows = []
    for n in ns:
        e = effects[effects["n_per_group"] == n]
        for col in ("mw_rank_biserial", "mw_hodges_lehmann", "anova_group_f",
                    "anova_interaction_f"):
            v = e[col].dropna().to_numpy(dtype=float)
            q = np.quantile(v, [0.025, 0.5, 0.975]) if len(v) else np.full(3, np.nan)
            summary_rows.append({"n_per_group": n, "effect": col.removeprefix("mw_"),
                                 "computed": len(v), "mean": float(v.mean()) if len(v)
                                 else np.nan, "q025": q[0], "median": q[1], "q975": q[2]})
    whole, whole_why = _tests(pool.groups, pool.last_score, pool.distance)
    pool_tests = pd.DataFrame([{"n_first": sizes[0], "n_second": sizes[1], **whole}])

    notes = []
    for n, (count, why) in failures.items():
        notes.append(f"n = {n} per group: the robust mixed ANOVA could not be computed in "
                     f"{count} of {draws} designs, which count as not significant; the first "
                     f"reason: {why}")
    if whole_why:
        notes.append(f"the robust mixed ANOVA of the whole pool could not be computed: "
                     f"{whole_why}")
    if min(sizes) < 4 * max(ns):
        notes.append(f"the pool has {sizes[0]} {pool.groups[0]} and {sizes[1]} "
                     f"{pool.groups[1]} participants, less than four times the largest n "
                     f"({max(ns)}): designs repeat participants (distinct_share) and the "
                     "power at the largest n is less certain than its interval says")
    return PowerResult(power=power, effects=effects, effect_sizes=pd.DataFrame(summary_rows),
                       pool_tests=pool_tests, groups=pool.groups, pool_sizes=sizes,
                       notes=tuple(notes), seed=seed, draws=draws, alphas=al,
                       confidence=confidence)


# --------------------------------------------------------------------------------------------
# Figures and files


def plot_power_curve(power: pd.DataFrame, *, target: float | None = 0.8,
                     ax: Axes | None = None, **kwargs: Any) -> Axes:
    """Power against n per group, one line per test and alpha, with the intervals as bars.

    Parameters
    ----------
    power
        :attr:`PowerResult.power`.
    target
        Draw a dotted line at this power (``None``: none).
    ax
        The axes to draw on (default: the current axes).
    **kwargs
        Passed to every :meth:`~matplotlib.axes.Axes.errorbar` call.
    """
    import matplotlib.pyplot as plt

    from hrcstats.plots import PALETTE

    ax = plt.gca() if ax is None else ax
    alphas = list(dict.fromkeys(power["alpha"]))  # as given: the first is drawn solid
    styles = ["-", "--", ":", "-."]
    for i, test in enumerate(TESTS):
        for j, a in enumerate(alphas):
            d = power[(power["test"] == test) & (power["alpha"] == a)].sort_values("n_per_group")
            if d.empty:
                continue
            err = np.vstack([d["power"] - d["ci_low"], d["ci_high"] - d["power"]])
            ax.errorbar(d["n_per_group"], d["power"], yerr=err, color=PALETTE[i % len(PALETTE)],
                        linestyle=styles[j % len(styles)], marker="o", markersize=3, capsize=2,
                        label=f"{TESTS[test][0]}, \u03b1 = {a:g}", **kwargs)
    if target is not None:
        ax.axhline(target, color="0.5", linewidth=0.8, linestyle=":")
    ax.set_xticks(sorted(power["n_per_group"].unique()))
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("participants per group")
    ax.set_ylabel("power")
    ax.legend(fontsize=7, frameon=False)
    return ax


def plot_effect_sizes(effects: pd.DataFrame, *, effect: str = "mw_rank_biserial",
                      pool_value: float | None = None, ax: Axes | None = None,
                      **kwargs: Any) -> Axes:
    """The distribution of an effect size over the designs, one box per n (whiskers at the
    2.5 and 97.5 % quantiles).

    Parameters
    ----------
    effects
        :attr:`PowerResult.effects`.
    effect
        The column to draw.
    pool_value
        The effect in the whole pool, drawn as a dashed line.
    ax
        The axes to draw on (default: the current axes).
    **kwargs
        Passed to :meth:`~matplotlib.axes.Axes.boxplot`.
    """
    import matplotlib.pyplot as plt

    from hrcstats.plots import PALETTE

    if effect not in effects.columns:
        raise DesignError(f"effect {effect!r} is not a column of the effects table")
    ax = plt.gca() if ax is None else ax
    ns = sorted(effects["n_per_group"].unique())
    data = [effects.loc[effects["n_per_group"] == n, effect].dropna().to_numpy() for n in ns]
    ax.boxplot(data, positions=range(len(ns)), whis=(2.5, 97.5), showfliers=False, **kwargs)
    ax.set_xticks(range(len(ns)), [str(n) for n in ns])
    if pool_value is not None and np.isfinite(pool_value):
        ax.axhline(pool_value, color=PALETTE[1], linewidth=0.8, linestyle="--", label="whole pool")
        ax.legend(fontsize="small", frameon=False)
    ax.set_xlabel("participants per group")
    ax.set_ylabel(effect.removeprefix("mw_").replace("_", " "))
    return ax


def _figure(result: PowerResult) -> tuple[bytes, bytes]:
    """The power curve beside the effect sizes, as SVG and PNG, in the report's figure style
    (:data:`hrcstats.report.figures.STYLE`: text stays text, fixed SVG ids)."""
    import matplotlib
    from matplotlib.figure import Figure

    from hrcstats.report.figures import PAGE_WIDTH_IN, PNG_DPI, STYLE

    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(PAGE_WIDTH_IN, 3.6), layout="constrained")
        left, right = fig.subplots(1, 2, width_ratios=(3, 2))
        plot_power_curve(result.power, ax=left)
        left.set_title(f"{result.groups[0]} vs {result.groups[1]}: power, {result.draws} designs "
                       f"per n ({result.confidence:.0%} Clopper-Pearson)")
        plot_effect_sizes(result.effects, pool_value=float(
            result.pool_tests.at[0, "mw_rank_biserial"]), ax=right)
        right.set_title(f"last-block rank-biserial r ({result.groups[0]} vs "
                        f"{result.groups[1]})")
        svg, png = io.BytesIO(), io.BytesIO()
        fig.savefig(svg, format="svg", metadata={"Date": None, "Creator": None})
        fig.set_layout_engine("none")
        fig.savefig(png, format="png", dpi=PNG_DPI, metadata={"Software": None})
    return svg.getvalue(), png.getvalue()


WRITER = "hrcstats power"
"""The writer of a power analysis's folder, as :mod:`hrcstats.outputs` names it."""

FILES = ("power.csv", "effects.csv", "effect_sizes.csv", "pool_tests.csv", "power_curve.svg",
         "power_curve.png")
"""What :func:`write_power` writes into its folder."""


def check_power_folder(out: str | os.PathLike[str],
                       inputs: Sequence[str | os.PathLike[str]] = (), *,
                       writer: str = WRITER) -> Path:
    """Refuse, before any work, an output folder that a power analysis may not write: a file,
    a folder with entries ``writer`` did not write, one of the pool's study folders or a folder
    holding one (:func:`hrcstats.outputs.check_output_folder`); return its absolute path.

    Raises
    ------
    hrcstats.OutputError
        The folder may not be written.
    """
    return check_output_folder(out, writer=writer, inputs=inputs)


def write_power(result: PowerResult, out: str | os.PathLike[str], *,
                inputs: Sequence[str | os.PathLike[str]] = (), writer: str = WRITER,
                entries_hint: Sequence[str] = ()) -> list[Path]:
    """Write ``power.csv``, ``effects.csv``, ``effect_sizes.csv``, ``pool_tests.csv`` and the
    figure ``power_curve.svg`` / ``.png`` into ``out``, replacing the folder when complete
    (:func:`hrcstats.outputs.replace_output`: output folders nested in it, such as a simulated
    pool, are kept). The same result gives the same bytes.

    Parameters
    ----------
    result
        What :func:`power_analysis` returned.
    out
        The output folder: new, empty, or one this ``writer`` wrote.
    inputs
        The pool's study folders, which ``out`` may neither be nor hold.
    writer
        The command that writes it (``simstudy power`` for its own folders).
    entries_hint
        Names the writer may add to ``out`` later (see :func:`hrcstats.outputs.replace_output`).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    path = check_power_folder(out, inputs, writer=writer)
    svg, png = _figure(result)
    files = {
        "power.csv": result.power, "effects.csv": result.effects,
        "effect_sizes.csv": result.effect_sizes, "pool_tests.csv": result.pool_tests,
    }
    with replace_output(path, writer=writer, inputs=inputs, entries_hint=entries_hint) as tmp:
        for name, table in files.items():
            write_csv(table, tmp / name, index=False)
        for name, data in (("power_curve.svg", svg), ("power_curve.png", png)):
            (tmp / name).write_bytes(data)
    return [path / name for name in FILES]
