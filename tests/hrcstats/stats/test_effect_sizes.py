"""akp_effect and robust_between_effects (WRS2's akp.effect) against R.

Reference: tests/reference/stats/effect_sizes.R, run with R 4.2.2 Patched (2022-11-10 r83330),
effectsize 0.8.3, MASS 7.3.58.2 (Debian). WRS2 is not installable here, so the script follows
WRS2 1.1-7's akp.effect step by step (winvar, tmean, the MASS::area constant, the percentile
bootstrap with sample(x, n1, TRUE), sample(y, n2, TRUE) per resample) and records its
resampling indices (akp_boot_indices.csv), which the tests below replay: the estimates and the
intervals are closed forms of the data and the resamples, compared to 1e-10. At tr = 0 the d
is Cohen's d with the pooled SD, compared with effectsize::cohens_d.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hrcstats.columns import RESULT_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.stats import akp_constant, akp_effect, robust_between_effects
from hrcstats.stats.effect_sizes import _akp_with_interval

REFERENCE = Path(__file__).resolve().parents[2] / "reference" / "stats"
AKP = pd.read_csv(REFERENCE / "akp_effect.csv")
CLOSED_FORM = 1e-10


def _indices(case: str) -> tuple[np.ndarray, np.ndarray]:
    """R's resampling indices of a case, 0-based: (nboot, n1) and (nboot, n2)."""
    table = pd.read_csv(REFERENCE / "akp_boot_indices.csv")
    table = table[table["case"] == case].sort_values(["group", "resample"])
    return tuple(np.array([[int(i) - 1 for i in row.split()]
                           for row in table.loc[table["group"] == g, "indices"]])
                 for g in ("x", "y"))  # type: ignore[return-value]


def _close(got: float, want: float) -> bool:
    return got == pytest.approx(want, rel=CLOSED_FORM, abs=CLOSED_FORM)


def test_constant_is_wrs2s_numerical_integral():
    # effect_sizes.R prints 0.64193981625799024 (MASS::area, as WRS2) against the exact
    # 0.64193981548599566: the tr-winsorized variance of N(0, 1), (1 - 2 tr) - 2 z phi(z) +
    # 2 tr z^2 at z = qnorm(1 - tr)
    assert akp_constant(0.2) == pytest.approx(0.64193981625799024, rel=1e-15)
    z = stats.norm.ppf(0.8)
    exact = math.sqrt(0.6 - 2 * z * stats.norm.pdf(z) + 0.4 * z * z)
    assert akp_constant(0.2) == pytest.approx(exact, rel=2e-9)
    assert akp_constant(0.0) == 1.0
    for tr, want in AKP.groupby("tr")["constant"].first().items():
        assert akp_constant(tr) == pytest.approx(want, rel=1e-15)


@pytest.mark.parametrize("case", ["normal_8_8", "heavy_12_9", "ties_10_10"])
def test_two_groups_match_the_wrs2_steps_in_r(case):
    data = pd.read_csv(REFERENCE / "akp_data.csv")
    data = data[data["set"] == case]
    x = data.loc[data["group"] == "x", "value"].to_numpy(float)
    y = data.loc[data["group"] == "y", "value"].to_numpy(float)
    x_index, y_index = _indices(case)
    assert x_index.shape == (200, len(x)) and y_index.shape == (200, len(y))
    refs = AKP[AKP["case"] == case]
    assert len(refs) == 3
    for _, ref in refs.iterrows():
        # the estimate through the public function, the interval on R's resamples
        row = akp_effect(data, dv="value", between="group", tr=ref["tr"],
                         confidence=ref["confidence"], nboot=200, rng=0).iloc[0]
        assert _close(row["effect_size"], ref["d"])
        for ours, theirs in (("trimmed_mean1", "trimmed_mean1"), ("trimmed_mean2",
                             "trimmed_mean2"), ("winsorized_var1", "winsorized_var1"),
                             ("winsorized_var2", "winsorized_var2")):
            assert _close(row[ours], ref[theirs])
        replay = _akp_with_interval(x[:, None], y[:, None], x_index, y_index, ref["tr"],
                                    ref["confidence"])
        assert _close(float(replay["d"][0]), ref["d"])
        assert _close(float(replay["low"][0]), ref["ci_low"])
        assert _close(float(replay["high"][0]), ref["ci_high"])
        if ref["tr"] == 0:  # Cohen's d, pooled SD (effectsize::cohens_d)
            assert _close(row["effect_size"], ref["cohens_d"])


MIXED = {
    "f_hangover": ("wrs2_f_hangover.csv", "id", "value"),
    "f_picture": ("wrs2_f_picture.csv", "id", "value"),
    "example_score": ("lmm_example_blocks.csv", "participant", "mean_score"),
    "example_distance": ("lmm_example_blocks.csv", "participant", "mean_normalized_distance"),
}


@pytest.mark.parametrize("case", list(MIXED))
def test_mixed_designs_match_the_wrs2_steps_in_r(case):
    file, subject, dv = MIXED[case]
    data = pd.read_csv(REFERENCE / file, dtype={subject: str, "group": str, "block": str})
    refs = AKP[AKP["case"] == case].reset_index(drop=True)
    res = robust_between_effects(data, dv=dv, between="group", within="block", subject=subject,
                                 nboot=200, rng=0)
    levels = sorted(data["block"].unique())
    assert res["within_level"].tolist() == [None, *levels]
    assert refs["source"].tolist() == ["subject_means", *[f"level_{lv}" for lv in levels]]
    for got, want in zip(res["effect_size"], refs["d"], strict=True):
        assert _close(got, want)
    # R's resamples: subjects (ids sorted within each group) resampled within their group
    wide = data.pivot_table(index=["group", subject], columns="block", values=dv)
    first, second = (wide.loc[g, levels].to_numpy() for g in sorted(data["group"].unique()))
    x = np.column_stack([first.mean(axis=1), first])
    y = np.column_stack([second.mean(axis=1), second])
    replay = _akp_with_interval(x, y, *_indices(case), 0.2, 0.95)
    np.testing.assert_allclose(replay["d"], refs["d"], rtol=CLOSED_FORM, atol=CLOSED_FORM)
    np.testing.assert_allclose(replay["low"], refs["ci_low"], rtol=CLOSED_FORM,
                               atol=CLOSED_FORM)
    np.testing.assert_allclose(replay["high"], refs["ci_high"], rtol=CLOSED_FORM,
                               atol=CLOSED_FORM)


@pytest.mark.realdata
@pytest.mark.parametrize("dv", ["mean_score", "mean_normalized_distance"])
def test_real_main_study_matches_the_wrs2_steps_in_r(shared_data, dv):
    # the real main study's test blocks as lmm_data.py builds them (the distance normalised by
    # the block's longest game); effect_sizes.R run with their folder
    import importlib.util

    spec = importlib.util.spec_from_file_location("lmm_data", REFERENCE / "lmm_data.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    blocks = module.real_main_blocks(shared_data)
    case = {"mean_score": "real_main_score", "mean_normalized_distance": "real_main_distance"}[dv]
    refs = AKP[AKP["case"] == case].reset_index(drop=True)
    res = robust_between_effects(blocks, dv=dv, between="group", within="block",
                                 subject="participant", nboot=200, rng=0)
    np.testing.assert_allclose(res["effect_size"], refs["d"], rtol=CLOSED_FORM)
    wide = blocks.pivot_table(index=["group", "participant"], columns="block", values=dv)
    first, second = (wide.loc[g].to_numpy() for g in ("NoTL", "TL"))
    replay = _akp_with_interval(np.column_stack([first.mean(axis=1), first]),
                                np.column_stack([second.mean(axis=1), second]),
                                *_indices(case), 0.2, 0.95)
    np.testing.assert_allclose(replay["low"], refs["ci_low"], rtol=CLOSED_FORM)
    np.testing.assert_allclose(replay["high"], refs["ci_high"], rtol=CLOSED_FORM)


def test_result_columns_sign_and_reproducibility():
    data = pd.read_csv(REFERENCE / "akp_data.csv")
    data = data[data["set"] == "heavy_12_9"]
    a = akp_effect(data, dv="value", between="group", rng=7)
    assert list(a.columns[: len(RESULT_COLUMNS)]) == list(RESULT_COLUMNS)
    row = a.iloc[0]
    assert (row["first"], row["second"], row["n1"], row["n2"], row["n"]) == ("x", "y", 12, 9, 21)
    assert row["effect_size_kind"] == "akp_robust_d" and row["ci_method"] == "percentile bootstrap"
    assert row["ci_low"] < row["effect_size"] < row["ci_high"] and row["nboot"] == 2000
    pd.testing.assert_frame_equal(a, akp_effect(data, dv="value", between="group", rng=7))
    assert not a.equals(akp_effect(data, dv="value", between="group", rng=8))
    flipped = akp_effect(data, dv="value", between="group", rng=7, order=["y", "x"]).iloc[0]
    assert flipped["effect_size"] == pytest.approx(-row["effect_size"], rel=1e-15)


def test_between_effects_reproducible_and_consistent_with_akp_effect():
    data = pd.read_csv(REFERENCE / "lmm_example_blocks.csv", dtype={"participant": str})
    a = robust_between_effects(data, dv="mean_score", between="group", within="block",
                               subject="participant", rng=3, nboot=500)
    b = robust_between_effects(data, dv="mean_score", between="group", within="block",
                               subject="participant", rng=np.random.default_rng(3), nboot=500)
    pd.testing.assert_frame_equal(a, b)
    last = data[data["block"] == 6]
    at_last = akp_effect(last, dv="mean_score", between="group").iloc[0]
    assert a.iloc[-1]["effect_size"] == pytest.approx(at_last["effect_size"], rel=1e-14)
    means = data.groupby(["participant", "group"], as_index=False)["mean_score"].mean()
    on_means = akp_effect(means, dv="mean_score", between="group").iloc[0]
    assert a.iloc[0]["effect_size"] == pytest.approx(on_means["effect_size"], rel=1e-14)
    assert a["source"].iloc[0] == "group" and a["source"].iloc[-1] == "group at block=6"


def test_degenerate_resamples_are_left_out_of_the_interval():
    # 3 subjects per group with two equal values: some resamples repeat one value only, so
    # both groups are constant and d is 0/0 (NaN, dropped as R's sort drops it) or +-inf
    d = pd.DataFrame({"g": ["a"] * 3 + ["b"] * 3, "y": [1.0, 1.0, 2.0, 1.0, 3.0, 3.0]})
    row = akp_effect(d, dv="y", between="g", tr=0.0, rng=0, nboot=400).iloc[0]
    assert row["boot_undefined"] > 0
    assert np.isfinite(row["effect_size"])


@pytest.mark.parametrize(
    ("change", "kwargs", "message"),
    [
        (lambda d: d.assign(group="x"), {}, r"compares two groups"),
        (lambda d: d, {"tr": 0.5}, r"tr must be in \[0, 0.5\)"),
        (lambda d: d, {"nboot": 1}, r"nboot must be an integer >= 2"),
        (lambda d: d, {"confidence": 95}, r"confidence must be between 0 and 1"),
        (lambda d: d.assign(value=1.0), {}, r"pooled winsorized standard deviation is 0"),
        (lambda d: d.iloc[[0, 1, 2, -1]], {}, r"at least 2 values in each group \('y' has 1\)"),
    ],
)
def test_bad_input_is_a_clear_error(change, kwargs, message):
    data = pd.read_csv(REFERENCE / "akp_data.csv")
    data = data[data["set"] == "normal_8_8"]
    with pytest.raises(DesignError, match=message):
        akp_effect(change(data), dv="value", between="group", **kwargs)


def test_between_effects_errors():
    data = pd.read_csv(REFERENCE / "wrs2_f_essays.csv", dtype={"id": str, "block": str})
    with pytest.raises(DesignError, match=r"compares two groups, but between='group' has 3"):
        robust_between_effects(data, dv="value", between="group", within="block", subject="id")
    two = data[data["group"].isin(["Control", "Direct"])]
    res = robust_between_effects(two, dv="value", between="group", within="block",
                                 subject="id", nboot=50, rng=1)
    assert len(res) == 5 and (res["n"] == 19).all()
    with pytest.raises(DesignError, match="lack some repeated measures"):
        robust_between_effects(two.iloc[1:], dv="value", between="group", within="block",
                               subject="id")
