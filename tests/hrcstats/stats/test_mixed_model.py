"""linear_mixed_model against lme4::lmer on the example study and the real main study's blocks.

Reference: tests/reference/stats/lmm_lme4.R (R 4.2.2 Patched (2022-11-10 r83330), lme4 1.1.31,
Debian packages), run on the block tables of lmm_data.py (the example study, the same with three
participant-blocks missing, the real main study):
lmer(dv ~ group * block + (1 | participant), REML = TRUE / FALSE) at tight optimiser
tolerances; fixef, sqrt(diag(vcov)), VarCorr, logLik, and the type 3 Wald chi-square of each
term computed from fixef / vcov of the contr.sum fit.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hrcstats.columns import RESULT_COLUMNS
from hrcstats.errors import DesignError
from hrcstats.stats import linear_mixed_model

REFERENCE = Path(__file__).resolve().parents[2] / "reference" / "stats"
LME4 = pd.read_csv(REFERENCE / "lmm_lme4.csv")
DVS = ["mean_score", "mean_normalized_distance"]


def _lmm_data():
    spec = importlib.util.spec_from_file_location("lmm_data", REFERENCE / "lmm_data.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_against_lme4(blocks: pd.DataFrame, dataset: str, dv: str, fit: str) -> None:
    ref = LME4[(LME4["dataset"] == dataset) & (LME4["dv"] == dv) & (LME4["fit"] == fit)]
    res = linear_mixed_model(blocks, dv=dv, between="group", within="block",
                             subject="participant", reml=fit == "REML")

    def values(quantity: str) -> np.ndarray:
        return ref.loc[ref["quantity"] == quantity, "value"].to_numpy(float)

    # lme4 names: (Intercept), groupTL, block2, groupTL:block2, ... in the same order
    names = ref.loc[ref["quantity"] == "coef", "name"].tolist()
    assert len(names) == len(res.coefficients) == 12
    np.testing.assert_allclose(res.coefficients["estimate"], values("coef"), rtol=1e-6,
                               atol=1e-9)
    np.testing.assert_allclose(res.coefficients["std_error"], values("se"), rtol=1e-6)
    np.testing.assert_allclose(res.variance["variance"], values("variance"), rtol=1e-6)
    assert res.log_likelihood == pytest.approx(values("loglik")[0], rel=1e-9)
    np.testing.assert_allclose(res.effects["statistic"], values("wald_chi2"), rtol=1e-6)
    assert res.effects["df1"].tolist() == [1.0, 5.0, 5.0]
    assert not res.singular and res.n_subjects == 16
    assert res.effects["n"].iloc[0] == len(blocks)


LMM_EFFECTS = pd.read_csv(REFERENCE / "lmm_effects.csv")


def _check_effect_sizes_against_r(blocks: pd.DataFrame, dataset: str, dv: str,
                                  fit: str) -> None:
    """Wald intervals and Nakagawa R^2 against tests/reference/stats/effect_sizes.R: R 4.2.2
    Patched (2022-11-10 r83330), lme4 1.1.31, performance 0.10.2, insight 0.19.0 (Debian):
    confint(fit, method = "Wald", level = 0.95 / 0.90) and r2_nakagawa(fit) of the lmer fits
    of lmm_lme4.R. Both are closed forms of the fit, so they agree to the fit's own tolerance
    (estimates and variances to 1e-6 relative, above): 1e-6 relative, 1e-8 absolute for
    bounds near 0."""
    ref = LMM_EFFECTS[(LMM_EFFECTS["dataset"] == dataset) & (LMM_EFFECTS["dv"] == dv)
                      & (LMM_EFFECTS["fit"] == fit)]

    def values(quantity: str) -> np.ndarray:
        return ref.loc[ref["quantity"] == quantity, "value"].to_numpy(float)

    for level in (0.95, 0.90):
        res = linear_mixed_model(blocks, dv=dv, between="group", within="block",
                                 subject="participant", reml=fit == "REML", confidence=level)
        scale = float(np.abs(res.coefficients["estimate"]).max())
        np.testing.assert_allclose(res.coefficients["ci_low"], values(f"wald_low_{level}"),
                                   rtol=1e-6, atol=1e-8 * scale)
        np.testing.assert_allclose(res.coefficients["ci_high"], values(f"wald_high_{level}"),
                                   rtol=1e-6, atol=1e-8 * scale)
        assert res.confidence == level
    assert res.r2_marginal == pytest.approx(values("r2_marginal")[0], rel=1e-6)
    assert res.r2_conditional == pytest.approx(values("r2_conditional")[0], rel=1e-6)


@pytest.fixture(scope="module")
def example_blocks() -> pd.DataFrame:
    blocks = pd.read_csv(REFERENCE / "lmm_example_blocks.csv", dtype={"participant": str})
    # the committed table is the example study as hrcstats builds it today (if the example
    # generator changes, rerun lmm_data.py and lmm_lme4.R)
    current = _lmm_data().example_blocks()
    pd.testing.assert_frame_equal(current.reset_index(drop=True), blocks, check_dtype=False,
                                  rtol=1e-15)
    return blocks


@pytest.mark.parametrize("fit", ["REML", "ML"])
@pytest.mark.parametrize("dv", DVS)
def test_example_study_equals_lme4(example_blocks, dv, fit):
    _check_against_lme4(example_blocks, "example", dv, fit)
    _check_effect_sizes_against_r(example_blocks, "example", dv, fit)


@pytest.mark.parametrize("fit", ["REML", "ML"])
@pytest.mark.parametrize("dv", DVS)
def test_unbalanced_example_equals_lme4(example_blocks, dv, fit):
    """Three participant-blocks missing (P03's block 6, P12's blocks 2 and 3), as lmm_lme4.R."""
    missing = (((example_blocks["participant"] == "P03") & (example_blocks["block"] == 6))
               | ((example_blocks["participant"] == "P12") & example_blocks["block"].isin([2, 3])))
    _check_against_lme4(example_blocks[~missing], "example_unbalanced", dv, fit)
    _check_effect_sizes_against_r(example_blocks[~missing], "example_unbalanced", dv, fit)


@pytest.mark.realdata
@pytest.mark.parametrize("fit", ["REML", "ML"])
@pytest.mark.parametrize("dv", DVS)
def test_real_main_study_equals_lme4(shared_data, dv, fit):
    blocks = _lmm_data().real_main_blocks(shared_data)
    assert len(blocks) == 96
    _check_against_lme4(blocks, "real_main", dv, fit)
    _check_effect_sizes_against_r(blocks, "real_main", dv, fit)


def test_result_tables_and_derived_columns(example_blocks):
    res = linear_mixed_model(example_blocks, dv="mean_score", between="group", within="block",
                             subject="participant")
    assert list(res.effects.columns) == list(RESULT_COLUMNS)
    assert res.to_frame() is res.effects
    assert res.coefficients["source"].tolist()[:3] == ["Intercept", "group[TL]", "block[2]"]
    assert res.coefficients["source"].iloc[-1] == "group[TL]:block[6]"
    c = res.coefficients
    from scipy import stats

    np.testing.assert_allclose(c["statistic"], c["estimate"] / c["std_error"])
    np.testing.assert_allclose(c["p_value"], 2 * stats.norm.sf(np.abs(c["statistic"])))
    np.testing.assert_allclose(c["ci_high"] - c["estimate"], 1.959963984540054 * c["std_error"])
    # Nakagawa's R^2 from the variance components: the fixed part's variance (n - 1) first
    tau2, sigma2 = res.variance["variance"]
    estimates = res.coefficients.set_index("source")["estimate"]
    fitted_fixed = estimates["Intercept"] + sum(
        estimates[name] * column for name, column in _treatment_columns(example_blocks).items())
    var_f = float(np.var(fitted_fixed, ddof=1))
    assert res.r2_marginal == pytest.approx(var_f / (var_f + tau2 + sigma2), rel=1e-12)
    assert res.r2_conditional == pytest.approx((var_f + tau2) / (var_f + tau2 + sigma2),
                                               rel=1e-12)
    assert 0 < res.r2_marginal < res.r2_conditional < 1
    np.testing.assert_allclose(res.effects["p_value"],
                               stats.chi2.sf(res.effects["statistic"], res.effects["df1"]))
    assert (res.coefficients["n"] == 96).all()


def _treatment_columns(blocks: pd.DataFrame) -> dict[str, np.ndarray]:
    """The treatment-coded columns of group * block, named as the coefficients."""
    tl = (blocks["group"] == "TL").to_numpy(float)
    columns = {"group[TL]": tl}
    for b in range(2, 7):
        in_block = (blocks["block"] == b).to_numpy(float)
        columns[f"block[{b}]"] = in_block
        columns[f"group[TL]:block[{b}]"] = tl * in_block
    return columns


def test_level_order_and_missing_values(example_blocks):
    """A reordered reference level reparametrises the same model; missing dv rows are left out."""
    base = linear_mixed_model(example_blocks, dv="mean_score", between="group", within="block",
                              subject="participant")
    flipped = linear_mixed_model(example_blocks, dv="mean_score", between="group",
                                 within="block", subject="participant",
                                 between_order=["TL", "NoTL"])
    assert flipped.log_likelihood == pytest.approx(base.log_likelihood, rel=1e-9)
    np.testing.assert_allclose(flipped.effects["statistic"], base.effects["statistic"],
                               rtol=1e-6)
    holes = example_blocks.copy()
    holes.loc[3, "mean_score"] = np.nan
    dropped = linear_mixed_model(holes, dv="mean_score", between="group", within="block",
                                 subject="participant")
    same = linear_mixed_model(example_blocks.drop(index=3), dv="mean_score", between="group",
                              within="block", subject="participant")
    assert dropped.log_likelihood == same.log_likelihood
    assert dropped.effects["n"].iloc[0] == 95


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.drop(columns="block"), r"within='block' is not a column"),
        (lambda d: d.assign(group="NoTL"), r"between='group' has 1 level"),
        (lambda d: d.assign(mean_score="x"), r"dv='mean_score' must be numeric"),
        (lambda d: d.assign(participant=np.where(d["group"] == "TL", "P01", d["participant"])),
         r"more than one level of between='group'"),
        (lambda d: d[~((d["group"] == "TL") & (d["block"] == 6))],
         r"cell group='TL', block=6 has no observations"),
        (lambda d: d.assign(mean_score=1.0), r"did not converge"),
        (lambda d: d[d["participant"].isin(["P01", "P09"])], r"at least 3 subjects"),
    ],
)
def test_bad_designs_are_clear_errors(example_blocks, change, message):
    with pytest.raises(DesignError, match=message):
        linear_mixed_model(change(example_blocks), dv="mean_score", between="group",
                           within="block", subject="participant")
