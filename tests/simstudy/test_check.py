"""simstudy.check: the predictive check of simulated against real studies.

Reference values are computed here independently: the draws are redrawn with the documented
scheme (``numpy.random.default_rng(seed)``; per draw ``integers(m)`` for the study, then per
group ``choice(size, n, replace=size < n)``), their quantiles with ``numpy.quantile``, the
percentiles with ``scipy.stats.percentileofscore(kind="mean")`` (the mid-rank) and the p-values
with hrcstats' ``mann_whitney`` on the redrawn participants; the real study's block medians
from its raw ``test_data.csv`` files (Rewards + 150). The synthetic study folders come from
``hrcstats.datasets.make_example_study`` (different seeds as simulated studies), so no
simulation runs.
"""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import mannwhitneyu, percentileofscore

from hrcstats.datasets import make_example_study
from hrcstats.outputs import read_csv
from hrcstats.stats import mann_whitney
from simstudy.check import (
    WRITER,
    StudyScores,
    check_command,
    check_scores,
    parse_group_pairs,
    plot_block_bands,
    plot_check_distribution,
    predictive_check,
    simulated_folders,
    study_scores,
    write_check,
)
from simstudy.errors import SimStudyError


def scores(name: str, groups: dict[str, list[list[float]]], *,
           labels: tuple[str, ...] = (), simulation: dict | None = None,
           title: str = "") -> StudyScores:
    """An in-memory study: per group, one list of block mean scores per participant."""
    k = len(next(iter(groups.values()))[0])
    return StudyScores(
        path=Path("/nowhere") / name, name=name, title=title or name, groups=tuple(groups),
        block_labels=labels or ("Baseline", *(str(b) for b in range(2, k + 1))),
        participants={g: tuple(f"{name}-{g}-{i}" for i in range(len(v)))
                      for g, v in groups.items()},
        scores={g: np.array(v, dtype=float) for g, v in groups.items()},
        simulation=simulation or {})


def sim_studies(m: int = 4, n: int = 3, k: int = 3, seed: int = 1) -> list[StudyScores]:
    """m simulated studies of n A and n B participants over k blocks, scores on a coarse grid
    (so that the Mann-Whitney tests meet ties); B higher than A."""
    rng = np.random.default_rng(seed)
    return [scores(f"sim{i}", {"A": rng.integers(0, 6, (n, k)).tolist(),
                               "B": (rng.integers(2, 8, (n, k)) * 10).tolist()})
            for i in range(m)]


def redraw(sims, n_real, draws, seed, k):
    """The documented two-stage scheme, redrawn: per draw the study, then per group."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        s = sims[int(rng.integers(len(sims)))]
        picked = []
        for g, n in zip(("A", "B"), n_real, strict=True):
            pool = s.scores[g][:, :k]
            picked.append(pool[rng.choice(len(pool), size=n, replace=len(pool) < n)])
        out.append((s.name, picked))
    return out


def sample(result, quantity, group, block):
    s = result.samples
    return s[(s["quantity"] == quantity) & (s["group"] == group) & (s["block"] == block)]


# ---------------------------------------------------------------------------- the draws


def test_draws_quantiles_and_percentiles_follow_the_documented_scheme():
    sims = sim_studies()
    real = scores("real", {"A": [[1, 2, 3], [4, 4, 0]], "B": [[30, 50, 60], [40, 70, 70]]})
    result = check_scores(sims, real, draws=150, seed=7)
    expected = redraw(sims, (2, 2), 150, 7, 3)
    t = result.table
    for j, g in enumerate(("A", "B")):
        for b in (1, 2, 3):
            got = sample(result, "block_median", g, b)
            want = np.array([np.median(p[j][:, b - 1]) for _, p in expected])
            np.testing.assert_array_equal(got["value"].to_numpy(), want)
            assert got["study"].tolist() == [name for name, _ in expected]
            row = t[(t["quantity"] == "block_median") & (t["group"] == g) & (t["block"] == b)]
            row = row.iloc[0]
            q = np.quantile(want, [0.05, 0.25, 0.5, 0.75, 0.95])
            np.testing.assert_allclose(row[["sim_low", "sim_q25", "sim_median", "sim_q75",
                                            "sim_high"]].to_numpy(float), q)
            real_median = float(np.median(real.scores[g][:, b - 1]))
            assert row["real"] == real_median
            assert row["percentile"] == pytest.approx(percentileofscore(want, real_median,
                                                                        kind="mean"))
            assert row["inside"] == (q[0] <= real_median <= q[4])
    diff = np.array([np.median(p[1][:, 2]) - np.median(p[0][:, 2]) for _, p in expected])
    np.testing.assert_array_equal(sample(result, "median_difference", "B - A", 3)["value"], diff)
    p_want = [float(mann_whitney(pd.DataFrame({"g": ["a"] * 2 + ["b"] * 2, "y": np.r_[
        p[0][:, 2], p[1][:, 2]]}), dv="y", between="g", order=("a", "b")).at[0, "p_value"])
        for _, p in expected]
    np.testing.assert_array_equal(sample(result, "mann_whitney_p", "A vs B", 3)["value"], p_want)
    real_p = mannwhitneyu([3, 0], [60, 70], method="exact").pvalue
    assert t.loc[t["quantity"] == "mann_whitney_p", "real"].iloc[0] == pytest.approx(real_p)
    assert t.loc[t["quantity"] == "median_difference", "real"].iloc[0] == 65 - 1.5


def test_the_mann_whitney_p_of_every_draw_is_the_reports_despite_ties():
    """Many draws of tied coarse scores, larger groups (asymptotic method): each p equals
    hrcstats' mann_whitney on the drawn participants."""
    rng = np.random.default_rng(3)
    sims = [scores(f"s{i}", {"A": rng.integers(0, 4, (12, 1)).tolist(),
                             "B": rng.integers(1, 5, (12, 1)).tolist()}) for i in range(3)]
    real = scores("real", {"A": [[0]] * 9, "B": [[3]] * 10})
    result = check_scores(sims, real, draws=100, seed=2)
    got = sample(result, "mann_whitney_p", "A vs B", 1)["value"].to_numpy()
    want = []
    for _, (a, b) in redraw(sims, (9, 10), 100, 2, 1):
        d = pd.DataFrame({"g": ["a"] * 9 + ["b"] * 10, "y": np.r_[a[:, 0], b[:, 0]]})
        want.append(float(mann_whitney(d, dv="y", between="g", order=("a", "b"))
                          .at[0, "p_value"]))
    np.testing.assert_array_equal(got, want)


def test_whole_studies_are_drawn_when_they_have_the_real_sizes():
    sims = [scores(f"s{i}", {"A": [[i], [i + 10]], "B": [[5 * i], [5 * i + 1]]})
            for i in range(4)]
    real = scores("real", {"A": [[3], [4]], "B": [[1], [2]]})
    result = check_scores(sims, real, draws=2000, seed=0)
    a = sample(result, "block_median", "A", 1)
    assert sorted(set(a["value"])) == [5.0, 6.0, 7.0, 8.0]  # each study's own median
    counts = a["study"].value_counts()
    assert set(counts.index) == {"s0", "s1", "s2", "s3"} and counts.between(400, 600).all()
    for _, row in a.iterrows():  # both groups of a draw come from the same study
        i = int(row["study"][1])
        assert row["value"] == i + 5
    assert any("every draw is one whole study" in n for n in result.notes)


def test_the_pooled_scheme_mixes_the_seeds():
    sims = [scores(f"s{i}", {"A": [[10 * i], [10 * i]], "B": [[1], [2]]}) for i in range(3)]
    real = scores("real", {"A": [[3], [4]], "B": [[1], [2]]})
    study = sample(check_scores(sims, real, draws=500), "block_median", "A", 1)
    assert set(study["value"]) == {0.0, 10.0, 20.0}
    pooled = check_scores(sims, real, draws=500, scheme="pooled")
    p = sample(pooled, "block_median", "A", 1)
    assert set(p["value"]) == {0.0, 5.0, 10.0, 15.0, 20.0} and set(p["study"]) == {""}
    assert any("pooled draws" in n for n in pooled.notes)


def test_participants_are_drawn_with_replacement_from_a_smaller_study():
    sims = [scores(f"s{i}", {"A": [[1], [3]], "B": [[2], [4]]}) for i in range(2)]
    real = scores("real", {"A": [[1], [2], [3]], "B": [[1], [2], [3]]})
    result = check_scores(sims, real, draws=400, seed=1)
    # medians of 3 draws from {1, 3}: 1 or 3 (never 2, which a whole study would give)
    assert set(sample(result, "block_median", "A", 1)["value"]) == {1.0, 3.0}
    assert any("drawn with replacement" in n and "group A" in n for n in result.notes)


def test_a_real_median_outside_the_band_is_flagged():
    sims = sim_studies()
    real = scores("real", {"A": [[1, 2, 3], [4, 4, 0]], "B": [[500, 500, 500]] * 2})
    result = check_scores(sims, real, draws=200)
    b = result.table[(result.table["quantity"] == "block_median") & (result.table["group"] == "B")]
    assert b["inside"].tolist() == [False] * 3 and b["percentile"].tolist() == [100.0] * 3
    s = result.summary.set_index(["quantity", "group"])
    assert s.loc[("block_median", "B"), "inside"] == 0 and s.loc[("block_median", "B"), "of"] == 3
    assert s.loc[("median_difference", "B - A"), "outside"] == "above"
    sentence = next(x for x in result.sentences if x.startswith("B "))
    assert "inside the simulated central 90 % in 0 of 3 blocks" in sentence
    assert "outside in block Baseline (above, percentile 100.0), 2 (above" in sentence


def test_a_real_value_on_a_point_mass_gets_the_mid_rank():
    sims = [scores(f"s{i}", {"A": [[7], [7]]}) for i in range(3)]
    row = check_scores(sims, scores("real", {"A": [[7], [7]]}), draws=50).table.iloc[0]
    assert row["percentile"] == 50.0 and bool(row["inside"])
    assert row["sim_low"] == row["sim_high"] == 7.0


def test_the_level_sets_the_band():
    sims = sim_studies()
    real = scores("real", {"A": [[1, 2, 3], [4, 4, 0]], "B": [[30, 50, 60], [40, 70, 70]]})
    wide = check_scores(sims, real, draws=300, level=0.9).table
    narrow = check_scores(sims, real, draws=300, level=0.5).table
    np.testing.assert_array_equal(narrow["sim_low"], narrow["sim_q25"])
    assert (wide["sim_low"] <= narrow["sim_low"]).all() and (narrow["level"] == 0.5).all()


# ---------------------------------------------------------------------------- groups and blocks


def three_group_sims():
    return [scores(f"s{i}", {"NoTL": [[1], [2]], "LfD": [[100 + i], [110]], "PPR": [[0], [0]]})
            for i in range(3)]


def test_designs_with_other_groups_are_refused_naming_both():
    real = scores("real", {"NoTL": [[1], [2]], "TL": [[90], [95]]})
    with pytest.raises(SimStudyError, match=r"3 groups \(NoTL, LfD, PPR\) \(s0\), the real "
                       r"study /nowhere/real has 2 groups \(NoTL, TL\).*--groups"):
        check_scores(three_group_sims(), real)


def test_groups_are_matched_by_an_explicit_mapping():
    sims = three_group_sims()
    real = scores("real", {"NoTL": [[1], [2]], "TL": [[90], [95]]})
    result = check_scores(sims, real, groups=[("NoTL", "NoTL"), ("LfD", "TL")], draws=100)
    t = result.table
    tl = t[(t["quantity"] == "block_median") & (t["group"] == "TL")].iloc[0]
    assert tl["simulated_group"] == "LfD" and 100 <= tl["sim_median"] <= 111
    assert t["group"].tolist() == ["NoTL", "TL", "TL - NoTL", "NoTL vs TL"]
    assert t["simulated_group"].tolist() == ["NoTL", "LfD", "LfD - NoTL", "NoTL vs LfD"]
    flipped = check_scores(sims, real, groups=[("LfD", "TL"), ("NoTL", "NoTL")], draws=100)
    d = flipped.table[flipped.table["quantity"] == "median_difference"].iloc[0]
    assert d["group"] == "NoTL - TL" and d["real"] == 1.5 - 92.5 and d["sim_high"] < 0


@pytest.mark.parametrize(("pairs", "message"), [
    ([("NoTL", "NoTL"), ("AMAC", "TL")], r"simulated study /nowhere/s0 has no group 'AMAC'; "
                                         r"its groups are \['NoTL', 'LfD', 'PPR'\]"),
    ([("NoTL", "NoTL"), ("LfD", "LfD")], r"real study /nowhere/real has no group 'LfD'"),
    ([("NoTL", "NoTL"), ("LfD", "NoTL")], r"names the real group 'NoTL' twice"),
    ([], r"names no pair"),
])
def test_a_bad_mapping_is_refused(pairs, message):
    real = scores("real", {"NoTL": [[1], [2]], "TL": [[90], [95]]})
    with pytest.raises(SimStudyError, match=message):
        check_scores(three_group_sims(), real, groups=pairs)


def test_group_pairs_parse_from_the_command_line():
    assert parse_group_pairs("NoTL=NoTL, LfD = TL") == (("NoTL", "NoTL"), ("LfD", "TL"))
    for bad in ("NoTL,LfD", "NoTL=", "=TL"):
        with pytest.raises(SimStudyError, match="SIMULATED=REAL pairs"):
            parse_group_pairs(bad)


def test_other_test_blocks_are_refused_unless_blocks_are_chosen():
    sims = sim_studies(k=3)
    real = scores("real", {"A": [[1, 2, 3, 4]] * 2, "B": [[5, 6, 7, 8]] * 2})
    with pytest.raises(SimStudyError, match=r"have 3 test blocks \(sim0\), the real study "
                       r"/nowhere/real has 4;.*--blocks N"):
        check_scores(sims, real)
    result = check_scores(sims, real, blocks=3, draws=50)
    assert result.block_labels == ("Baseline", "2", "3") and result.table["block"].max() == 3
    assert result.table.loc[result.table["quantity"] == "mann_whitney_p", "block"].iloc[0] == 3
    with pytest.raises(SimStudyError, match=r"--blocks 4: the simulated study /nowhere/sim0 "
                       r"has only 3 test blocks"):
        check_scores(sims, real, blocks=4)


def test_a_real_participant_without_a_compared_block_is_named():
    real = scores("real", {"A": [[1, 2, 3], [1, 2, np.nan]], "B": [[5, 6, 7]] * 2})
    with pytest.raises(SimStudyError, match=r"participant 'real-A-1' of the real study "
                       r"/nowhere/real has no test games in block 3 \(3\).*--blocks 2"):
        check_scores(sim_studies(), real)
    assert check_scores(sim_studies(), real, blocks=2, draws=20).table["block"].max() == 2


def test_simulated_studies_of_other_designs_or_presets_are_refused():
    sims = sim_studies()
    other = scores("odd", {"B": [[1, 2, 3]], "A": [[1, 2, 3]]})
    real = scores("real", {"A": [[1, 2, 3]] * 2, "B": [[5, 6, 7]] * 2})
    with pytest.raises(SimStudyError, match=r"different designs \(sim0: 2 groups \(A, B\); "
                       r"odd: 2 groups \(B, A\)\)"):
        check_scores([*sims, other], real)
    a = scores("pa", {"A": [[1, 2, 3]], "B": [[1, 2, 3]]},
               simulation={"preset": "thesis-main", "seed": 1, "backend": "kinematic"})
    b = scores("pb", {"A": [[1, 2, 3]], "B": [[1, 2, 3]]},
               simulation={"preset": "thesis-followup", "seed": 1, "backend": "kinematic"})
    with pytest.raises(SimStudyError, match=r"different presets \(pb: thesis-followup, pa: "
                       r"thesis-main\); check the studies of one preset"):
        check_scores([a, b], real)
    twin = scores("pc", {"A": [[1, 2, 3]], "B": [[1, 2, 3]]}, simulation=a.simulation)
    notes = check_scores([a, twin], real, draws=10).notes
    assert any("pa and pc have the same preset, backend and seed (1)" in n for n in notes)


@pytest.mark.parametrize(("option", "value", "message"), [
    ("draws", 0, "draws must be a whole number >= 1"),
    ("seed", -1, "seed must be a whole number >= 0"),
    ("level", 1.0, "level of the central band must be between 0 and 1"),
    ("scheme", "bootstrap", r"draw scheme must be one of \['study', 'pooled'\]"),
    ("blocks", 0, "blocks must be a whole number >= 1"),
])
def test_bad_settings_are_refused(option, value, message):
    real = scores("real", {"A": [[1, 2, 3]] * 2, "B": [[5, 6, 7]] * 2})
    with pytest.raises(SimStudyError, match=message):
        check_scores(sim_studies(), real, **{option: value})


# ---------------------------------------------------------------------------- study folders


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    """Four synthetic "simulated" studies (3 + 3 participants, 3 test blocks of 2 games) in a
    sweep-like folder, and a "real" one (2 + 2) of another seed."""
    root = tmp_path_factory.mktemp("check")
    for seed in (11, 12, 13, 14):
        make_example_study(root / "sweep" / "studies" / f"sim{seed}", seed=seed,
                           games_per_block=2, training_sessions=2, participants_per_group=3,
                           surveys=False, reference=False)
    (root / "sweep" / "studies" / "sim15.partial").mkdir()  # a study in progress: not read
    real = make_example_study(root / "real", seed=20, games_per_block=2, training_sessions=2,
                              participants_per_group=2, surveys=False, reference=False,
                              title="Real <pilot> & co")
    return {"root": root, "sweep": root / "sweep", "real": real}


@pytest.fixture(scope="module")
def loaded(folders) -> tuple[list[StudyScores], StudyScores]:
    """The synthetic folders read once."""
    sims = [study_scores(f) for f in simulated_folders([folders["sweep"]])]
    return sims, study_scores(folders["real"])


def raw_block_medians(study: Path, games_per_block: int) -> dict[str, list[float]]:
    """Per group, the median over participants of the block mean of Rewards + 150, read from
    the participants' test_data.csv as listed in study.toml."""
    import tomllib

    manifest = tomllib.loads((study / "study.toml").read_text())
    means: dict[str, list[np.ndarray]] = {}
    for p in manifest["participants"]:
        path = Path(p["run"])
        path = path if path.is_absolute() else study / path
        r = pd.read_csv(path / "data" / "test_data.csv")["Rewards"].to_numpy() + 150
        means.setdefault(p["group"], []).append(r.reshape(-1, games_per_block).mean(axis=1))
    return {g: np.median(np.vstack(v), axis=0).tolist() for g, v in means.items()}


def test_a_sweep_folder_its_studies_folder_and_the_studies_are_the_same_input(folders):
    sweep = folders["sweep"]
    listed = simulated_folders([sweep])
    assert [f.name for f in listed] == ["sim11", "sim12", "sim13", "sim14"]
    assert simulated_folders([sweep / "studies"]) == listed
    a = predictive_check([sweep], folders["real"], draws=100)
    b = predictive_check(listed, folders["real"], draws=100)
    pd.testing.assert_frame_equal(a.table, b.table)
    want = raw_block_medians(folders["real"], 2)
    for g in ("NoTL", "TL"):
        got = a.table[(a.table["quantity"] == "block_median") & (a.table["group"] == g)]
        np.testing.assert_allclose(got["real"], want[g])
    assert a.table["participants"].iloc[0] == 12 and a.table["studies"].iloc[0] == 4


def test_folders_without_studies_or_given_twice_are_refused(folders, tmp_path):
    with pytest.raises(SimStudyError, match="neither a study folder"):
        simulated_folders([tmp_path])
    one = folders["sweep"] / "studies" / "sim11"
    with pytest.raises(SimStudyError, match="sim11 is given twice"):
        simulated_folders([one, folders["sweep"]])
    with pytest.raises(SimStudyError, match="also given as a simulated study"):
        predictive_check([one, folders["real"]], folders["real"])
    with pytest.raises(SimStudyError, match=r"real study .*nothing.* does not exist"):
        predictive_check([one], tmp_path / "nothing")


def test_simulation_records_are_read_and_never_shown(folders, tmp_path):
    good = Path(shutil.copytree(folders["sweep"] / "studies" / "sim11", tmp_path / "good"))
    (good / "simulation.json").write_text(json.dumps(
        {"seed": 5, "simstudy": "0.1.0", "config": {"name": "thesis-followup",
                                                    "backend": "kinematic"}}))
    bad = Path(shutil.copytree(folders["sweep"] / "studies" / "sim12", tmp_path / "bad"))
    (bad / "simulation.json").write_text('<script>alert("x")</script>')
    assert study_scores(good).simulation == {"seed": 5, "simstudy": "0.1.0",
                                             "preset": "thesis-followup",
                                             "backend": "kinematic"}
    assert study_scores(bad).simulation == {}
    out = write_check(predictive_check([good, bad], folders["real"], draws=50), tmp_path / "o")
    record = json.loads((out / "check.json").read_text())
    assert [(s["name"], s["preset"], s["seed"]) for s in record["simulated"]] == [
        ("good", "thesis-followup", 5), ("bad", None, None)]
    assert record["real"]["participants"] == {"NoTL": 2, "TL": 2}
    assert "alert" not in (out / "index.html").read_text()


def test_the_same_inputs_and_seed_write_the_same_bytes(loaded, tmp_path):
    def files(out: Path) -> dict[str, bytes]:
        return {p.name: p.read_bytes() for p in sorted(out.iterdir())}

    sims, real = loaded
    a = write_check(check_scores(sims, real, draws=300, seed=4), tmp_path / "a")
    b = write_check(check_scores(sims, real, draws=300, seed=4), tmp_path / "b")
    assert sorted(files(a)) == [".hrcstats-output.json", "check.csv", "check.json",
                                "draws.csv", "index.html", "studies.csv"]
    assert files(a) == files(b)
    c = write_check(check_scores(sims, real, draws=300, seed=5), tmp_path / "c")
    assert files(c)["draws.csv"] != files(a)["draws.csv"]
    back = read_csv(a / "check.csv")
    assert len(back) == 2 * 3 + 2 and back["inside"].dtype == bool


def test_the_output_folder_is_replaced_only_when_this_command_wrote_it(folders, loaded,
                                                                        tmp_path):
    result = check_scores(*loaded, draws=20)
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(SimStudyError, match=r"holds entries simstudy check did not write "
                       r"\(notes.txt\)"):
        write_check(result, out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    with pytest.raises(SimStudyError, match="written by hrcstats example-study, not "
                       "simstudy check"):
        write_check(result, shutil.copytree(folders["real"], tmp_path / "study"))
    written = write_check(result, tmp_path / "fresh")
    marker = json.loads((written / ".hrcstats-output.json").read_text())
    assert marker["writer"] == WRITER
    assert write_check(result, written) == written  # its own output may be replaced
    with pytest.raises(SimStudyError, match="is the input"):
        write_check(result, folders["real"])


def test_the_page_escapes_every_text_and_needs_no_network(tmp_path):
    evil = '<script>alert("g")</script>'
    sims = [scores(f"s<{i}>&", {"=cmd": [[1, 2], [3, 4]], evil: [[5, 6], [7, 8]]},
                   simulation={"preset": "<b>p</b>", "seed": 1, "backend": "kinematic"})
            for i in range(2)]
    real = scores("real", {"=cmd": [[1, 2], [3, 4]], evil: [[5, 6], [7, 9]]},
                  title="<img src=x onerror=alert(1)>")
    out = write_check(check_scores(sims, real, draws=30), tmp_path / "out")
    page = (out / "index.html").read_text()
    assert "<script" not in page and "<img src=x" not in page and "<b>p</b>" not in page
    assert "&lt;script&gt;alert(&quot;g&quot;)&lt;/script&gt;" in page
    assert "&lt;img src=x onerror=alert(1)&gt;" in page and "s&lt;0&gt;&amp;" in page
    assert "http://" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "https://" not in page
    assert page.count('src="data:image/svg+xml;base64,') == 2
    with open(out / "check.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows[0]["group"] == "'=cmd" and rows[-1]["group"].startswith("'=cmd vs")


def test_check_command_reads_checks_and_writes(folders, tmp_path):
    result = check_command([folders["sweep"]], folders["real"], tmp_path / "out",
                           groups="TL=TL,NoTL=NoTL", draws=40, seed=1, level=0.8)
    assert result.groups == (("TL", "TL"), ("NoTL", "NoTL")) and result.level == 0.8
    record = json.loads((tmp_path / "out" / "check.json").read_text())
    assert record["settings"] == {"blocks": 3, "draws": 40, "groups": [
        {"real": "TL", "simulated": "TL"}, {"real": "NoTL", "simulated": "NoTL"}],
        "level": 0.8, "scheme": "study", "seed": 1}
    assert record["sentences"] == list(result.sentences)
    with pytest.raises(SimStudyError, match="draw scheme"):
        check_command([folders["sweep"]], folders["real"], tmp_path / "x", scheme="all")


# ---------------------------------------------------------------------------- the studies


def test_the_studies_table_gives_each_studys_lead_wall_share_and_pre_training(tmp_path):
    """Leads from the last-block medians, wall shares as the mean of blocks 2 on, the
    pre-training as recorded; the sentences count the studies."""
    real = scores("real", {"A": [[0, 10, 20], [0, 30, 40]], "B": [[0, 90, 100], [0, 80, 60]]})
    real = replace(real, wall_share={"A": np.array([[0.9, 0.5, 0.3], [0.8, 0.7, 0.1]]),
                                     "B": np.array([[0.9, 0.0, 0.02], [0.8, 0.01, np.nan]])})
    sims = []
    for i, (lead, bounded) in enumerate([(50, True), (-10, False), (5, True)]):
        s = scores(f"sim{i}", {"A": [[0, 50, 60], [0, 50, 70]],
                               "B": [[0, 60, 65 + lead], [0, 60, 65 + lead]]},
                   simulation={"seed": i, "backend": "kinematic",
                               "pretraining": {"B": {"bounded": bounded, "alpha": 0.1 * (i + 1),
                                                     "critic_loss": 10.0 ** i}}})
        sims.append(replace(s, wall_share={"A": np.full((2, 3), 0.2 * i),
                                           "B": np.array([[1.0, 0.0, 0.1 * i]] * 2)}))
    result = check_scores(sims, real, draws=50)
    t = result.studies
    assert list(t.columns) == ["study", "role", "seed", "backend", "group", "study_group",
                               "participants", "last_block_median", "difference", "ahead",
                               "wall_share", "pretraining_bounded", "pretraining_alpha",
                               "pretraining_critic_loss"]
    assert t["study"].tolist() == ["real", "real", "sim0", "sim0", "sim1", "sim1", "sim2",
                                   "sim2"]
    b = t[t["group"] == "B"].set_index("study")
    np.testing.assert_allclose(b["difference"], [80 - 30, 50, -10, 5])
    assert b["ahead"].tolist() == [True, True, False, True]
    np.testing.assert_allclose(b["wall_share"], [np.mean([0.0, 0.02, 0.01]), 0.0, 0.05, 0.1])
    np.testing.assert_allclose(t[t["group"] == "A"]["wall_share"], [0.4, 0.0, 0.2, 0.4])
    assert b["pretraining_bounded"].tolist()[1:] == [True, False, True]
    assert pd.isna(b.loc["real", "pretraining_bounded"]) and pd.isna(b.loc["real", "seed"])
    np.testing.assert_allclose(b["pretraining_critic_loss"].iloc[1:], [1, 10, 100])
    assert t[t["group"] == "A"]["pretraining_alpha"].isna().all()
    page = write_check(result, tmp_path / "o") / "index.html"
    assert ">nan<" not in page.read_text()  # the real study has no backend: an empty cell
    sentences = result.sentences[-4:]
    assert sentences[0] == ("simulated B ahead of A in the last block in 2 of 3 studies "
                            "(differences -10.0 to 50.0); the real B group is ahead (+50.0)")
    assert sentences[1].endswith("simulated A: 0.0-40.0 % (median 20.0 %) over the studies; "
                                 "real A: 40.0 %")
    assert sentences[2].endswith("simulated B: 0.0-10.0 % (median 5.0 %) over the studies; "
                                 "real B: 1.0 %")
    assert sentences[3] == ("B's pre-training ended bounded in 2 of 3 studies (temperature "
                            "0.10-0.30, critic loss 1.0-100.0)")


def test_pre_training_records_of_the_wrong_type_are_left_out(folders, tmp_path):
    study = Path(shutil.copytree(folders["sweep"] / "studies" / "sim11", tmp_path / "s"))
    (study / "simulation.json").write_text(json.dumps({"transfer": {"pretraining": {
        "LfD": {"bounded": "yes", "alpha": 0.5, "critic_loss": float("inf")},
        "PPR": {"bounded": True, "alpha": True}, "X": [1], "Y": {"alpha": "0.1"}}}}))
    assert study_scores(study).simulation == {"pretraining": {"LfD": {"alpha": 0.5},
                                                              "PPR": {"bounded": True}}}


def test_wall_shares_are_those_of_the_raw_logs(shared_data, real_study_path):
    """The real follow-up: per participant and block, the share of the test games' step rows
    (the all-zero terminator rows left out) within 5 mm of the workspace's x walls, read from
    rl_test_data.csv with the x range of the real study's manifest."""
    import tomllib

    folder = real_study_path("followup")
    s = study_scores(folder)
    manifest = tomllib.loads((folder / "study.toml").read_text())
    lo, hi = manifest["design"]["workspace"][0]
    runs = pd.read_csv(shared_data / "studies.csv").query("study == 'followup'")
    for group in ("NoTL", "TL"):
        for i, pid in enumerate(s.participants[group]):
            run = runs.loc[runs["participant"] == pid, "run"].iloc[0]
            games = pd.read_csv(shared_data / run / "data" / "test_data.csv")
            steps = pd.read_csv(shared_data / run / "data" / "rl_test_data.csv")
            n = games["Episodes Duration in Timesteps"].to_numpy(int)
            block = np.repeat(np.arange(len(n)) // 10 + 1, n + 1)
            x = steps["ee_pos_x_prev"].to_numpy()
            keep = ~(steps == 0).all(axis=1).to_numpy()
            at = (x < lo + 0.005) | (x > hi - 0.005)
            want = [at[keep & (block == b)].mean() for b in range(1, 9)]
            np.testing.assert_allclose(s.wall_share[group][i], want, err_msg=pid)


# ---------------------------------------------------------------------------- figures


def test_the_band_plot_draws_both_bands_the_real_curve_and_rings_outside_blocks():
    import matplotlib.pyplot as plt

    real = scores("real", {"A": [[1, 2, 3], [4, 4, 0]], "B": [[500, 30, 500]] * 2})
    result = check_scores(sim_studies(), real, draws=100)
    ax = plot_block_bands(result.table, group="B", color="#D55E00")
    assert len(ax.collections) == 2
    lines = {line.get_label(): line for line in ax.get_lines()}
    np.testing.assert_array_equal(lines["real B"].get_ydata(), [500, 30, 500])
    ring = lines["real outside the band"]
    np.testing.assert_array_equal(ring.get_xdata(), [1, 3])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["Baseline", "2", "3"]
    with pytest.raises(SimStudyError, match="no block medians of group 'C'"):
        plot_block_bands(result.table, group="C", ax=plt.figure().gca())


def test_the_distribution_plot_draws_the_draws_the_band_and_the_real_value():
    import matplotlib.pyplot as plt

    ax = plt.figure().gca()
    plot_check_distribution(np.array([1.0, 2, 2, 3, np.nan]), real=2.5, low=1.1, high=2.9,
                            ax=ax)
    assert sum(p.get_height() for p in ax.patches) == 4
    vertical = [line.get_xdata()[0] for line in ax.get_lines()]
    assert vertical == [1.1, 2.9, 2.5]


# ---------------------------------------------------------------------------- real data


def test_against_the_real_follow_up(shared_data, real_study_path, tmp_path_factory):
    """Synthetic 8-block studies against the real follow-up: the real group medians are the
    raw logs' (blocks of 10 test games), the real last-block p is scipy's exact test (4 + 4
    without ties), and the table has a row per group and block plus the comparison."""
    root = tmp_path_factory.mktemp("followup")
    sims = [make_example_study(root / f"s{seed}", seed=seed, games_per_block=2,
                               training_sessions=7, participants_per_group=2, surveys=False,
                               reference=False) for seed in (1, 2)]
    real = real_study_path("followup")
    result = predictive_check(sims, real, groups=[("NoTL", "NoTL"), ("TL", "TL")], draws=200)
    t = result.table
    assert result.block_labels == ("Baseline", *map(str, range(2, 9))) and len(t) == 18
    runs = pd.read_csv(shared_data / "studies.csv").query("study == 'followup'")
    last = {}
    for g in ("NoTL", "TL"):
        means = np.vstack([(pd.read_csv(shared_data / r / "data" / "test_data.csv")["Rewards"]
                            .to_numpy() + 150).reshape(8, 10).mean(axis=1)
                           for r in runs.loc[runs["group"] == g, "run"]])
        got = t[(t["quantity"] == "block_median") & (t["group"] == g)]["real"]
        np.testing.assert_allclose(got, np.median(means, axis=0))
        last[g] = means[:, -1]
    assert t.loc[t["quantity"] == "median_difference", "real"].iloc[0] == pytest.approx(
        np.median(last["TL"]) - np.median(last["NoTL"]))
    assert t.loc[t["quantity"] == "mann_whitney_p", "real"].iloc[0] == pytest.approx(
        mannwhitneyu(last["NoTL"], last["TL"], method="exact").pvalue)
    assert any("fewer participants than the real NoTL group (4)" in n for n in result.notes)


def test_the_check_command_line(folders, tmp_path):
    from typer.testing import CliRunner

    from simstudy.cli import app

    out = tmp_path / "cli"
    args = ["check", str(folders["sweep"]), "--against", str(folders["real"]), "--out",
            str(out), "--draws", "200", "--seed", "3"]
    done = CliRunner().invoke(app, args)
    assert done.exit_code == 0, done.output
    assert "wrote check.csv" in done.output
    direct = check_command([folders["sweep"]], folders["real"], tmp_path / "direct", draws=200,
                           seed=3)
    assert direct.sentences[0] in done.output
    assert (out / "check.csv").read_bytes() == (tmp_path / "direct" / "check.csv").read_bytes()
    refused = CliRunner().invoke(app, [*args[:-4], "--draws", "1000000"])
    assert refused.exit_code == 1 and "--allow-large" in refused.output
    assert "Traceback" not in refused.output
