"""Predictive check: where a real study's results fall among the studies a simulator produces.

A simulator stands for a real study only if the real study's results are among those it
produces at the real study's size, with the variation between seeds included. The check draws
many simulated studies of the real study's group sizes from the participants of many
simulated study folders of one preset (for example the ``studies/`` of a ``simstudy sweep``),
and says where each real value falls in the distribution of the simulated ones.

Method
------
1. **Block mean scores.** Every study folder is read once (:func:`hrcstats.load_study`). For
   every participant and test block the block mean score (score = reward sum + 150, averaged
   over the block's test games) comes from :func:`hrcstats.measures.block_measures`, as the
   report computes it.
2. **Groups and blocks.** The simulated groups are matched with the real ones in the designs'
   order (the first is the reference, e.g. simulated NoTL, LfD with real NoTL, TL) or by an
   explicit list of (simulated, real) pairs; the studies must have the same test blocks (or the
   first ``blocks`` of them are compared), matched by number.
3. **Draws** (default 2,000, from one seed). With the default scheme ``"study"`` a draw is
   made in two stages: (a) one simulated study, uniformly at random; (b) for every group, as
   many of *that study's* participants of the group as the real group has, without
   replacement when the study's group has at least that many, else with replacement. Every
   group of one draw comes from the same study, as the groups of a real study share one
   expert and one lab. With the scheme ``"pooled"`` the participants of each group are drawn
   from all studies' participants of the group together (without replacement when there are
   enough), ignoring which seed they come from: the view of ``benchmarks/calibration.py``'s
   pooled tables, given for comparison. On every draw: each group's median of the block mean
   score in every test block; for every later group the last-block difference of the medians
   (group - reference) and the two-sided Mann-Whitney p of the last-block mean scores
   (:func:`hrcstats.stats.mann_whitney`, reference first: what the report runs).
4. **Where the real value falls.** Its percentile among the draws is
   100 (#draws below + #draws equal / 2) / #draws (mid-rank, so a real value on a point mass of
   the simulated distribution gets its middle). It is *inside* the central ``level`` (default
   90 %) when q_low <= real <= q_high, where q_low and q_high are the (1 - level) / 2 and
   (1 + level) / 2 quantiles of the draws (numpy's linear interpolation), the numbers the table
   and the figure show. Each group's count says in how many test blocks its real median is
   inside.

Why two stages
--------------
In a simulated study every participant of the LfD group learns from the same simulated
expert's demonstrations and starts from the same pre-trained agent, and the initialised agents
come from the same ranking: participants of one seed are not independent of each other, but
participants of different seeds are. Whether a seed's pre-training diverges decides whether its
whole LfD group learns (issue 21), and a real study has one such pre-training. Drawing a study
first keeps this: each draw is distributed as one simulated study of the real size (exactly so
when the study's group has at least the real number of participants: a random subset of
participants that are independent given their seed). Pooling all seeds' participants would mix
a diverged seed's participants with a stable seed's inside one draw and so report a narrower
band, one no single study can produce. When a study's group has *fewer* participants than the
real one, its participants are drawn with replacement rather than completed from other seeds,
for the same reason; a note says so, since repeats make the band narrower than new participants
of that seed would.

Assumptions, and what the check cannot show
-------------------------------------------
- Seeds are exchangeable realisations of the simulator: each simulated study has the same
  weight, whatever its size, and every draw is one of them. With m studies whose groups have
  exactly the real group sizes, every draw is one whole study, so the distribution is that of
  the m studies' own values and the 2,000 draws only resample them: its 5th and 95th
  percentiles then rest on the most extreme studies. Simulate more seeds, or studies with more
  participants per group than the real study (a sweep's ``per_group``), for a finer band.
- The band covers the simulator's variation (seeds and participants), not the uncertainty of
  the real study's own value: a real median of 4 people is itself noisy, and a real value
  outside the band in one block of eight is expected in about 10 % x 8 = 0.8 blocks even when
  the simulator is right (the blocks are not independent, so the count is no test).
- Inside is not the same as right: a broad simulated distribution contains almost anything.
  Read the percentiles and the band's width beside the counts.
- The check compares the block medians of the mean score, their last-block difference and its
  p; it says nothing about other measures (distances, questionnaires) or about why a value
  falls outside.

Like :mod:`hrcstats.power`, this module reads study folders only with hrcstats' public API
(:func:`hrcstats.load_study`, :mod:`hrcstats.measures`, :mod:`hrcstats.stats`,
:mod:`hrcstats.outputs`, :mod:`hrcstats.plots`): the check is an analysis consumer of study
folders, simulated or real, and must compute the report's numbers.

Examples
--------
The lead's command line (``simstudy check``) calls :func:`check_command`; in Python::

    result = predictive_check(["sweep/"], "real_followup/", draws=2000, seed=0)
    write_check(result, "check/")    # check.csv, check.json, draws.csv, studies.csv, index.html
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast, get_args

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hrcstats import HrcStatsError, load_study
from hrcstats.measures import WALL_MARGIN_M, agent_behaviour, block_measures
from hrcstats.outputs import replace_output, write_csv
from hrcstats.plots import group_colors
from hrcstats.power import MW_DV, study_folders
from hrcstats.stats import mann_whitney
from simstudy import __version__
from simstudy.errors import SimStudyError
from simstudy.sweep import groups_phrase

__all__ = [
    "WRITER",
    "CheckResult",
    "DrawScheme",
    "StudyScores",
    "check_command",
    "check_scores",
    "parse_group_pairs",
    "plot_block_bands",
    "plot_check_distribution",
    "predictive_check",
    "simulated_folders",
    "study_scores",
    "write_check",
]

WRITER = "simstudy check"
"""The writer named in the output folder's marker (:mod:`hrcstats.outputs`)."""

DrawScheme = Literal["study", "pooled"]
"""How a draw picks its participants: ``"study"`` (one simulated study at random, then the
participants of that study; the default) or ``"pooled"`` (all studies' participants of a group
together). See the module documentation."""


# --------------------------------------------------------------------------------------------
# The studies' scores


@dataclass(frozen=True, eq=False)
class StudyScores:
    """The test-block mean scores of one study's participants, per group.

    Build one from a study folder with :func:`study_scores`.
    """

    path: Path
    """the study folder (absolute)"""
    name: str
    """the study's name in tables (the folder's name)"""
    title: str
    """the study's title (``study.toml``)"""
    groups: tuple[str, ...]
    """the groups in the design's order (the first is the reference)"""
    block_labels: tuple[str, ...]
    """labels of the test blocks 1, 2, ... that the study's games hold"""
    participants: dict[str, tuple[str, ...]]
    """participant ids per group, in the study's order"""
    scores: dict[str, np.ndarray]
    """per group: (participants, test blocks) array of block mean scores; NaN where a
    participant did not play that block"""
    simulation: dict[str, Any] = field(default_factory=dict)
    """what the study's ``simulation.json`` says of it (``preset``, ``backend``, ``seed``,
    ``simstudy``: the version; ``pretraining``: per transfer group its LfD pre-training's
    ``bounded``, ``alpha`` and ``critic_loss``); empty for a study without one (a real study)"""
    wall_share: dict[str, np.ndarray] = field(default_factory=dict)
    """per group: (participants, test blocks) array of the share of the block's test steps
    with the end effector within :data:`WALL_MARGIN_M` of a wall of the agent's axis (x); NaN
    where a participant has no step rows for the block"""

    @property
    def sizes(self) -> dict[str, int]:
        """Participants per group."""
        return {g: len(self.participants[g]) for g in self.groups}

    def to_frame(self) -> pd.DataFrame:
        """One row per participant and test block: ``participant, group, block, block_label,
        mean_score`` (blocks a participant did not play are left out)."""
        rows = []
        for g in self.groups:
            for pid, values in zip(self.participants[g], self.scores[g], strict=True):
                for b, v in enumerate(values):
                    if not math.isnan(v):
                        rows.append({"participant": pid, "group": g, "block": b + 1,
                                     "block_label": self.block_labels[b], MW_DV: float(v)})
        return pd.DataFrame(rows, columns=["participant", "group", "block", "block_label",
                                           MW_DV])


def _pretraining_record(data: Any) -> dict[str, dict[str, Any]]:
    """Per group, ``bounded``, ``alpha`` and ``critic_loss`` of ``transfer.pretraining``, each
    only when it has the expected type."""
    if not isinstance(data, dict):
        return {}
    out: dict[str, dict[str, Any]] = {}
    for group, stats in data.items():
        if not isinstance(group, str) or not isinstance(stats, dict):
            continue
        entry: dict[str, Any] = {}
        if isinstance(stats.get("bounded"), bool):
            entry["bounded"] = stats["bounded"]
        for key in ("alpha", "critic_loss"):
            v = stats.get(key)
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
                entry[key] = float(v)
        if entry:
            out[group] = entry
    return out


def _simulation_record(folder: Path) -> dict[str, Any]:
    """``preset, backend, seed, simstudy`` and the LfD ``pretraining`` statistics from
    ``folder/simulation.json``, each only when it has the expected type; empty when there is
    no readable record (its content is never shown)."""
    try:
        data = json.loads((folder / "simulation.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    config = data.get("config")
    config = config if isinstance(config, dict) else {}
    found = {"preset": config.get("name"), "backend": config.get("backend"),
             "seed": data.get("seed"), "simstudy": data.get("simstudy")}
    kinds = {"preset": str, "backend": str, "seed": int, "simstudy": str}
    record = {k: v for k, v in found.items()
              if isinstance(v, kinds[k]) and not isinstance(v, bool)}
    transfer = data.get("transfer")
    pretraining = _pretraining_record(transfer.get("pretraining")
                                      if isinstance(transfer, dict) else None)
    if pretraining:
        record["pretraining"] = pretraining
    return record


def _wall_shares(study: Any, groups: Sequence[str], participants: dict[str, tuple[str, ...]],
                 n_blocks: int) -> dict[str, np.ndarray]:
    """Per group, (participants, blocks): the share of test steps at a wall of the agent's
    axis (:func:`hrcstats.measures.agent_behaviour`; see :attr:`StudyScores.wall_share`)."""
    steps = study.steps
    table = agent_behaviour(steps[steps["phase"] == "test"], study.design.workspace[0])
    share = {(str(r.participant), int(r.block)): float(r.agent_at_wall)
             for r in table.itertuples()}
    return {g: np.array([[share.get((pid, b), math.nan) for b in range(1, n_blocks + 1)]
                         for pid in participants[g]]).reshape(len(participants[g]), n_blocks)
            for g in groups}


def study_scores(path: str | os.PathLike[str], *, role: str = "study") -> StudyScores:
    """Read a study folder's test-block mean scores (the folder is read once).

    Parameters
    ----------
    path
        A study folder (with ``study.toml``; ros1-csv or mcap logs).
    role
        How errors name the study (``"simulated study"``, ``"real study"``).

    Raises
    ------
    SimStudyError
        The folder cannot be read as a study (the message is hrcstats', on one line), or it
        has no test games.
    """
    folder = Path(path)
    try:
        study = load_study(folder, surveys="lazy")
    except HrcStatsError as e:
        raise SimStudyError(f"{role} {folder}: {' '.join(str(e).split())}") from None
    test = study.games[study.games["phase"] == "test"]
    if test.empty:
        raise SimStudyError(f"{role} {folder} has no test games")
    blocks = block_measures(test)
    blocks = blocks.assign(participant=blocks["participant"].astype(str),
                           group=blocks["group"].astype(str))
    n_blocks = int(blocks["block"].max())
    labels = dict(zip(blocks["block"].astype(int), blocks["block_label"].astype(str),
                      strict=True))
    groups = tuple(study.groups) or tuple(sorted(blocks["group"].unique()))
    participants: dict[str, tuple[str, ...]] = {}
    scores: dict[str, np.ndarray] = {}
    for g in groups:
        ids = tuple(p.id for p in study.participants if p.group == g)
        table = np.full((len(ids), n_blocks), np.nan)
        part = blocks[blocks["group"] == g]
        row = {pid: i for i, pid in enumerate(ids)}
        table[part["participant"].map(row).to_numpy(), part["block"].to_numpy() - 1] = (
            part[MW_DV].to_numpy(dtype=float))
        participants[g], scores[g] = ids, table
    return StudyScores(path=study.root, name=study.root.name, title=study.title,
                       groups=groups,
                       block_labels=tuple(labels.get(b, str(b)) for b in range(1, n_blocks + 1)),
                       participants=participants, scores=scores,
                       simulation=_simulation_record(study.root),
                       wall_share=_wall_shares(study, groups, participants, n_blocks))


def simulated_folders(paths: Sequence[str | os.PathLike[str]]) -> list[Path]:
    """The study folders of ``paths``: study folders themselves, or folders holding study
    folders (a sweep's folder, its ``studies/`` folder), whose studies are taken in name order.

    Raises
    ------
    SimStudyError
        A path holds no study, or a study folder is given twice.
    """
    try:
        return study_folders(paths, use="the check")
    except HrcStatsError as e:
        raise SimStudyError(str(e)) from None


# --------------------------------------------------------------------------------------------
# The check


@dataclass(frozen=True, slots=True)
class CheckResult:
    """Result of :func:`check_scores` (and :func:`predictive_check`).

    Attributes
    ----------
    table
        One row per group and test block (``quantity = "block_median"``), then per later group
        one row of the last-block median difference (``"median_difference"``, later group -
        reference) and one of its Mann-Whitney p (``"mann_whitney_p"``). Columns:
        ``quantity``; ``group`` (the real group, or ``"TL - NoTL"`` / ``"NoTL vs TL"`` for
        the comparisons) and ``simulated_group`` (the same in simulated names); ``block``,
        ``block_label``; ``n_real`` (real participants of the group; of both groups for a
        comparison); ``real`` (the real value); ``sim_low``,
        ``sim_q25``, ``sim_median``, ``sim_q75``, ``sim_high`` (quantiles of the draws:
        ``sim_low`` and ``sim_high`` at (1 -/+ level) / 2); ``level``; ``percentile`` (of the
        real value among the draws, mid-rank); ``inside`` (sim_low <= real <= sim_high; empty
        when the real value could not be computed); ``draws`` (draws with a value);
        ``studies`` (simulated studies drawn from); ``participants`` (simulated participants
        of the group, or of both groups for a comparison, in those studies).
    samples
        One row per draw and quantity: ``draw`` (1, 2, ...), ``study`` (the simulated study
        drawn; empty with the pooled scheme), ``quantity``, ``group``, ``block``, ``value``.
    summary
        One row per real group (its block medians) and per comparison quantity: ``quantity,
        group, simulated_group, inside, of`` (blocks or values inside the central band, of how
        many), ``outside`` (the blocks outside, with below/above and the percentile).
    sentences
        The summary in words, for the page and the command line (the studies' sentences
        last).
    studies
        One row per study and compared group, the real study first: ``study``, ``role``
        (``real`` or ``simulated``), ``seed``, ``backend``, ``group`` (the real group's name)
        and ``study_group`` (the study's), ``participants``; ``last_block_median``;
        ``difference`` (the group's last-block median minus the reference group's; empty for
        the reference) and ``ahead`` (difference > 0); ``wall_share`` (the mean over the
        group's participants and the test blocks from the second on of the share of test
        steps at a wall of the agent's axis; empty without step rows); and, where the study's
        ``simulation.json`` records the group's LfD pre-training, ``pretraining_bounded``,
        ``pretraining_alpha`` and ``pretraining_critic_loss``.
    groups
        The (simulated, real) group pairs, the reference first.
    block_labels
        Labels of the compared test blocks (the real study's).
    real
        The real study's scores.
    simulated
        The simulated studies' scores, in the order drawn from.
    notes
        What a reader must know about these draws (participants drawn with replacement, few
        studies, block labels that differ, tests that could not be computed ...).
    draws, seed, level, scheme
        The settings.
    """

    table: pd.DataFrame
    samples: pd.DataFrame
    summary: pd.DataFrame
    sentences: tuple[str, ...]
    studies: pd.DataFrame
    groups: tuple[tuple[str, str], ...]
    block_labels: tuple[str, ...]
    real: StudyScores
    simulated: tuple[StudyScores, ...]
    notes: tuple[str, ...]
    draws: int
    seed: int
    level: float
    scheme: DrawScheme

    def to_frame(self) -> pd.DataFrame:
        """The check table."""
        return self.table


def parse_group_pairs(text: str) -> tuple[tuple[str, str], ...]:
    """Parse ``"NoTL=NoTL,LfD=TL"`` (simulated=real, the reference first) into pairs.

    Raises
    ------
    SimStudyError
        An entry is not ``SIMULATED=REAL`` with two non-empty names.
    """
    pairs = []
    for part in str(text).split(","):
        sim, sep, real = (s.strip() for s in part.partition("="))
        if not sep or not sim or not real:
            raise SimStudyError(f"--groups must be SIMULATED=REAL pairs separated by commas, "
                                f"the reference first (e.g. NoTL=NoTL,LfD=TL); got {text!r}")
        pairs.append((sim, real))
    return tuple(pairs)


def _check_settings(draws: int, seed: int, level: float, scheme: str) -> None:
    if isinstance(draws, bool) or not isinstance(draws, int | np.integer) or draws < 1:
        raise SimStudyError(f"draws must be a whole number >= 1, got {draws!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise SimStudyError(f"the seed must be a whole number >= 0, got {seed!r}")
    if isinstance(level, bool) or not isinstance(level, int | float) or not 0 < level < 1:
        raise SimStudyError(f"the level of the central band must be between 0 and 1 (0.9 for "
                            f"the 5th-95th percentiles), got {level!r}")
    if scheme not in get_args(DrawScheme):
        raise SimStudyError(f"the draw scheme must be one of {list(get_args(DrawScheme))}, "
                            f"got {scheme!r}")


def _pairs(simulated: Sequence[StudyScores], real: StudyScores,
           groups: Sequence[tuple[str, str]] | None) -> tuple[tuple[str, str], ...]:
    """The (simulated, real) group pairs, checked against every study."""
    first = simulated[0]
    if groups is None:
        for s in simulated[1:]:
            if s.groups != first.groups:
                raise SimStudyError(
                    f"the simulated studies have different designs ({first.name}: "
                    f"{groups_phrase(first.groups)}; {s.name}: {groups_phrase(s.groups)}); "
                    "check studies of one preset, or name the groups to compare with --groups "
                    "SIMULATED=REAL,...")
        if len(first.groups) != len(real.groups):
            raise SimStudyError(
                f"the simulated studies have {groups_phrase(first.groups)} ({first.name}), the "
                f"real study {real.path} has {groups_phrase(real.groups)}; the groups are "
                "matched in the designs' order, so name the pairs to compare with --groups "
                "SIMULATED=REAL,... (the reference first, e.g. NoTL=NoTL,LfD=TL)")
        return tuple(zip(first.groups, real.groups, strict=True))
    pairs = tuple((str(a), str(b)) for a, b in groups)
    if not pairs:
        raise SimStudyError("--groups names no pair of groups to compare")
    for side, names in (("simulated", [a for a, _ in pairs]), ("real", [b for _, b in pairs])):
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise SimStudyError(f"--groups names the {side} group {twice[0]!r} twice; pair "
                                "every group once")
    for a, b in pairs:
        if b not in real.groups:
            raise SimStudyError(f"--groups: the real study {real.path} has no group {b!r}; its "
                                f"groups are {list(real.groups)}")
        for s in simulated:
            if a not in s.groups:
                raise SimStudyError(f"--groups: the simulated study {s.path} has no group "
                                    f"{a!r}; its groups are {list(s.groups)}")
    return pairs


def _n_blocks(simulated: Sequence[StudyScores], real: StudyScores, blocks: int | None) -> int:
    """The number of test blocks compared, checked against every study."""
    if blocks is not None:
        if isinstance(blocks, bool) or not isinstance(blocks, int | np.integer) or blocks < 1:
            raise SimStudyError(f"blocks must be a whole number >= 1, got {blocks!r}")
        for s, role in ((real, "real"), *((s, "simulated") for s in simulated)):
            if len(s.block_labels) < blocks:
                raise SimStudyError(f"--blocks {blocks}: the {role} study {s.path} has only "
                                    f"{len(s.block_labels)} test blocks")
        return int(blocks)
    first = simulated[0]
    for s in simulated[1:]:
        if len(s.block_labels) != len(first.block_labels):
            raise SimStudyError(
                f"the simulated studies have different test blocks ({first.name}: "
                f"{len(first.block_labels)}, {s.name}: {len(s.block_labels)}); check studies "
                "of one preset, or compare the first N blocks with --blocks N")
    if len(first.block_labels) != len(real.block_labels):
        raise SimStudyError(
            f"the simulated studies have {len(first.block_labels)} test blocks "
            f"({first.name}), the real study {real.path} has {len(real.block_labels)}; check a "
            "preset of the real study's design, or compare the first N blocks with --blocks N")
    return len(real.block_labels)


def _complete(s: StudyScores, groups: Sequence[str], k: int, role: str) -> None:
    """Refuse a study some of whose participants lack one of test blocks 1 to k."""
    for g in groups:
        if not s.participants[g]:
            raise SimStudyError(f"the {role} study {s.path} has no participants in group "
                                f"{g!r}")
        missing = np.isnan(s.scores[g][:, :k])
        if not missing.any():
            continue
        i, b = (int(v) for v in np.argwhere(missing)[0])
        fix = (f"compare the first {b} blocks with --blocks {b}" if b else
               "leave the participant out of study.toml")
        raise SimStudyError(
            f"participant {s.participants[g][i]!r} of the {role} study {s.path} has no test "
            f"games in block {b + 1} ({s.block_labels[b]}); every participant needs every "
            f"compared block: {fix}")


class _MannWhitneyP:
    """The two-sided Mann-Whitney p of two samples, each test run once per distinct case.

    The p-value of :func:`hrcstats.stats.mann_whitney` depends only on the group sizes, the
    first group's U (from the mid-ranks of the pooled values) and the sizes of the tied runs
    (the tie correction, and whether the exact or the asymptotic method is used), so each
    such case is tested once, on the first samples met, and looked up afterwards.
    """

    def __init__(self) -> None:
        self._cache: dict[tuple[int, ...], float] = {}
        self.failures: dict[str, int] = {}

    def __call__(self, first: np.ndarray, second: np.ndarray) -> float:
        pooled = np.concatenate([first, second])
        _, code, counts = np.unique(pooled, return_inverse=True, return_counts=True)
        twice_midrank = 2 * (np.cumsum(counts) - counts) + counts + 1
        twice_u = int(twice_midrank[code[: len(first)]].sum()) - len(first) * (len(first) + 1)
        key = (len(first), len(second), twice_u, *np.sort(counts[counts > 1]).tolist())
        if key not in self._cache:
            self._cache[key] = self._test(first, second)
        return self._cache[key]

    def _test(self, first: np.ndarray, second: np.ndarray) -> float:
        data = pd.DataFrame({"group": ["first"] * len(first) + ["second"] * len(second),
                             MW_DV: np.concatenate([first, second]).astype(float)})
        try:
            p = float(mann_whitney(data, dv=MW_DV, between="group",
                                   order=("first", "second")).at[0, "p_value"])
        except HrcStatsError as e:
            why = " ".join(str(e).split())
            self.failures[why] = self.failures.get(why, 0) + 1
            return math.nan
        return p


def _percentile(values: np.ndarray, x: float) -> float:
    """Mid-rank percentile of ``x`` among ``values``: 100 (#below + #equal / 2) / #values."""
    if math.isnan(x) or not len(values):
        return math.nan
    return float(100.0 * (np.sum(values < x) + 0.5 * np.sum(values == x)) / len(values))


def _row(values: np.ndarray, real: float, level: float) -> dict[str, Any]:
    """The distribution columns of one row of the check table."""
    v = values[~np.isnan(values)]
    lo_q, hi_q = (1 - level) / 2, (1 + level) / 2
    if len(v):
        q = np.quantile(v, [lo_q, 0.25, 0.5, 0.75, hi_q])
    else:
        q = np.full(5, np.nan)
    inside: bool | None = None
    if not math.isnan(real) and len(v):
        inside = bool(q[0] <= real <= q[4])
    return {"real": real, "sim_low": q[0], "sim_q25": q[1], "sim_median": q[2],
            "sim_q75": q[3], "sim_high": q[4], "level": level,
            "percentile": _percentile(v, real), "inside": inside, "draws": len(v)}


def _level_text(level: float) -> str:
    return f"{100 * level:g} %"


def _outside_text(row: pd.Series) -> str:
    side = "below" if row["real"] < row["sim_low"] else "above"
    return f"{row['block_label']} ({side}, percentile {row['percentile']:.1f})"


def _summary(table: pd.DataFrame, level: float) -> tuple[pd.DataFrame, tuple[str, ...]]:
    rows, sentences = [], []
    band = f"the simulated central {_level_text(level)}"
    medians = table[table["quantity"] == "block_median"]
    for (group, sim), part in medians.groupby(["group", "simulated_group"], sort=False):
        inside = part["inside"].fillna(False).astype(bool)
        out = part[part["inside"].notna() & ~inside]
        outside = ", ".join(_outside_text(r) for _, r in out.iterrows())
        rows.append({"quantity": "block_median", "group": group, "simulated_group": sim,
                     "inside": int(inside.sum()), "of": len(part), "outside": outside})
        sentences.append(
            f"{group} (simulated {sim}): the real median is inside {band} in "
            f"{int(inside.sum())} of {len(part)} blocks"
            + (f"; outside in block {outside}" if outside else ""))
    for quantity, what, fmt in (("median_difference", "last-block median difference", ".1f"),
                                ("mann_whitney_p", "last-block Mann-Whitney p", ".3f")):
        for _, r in table[table["quantity"] == quantity].iterrows():
            verdict = ("not computed" if pd.isna(r["inside"]) else
                       "inside" if r["inside"] else
                       "below" if r["real"] < r["sim_low"] else "above")
            rows.append({"quantity": quantity, "group": r["group"],
                         "simulated_group": r["simulated_group"],
                         "inside": int(bool(r["inside"])) if pd.notna(r["inside"]) else 0,
                         "of": 1, "outside": "" if verdict == "inside" else verdict})
            real = "not computed" if math.isnan(r["real"]) else format(r["real"], fmt)
            sentences.append(
                f"{what} {r['group']}: real {real}, {band} [{r['sim_low']:{fmt}}, "
                f"{r['sim_high']:{fmt}}], percentile {r['percentile']:.1f}: {verdict}")
    return pd.DataFrame(rows), tuple(sentences)


def check_scores(simulated: Sequence[StudyScores], real: StudyScores, *,
                 groups: Sequence[tuple[str, str]] | None = None, blocks: int | None = None,
                 draws: int = 2000, seed: int = 0, level: float = 0.9,
                 scheme: DrawScheme = "study") -> CheckResult:
    """The predictive check of a real study against simulated studies' scores.

    Parameters
    ----------
    simulated
        The simulated studies (:func:`study_scores` of each folder).
    real
        The real study.
    groups
        (simulated, real) pairs of groups to compare, the reference first (default: the
        designs' groups in their order; then the designs must have as many groups).
    blocks
        Compare test blocks 1 to ``blocks`` (default: all; then all studies must have as many
        test blocks).
    draws
        Simulated studies drawn.
    seed
        Seed of the draws; the same seed and studies give the same result.
    level
        Central share of the simulated distribution that counts as inside (0.9: the 5th to
        95th percentiles).
    scheme
        ``"study"`` (two-stage: a study, then its participants; default) or ``"pooled"``;
        see :data:`DrawScheme` and the module documentation.

    Returns
    -------
    CheckResult
        The table of real values against the simulated distributions, every draw's values,
        the counts of values inside and the notes.

    Raises
    ------
    SimStudyError
        Bad settings; studies that do not match (groups, test blocks, a participant lacking a
        compared block), a study given twice or named like another.
    """
    _check_settings(draws, seed, level, scheme)
    _distinct(simulated, real)
    pairs = _pairs(simulated, real, groups)
    k = _n_blocks(simulated, real, blocks)
    _complete(real, [b for _, b in pairs], k, "real")
    for s in simulated:
        _complete(s, [a for a, _ in pairs], k, "simulated")
    pools = [[s.scores[a][:, :k] for s in simulated] for a, _ in pairs]
    real_scores = [real.scores[b][:, :k] for _, b in pairs]
    picked, drawn = _draw(pools, [len(x) for x in real_scores], int(draws), int(seed), scheme)
    medians = np.stack([np.median(x, axis=1) for x in picked], axis=1)  # draws, groups, blocks
    mw = _MannWhitneyP()
    p_values = np.array([[mw(picked[0][d, :, -1], picked[j][d, :, -1])
                          for j in range(1, len(pairs))] for d in range(int(draws))]
                        ).reshape(int(draws), len(pairs) - 1)
    real_mw = _MannWhitneyP()
    real_p = [real_mw(real_scores[0][:, -1], x[:, -1]) for x in real_scores[1:]]
    labels = real.block_labels[:k]
    table = _table(pairs, labels, pools, real_scores, medians, p_values, real_p, level)
    summary, sentences = _summary(table, level)
    studies = _studies_table(simulated, real, pairs, k)
    return CheckResult(table=table, samples=_samples(simulated, drawn, medians, p_values, pairs),
                       summary=summary, sentences=sentences + _study_sentences(studies, pairs),
                       studies=studies, groups=pairs,
                       block_labels=tuple(labels), real=real, simulated=tuple(simulated),
                       notes=_notes(simulated, real, pairs, [len(x) for x in real_scores], k,
                                    scheme, mw, real_mw),
                       draws=int(draws), seed=int(seed), level=float(level), scheme=scheme)


STUDY_COLUMNS = ("study", "role", "seed", "backend", "group", "study_group", "participants",
                 "last_block_median", "difference", "ahead", "wall_share",
                 "pretraining_bounded", "pretraining_alpha", "pretraining_critic_loss")
"""The columns of :attr:`CheckResult.studies`."""


def _studies_table(simulated: Sequence[StudyScores], real: StudyScores,
                   pairs: Sequence[tuple[str, str]], k: int) -> pd.DataFrame:
    """:attr:`CheckResult.studies`: per study and group, what decides the study's transfer
    regime (its last-block lead, the agents at a wall, the pre-training)."""
    rows = []
    for role, study, column in [("real", real, 1), *(("simulated", s, 0) for s in simulated)]:
        names = [pair[column] for pair in pairs]
        last = {g: float(np.median(study.scores[g][:, k - 1])) for g in names}
        pretraining = study.simulation.get("pretraining", {})
        for (_, b), g in zip(pairs, names, strict=True):
            wall = study.wall_share.get(g)
            later = wall[:, 1:k] if wall is not None and k > 1 else np.full((1, 1), np.nan)
            diff = last[g] - last[names[0]] if g != names[0] else math.nan
            stats = pretraining.get(g, {})
            rows.append({
                "study": study.name, "role": role, "seed": study.simulation.get("seed"),
                "backend": study.simulation.get("backend"), "group": b, "study_group": g,
                "participants": len(study.participants[g]), "last_block_median": last[g],
                "difference": diff, "ahead": None if math.isnan(diff) else bool(diff > 0),
                "wall_share": (float(np.nanmean(later)) if np.isfinite(later).any()
                               else math.nan),
                "pretraining_bounded": stats.get("bounded"),
                "pretraining_alpha": stats.get("alpha", math.nan),
                "pretraining_critic_loss": stats.get("critic_loss", math.nan)})
    table = pd.DataFrame(rows, columns=list(STUDY_COLUMNS))
    return table.astype({"seed": "Int64", "ahead": "boolean", "pretraining_bounded": "boolean"})


def _percent_range(values: pd.Series) -> str:
    v = values.dropna().to_numpy(dtype=float) * 100
    return f"{v.min():.1f}-{v.max():.1f} % (median {np.median(v):.1f} %)"


def _study_sentences(studies: pd.DataFrame, pairs: Sequence[tuple[str, str]]
                     ) -> tuple[str, ...]:
    """The per-study regime in words: leads, agents at a wall, pre-trainings."""
    sim = studies[studies["role"] == "simulated"]
    real = studies[studies["role"] == "real"].set_index("group")
    m = sim["study"].nunique()
    out = []
    a0 = pairs[0][0]
    for a, b in pairs[1:]:
        s = sim[sim["study_group"] == a]
        d = float(real.loc[b, "difference"])
        out.append(f"simulated {a} ahead of {a0} in the last block in "
                   f"{int(s['ahead'].fillna(False).sum())} of {m} studies (differences "
                   f"{s['difference'].min():.1f} to {s['difference'].max():.1f}); the real "
                   f"{b} group is {'ahead' if d > 0 else 'not ahead'} ({d:+.1f})")
    for a, b in pairs:
        s = sim[sim["study_group"] == a]
        if s["wall_share"].notna().any():
            r = real.loc[b, "wall_share"]
            real_text = "no step rows" if pd.isna(r) else f"{100 * float(r):.1f} %"
            out.append(f"test steps at a wall of the agent's axis from test block 2 on, "
                       f"simulated {a}: {_percent_range(s['wall_share'])} over the studies; "
                       f"real {b}: {real_text}")
        known = s[s["pretraining_bounded"].notna()]
        if len(known):
            out.append(f"{a}'s pre-training ended bounded in "
                       f"{int(known['pretraining_bounded'].sum())} of {len(known)} "
                       f"studies (temperature {known['pretraining_alpha'].min():.2f}-"
                       f"{known['pretraining_alpha'].max():.2f}, critic loss "
                       f"{known['pretraining_critic_loss'].min():.1f}-"
                       f"{known['pretraining_critic_loss'].max():.1f})")
    return tuple(out)


def _distinct(simulated: Sequence[StudyScores], real: StudyScores) -> None:
    """Refuse no simulated study, one given twice or named like another, the real study among
    them, and simulated studies of different presets."""
    if not simulated:
        raise SimStudyError("give at least one simulated study")
    names = [s.name for s in simulated]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SimStudyError(f"two simulated studies are both named {twice[0]!r}; the draws "
                            "name studies by folder name, so rename one")
    paths = {s.path.resolve() for s in simulated}
    if len(paths) != len(simulated):
        raise SimStudyError("a simulated study is given twice; each may enter the check once")
    if real.path.resolve() in paths:
        raise SimStudyError(f"the real study {real.path} is also given as a simulated study")
    presets = sorted({str(s.simulation["preset"]) for s in simulated
                      if "preset" in s.simulation})
    if len(presets) > 1:
        first = {p: next(s.name for s in simulated if s.simulation.get("preset") == p)
                 for p in presets[:2]}
        raise SimStudyError("the simulated studies are of different presets ("
                            + ", ".join(f"{n}: {p}" for p, n in first.items())
                            + "); check the studies of one preset")


def _draw(pools: Sequence[Sequence[np.ndarray]], n_real: Sequence[int], draws: int, seed: int,
          scheme: DrawScheme) -> tuple[list[np.ndarray], np.ndarray]:
    """The draws: per group a (draws, n_real, blocks) array of the drawn participants' block
    mean scores, and the simulated study of every draw (-1 with the pooled scheme).

    ``pools[j][i]`` holds the scores of group j's participants in simulated study i. The
    random stream is ``numpy.random.default_rng(seed)``; per draw, with the study scheme,
    ``integers(studies)`` picks the study, then per group in order ``choice(size, n_real,
    replace=size < n_real)`` its participants.
    """
    rng = np.random.default_rng(seed)
    pooled = [np.concatenate(p) for p in pools]
    k = pooled[0].shape[1]
    picked = [np.empty((draws, n, k)) for n in n_real]
    drawn = np.full(draws, -1)
    for d in range(draws):
        if scheme == "study":
            drawn[d] = int(rng.integers(len(pools[0])))
            sources = [p[drawn[d]] for p in pools]
        else:
            sources = pooled
        for j, (source, n) in enumerate(zip(sources, n_real, strict=True)):
            picked[j][d] = source[rng.choice(len(source), size=n, replace=len(source) < n)]
    return picked, drawn


def _table(pairs: Sequence[tuple[str, str]], labels: Sequence[str],
           pools: Sequence[Sequence[np.ndarray]], real_scores: Sequence[np.ndarray],
           medians: np.ndarray, p_values: np.ndarray, real_p: Sequence[float],
           level: float) -> pd.DataFrame:
    """The check table (see :attr:`CheckResult.table`)."""
    k = len(labels)
    studies = len(pools[0])
    n_real = [len(x) for x in real_scores]
    participants = [int(sum(len(x) for x in p)) for p in pools]
    real_medians = np.array([np.median(x, axis=0) for x in real_scores])
    rows: list[dict[str, Any]] = []
    for j, (a, b) in enumerate(pairs):
        for blk in range(k):
            rows.append({"quantity": "block_median", "group": b, "simulated_group": a,
                         "block": blk + 1, "block_label": labels[blk], "n_real": n_real[j],
                         **_row(medians[:, j, blk], float(real_medians[j, blk]), level),
                         "studies": studies, "participants": participants[j]})
    a0, b0 = pairs[0]
    for j in range(1, len(pairs)):
        a, b = pairs[j]
        common = {"block": k, "block_label": labels[-1], "n_real": n_real[0] + n_real[j]}
        used = {"studies": studies, "participants": participants[0] + participants[j]}
        diff = medians[:, j, -1] - medians[:, 0, -1]
        rows.append({"quantity": "median_difference", "group": f"{b} - {b0}",
                     "simulated_group": f"{a} - {a0}", **common,
                     **_row(diff, float(real_medians[j, -1] - real_medians[0, -1]), level),
                     **used})
        rows.append({"quantity": "mann_whitney_p", "group": f"{b0} vs {b}",
                     "simulated_group": f"{a0} vs {a}", **common,
                     **_row(p_values[:, j - 1], real_p[j - 1], level), **used})
    table = pd.DataFrame(rows)
    table["inside"] = table["inside"].astype("boolean")
    return table


def _samples(simulated: Sequence[StudyScores], drawn: np.ndarray, medians: np.ndarray,
             p_values: np.ndarray, pairs: Sequence[tuple[str, str]]) -> pd.DataFrame:
    """The draws as a long table (``draw, study, quantity, group, block, value``)."""
    draws, n_groups, k = medians.shape
    names = np.array([s.name for s in simulated] + [""], dtype=object)
    study = names[drawn]  # -1 (pooled) -> ""
    frames = []
    for j, (_, b) in enumerate(pairs):
        for blk in range(k):
            frames.append(pd.DataFrame({"quantity": "block_median", "group": b,
                                        "block": blk + 1, "value": medians[:, j, blk]}))
    b0 = pairs[0][1]
    for j in range(1, n_groups):
        b = pairs[j][1]
        frames.append(pd.DataFrame({"quantity": "median_difference", "group": f"{b} - {b0}",
                                    "block": k, "value": medians[:, j, -1] - medians[:, 0, -1]}))
        frames.append(pd.DataFrame({"quantity": "mann_whitney_p", "group": f"{b0} vs {b}",
                                    "block": k, "value": p_values[:, j - 1]}))
    table = pd.concat([f.assign(draw=np.arange(1, draws + 1), study=study) for f in frames],
                      ignore_index=True)
    return table[["draw", "study", "quantity", "group", "block", "value"]]


def _notes(simulated: Sequence[StudyScores], real: StudyScores,
           pairs: Sequence[tuple[str, str]], n_real: Sequence[int], k: int, scheme: str,
           mw: _MannWhitneyP, real_mw: _MannWhitneyP) -> tuple[str, ...]:
    notes = []
    m = len(simulated)
    for (a, b), n in zip(pairs, n_real, strict=True):
        small = [s.name for s in simulated if len(s.participants[a]) < n]
        if scheme == "study" and small:
            notes.append(
                f"in {len(small)} of {m} simulated studies ({', '.join(small[:3])}"
                f"{' ...' if len(small) > 3 else ''}) group {a} has fewer participants than "
                f"the real {b} group ({n}): there its participants are drawn with replacement "
                "(one can enter a draw twice), which makes the band narrower than new "
                "participants of that seed would; simulate studies with at least "
                f"{n} participants per group")
        total = sum(len(s.participants[a]) for s in simulated)
        if scheme == "pooled" and total < n:
            notes.append(f"the simulated studies have {total} {a} participants together, fewer "
                         f"than the real {b} group ({n}): they are drawn with replacement")
    exact = all(len(s.participants[a]) == n for s in simulated
                for (a, _), n in zip(pairs, n_real, strict=True))
    if scheme == "study" and exact:
        notes.append(
            f"every simulated study has the real group sizes, so every draw is one whole study "
            f"and the distribution is that of the {m} studies' own values; the band's ends "
            "rest on the most extreme studies: simulate more seeds, or studies with more "
            "participants per group, for a finer band")
    if scheme == "pooled":
        notes.append("pooled draws: each group's participants come from all simulated studies "
                     "together, ignoring that the participants of one seed share its expert, "
                     "demonstrations and pre-trained agent; the default scheme (study) draws "
                     "one study first")
    seen: dict[tuple[Any, ...], str] = {}
    for s in simulated:
        key = tuple(s.simulation.get(f) for f in ("preset", "backend", "seed"))
        if None not in key and key in seen:
            notes.append(f"the simulated studies {seen[key]} and {s.name} have the same preset, "
                         f"backend and seed ({key[2]}): they share the expert's session and "
                         "the pre-training, yet count as two studies")
        seen.setdefault(key, s.name)
    for s in simulated:
        if s.block_labels[:k] != real.block_labels[:k]:
            notes.append(f"the test blocks of {s.name} are labelled "
                         f"{list(s.block_labels[:k])}, the real study's "
                         f"{list(real.block_labels[:k])}; blocks are matched by number")
            break
    for what, counter in (("the simulated draws", mw), ("the real study", real_mw)):
        for why, count in counter.failures.items():
            notes.append(f"the Mann-Whitney test could not be computed for {count} rank "
                         f"pattern(s) of {what}: {why}")
    return tuple(notes)


def predictive_check(simulated: Sequence[str | os.PathLike[str]],
                     real: str | os.PathLike[str], *,
                     groups: Sequence[tuple[str, str]] | None = None,
                     blocks: int | None = None, draws: int = 2000, seed: int = 0,
                     level: float = 0.9, scheme: DrawScheme = "study") -> CheckResult:
    """Read the study folders (each once) and run :func:`check_scores`.

    Parameters
    ----------
    simulated
        Simulated study folders, or folders of them (a sweep's folder or its ``studies/``);
        see :func:`simulated_folders`.
    real
        The real study folder (any study folder hrcstats reads).
    groups, blocks, draws, seed, level, scheme
        As for :func:`check_scores`.

    Raises
    ------
    SimStudyError
        A folder cannot be read, the studies do not match, or bad settings.
    """
    _check_settings(draws, seed, level, scheme)
    folders = simulated_folders(simulated)
    real_scores = study_scores(real, role="real study")
    if real_scores.path in {f.resolve() for f in folders}:
        raise SimStudyError(f"the real study {real} is also given as a simulated study")
    sims = [study_scores(f, role="simulated study") for f in folders]
    return check_scores(sims, real_scores, groups=groups, blocks=blocks, draws=draws,
                        seed=seed, level=level, scheme=scheme)


# --------------------------------------------------------------------------------------------
# Figures


def plot_block_bands(table: pd.DataFrame, *, group: str, color: str | None = None,
                     ax: Axes | None = None, **kwargs: Any) -> Axes:
    """One group's simulated central band and 50 % band of the block median over the test
    blocks, the simulated median dashed, and the real median on top (an open ring marks a
    real median outside the band).

    Parameters
    ----------
    table
        :attr:`CheckResult.table`.
    group
        The real group to draw.
    color
        Its colour (default: the first of :data:`hrcstats.plots.PALETTE`).
    ax
        The axes to draw on (default: the current axes).
    **kwargs
        Passed to the :meth:`~matplotlib.axes.Axes.plot` call of the real median.
    """
    import matplotlib.pyplot as plt

    rows = table[(table["quantity"] == "block_median") & (table["group"] == group)]
    if rows.empty:
        raise SimStudyError(f"the check table has no block medians of group {group!r}")
    ax = plt.gca() if ax is None else ax
    color = color or group_colors([group])[group]
    rows = rows.sort_values("block")
    x = rows["block"].to_numpy()
    level = float(rows["level"].iloc[0])
    ax.fill_between(x, rows["sim_low"], rows["sim_high"], color=color, alpha=0.15, linewidth=0,
                    label=f"simulated central {_level_text(level)}")
    ax.fill_between(x, rows["sim_q25"], rows["sim_q75"], color=color, alpha=0.3, linewidth=0,
                    label="simulated central 50 %")
    ax.plot(x, rows["sim_median"], color=color, linestyle="--", linewidth=1,
            label="simulated median")
    ax.plot(x, rows["real"], color=color, marker="o", label=f"real {group}", **kwargs)
    out = rows[rows["inside"].notna() & ~rows["inside"].fillna(True).astype(bool)]
    if len(out):
        ax.plot(out["block"], out["real"], linestyle="none", marker="o", markersize=11,
                markerfacecolor="none", markeredgecolor="#000000",
                label="real outside the band")
    ax.set_xticks(x, rows["block_label"].astype(str).tolist())
    ax.set_xlabel("Test block")
    ax.set_ylabel("block median of the mean score")
    ax.grid(True, alpha=0.3)
    ax.legend(frameon=False, fontsize="small")
    return ax


def plot_check_distribution(values: np.ndarray, *, real: float, low: float, high: float,
                            color: str | None = None, ax: Axes | None = None,
                            **kwargs: Any) -> Axes:
    """The simulated distribution of one value as a histogram, its central band's ends
    dotted and the real value as a solid line.

    Parameters
    ----------
    values
        The draws (NaN ignored).
    real
        The real value (not drawn when NaN).
    low, high
        The central band's ends.
    color
        Colour of the histogram (default: the first of :data:`hrcstats.plots.PALETTE`).
    ax
        The axes to draw on (default: the current axes).
    **kwargs
        Passed to :meth:`~matplotlib.axes.Axes.hist`.
    """
    import matplotlib.pyplot as plt

    ax = plt.gca() if ax is None else ax
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    color = color or group_colors(["x"])["x"]
    ax.hist(v, bins=30, color=color, alpha=0.6, label="simulated", **kwargs)
    ends = [end for end in (low, high) if not math.isnan(end)]
    for i, end in enumerate(ends):
        ax.axvline(end, color="#555555", linestyle=":", linewidth=1,
                   label="simulated central band" if i == 0 else None)
    if not math.isnan(real):
        ax.axvline(real, color="#000000", linewidth=1.5, label="real")
    ax.set_ylabel("draws")
    ax.grid(True, alpha=0.3)
    ax.legend(frameon=False, fontsize="small")
    return ax


_RC: dict[str, Any] = {
    "svg.hashsalt": "simstudy-check",
    "svg.fonttype": "path",
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
}
"""Fixed figure settings: the SVG ids come from the salt, not from a random number."""


def _svg(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="svg", metadata={"Date": None, "Creator": None})
    return buffer.getvalue()


def _figures(result: CheckResult) -> list[tuple[str, bytes]]:
    """The page's figures: the bands of every group; the comparisons' distributions."""
    real_groups = [b for _, b in result.groups]
    colors = group_colors(real_groups)
    figures = []
    with matplotlib.rc_context(_RC):  # type: ignore[arg-type]
        n = len(real_groups)
        fig = Figure(figsize=(4.2 * n, 3.4), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, n, sharey=True))
        for ax, (a, b) in zip(axes, result.groups, strict=True):
            plot_block_bands(result.table, group=b, color=colors[b], ax=ax)
            ax.set_title(f"real {b} against simulated {a} ({len(result.simulated)} studies)",
                         fontsize=9)
        figures.append(("Block medians: the real groups against the simulated bands",
                        _svg(fig)))
        comparisons = result.table[result.table["quantity"] != "block_median"]
        if len(comparisons):
            rows = len(comparisons) // 2
            fig = Figure(figsize=(8.4, 3.0 * rows), layout="constrained")
            axes = np.atleast_2d(fig.subplots(rows, 2))
            for i in range(rows):
                for ax, (_, r) in zip(axes[i], comparisons.iloc[2 * i: 2 * i + 2].iterrows(),
                                      strict=True):
                    s = result.samples
                    values = s.loc[(s["quantity"] == r["quantity"]) & (s["group"] == r["group"]),
                                   "value"].to_numpy(dtype=float)
                    later = result.groups[i + 1][1]
                    plot_check_distribution(values, real=float(r["real"]),
                                            low=float(r["sim_low"]), high=float(r["sim_high"]),
                                            color=colors[later], ax=ax)
                    what = ("last-block median difference" if r["quantity"] ==
                            "median_difference" else "last-block Mann-Whitney p")
                    ax.set_xlabel(f"{what}, {r['group']}")
                    if r["quantity"] == "mann_whitney_p":
                        ax.set_xlim(0, 1)
            figures.append(("The last-block comparison: simulated distributions and the real "
                            "values", _svg(fig)))
    return figures


# --------------------------------------------------------------------------------------------
# Files


def _plain(value: Any) -> Any:
    """A JSON value: NaN -> None, numpy scalars -> Python numbers."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return None if math.isnan(value) else float(value)
    if value is pd.NA:
        return None
    return value


def _study_entry(s: StudyScores) -> dict[str, Any]:
    return {"name": s.name, "path": str(s.path), "title": s.title,
            "participants": s.sizes, "preset": s.simulation.get("preset"),
            "backend": s.simulation.get("backend"), "seed": s.simulation.get("seed"),
            "simstudy": s.simulation.get("simstudy")}


def _record(result: CheckResult) -> dict[str, Any]:
    """``check.json``: the settings, the studies and the summary."""
    return _plain({
        "writer": WRITER, "simstudy": __version__,
        "settings": {"draws": result.draws, "seed": result.seed, "level": result.level,
                     "scheme": result.scheme, "blocks": len(result.block_labels),
                     "groups": [{"simulated": a, "real": b} for a, b in result.groups]},
        "real": _study_entry(result.real),
        "simulated": [_study_entry(s) for s in result.simulated],
        "summary": result.summary.to_dict(orient="records"),
        "studies": result.studies.to_dict(orient="records"),
        "sentences": list(result.sentences), "notes": list(result.notes),
    })


def _fmt(value: Any, digits: int) -> str:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return "&ndash;"
    return f"{float(value):.{digits}f}"


_CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; font-size: 14px; margin: 2em auto;
       max-width: 70em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.8em 0; }
th, td { padding: 0.2em 0.6em; text-align: right; }
th { border-bottom: 1px solid #444; } thead th { border-top: 2px solid #444; }
tbody tr:last-child td { border-bottom: 2px solid #444; }
td.text, th.text { text-align: left; }
tr.outside td { background: #fbe3d3; }
figure { margin: 1em 0; } figure img { max-width: 100%; }
figcaption { font-size: 0.9em; color: #444; }
p.note { color: #444; }
"""


def _page(result: CheckResult, figures: Sequence[tuple[str, bytes]]) -> str:
    """The self-contained page (every text from a study or an option is escaped)."""
    e = html.escape
    level = _level_text(result.level)
    real = result.real
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           f"<title>Predictive check: {e(real.title or real.name)}</title>",
           f"<style>{_CSS}</style>", "</head>", "<body>",
           f"<h1>Predictive check: {e(real.title or real.name)} against "
           f"{len(result.simulated)} simulated studies</h1>",
           f"<p>Real study: <code>{e(str(real.path))}</code>. "
           f"{result.draws:,} simulated studies of the real group sizes ("
           + ", ".join(f"{real.sizes[b]} {e(b)}" for _, b in result.groups)
           + f"), drawn with seed {result.seed} ({e(result.scheme)} scheme); a real value is "
           f"inside when it lies within the simulated central {level} "
           f"({100 * (1 - result.level) / 2:g}th to {100 * (1 + result.level) / 2:g}th "
           "percentile).</p>",
           "<h2>Summary</h2>", "<ul>"]
    out += [f"<li>{e(s)}</li>" for s in result.sentences]
    out.append("</ul>")
    if result.notes:
        out.append("<h2>Notes</h2>")
        out += [f'<p class="note">{e(n)}</p>' for n in result.notes]
    out.append("<h2>Figures</h2>")
    for caption, svg in figures:
        data = base64.b64encode(svg).decode("ascii")
        out.append(f'<figure><img alt="{e(caption)}" src="data:image/svg+xml;base64,{data}">'
                   f"<figcaption>{e(caption)}</figcaption></figure>")
    out += ["<h2>Table</h2>", "<table>", "<thead><tr>",
            '<th class="text">quantity</th><th class="text">real group</th>'
            '<th class="text">simulated group</th><th class="text">block</th>'
            f"<th>n real</th><th>real</th><th>simulated {100 * (1 - result.level) / 2:g} %</th>"
            "<th>25 %</th><th>50 %</th><th>75 %</th>"
            f"<th>{100 * (1 + result.level) / 2:g} %</th><th>percentile</th>"
            '<th class="text">inside</th><th>studies</th><th>participants</th>',
            "</tr></thead>", "<tbody>"]
    for _, r in result.table.iterrows():
        digits = 3 if r["quantity"] == "mann_whitney_p" else 1
        inside = "" if pd.isna(r["inside"]) else ("yes" if r["inside"] else "no")
        css = ' class="outside"' if inside == "no" else ""
        out.append(
            f"<tr{css}><td class=\"text\">{e(str(r['quantity']).replace('_', ' '))}</td>"
            f'<td class="text">{e(str(r["group"]))}</td>'
            f'<td class="text">{e(str(r["simulated_group"]))}</td>'
            f'<td class="text">{e(str(r["block_label"]))}</td><td>{int(r["n_real"])}</td>'
            + "".join(f"<td>{_fmt(r[c], digits)}</td>" for c in
                      ("real", "sim_low", "sim_q25", "sim_median", "sim_q75", "sim_high"))
            + f"<td>{_fmt(r['percentile'], 1)}</td><td class=\"text\">{inside}</td>"
            f"<td>{int(r['studies'])}</td><td>{int(r['participants'])}</td></tr>")
    out += ["</tbody></table>", "<h2>Studies</h2>",
            "<p>Per study and group: the last-block median, its difference from the reference "
            "group, the share of test steps at a wall of the agent's axis from test block 2 on "
            f"(within {1000 * WALL_MARGIN_M:g} mm), and the LfD pre-training where the study "
            "records one (bounded: temperature and critic loss within the simulator's "
            "bounds).</p>", "<table>",
            '<thead><tr><th class="text">study</th><th class="text">role</th>'
            '<th class="text">backend</th><th>seed</th><th class="text">group</th><th>n</th>'
            "<th>last-block median</th><th>difference</th><th>at a wall</th>"
            '<th class="text">pre-training</th><th>temperature</th><th>critic loss</th>'
            '<th class="text">folder</th></tr></thead>', "<tbody>"]
    paths = {result.real.name: result.real.path, **{s.name: s.path for s in result.simulated}}
    for _, r in result.studies.iterrows():
        bounded = r["pretraining_bounded"]
        pre = "" if pd.isna(bounded) else ("bounded" if bounded else "not bounded")
        css = ' class="outside"' if pre == "not bounded" else ""
        wall = r["wall_share"]
        out.append(f'<tr{css}><td class="text">{e(str(r["study"]))}</td>'
                   f'<td class="text">{e(str(r["role"]))}</td>'
                   f'<td class="text">{"" if pd.isna(r["backend"]) else e(str(r["backend"]))}'
                   "</td>"
                   f'<td>{"" if pd.isna(r["seed"]) else int(r["seed"])}</td>'
                   f'<td class="text">{e(str(r["study_group"]))}</td>'
                   f'<td>{int(r["participants"])}</td>'
                   f'<td>{_fmt(r["last_block_median"], 1)}</td>'
                   f'<td>{_fmt(r["difference"], 1)}</td>'
                   f'<td>{"&ndash;" if pd.isna(wall) else f"{100 * float(wall):.1f} %"}</td>'
                   f'<td class="text">{pre}</td><td>{_fmt(r["pretraining_alpha"], 2)}</td>'
                   f'<td>{_fmt(r["pretraining_critic_loss"], 1)}</td>'
                   f'<td class="text"><code>{e(str(paths[str(r["study"])]))}</code></td></tr>')
    out += ["</tbody></table>",
            "<h2>Method</h2>",
            "<p>Each participant's block mean score is the mean of reward sum + 150 over the "
            "block's test games. A draw is one simulated study of the real group sizes: with "
            "the study scheme one simulated study is picked at random (a seed: its expert, "
            "demonstrations and pre-trained agent), then each group's participants of that "
            "study (without replacement when it has enough, else with replacement); with the "
            "pooled scheme each group's participants come from all studies together. On every "
            "draw: each group's block medians, the last-block difference of the medians (later "
            "group minus the reference) and the two-sided Mann-Whitney p of the last-block "
            "mean scores, as the report runs it. The percentile of a real value is its "
            "mid-rank among the draws. The band covers the simulator's variation, not the "
            "uncertainty of the real study's own values; a broad band contains almost "
            "anything, so read the percentiles beside the counts.</p>",
            f"<p>Written by {e(WRITER)} (simstudy {e(__version__)}); the same studies and seed "
            "give the same page. Tables: check.csv, draws.csv, studies.csv; settings: "
            "check.json.</p>",
            "</body>", "</html>"]
    return "\n".join(out) + "\n"


def write_check(result: CheckResult, out: str | os.PathLike[str]) -> Path:
    """Write the check's folder: ``check.csv`` (the table), ``draws.csv`` (every draw),
    ``studies.csv`` (:attr:`CheckResult.studies`),
    ``check.json`` (settings, studies, summary) and ``index.html`` (self-contained: the
    figures embedded as SVG, no network).

    The folder is replaced as a whole and only if this command wrote it (or it is new or
    empty); the same result gives the same bytes. Returns the folder.

    Raises
    ------
    SimStudyError
        ``out`` holds files this command did not write, is an input, or cannot be written.
    """
    inputs = [result.real.path, *(s.path for s in result.simulated)]
    try:
        with replace_output(out, writer=WRITER, inputs=inputs) as tmp:  # refuses at once
            record = json.dumps(_record(result), indent=2, sort_keys=True,
                                ensure_ascii=False) + "\n"
            page = _page(result, _figures(result))
            write_csv(result.table, tmp / "check.csv", index=False)
            write_csv(result.samples, tmp / "draws.csv", index=False)
            write_csv(result.studies, tmp / "studies.csv", index=False)
            (tmp / "check.json").write_text(record, encoding="utf-8", newline="")
            (tmp / "index.html").write_text(page, encoding="utf-8", newline="")
    except HrcStatsError as e:
        raise SimStudyError(" ".join(str(e).split())) from None
    return Path(os.path.abspath(out))


def check_command(studies: Sequence[str | os.PathLike[str]], against: str | os.PathLike[str],
                  out: str | os.PathLike[str], *, groups: str | None = None,
                  blocks: int | None = None, draws: int = 2000, seed: int = 0,
                  level: float = 0.9, scheme: str = "study") -> CheckResult:
    """What ``simstudy check STUDIES... --against REAL --out OUT`` runs: read, check, write.

    Parameters
    ----------
    studies
        Simulated study folders or folders of them (a sweep's folder).
    against
        The real study folder.
    out
        The output folder (see :func:`write_check`).
    groups
        ``"NoTL=NoTL,LfD=TL"`` (simulated=real pairs, the reference first), or None to match
        the designs' groups in order.
    blocks, draws, seed, level
        As for :func:`check_scores`.
    scheme
        ``"study"`` or ``"pooled"``.

    Raises
    ------
    SimStudyError
        Every problem, as one message.
    """
    _check_settings(draws, seed, level, scheme)
    pairs = parse_group_pairs(groups) if groups is not None else None
    result = predictive_check(studies, against, groups=pairs, blocks=blocks, draws=draws,
                              seed=seed, level=level, scheme=cast(DrawScheme, scheme))
    write_check(result, out)
    return result
