"""mann_whitney and normality against R (wilcox.test, shapiro.test), scipy and pingouin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pingouin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from hrcstats.columns import RESULT_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.stats import mann_whitney, normality

REFERENCE = Path(__file__).resolve().parents[2] / "reference" / "stats"


@pytest.fixture(scope="module")
def wilcox_data() -> pd.DataFrame:
    return pd.read_csv(REFERENCE / "wilcox_data.csv")


def test_matches_r_wilcox_test(wilcox_data):
    # R 4.2.2, stats::wilcox.test(x, y, alternative, exact, correct, conf.int = exact)
    ref = pd.read_csv(REFERENCE / "wilcox_test.csv")
    for _, r in ref.iterrows():
        sub = wilcox_data[wilcox_data["set"] == r["set"]]
        res = mann_whitney(sub, dv="value", between="group",
                           alternative=r["alternative"].replace(".", "-"),
                           method="exact" if r["exact"] else "asymptotic",
                           continuity=bool(r["correct"]))
        row = res.iloc[0]
        assert row["statistic"] == r["W"]
        assert row["p_value"] == pytest.approx(r["p"], rel=1e-9)
        if r["exact"]:
            assert row["hodges_lehmann"] == pytest.approx(r["estimate"], abs=1e-9)
            assert row["hl_ci_low"] == pytest.approx(r["ci_low"], abs=1e-9)  # -inf for "less"
            assert row["hl_ci_high"] == pytest.approx(r["ci_high"], abs=1e-9)


def test_rank_biserial_interval_matches_r_effectsize(wilcox_data):
    # tests/reference/stats/effect_sizes.R: R 4.2.2 Patched (2022-11-10 r83330), effectsize
    # 0.8.3 (Debian): rank_biserial(x, y, ci = 0.95 / 0.90, alternative); closed form, 1e-12
    ref = pd.read_csv(REFERENCE / "rank_biserial.csv")
    assert len(ref) == 24
    for _, r in ref.iterrows():
        sub = wilcox_data[wilcox_data["set"] == r["set"]]
        row = mann_whitney(sub, dv="value", between="group", confidence=r["ci"],
                           alternative=r["alternative"].replace(".", "-")).iloc[0]
        assert row["effect_size"] == pytest.approx(r["r"], rel=1e-12, abs=1e-15)
        assert row["ci_low"] == pytest.approx(r["ci_low"], rel=1e-12, abs=1e-15)
        assert row["ci_high"] == pytest.approx(r["ci_high"], rel=1e-12, abs=1e-15)
        assert row["effect_size_ci_method"] == "fisher_z"


def test_rank_biserial_interval_at_complete_separation():
    # r = 1 (every x above every y): atanh(1) is infinite and effectsize gives [1, 1]
    d = pd.DataFrame({"g": ["a"] * 4 + ["b"] * 4, "y": [5.0, 6, 7, 8, 1, 2, 3, 4]})
    row = mann_whitney(d, dv="y", between="g").iloc[0]
    assert (row["effect_size"], row["ci_low"], row["ci_high"]) == (1.0, 1.0, 1.0)


@pytest.mark.parametrize("alternative", ["two-sided", "less", "greater"])
@pytest.mark.parametrize("method", ["auto", "asymptotic"])
@pytest.mark.parametrize("continuity", [True, False])
def test_matches_scipy(wilcox_data, alternative, method, continuity):
    for name, sub in wilcox_data.groupby("set"):
        x = sub.loc[sub["group"] == "x", "value"]
        y = sub.loc[sub["group"] == "y", "value"]
        ref = stats.mannwhitneyu(x, y, alternative=alternative, method=method,
                                 use_continuity=continuity)
        res = mann_whitney(sub, dv="value", between="group", alternative=alternative,
                           method=method, continuity=continuity)
        assert res.at[0, "statistic"] == ref.statistic, name
        assert res.at[0, "p_value"] == pytest.approx(ref.pvalue, rel=1e-12), name


def test_effect_sizes(wilcox_data):
    sub = wilcox_data[wilcox_data["set"] == "ties"]
    res = mann_whitney(sub, dv="value", between="group").iloc[0]
    x = sub.loc[sub["group"] == "x", "value"].to_numpy()
    y = sub.loc[sub["group"] == "y", "value"].to_numpy()
    n1, n2 = len(x), len(y)
    greater = (x[:, None] > y[None, :]).mean() + 0.5 * (x[:, None] == y[None, :]).mean()
    assert res["cles"] == pytest.approx(greater)
    assert res["effect_size"] == pytest.approx(2 * greater - 1)
    assert res["effect_size_kind"] == "rank_biserial"
    # pingouin 0.7: same rank-biserial sign convention and CLES = P(X > Y) + ties / 2
    pg = pingouin.mwu(x, y)
    assert res["effect_size"] == pytest.approx(pg["RBC"].iloc[0])
    assert res["cles"] == pytest.approx(pg["CLES"].iloc[0])
    ranks = stats.rankdata(np.concatenate([x, y]))
    assert res["mean_rank1"] == pytest.approx(ranks[:n1].mean())
    assert res["mean_rank2"] == pytest.approx(ranks[n1:].mean())
    assert (res["n1"], res["n2"], res["n"]) == (n1, n2, n1 + n2)
    assert res["median1"] == np.median(x) and res["median2"] == np.median(y)
    # r = Z / sqrt(N), Z the tie-corrected normal deviate without continuity correction
    z = stats.norm.isf(stats.mannwhitneyu(x, y, method="asymptotic",
                                          use_continuity=False).pvalue / 2)
    assert abs(res["z"]) == pytest.approx(z, rel=1e-9)
    assert res["r"] == pytest.approx(res["z"] / np.sqrt(n1 + n2))
    assert res["hodges_lehmann"] == np.median(np.subtract.outer(x, y))
    assert res["hl_ci_low"] <= res["hodges_lehmann"] <= res["hl_ci_high"]


def test_order_decides_which_u_is_reported(wilcox_data):
    sub = wilcox_data[wilcox_data["set"] == "medium_noties"]
    a = mann_whitney(sub, dv="value", between="group").iloc[0]
    b = mann_whitney(sub, dv="value", between="group", order=["y", "x"]).iloc[0]
    assert a["u_group"] == "x" and b["u_group"] == "y"
    assert a["statistic"] + b["statistic"] == a["n1"] * a["n2"]
    assert a["p_value"] == pytest.approx(b["p_value"])
    assert a["effect_size"] == pytest.approx(-b["effect_size"])
    assert list(a.index[: len(RESULT_COLUMNS)]) == list(RESULT_COLUMNS)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(0, 20), min_size=3, max_size=15),
       st.lists(st.integers(0, 20), min_size=3, max_size=15))
def test_row_order_changes_nothing(x, y):
    d = pd.DataFrame({"g": ["a"] * len(x) + ["b"] * len(y), "v": np.array(x + y, float)})
    a = mann_whitney(d, dv="v", between="g")
    b = mann_whitney(d.iloc[::-1], dv="v", between="g")
    pd.testing.assert_frame_equal(a, b)


def test_errors(wilcox_data):
    sub = wilcox_data[wilcox_data["set"] == "ties"]
    with pytest.raises(DesignError, match="without ties"):
        mann_whitney(sub, dv="value", between="group", method="exact")
    with pytest.raises(DesignError, match="two groups"):
        mann_whitney(wilcox_data.assign(group=wilcox_data["set"]), dv="value", between="group")
    with pytest.raises(DesignError, match="alternative"):
        mann_whitney(sub, dv="value", between="group", alternative="two.sided")
    with pytest.raises(DesignError, match="not a column"):
        mann_whitney(sub, dv="reward", between="group")


def test_normality_matches_r(wilcox_data):
    # R 4.2.2 stats::shapiro.test per set and group
    ref = pd.read_csv(REFERENCE / "shapiro_test.csv")
    res = normality(wilcox_data, dv="value", by=["set", "group"])
    merged = res.merge(ref, on=["set", "group"])
    assert len(merged) == len(ref)
    np.testing.assert_allclose(merged["statistic"], merged["W"], rtol=1e-6)
    np.testing.assert_allclose(merged["p_value"], merged["p"], rtol=1e-5)
    assert merged.loc[merged["p"] < 0.05, "normal"].eq(False).all()
    assert res.at[0, "source"].startswith("set=")


def test_normality_errors():
    d = pd.DataFrame({"g": ["a", "a", "b", "b", "b"], "y": [1.0, 2, 3, 4, 5]})
    with pytest.raises(DesignError, match="at least 3 values"):
        normality(d, dv="y", by="g")
    one = normality(d, dv="y")
    assert one.at[0, "source"] == "all" and one.at[0, "n"] == 5


def test_repeated_subjects_are_warned_about():
    """Every block of every participant given to a between-subjects test: a warning that
    names the column and an example; one row per participant: none."""
    import warnings

    from hrcstats.stats import RepeatedSubjectsWarning

    rows = pd.DataFrame({"participant": [f"P{i}" for i in range(6) for _ in range(3)],
                         "group": ["a"] * 9 + ["b"] * 9, "y": np.arange(18.0)})
    with pytest.warns(RepeatedSubjectsWarning, match=r"18 rows of 6 subjects \('participant'\)"):
        mann_whitney(rows, dv="y", between="group")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        one = rows.groupby(["participant", "group"], as_index=False)["y"].mean()
        mann_whitney(one, dv="y", between="group")
        mann_whitney(rows, dv="y", between="group", subject=None)
