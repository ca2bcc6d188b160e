"""robust_mixed_anova (WRS2 bwtrim) and the bootstrap tests sppba / sppbb / sppbi."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import stats

from hrcstats.errors import DesignError, HrcStatsError
from hrcstats.stats import robust_mixed_anova, sppba, sppbb, sppbi

REFERENCE = Path(__file__).resolve().parents[2] / "reference" / "stats"
EFFECTS = ["A", "B", "AB"]
COLS = ["statistic", "df1", "df2", "p_value"]


def _wrs2_case(case: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    data = pd.read_csv(REFERENCE / f"wrs2_{case}.csv", dtype={"id": str, "group": str,
                                                              "block": str})
    ref = pd.read_csv(REFERENCE / "wrs2_examples.csv")
    return data, ref[ref["case"] == case]


def _levels(ref: pd.DataFrame) -> dict[str, list[str]]:
    return {"between_order": ref["group_levels"].iloc[0].split("|"),
            "within_order": ref["block_levels"].iloc[0].split("|")}


def _mixed(rng: np.random.Generator, n=(8, 8), K=6, shift=0.5) -> pd.DataFrame:
    rows = []
    sid = 0
    for j, nj in enumerate(n):
        for _ in range(nj):
            sid += 1
            u = rng.normal()
            for k in range(K):
                rows.append({"subject": f"s{sid:03d}", "group": f"g{j + 1}",
                             "block": k + 1,
                             "y": u + shift * j * (k + 1) / K + rng.standard_t(4)})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# reference values


@pytest.mark.parametrize("case", ["f_essays", "f_hangover", "f_picture"])
@pytest.mark.parametrize("df_correction", ["wrs2", "per_group"])
def test_matches_wrs2_examples(case, df_correction):
    # WRS2 1.1-7 on R 4.2.2: bwtrim(value ~ group * block, id = id, data = d, tr = 0.2);
    # per_group: the "alt_h_own_group" values of the same files (own h per group, 1 - pf).
    data, ref = _wrs2_case(case)
    ref = ref[ref["df_correction"] == df_correction]
    if ref.empty:
        pytest.skip("no per-group reference for this case (balanced: same as wrs2)")
    ref = ref.set_index("effect").loc[EFFECTS]
    res = robust_mixed_anova(data, dv="value", between="group", within="block", subject="id",
                             tr=float(ref["tr"].iloc[0]), df_correction=df_correction,
                             **_levels(ref))
    got = res.table[COLS].to_numpy()
    np.testing.assert_allclose(got[:, :3], ref[["F", "df1", "df2"]].to_numpy(), rtol=1e-9)
    # the reference p of the per-group variant is 1 - pf (absolute error ~1e-16); ours is the
    # accurate upper tail, so allow that absolute error for tiny p
    atol = 0 if df_correction == "wrs2" else 1e-15
    np.testing.assert_allclose(got[:, 3], ref["p"].to_numpy(), rtol=1e-9, atol=atol)
    assert list(res.table["source"]) == ["group", "block", "group:block"]
    assert (res.table["df_correction"] == df_correction).all()


def test_wrs2_trimmed_means_and_h_of_essays():
    # intermediates of f_essays.json (WRS2 vignette, 3 x 4, n = 10, 11, 9)
    data, ref = _wrs2_case("f_essays")
    res = robust_mixed_anova(data, dv="value", between="group", within="block", subject="id",
                             **_levels(ref))
    np.testing.assert_allclose(res.trimmed_means.loc["Control"].to_numpy(),
                               [1.2, 1.215, 1.03, 1.2116666666666667], rtol=1e-12)
    assert res.h_used == (6, 6, 6)  # WRS2's quirk: group 1's h for every group (J <= K)
    assert list(res.n_per_group) == [10, 11, 9]
    assert res.table.at[0, "q"] == pytest.approx(1.3542082568977893, rel=1e-12)


def test_hangover_tr10_oracle():
    # original-study.md 6.3, WRS2 1.1.7 (R 4.2.2), bwtrim(symptoms ~ group*time, tr = 0.1),
    # printed to 6-7 significant digits
    data, ref = _wrs2_case("f_hangover")
    res = robust_mixed_anova(data, dv="value", between="group", within="block", subject="id",
                             tr=0.1, **_levels(ref))
    expected = [[4.982381, 1, 27.783185, 0.0338518], [3.673482, 2, 21.771843, 0.042203],
                [0.155645, 2, 21.771843, 0.856807]]
    np.testing.assert_allclose(res.table[COLS].to_numpy(), expected, rtol=2e-6)


def test_matches_independent_r_oracle():
    # bwtrim_oracle.R: an R implementation of shared/reference/bwtrim.md (R's own solve, pf,
    # mean(trim=)), validated there against the WRS2 outputs; new unbalanced / J > K / tr cases
    cases = pd.read_csv(REFERENCE / "bwtrim_cases.csv")
    oracle = pd.read_csv(REFERENCE / "bwtrim_oracle.csv")
    for (case, corr), ref in oracle.groupby(["case", "df_correction"]):
        data = cases[cases["case"] == case]
        res = robust_mixed_anova(data, dv="value", between="group", within="block",
                                 subject="id", tr=float(ref["tr"].iloc[0]), df_correction=corr)
        ref = ref.set_index("effect").loc[EFFECTS]
        np.testing.assert_allclose(res.table[COLS].to_numpy(),
                                   ref[["F", "df1", "df2", "p"]].to_numpy(), rtol=1e-9,
                                   err_msg=f"{case} {corr}")


def test_wrs2_quirk_depends_on_first_group_level(rng):
    data = _mixed(rng, n=(6, 9, 14), K=4)
    a = robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject")
    b = robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject",
                           between_order=["g3", "g2", "g1"])
    np.testing.assert_allclose(a.table["q"], b.table["q"], rtol=1e-10)  # Q does not change
    assert a.h_used == (4, 4, 4) and b.h_used == (10, 10, 10)
    assert abs(a.table.at[0, "df2"] - b.table.at[0, "df2"]) > 0.5  # df2 does
    pa = robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject",
                            df_correction="per_group")
    pb = robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject",
                            df_correction="per_group", between_order=["g3", "g2", "g1"])
    np.testing.assert_allclose(pa.table[COLS], pb.table[COLS], rtol=1e-9)
    assert pa.h_used == (4, 7, 10)


def test_balanced_design_both_corrections_agree(rng):
    data = _mixed(rng)
    a = robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject")
    b = robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject",
                           df_correction="per_group")
    np.testing.assert_allclose(a.table[COLS], b.table[COLS], rtol=1e-9, atol=1e-15)


def test_result_shape(rng):
    res = robust_mixed_anova(_mixed(rng), dv="y", between="group", within="block",
                             subject="subject")
    from hrcstats.columns import RESULT_COLUMNS

    assert list(res.to_frame().columns[: len(RESULT_COLUMNS)]) == list(RESULT_COLUMNS)
    assert res.trimmed_means.shape == (2, 6)
    assert res.dropped_subjects == ()
    with pytest.raises(AttributeError):
        res.tr = 0.1  # frozen


# --------------------------------------------------------------------------------------------
# properties


@st.composite
def _designs(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    J = draw(st.integers(2, 3))
    K = draw(st.integers(2, 5))
    n = tuple(draw(st.integers(K + 3, K + 8)) for _ in range(J))
    return _mixed(np.random.default_rng(seed), n=n, K=K), seed


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_designs(), st.sampled_from([0.0, 0.1, 0.2]))
def test_row_order_and_relabelling_change_nothing(design, tr):
    data, seed = design
    base = robust_mixed_anova(data, dv="y", between="group", within="block",
                              subject="subject", tr=tr)
    perm = np.random.default_rng(seed + 1).permutation(len(data))
    shuffled = data.iloc[perm].reset_index(drop=True)
    ids = shuffled["subject"].unique()
    new = dict(zip(ids, np.random.default_rng(seed + 2).permutation(len(ids)).astype(str),
                   strict=True))
    relabelled = shuffled.assign(subject=shuffled["subject"].map(new))
    other = robust_mixed_anova(relabelled, dv="y", between="group", within="block",
                               subject="subject", tr=tr)
    np.testing.assert_allclose(other.table[COLS], base.table[COLS], rtol=1e-9, atol=1e-14)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(3, 12), st.integers(3, 12), st.integers(2, 6))
def test_two_groups_tr0_between_is_welch_t_squared(seed, n1, n2, K):
    # with unequal n the df identity needs each group's own h (WRS2 uses group 1's h for
    # both); the statistic itself (c = 1 for k = 1) holds either way
    assume(n1 + n2 - 2 >= K)  # else the K - 1 within contrasts make the design singular
    data = _mixed(np.random.default_rng(seed), n=(n1, n2), K=K)
    res = robust_mixed_anova(data, dv="y", between="group", within="block",
                             subject="subject", tr=0.0, df_correction="per_group")
    wrs2 = robust_mixed_anova(data, dv="y", between="group", within="block",
                              subject="subject", tr=0.0)
    sums = data.groupby(["group", "subject"])["y"].sum()
    t = stats.ttest_ind(sums["g1"], sums["g2"], equal_var=False)
    v1, v2 = sums["g1"].var() / n1, sums["g2"].var() / n2
    welch_df = (v1 + v2) ** 2 / (v1**2 / (n1 - 1) + v2**2 / (n2 - 1))
    row = res.table.iloc[0]
    assert row["statistic"] == pytest.approx(t.statistic**2, rel=1e-9)
    assert wrs2.table.at[0, "statistic"] == pytest.approx(t.statistic**2, rel=1e-9)
    if n1 == n2:
        assert wrs2.table.at[0, "df2"] == pytest.approx(welch_df, rel=1e-9)
    assert row["df1"] == 1
    assert row["df2"] == pytest.approx(welch_df, rel=1e-9)
    assert row["p_value"] == pytest.approx(t.pvalue, rel=1e-7, abs=1e-15)


# --------------------------------------------------------------------------------------------
# design checks


def test_ids_reused_across_groups_are_refused(rng):
    data = _mixed(rng)
    data["subject"] = data.groupby("group")["subject"].transform(
        lambda s: s.rank(method="dense").astype(int).astype(str))
    with pytest.raises(DesignError, match="more than one level of between='group'") as e:
        robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject")
    assert "unique across groups" in str(e.value)
    assert isinstance(e.value, HrcStatsError)


def test_missing_repeated_measure(rng):
    data = _mixed(rng)
    gone = data.drop(index=data.index[(data["subject"] == "s003") & (data["block"] == 4)])
    with pytest.raises(DesignError, match="lack some repeated measures") as e:
        robust_mixed_anova(gone, dv="y", between="group", within="block", subject="subject")
    assert "'s003' lacks [4]" in str(e.value) and "incomplete='drop'" in str(e.value)
    nan = data.copy()
    nan.loc[(nan["subject"] == "s010") & (nan["block"] == 2), "y"] = np.nan
    for broken, who in [(gone, "s003"), (nan, "s010")]:
        res = robust_mixed_anova(broken, dv="y", between="group", within="block",
                                 subject="subject", incomplete="drop")
        assert res.dropped_subjects == (who,)
        complete = data[data["subject"] != who]
        ref = robust_mixed_anova(complete, dv="y", between="group", within="block",
                                 subject="subject")
        np.testing.assert_allclose(res.table[COLS], ref.table[COLS])


def test_empty_level_and_other_errors(rng):
    data = _mixed(rng)
    cat = data.assign(group=pd.Categorical(data["group"], categories=["g1", "g2", "g3"]))
    with pytest.raises(DesignError, match=r"level\(s\) \['g3'\] of between='group' have no data"):
        robust_mixed_anova(cat, dv="y", between="group", within="block", subject="subject")
    with pytest.raises(DesignError, match="'score' is not a column"):
        robust_mixed_anova(data, dv="score", between="group", within="block", subject="subject")
    with pytest.raises(DesignError, match="one value per subject and level"):
        robust_mixed_anova(pd.concat([data, data.iloc[:1]]), dv="y", between="group",
                           within="block", subject="subject")
    with pytest.raises(DesignError, match="tr must be in"):
        robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject",
                           tr=0.5)
    with pytest.raises(DesignError, match="df_correction"):
        robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject",
                           df_correction="welch")
    with pytest.raises(DesignError, match="must be numeric"):
        robust_mixed_anova(data.assign(y=data["y"].astype(str) + "x"), dv="y",
                           between="group", within="block", subject="subject")
    with pytest.raises(DesignError, match="at least two groups"):
        robust_mixed_anova(data[data["group"] == "g1"], dv="y", between="group",
                           within="block", subject="subject")
    with pytest.raises(DesignError, match="missing values"):
        robust_mixed_anova(data.assign(group=data["group"].where(data.index != 5)), dv="y",
                           between="group", within="block", subject="subject")


def test_singular_design_explains_what_to_do(rng):
    data = _mixed(rng, n=(4, 4), K=8)
    with pytest.raises(DesignError, match="computationally singular") as e:
        robust_mixed_anova(data, dv="y", between="group", within="block", subject="subject")
    msg = str(e.value)
    for hint in ["too few subjects", "fewer within levels", "sppba/sppbb/sppbi", "tr=0.2",
                 "block (within)"]:
        assert hint in msg
    # with 5 per group it works (bwtrim.md section 4)
    robust_mixed_anova(_mixed(rng, n=(5, 5), K=8), dv="y", between="group", within="block",
                       subject="subject")


# --------------------------------------------------------------------------------------------
# bootstrap companions


def _spp_ref(case: str, est: str, test: str) -> pd.DataFrame:
    ref = pd.read_csv(REFERENCE / "wrs2_spp.csv")
    return ref[(ref["case"] == case) & (ref["est"] == est) & (ref["test"] == test)]


SPP = [
    ("f_hangover", "mom"), ("f_hangover", "median"), ("f_essays", "mom"), ("f_picture", "mom"),
]
TESTS = {"sppba_avg": (sppba, {}), "sppba_noavg": (sppba, {"avg": False}),
         "sppbb": (sppbb, {}), "sppbi": (sppbi, {})}


@pytest.mark.parametrize(("case", "est"), SPP)
@pytest.mark.parametrize("test", list(TESTS))
def test_bootstrap_estimates_match_wrs2(case, est, test):
    # WRS2 1.1-7, R 4.2.2, set.seed(123), nboot = 500 (wrs2_spp.csv from the example files)
    ref = _spp_ref(case, est, test)
    if ref.empty:
        pytest.skip("not recorded")
    data, meta = _wrs2_case(case)
    fn, kw = TESTS[test]
    res = fn(data, dv="value", between="group", within="block", subject="id", est=est,
             nboot=50, rng=1, **kw, **_levels(meta))
    assert list(res.estimates["contrast"]) == list(ref["contrast"])
    np.testing.assert_allclose(res.estimates["estimate"], ref["estimate"], rtol=1e-12,
                               atol=1e-15)


@pytest.mark.parametrize("test", list(TESTS))
def test_bootstrap_p_values_agree_in_distribution(test):
    # R's p (one draw with set.seed(123)) must look like a draw from our seeds' p distribution
    case = "f_essays"
    ref = _spp_ref(case, "mom", test)
    data, meta = _wrs2_case(case)
    fn, kw = TESTS[test]
    gen = np.random.default_rng(2024)
    ps = np.array([fn(data, dv="value", between="group", within="block", subject="id",
                      rng=gen, **kw, **_levels(meta)).p_value for _ in range(20)])
    r_p = float(ref["p_value"].iloc[0])
    assert abs(ps.mean() - r_p) < 3.5 * ps.std() + 0.01, (ps.mean(), ps.std(), r_p)


def test_bootstrap_is_seeded_and_onestep_failure_is_explained():
    data, meta = _wrs2_case("f_hangover")
    kw = dict(dv="value", between="group", within="block", subject="id", **_levels(meta))
    a = sppba(data, rng=np.random.default_rng(5), **kw)
    b = sppba(data, rng=np.random.default_rng(5), **kw)
    assert a.p_value == b.p_value and a.distance == b.distance
    assert a.to_frame().at[0, "p_value"] == a.p_value
    # WRS2 returns NA / errors for onestep on these data (MAD = 0)
    with pytest.raises(DesignError, match="median absolute deviation is 0"):
        sppba(data, est="onestep", **kw)
    with pytest.raises(DesignError, match="est must be"):
        sppbb(data, est="mean", **kw)
    with pytest.raises(DesignError, match="nboot"):
        sppbi(data, nboot=1, **kw)


def test_bootstrap_works_where_bwtrim_is_singular(rng):
    data = _mixed(rng, n=(4, 4), K=8, shift=3.0)
    for fn in (sppba, sppbb, sppbi):
        res = fn(data, dv="y", between="group", within="block", subject="subject", rng=3,
                 nboot=200)
        assert 0 <= res.p_value <= 1
        assert res.n == 8


def test_sppba_mahalanobis_option_and_dropping():
    data, meta = _wrs2_case("f_essays")
    kw = dict(dv="value", between="group", within="block", subject="id", **_levels(meta))
    pd_res = sppba(data, rng=7, avg=False, **kw)
    md_res = sppba(data, rng=7, avg=False, mdis=True, **kw)
    pd.testing.assert_frame_equal(pd_res.estimates, md_res.estimates)
    assert 0 <= md_res.p_value <= 1 and md_res.distance != pd_res.distance
    gap = data.drop(index=data.index[0])
    with pytest.raises(DesignError, match="lack some repeated measures"):
        sppbb(gap, **kw)
    res = sppbb(gap, incomplete="drop", rng=1, **kw)
    assert res.dropped_subjects == (data.at[data.index[0], "id"],)
    assert res.n == 29


def test_table_dtypes(rng):
    table = robust_mixed_anova(_mixed(rng), dv="y", between="group", within="block",
                               subject="subject").table
    for col in ["statistic", "df1", "df2", "p_value", "effect_size", "ci_low", "ci_high", "q",
                "tr"]:
        assert table[col].dtype == np.float64, col
    assert table["n"].dtype.kind == "i"


def test_bootstrap_tests_refuse_a_group_of_one_subject():
    """One subject per group resamples to itself: sppba, sppbb and sppbi refuse it, naming the
    groups, instead of an infinite statistic and p = 0."""
    from hrcstats.stats import sppba, sppbb, sppbi

    rng = np.random.default_rng(0)
    rows = [(f"P{i}", g, b, float(rng.normal()))
            for i, g in enumerate(["a", "b", "b"]) for b in range(3)]
    data = pd.DataFrame(rows, columns=["participant", "group", "block", "y"])
    for test in (sppba, sppbb, sppbi):
        with pytest.raises(DesignError, match=r"at least 2 subjects in every group \('a' has 1\)"):
            test(data, dv="y", between="group", within="block", subject="participant", nboot=50)
