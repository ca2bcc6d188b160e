"""Objective measures on small hand-made tables with values worked out by hand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hrcstats.errors import DesignError
from hrcstats.measures import (
    block_measures,
    group_summary,
    interaction_time,
    normalized_distance,
    occupancy,
)


@pytest.fixture
def games() -> pd.DataFrame:
    # two participants, one test block of 2 games each and one training block of 1 game
    rows = [
        ("A", "TL", "test", 1, "Baseline", 1, "win", -9.0, 141.0, 20, 4.0, 0.5),
        ("A", "TL", "test", 1, "Baseline", 2, "loss", -150.0, 0.0, 150, 30.0, 2.0),
        ("A", "TL", "train", 1, "1", 1, "win", 1.0, 151.0, 10, 2.0, 0.2),
        ("B", "NoTL", "test", 1, "Baseline", 1, "loss", -150.0, 0.0, 150, 30.0, 3.0),
        ("B", "NoTL", "test", 1, "Baseline", 2, "loss", -150.0, 0.0, 150, 15.0, 1.5),
    ]
    cols = ["participant", "group", "phase", "block", "block_label", "game", "outcome",
            "reward_sum", "score", "steps", "duration_s", "distance_m"]
    table = pd.DataFrame(rows, columns=cols)
    table["normalized_distance"] = normalized_distance(table)
    return table


def test_normalized_distance_variants(games):
    np.testing.assert_allclose(normalized_distance(games), [0.5 * 4 / 30, 2.0, 0.2 * 2 / 30,
                                                            3.0, 1.5 * 15 / 30])
    np.testing.assert_allclose(normalized_distance(games, by="block_max"),
                               [0.5 * 4 / 30, 2.0, 0.2, 3.0, 1.5 * 15 / 30])
    np.testing.assert_allclose(normalized_distance(games, by="run_max", max_game_s=99),
                               [0.5 * 4 / 30, 2.0, 0.2, 3.0, 0.75])
    with pytest.raises(DesignError, match="'max_game', 'block_max' or 'run_max'"):
        normalized_distance(games, by="mean")  # type: ignore[arg-type]


def test_block_measures(games):
    table = block_measures(games)
    assert table[["participant", "phase", "block"]].values.tolist() == [
        ["A", "test", 1], ["A", "train", 1], ["B", "test", 1]]
    a = table.iloc[0]
    assert (a.n_games, a.wins, a.mean_score, a.mean_steps) == (2, 1, 70.5, 85.0)
    assert a.interaction_min == pytest.approx(34 / 60)
    assert a.mean_normalized_distance == pytest.approx((0.5 * 4 / 30 + 2.0) / 2)
    assert table.iloc[2].wins == 0


def test_interaction_time_and_summary(games):
    it = interaction_time(games)
    assert it.set_index("participant")["interaction_min"].to_dict() == pytest.approx(
        {"A": 34 / 60, "B": 45 / 60})
    both = pd.DataFrame({"group": ["g", "g", "g"], "v": [1.0, 2.0, 4.0]})
    sample = group_summary(both, dv="v", between="group")
    population = group_summary(both, dv="v", between="group", ddof=0)
    assert sample.loc[0, "sd"] == pytest.approx(np.std([1, 2, 4], ddof=1))
    assert population.loc[0, "sd"] == pytest.approx(np.std([1, 2, 4], ddof=0))
    assert (sample.loc[0, "sd_kind"], population.loc[0, "sd_kind"]) == ("sample (n-1)",
                                                                        "population (n)")
    with pytest.raises(DesignError, match="ddof must be 0"):
        group_summary(both, dv="v", ddof=2)


def test_occupancy_cells_sum_to_one_per_block():
    steps = pd.DataFrame({
        "participant": ["A"] * 4 + ["B"] * 2, "group": ["TL"] * 4 + ["NoTL"] * 2,
        "phase": ["test"] * 6, "block": [1, 1, 1, 2, 1, 1],
        "x": [-0.3585, -0.3585, -0.265, -0.265, -0.18, -0.5],
        "y": [0.1605, 0.1605, 0.251, 0.251, 0.339, 0.251],
    })
    grid = occupancy(steps)
    assert grid.groupby(["participant", "block"])["fraction"].sum().tolist() == [1.0, 1.0, 1.0]
    cells = grid[(grid["participant"] == "A") & (grid["block"] == 1) & (grid["count"] > 0)]
    assert cells[["ix", "iy", "count"]].values.tolist() == [[0, 0, 2], [9, 9, 1]]
    assert grid.groupby(["participant", "block"]).size().tolist() == [18 * 18] * 3
    # the position outside the workspace lands in the nearest edge cell
    b = grid[(grid["participant"] == "B") & (grid["count"] > 0)]
    assert b[["ix", "iy"]].values.tolist() == [[0, 9], [17, 17]]


def test_occupancy_original_bins_variant():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-0.35, -0.19, 500), rng.uniform(0.17, 0.33, 500)
    steps = pd.DataFrame({"participant": "A", "group": "TL", "phase": "test", "block": 1,
                          "x": x, "y": y})
    grid = occupancy(steps, bins=50)
    hist, _, _ = np.histogram2d(x, y, bins=50)
    np.testing.assert_array_equal(grid["count"].to_numpy().reshape(50, 50), hist)


def test_missing_columns_are_explained(games):
    with pytest.raises(DesignError, match=r"block_measures needs the columns \['outcome'\]"):
        block_measures(games.drop(columns="outcome"))


# ---------------------------------------------------------------------------- agent_behaviour


def test_agent_behaviour_by_hand():
    # participant A: game 1 actions 1 1 2 (x at the left wall, free, free), game 2 actions
    # 2 2 (free, right wall); one block. Repeats: game 1 has 1 of 2 pairs, game 2 1 of 1 ->
    # 2/3 (pairs across games do not count). Frequencies 2/5 of action 1, 3/5 of action 2.
    # At a wall within 5 mm of x = -0.3 or x = -0.2: 2 of 5 steps.
    from hrcstats.measures import AGENT_COLUMNS, agent_behaviour

    rows = [("A", "TL", "test", 1, 1, 1, -0.299, 1), ("A", "TL", "test", 1, 1, 2, -0.25, 1),
            ("A", "TL", "test", 1, 1, 3, -0.24, 2), ("A", "TL", "test", 1, 2, 1, -0.25, 2),
            ("A", "TL", "test", 1, 2, 2, -0.2049, 2),
            ("B", "NoTL", "train", 2, 7, 1, -0.25, 0)]
    steps = pd.DataFrame(rows, columns=["participant", "group", "phase", "block", "game",
                                        "step", "x", "agent_action"])
    t = agent_behaviour(steps.iloc[::-1], (-0.3, -0.2))  # row order does not matter
    assert list(t.columns) == list(AGENT_COLUMNS)
    a = t[t["participant"] == "A"].iloc[0]
    assert a["n_steps"] == 5
    assert a["agent_repeat"] == pytest.approx(2 / 3)
    assert a["agent_entropy"] == pytest.approx(-(0.4 * np.log(0.4) + 0.6 * np.log(0.6)))
    assert a["agent_at_wall"] == pytest.approx(2 / 5)
    b = t[t["participant"] == "B"].iloc[0]
    assert (b["phase"], b["block"], b["agent_entropy"], b["agent_at_wall"]) == ("train", 2, 0, 0)
    assert np.isnan(b["agent_repeat"])  # one step: no pair
    assert agent_behaviour(steps.iloc[:0], (-0.3, -0.2)).empty
    with pytest.raises(DesignError, match="not \\(min, max\\)"):
        agent_behaviour(steps, (-0.2, -0.3))


def test_agent_behaviour_of_the_real_follow_up_is_the_raw_logs(shared_data, real_study_path):
    """Per participant and test block, from rl_test_data.csv with numpy (the all-zero
    terminator rows left out, games split by their step counts)."""
    import tomllib

    from hrcstats import load_study
    from hrcstats.measures import agent_behaviour

    folder = real_study_path("followup")
    study = load_study(folder, surveys="lazy")
    lo, hi = tomllib.loads((folder / "study.toml").read_text())["design"]["workspace"][0]
    got = agent_behaviour(study.steps[study.steps["phase"] == "test"], (lo, hi))
    runs = pd.read_csv(shared_data / "studies.csv").query("study == 'followup'")
    for pid, run in zip(runs["participant"], runs["run"], strict=True):
        games = pd.read_csv(shared_data / run / "data" / "test_data.csv")
        steps = pd.read_csv(shared_data / run / "data" / "rl_test_data.csv")
        n = games["Episodes Duration in Timesteps"].to_numpy(int)
        game = np.repeat(np.arange(len(n)), n + 1)
        keep = ~(steps == 0).all(axis=1).to_numpy()
        x, a, game = steps["ee_pos_x_prev"].to_numpy()[keep], steps["agent_action"].to_numpy()[
            keep].astype(int), game[keep]
        mine = got[got["participant"] == pid].set_index("block")
        for b in range(1, 9):
            inb = game // 10 == b - 1
            freq = np.bincount(a[inb], minlength=3) / inb.sum()
            freq = freq[freq > 0]
            pairs = inb[1:] & inb[:-1] & (game[1:] == game[:-1])
            assert mine.loc[b, "agent_entropy"] == pytest.approx(-(freq * np.log(freq)).sum())
            assert mine.loc[b, "agent_repeat"] == pytest.approx(
                (a[1:] == a[:-1])[pairs].mean())
            assert mine.loc[b, "agent_at_wall"] == pytest.approx(
                ((x < lo + 0.005) | (x > hi - 0.005))[inb].mean())
