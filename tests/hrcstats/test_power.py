"""hrcstats.power: the pool, the draws, Clopper-Pearson intervals, files, figures, the command.

Reference values: ``scipy.stats.binomtest(k, n).proportion_ci(method="exact")`` for the
Clopper-Pearson intervals; the designs are redrawn here with the documented scheme
(``numpy.random.default_rng([seed, n])``, n indices per group with replacement, first group
first) and their last-block Mann-Whitney p-values recomputed with ``scipy.stats.mannwhitneyu``
under hrcstats' documented choice of method (exact without ties when a group has at most 8
values, else the normal approximation with continuity correction). The pool comes from real
example studies (:func:`hrcstats.datasets.make_example_study`, seeds 0 and 1, 8 + 8
participants each); two groups are made by relabelling whole studies (one study per
condition).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binomtest, mannwhitneyu

from hrcstats.cli import app
from hrcstats.datasets import make_example_study
from hrcstats.errors import DesignError, HrcStatsError, StudyError
from hrcstats.power import (
    TESTS,
    Pool,
    clopper_pearson,
    plot_effect_sizes,
    plot_power_curve,
    pool_from_studies,
    power_analysis,
    study_blocks,
    summarise_study,
    write_power,
)


@pytest.mark.parametrize(("k", "n", "confidence"), [(0, 20, 0.95), (20, 20, 0.95),
                                                     (7, 20, 0.95), (512, 1000, 0.99),
                                                     (1, 3, 0.9)])
def test_clopper_pearson_matches_scipy_binomtest(k, n, confidence):
    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="exact")
    lo, hi = clopper_pearson(k, n, confidence)
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)


def test_clopper_pearson_rejects_impossible_counts():
    for k, n, c in ((3, 2, 0.95), (-1, 2, 0.95), (0, 0, 0.95), (1, 2, 1.0)):
        with pytest.raises(DesignError):
            clopper_pearson(k, n, c)


# ---------------------------------------------------------------------------- the pool
@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """Two example studies of 16 participants each (8 NoTL, 8 TL; no surveys)."""
    root = tmp_path_factory.mktemp("pool")
    return [make_example_study(root / f"s{seed}", seed=seed, surveys=False, reference=False)
            for seed in (0, 1)]


@pytest.fixture(scope="module")
def blocks(studies) -> pd.DataFrame:
    """The two studies' test blocks, study 0 relabelled "A" and study 1 "B"."""
    frames = []
    for label, path in zip("AB", studies, strict=True):
        b, _, _ = study_blocks(path)
        frames.append(b.assign(participant=path.name + "/" + b["participant"].astype(str),
                               group=label))
    return pd.concat(frames, ignore_index=True)


@pytest.fixture(scope="module")
def pool(blocks) -> Pool:
    return Pool.from_blocks(blocks, groups=("A", "B"))


def test_pool_holds_each_participants_measures(pool, blocks):
    assert pool.sizes == (16, 16) and pool.groups == ("A", "B")
    last = int(blocks["block"].max())
    assert pool.last_block == last
    frame = pool.to_frame()
    for _, r in frame.sample(5, random_state=0).iterrows():
        mine = blocks[blocks["participant"] == r["participant"]].set_index("block")
        assert r["group"] == mine["group"].iloc[0]
        assert r["last_score"] == mine.at[last, "mean_score"]
        for b in range(1, last + 1):
            assert r[f"distance_block_{b}"] == mine.at[b, "mean_normalized_distance"]


def test_pool_errors_say_what_to_fix(blocks):
    with pytest.raises(DesignError, match="compares two groups"):
        Pool.from_blocks(blocks, groups=("A",))
    with pytest.raises(DesignError, match="no participants of group 'C'"):
        Pool.from_blocks(blocks, groups=("A", "C"))
    twice = blocks.copy()
    twice.loc[twice.index[0], "group"] = "B"
    with pytest.raises(DesignError, match="more than one group"):
        Pool.from_blocks(twice, groups=("A", "B"))
    with pytest.raises(DesignError, match="lacks the columns"):
        Pool.from_blocks(blocks.drop(columns="mean_score"), groups=("A", "B"))


def test_pool_from_study_folders(studies, tmp_path):
    pool = pool_from_studies(studies)
    assert pool.groups == ("NoTL", "TL") and pool.sizes == (16, 16)
    assert pool.participants[0][0] == "s0/P01" and pool.participants[1][-1] == "s1/P16"
    assert pool_from_studies(studies, groups=("TL", "NoTL")).groups == ("TL", "NoTL")
    with pytest.raises(StudyError, match="given twice"):
        pool_from_studies([studies[0], studies[0]])
    with pytest.raises(StudyError, match="neither a study folder"):
        pool_from_studies([tmp_path])
    import shutil

    shutil.copytree(studies[0], tmp_path / "copy" / studies[0].name)
    with pytest.raises(StudyError, match="both named 's0'"):
        pool_from_studies([studies[0], tmp_path / "copy" / studies[0].name])


# ---------------------------------------------------------------------------- the draws
@pytest.fixture(scope="module")
def result(pool):
    return power_analysis(pool, n_per_group=(2, 4, 8), draws=60, alphas=(0.05, 0.25), seed=3)


def _mw_p(x: np.ndarray, y: np.ndarray) -> float:
    ties = len(np.unique(np.concatenate([x, y]))) < len(x) + len(y)
    method = "asymptotic" if ties or (len(x) > 8 and len(y) > 8) else "exact"
    return float(mannwhitneyu(x, y, method=method).pvalue)


def test_mann_whitney_power_from_redrawn_designs(result, pool):
    for n in (2, 4, 8):
        rng = np.random.default_rng([3, n])
        ps, rbc = [], []
        for _ in range(60):
            x = pool.last_score[0][rng.integers(16, size=n)]
            y = pool.last_score[1][rng.integers(16, size=n)]
            ps.append(_mw_p(x, y))
            rbc.append(2 * mannwhitneyu(x, y).statistic / (n * n) - 1)
        e = result.effects[result.effects["n_per_group"] == n]
        np.testing.assert_allclose(e["mw_p"], ps, rtol=1e-12)
        np.testing.assert_allclose(e["mw_rank_biserial"], rbc, rtol=1e-12)
        for alpha in (0.05, 0.25):
            row = result.power[(result.power["test"] == "mann_whitney")
                               & (result.power["n_per_group"] == n)
                               & (result.power["alpha"] == alpha)].iloc[0]
            k = int((np.array(ps) < alpha).sum())
            assert row["significant"] == k and row["power"] == k / 60
            ci = binomtest(k, 60).proportion_ci(method="exact")
            assert row["ci_low"] == pytest.approx(ci.low) and row["ci_high"] == pytest.approx(
                ci.high)


def test_designs_where_bwtrim_cannot_be_computed_count_as_not_significant(result):
    e = result.effects[result.effects["n_per_group"] == 2]
    failed = int((~e["anova_computed"]).sum())
    # two participants per group and six blocks: the trimmed covariance matrix is singular
    assert failed > 0
    for test, p in (("bwtrim_group", "anova_group_p"),
                    ("bwtrim_interaction", "anova_interaction_p")):
        row = result.power[(result.power["test"] == test) & (result.power["n_per_group"] == 2)
                           & (result.power["alpha"] == 0.25)].iloc[0]
        # not computed: bwtrim refused the design, or computed a statistic without a p value
        # (no variance left after trimming); both count as not significant
        no_p = int(e[p].isna().sum())
        assert no_p >= failed and row["not_computed"] == no_p
        assert row["significant"] <= 60 - no_p
    assert e.loc[~e["anova_computed"], "anova_group_p"].isna().all()
    assert any(note.startswith(f"n = 2 per group: the robust mixed ANOVA could not be computed "
                               f"in {failed} of 60 designs") for note in result.notes)


def test_power_table_shape_and_same_draws_for_every_alpha(result):
    p = result.power
    assert len(p) == len(TESTS) * 3 * 2
    wide = p.pivot_table(index=["test", "n_per_group"], columns="alpha", values="significant")
    assert (wide[0.25] >= wide[0.05]).all()  # same designs: a larger alpha never loses one
    assert ((p["ci_low"] <= p["power"]) & (p["power"] <= p["ci_high"])).all()
    shares = result.effects.groupby("n_per_group")["distinct_share"].mean()
    assert shares.is_monotonic_decreasing and shares[2] <= 1.0
    assert any("less than four times the largest n" in note for note in result.notes)


def test_effect_size_summary_is_the_distribution_of_the_draws(result):
    s = result.effect_sizes.set_index(["n_per_group", "effect"])
    for n in (2, 4, 8):
        v = result.effects.loc[result.effects["n_per_group"] == n, "mw_rank_biserial"]
        row = s.loc[(n, "rank_biserial")]
        assert row["median"] == pytest.approx(np.quantile(v, 0.5))
        assert row["q975"] == pytest.approx(np.quantile(v, 0.975))
        assert row["computed"] == 60


def test_same_seed_same_bytes_and_an_added_n_changes_nothing_else(pool, result, tmp_path):
    again = power_analysis(pool, n_per_group=(2, 4, 8), draws=60, alphas=(0.05, 0.25), seed=3)
    a = write_power(result, tmp_path / "a")
    b = write_power(again, tmp_path / "b")
    assert [p.name for p in a] == ["power.csv", "effects.csv", "effect_sizes.csv",
                                   "pool_tests.csv", "power_curve.svg", "power_curve.png"]
    for x, y in zip(a, b, strict=True):
        assert x.read_bytes() == y.read_bytes(), x.name
    assert a[4].read_bytes().startswith(b"<?xml")
    assert a[5].read_bytes().startswith(b"\x89PNG")
    more = power_analysis(pool, n_per_group=(4, 6), draws=60, alphas=(0.05, 0.25), seed=3)
    pd.testing.assert_frame_equal(
        more.effects[more.effects["n_per_group"] == 4].reset_index(drop=True),
        result.effects[result.effects["n_per_group"] == 4].reset_index(drop=True))
    other = power_analysis(pool, n_per_group=(4,), draws=60, seed=4)
    assert not other.effects["mw_p"].equals(more.effects.loc[
        more.effects["n_per_group"] == 4, "mw_p"].reset_index(drop=True))


def test_bad_settings_are_one_line_errors(pool):
    for kwargs, what in (({"n_per_group": (1,)}, ">= 2"), ({"n_per_group": ()}, ">= 2"),
                         ({"n_per_group": (4, 4)}, "twice"),
                         ({"n_per_group": (4,), "draws": 0}, "draws"),
                         ({"n_per_group": (4,), "alphas": (1.5,)}, "alphas"),
                         ({"n_per_group": (4,), "confidence": 1.0}, "confidence")):
        with pytest.raises(DesignError, match=what):
            power_analysis(pool, **kwargs)


def test_figures_are_axes_level(result):
    import matplotlib.pyplot as plt

    _, (left, right) = plt.subplots(1, 2)
    assert plot_power_curve(result.power, ax=left) is left
    assert len(left.containers) == len(TESTS) * 2  # one errorbar per test and alpha
    assert list(left.get_xticks()) == [2, 4, 8]
    assert plot_effect_sizes(result.effects, pool_value=0.1, ax=right) is right
    assert [t.get_text() for t in right.get_xticklabels()] == ["2", "4", "8"]
    with pytest.raises(DesignError, match="not a column"):
        plot_effect_sizes(result.effects, effect="nope", ax=right)


# ---------------------------------------------------------------------------- one study's summary
def test_summary_of_a_study_runs_the_reports_tests(studies):
    from hrcstats.stats import robust_mixed_anova

    rows = summarise_study(studies[0])
    blocks, groups, last = study_blocks(studies[0])
    assert groups == ("NoTL", "TL") and last == 6
    assert list(rows["group"]) == ["NoTL", "TL"] and list(rows["n"]) == [8, 8]
    final = blocks[blocks["block"] == last]
    x, y = (final.loc[final["group"] == g, "mean_score"].to_numpy() for g in groups)
    ref = mannwhitneyu(x, y, method="exact" if len(np.unique(np.r_[x, y])) == 16 else
                       "asymptotic")
    tl = rows.iloc[1]
    assert tl["mw_u_group"] == "NoTL" and tl["mw_u"] == ref.statistic
    assert tl["mw_p"] == pytest.approx(ref.pvalue, rel=1e-12)
    assert np.isnan(rows.iloc[0]["mw_p"])  # the reference group's row holds no pair
    anova = robust_mixed_anova(blocks, dv="mean_normalized_distance", between="group",
                               within="block", subject="participant", tr=0.2).table
    assert (rows["anova_group_f"] == anova.iloc[0]["statistic"]).all()
    assert (rows["anova_interaction_p"] == anova.iloc[2]["p_value"]).all()
    medians = blocks.groupby(["group", "block"])["mean_score"].median()
    assert tl["median_score_block_3"] == medians[("TL", 3)]
    assert rows["note"].eq("").all()


# ---------------------------------------------------------------------------- hrcstats power
def test_power_command_on_study_folders_a_lab_already_has(studies, tmp_path):
    from typer.testing import CliRunner

    runner = CliRunner()
    out = tmp_path / "power"
    args = ["power", str(studies[0]), str(studies[1]), "--n", "4,6", "--draws", "40",
            "--alpha", "0.05,0.1", "--seed", "5", "--out", str(out)]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    assert "pool: 16 NoTL and 16 TL participants, test blocks 1 to 6" in first.output
    expected = power_analysis(pool_from_studies(studies), n_per_group=(4, 6), draws=40,
                              alphas=(0.05, 0.1), seed=5)
    written = pd.read_csv(out / "power.csv")
    np.testing.assert_array_equal(written["significant"], expected.power["significant"])
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert runner.invoke(app, args).exit_code == 0  # its own folder: replaced, same bytes
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert json_writer(out) == "hrcstats power"

    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    refused = runner.invoke(app, [*args[:-1], str(foreign)])
    assert refused.exit_code == 1 and "notes.txt" in refused.output
    assert (foreign / "notes.txt").read_text() == "mine"
    listing = sorted(p.name for p in studies[1].iterdir())
    onto = runner.invoke(app, [*args[:-1], str(studies[1])])  # an input is never an output
    assert onto.exit_code == 1 and sorted(p.name for p in studies[1].iterdir()) == listing
    for bad, what in ((["--n", "4,x"], "--n must be whole numbers"),
                      (["--n", "1"], ">= 2"), (["--groups", "NoTL,XX", "--n", "4"], "'XX'"),
                      (["--n", "4", "--draws", "1000000"], "above 100,000")):
        r = runner.invoke(app, ["power", str(studies[0]), *bad, "--out", str(tmp_path / "x")])
        assert r.exit_code == 1 and what in r.output and "Traceback" not in r.output, r.output
        assert not (tmp_path / "x").exists()


def json_writer(folder) -> str:
    import json

    return json.loads((folder / ".hrcstats-output.json").read_text())["writer"]


def test_hrcstats_errors_are_the_root_of_the_power_errors():
    assert issubclass(DesignError, HrcStatsError) and issubclass(StudyError, HrcStatsError)
