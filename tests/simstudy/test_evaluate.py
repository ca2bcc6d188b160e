"""simstudy evaluate: robustness of trained agents under start-position noise (issue 13).

Reference values and how they were produced:

* an agent that never accelerates cannot win: every start is at least 3 cm from the goal on the
  agent's axis (8 cm start edges, at most 5 cm of noise) and the goal needs 1 cm, so every cell
  is 0 % and 150 steps (worked out by hand from the game's geometry);
* single episodes are replayed in this file one at a time (a one-slot ``TeamGame``) from the
  stream definition in the module docstring, and must match the batched evaluation;
* Wilson intervals come from statsmodels' ``proportion_confint(method="wilson")`` (0.15), an
  implementation independent of the scipy one the module uses;
* the paper-layout tables are recomputed here from the episode table with pandas.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import tomllib
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hrcstats.manifest import Design, Manifest, Team
from simstudy.errors import SimStudyError
from simstudy.evaluate import (
    DISTANCE_BINS_CM,
    NOISE_CM,
    EvaluationResult,
    evaluate,
    partner,
    write_evaluation,
)
from simstudy.game import GameConfig, KinematicBackend, TeamGame
from simstudy.humans import EXPERT, HumanTeam
from simstudy.policy import Policy

GOAL_X = GameConfig().goal[0]


def _controller(k: float = 2.0, sharpness: float = 300.0, **meta) -> Policy:
    """An agent that tracks ``vx = k (goal_x - x)``: ReLU units ``relu(+-f)`` of
    ``f = k (goal_x - x) - vx``, logits ``(0, c f, -c f)`` (push +x when too slow)."""
    w0 = np.array([[-k, 0.0, -1.0, 0.0], [k, 0.0, 1.0, 0.0]])
    b0 = np.array([k * GOAL_X, -k * GOAL_X])
    w1 = np.array([[0.0, 0.0], [sharpness, -sharpness], [-sharpness, sharpness]])
    return Policy(((w0, b0), (w1, np.zeros(3))), "relu", dict(meta))


def _idle(**meta) -> Policy:
    """An agent that (with probability 1 - 2e-87) always chooses action 0: no acceleration."""
    w0 = np.zeros((2, 4))
    w1 = np.zeros((3, 2))
    return Policy(((w0, np.zeros(2)), (w1, np.array([200.0, 0.0, 0.0]))), "relu", dict(meta))


def _sac_policy(i: int, **meta) -> Policy:
    pytest.importorskip("torch")
    from simstudy.sac import DiscreteSAC, SACConfig

    sac = DiscreteSAC(3, SACConfig(activation="relu"),
                      [np.random.default_rng(100 + j) for j in range(3)])
    return sac.policy(i, **meta)


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("policy") / "S07.npz"
    _controller(participant="S07", condition="TL").save(path)
    return path


@pytest.fixture(scope="module")
def small_result(policy_file) -> EvaluationResult:
    return evaluate(policy_file, partner="novice", seed=3, episodes=40)


def _study(folder: Path, game: GameConfig, policies: dict[str, Policy],
           groups: dict[str, str]) -> Path:
    """A study folder as simstudy writes it, reduced to what evaluate reads: the manifest's
    design and participants, ``simulation.json``'s game and the policy files."""
    (folder / "policies").mkdir(parents=True)
    Manifest(Design(groups=("A", "B")),
             tuple(Team(pid, f"logs/{pid}.mcap", group) for pid, group in groups.items()),
             title="evaluate test", source="mcap").write(folder)
    (folder / "simulation.json").write_text(json.dumps({"config": {"game": asdict(game)}}))
    for name, pol in policies.items():
        pol.save(folder / "policies" / f"{name}.npz")
    return folder


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    policies = {"S01": _controller(participant="S01"), "S02": _idle(participant="S02"),
                "S03": _sac_policy(0, participant="S03"), "expert": _controller(k=1.0)}
    return _study(tmp_path_factory.mktemp("s") / "study", replace(GameConfig(),
                  start_mode="corners"), policies, {"S01": "A", "S02": "A", "S03": "B"})


def _replay(policy: Policy, name: str, cfg: GameConfig, seed: int, episode: int,
            noise_cm: float) -> tuple[np.ndarray, bool, int]:
    """One episode alone, from the definitions of the module docstring."""
    prt = partner(name)
    streams = [np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(episode, k)))
               for k in range(3)]
    nominal = cfg.sample_start(streams[0], 1)[0]
    start = np.clip(nominal + noise_cm / 100 * streams[0].uniform(-1, 1, 2), cfg.lows, cfg.highs)
    one = np.array([0])
    game = TeamGame(1, KinematicBackend(1, cfg), cfg)
    game.backend.place(one, start[None])
    humans = HumanTeam([prt.profile], cfg.goal[1], cfg.human_acceleration)
    humans.set_block(one, np.array([prt.block]))
    humans.start_game(one, game.observe(one))
    while True:
        obs = game.observe(one)
        _, acc, switch = humans.act(one, obs, [streams[1]])
        action = policy.sample(obs, np.array([streams[2].random()]))
        res = game.step(one, action, acc, switch)
        if res.done[0]:
            return start, bool(res.won[0]), int(res.step[0])


# ---------------------------------------------------------------------------- definitions
def test_batched_episodes_equal_episodes_played_alone(policy_file, small_result):
    pol = Policy.load(policy_file)
    ep = small_result.episodes.set_index(["noise_cm", "episode"])
    for d, e in [(0.5, 0), (0.5, 17), (2.0, 5), (5.0, 39), (5.0, 22), (3.0, 11)]:
        start, won, steps = _replay(pol, "novice", GameConfig(), 3, e, d)
        row = ep.loc[(d, e)]
        assert (row["start_x"], row["start_y"]) == (start[0], start[1])
        assert (bool(row["success"]), int(row["steps"])) == (won, steps)


def test_noise_is_a_uniform_offset_per_axis_clipped_to_the_workspace(small_result):
    cfg = GameConfig()
    ep = small_result.episodes
    wide = ep.pivot(index="episode", columns="noise_cm", values="start_x")
    for d in NOISE_CM:
        dx = ep.loc[ep["noise_cm"] == d, "start_x"].to_numpy()
        edge = np.where(ep.loc[ep["noise_cm"] == d, "edge"] == "x-", -1, 1)
        nominal_x = GOAL_X + edge * cfg.start_offset
        assert np.all(np.abs(dx - nominal_x) <= d / 100 + 1e-15)
    assert ep["start_x"].between(*cfg.x_range).all() and ep["start_y"].between(*cfg.y_range).all()
    # 5 cm of noise reaches the box on x (1.1 cm beyond the start edges): some starts sit on it
    assert set(wide[5.0].round(12)) & {cfg.x_range[0], cfg.x_range[1]}
    # common random numbers: the offsets at 0.5 and 1 cm (inside the box, whose walls are 1.1 cm
    # beyond the start edges on x) are the same unit offset, scaled
    edge = np.where(wide.index.map(ep.drop_duplicates("episode").set_index("episode")["edge"])
                    == "x-", -1, 1)
    nominal_x = GOAL_X + edge * cfg.start_offset
    np.testing.assert_allclose((wide[1.0] - nominal_x) / 1.0, (wide[0.5] - nominal_x) / 0.5,
                               atol=1e-14)


def test_an_agent_that_never_accelerates_never_wins(tmp_path):
    path = tmp_path / "idle.npz"
    _idle(participant="idle").save(path)
    res = evaluate(path, partner="expert", seed=0, episodes=25)
    assert res.by_noise["success_pct"].tolist() == [0.0] * 6
    assert res.by_noise["mean_steps"].tolist() == [150.0] * 6
    assert res.by_noise["mean_steps_success"].isna().all()
    assert (res.episodes["steps"] == 150).all()
    assert res.robustness.loc[0, "5 cm mean steps"] == 150.0


def test_steps_are_the_winning_decision_and_the_cap_for_timeouts(small_result):
    ep = small_result.episodes
    assert ep.loc[~ep["success"], "steps"].eq(150).all()
    assert ep.loc[ep["success"], "steps"].between(1, 150).all()
    # the controller with the novice wins most games (measured: 90 to 97.5 % per cell, 92.5 %
    # of all 240)
    assert 0.8 < ep["success"].mean() < 1.0


# ---------------------------------------------------------------------------- tables
def test_tables_agree_with_the_episodes(small_result):
    from statsmodels.stats.proportion import proportion_confint

    ep, by_noise = small_result.episodes, small_result.by_noise
    assert by_noise["noise_cm"].tolist() == list(NOISE_CM)
    for d, cell in ep.groupby("noise_cm"):
        got = by_noise[by_noise["noise_cm"] == d].iloc[0]
        k = int(cell["success"].sum())
        assert got["episodes"] == 40 and got["successes"] == k
        assert got["success_pct"] == pytest.approx(100 * k / 40)
        assert got["mean_steps"] == pytest.approx(cell["steps"].mean())
        assert got["mean_steps_success"] == pytest.approx(cell.loc[cell["success"],
                                                                   "steps"].mean())
        lo, hi = proportion_confint(k, 40, alpha=0.05, method="wilson")
        assert (got["ci_low_pct"], got["ci_high_pct"]) == (pytest.approx(100 * lo),
                                                           pytest.approx(100 * hi))
        assert small_result.robustness.loc[0, f"{d:g} cm success %"] == got["success_pct"]
        assert small_result.robustness.loc[0, f"{d:g} cm mean steps"] == got["mean_steps"]
    assert list(small_result.robustness.columns[:5]) == [
        "row", "kind", "group", "0.5 cm success %", "0.5 cm mean steps"]
    assert small_result.robustness.loc[0, ["row", "kind", "group"]].tolist() == [
        "S07", "policy", "TL"]


def test_success_by_initial_state(small_result):
    ep, by_start = small_result.episodes, small_result.by_start
    dist = 100 * np.hypot(ep["start_x"] - GOAL_X, ep["start_y"] - GameConfig().goal[1])
    np.testing.assert_allclose(ep["start_distance_cm"], dist, rtol=1e-12)
    expected_bin = pd.cut(dist, [*DISTANCE_BINS_CM, math.inf], right=False,
                          labels=["[0, 6) cm", "[6, 8) cm", "[8, 10) cm", "[10, 12) cm",
                                  ">= 12 cm"])
    assert (ep["distance_bin"].astype(str) == expected_bin.astype(str)).all()
    levels = by_start.loc[by_start["factor"] == "distance", "level"].tolist()
    assert levels == sorted(set(expected_bin.astype(str)), key=lambda s: expected_bin.cat
                            .categories.get_loc(s))
    for (factor, column) in (("distance", "distance_bin"), ("edge", "edge")):
        part = by_start[by_start["factor"] == factor].set_index("level")
        for level, cell in ep.groupby(column, observed=True):
            assert part.loc[str(level), "episodes"] == len(cell)
            assert part.loc[str(level), "success_pct"] == pytest.approx(
                100 * cell["success"].mean())
            name = str(level) if factor == "distance" else f"edge {level}"
            assert small_result.initial_state.loc[0, name] == pytest.approx(
                100 * cell["success"].mean())
    assert part["episodes"].sum() == 240


# ---------------------------------------------------------------------------- studies
def test_study_rows_groups_and_reference(study):
    res = evaluate(study, partner="expert", seed=1, episodes=20, noise_cm=(0.0, 2.0))
    rob = res.robustness
    assert rob[["row", "kind", "group"]].values.tolist() == [
        ["S01", "participant", "A"], ["S02", "participant", "A"], ["S03", "participant", "B"],
        ["expert", "reference", "reference"], ["A", "group", "A"], ["B", "group", "B"]]
    rob = rob.set_index("row")
    for col in ("0 cm success %", "2 cm success %", "0 cm mean steps", "2 cm mean steps"):
        assert rob.loc["A", col] == pytest.approx((rob.loc["S01", col] + rob.loc["S02", col]) / 2)
        assert rob.loc["B", col] == rob.loc["S03", col]
    assert rob.loc["S02", "0 cm success %"] == rob.loc["S02", "2 cm success %"] == 0.0
    assert res.by_noise.loc[res.by_noise["kind"] == "group", "ci_low_pct"].isna().all()
    # the study's game is used: corners, so without noise every start is 8 cm off on both axes
    ep = res.episodes[(res.episodes["noise_cm"] == 0.0) & (res.episodes["row"] == "S01")]
    np.testing.assert_allclose(np.abs(ep["start_x"] - GOAL_X), 0.08, atol=1e-12)
    np.testing.assert_allclose(np.abs(ep["start_y"] - GameConfig().goal[1]), 0.08, atol=1e-12)
    assert res.settings["game"]["start_mode"] == "corners"


def test_study_agents_play_the_study_game(study):
    res = evaluate(study, partner="median", seed=4, episodes=15, noise_cm=(1.0, 4.0))
    in_study = res.episodes[res.episodes["row"] == "S03"].reset_index(drop=True)
    cfg = replace(GameConfig(), start_mode="corners")  # the game of the study's simulation.json
    pol = Policy.load(study / "policies" / "S03.npz")
    for i in (0, 7, 14, 22, 29):
        r = in_study.iloc[i]
        start, won, steps = _replay(pol, "median", cfg, 4, int(r["episode"]), r["noise_cm"])
        assert (r["start_x"], r["start_y"], bool(r["success"]), int(r["steps"])) == (
            start[0], start[1], won, steps)


def test_an_evaluation_does_not_depend_on_the_other_agents(tmp_path):
    pols = {"S01": _controller(participant="S01"), "S02": _sac_policy(1, participant="S02")}
    both = _study(tmp_path / "both", GameConfig(), pols, {"S01": "A", "S02": "B"})
    one = tmp_path / "S02.npz"
    pols["S02"].save(one)
    a = evaluate(both, partner="novice", seed=9, episodes=30)
    b = evaluate(one, partner="novice", seed=9, episodes=30)
    cols = ["noise_cm", "episode", "start_x", "start_y", "success", "steps"]
    pd.testing.assert_frame_equal(a.episodes.loc[a.episodes["row"] == "S02", cols]
                                  .reset_index(drop=True), b.episodes[cols])


# ---------------------------------------------------------------------------- reproducibility
def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_same_seed_gives_identical_files(tmp_path, policy_file, small_result):
    again = evaluate(policy_file, partner="novice", seed=3, episodes=40)
    write_evaluation(small_result, tmp_path / "a")
    index = write_evaluation(again, tmp_path / "b")
    assert index == tmp_path / "b" / "index.html"
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    assert sorted(_files(tmp_path / "a")) == [
        ".hrcstats-output.json", "by_noise.csv", "by_start.csv", "episodes.csv",
        "evaluation.json", "index.html", "initial_state.csv", "robustness.csv"]
    other = evaluate(policy_file, partner="novice", seed=4, episodes=40)
    write_evaluation(other, tmp_path / "c")
    assert _files(tmp_path / "c")["episodes.csv"] != _files(tmp_path / "a")["episodes.csv"]


def test_written_tables_and_page(tmp_path, small_result):
    index = write_evaluation(small_result, tmp_path / "ev")
    rob = pd.read_csv(tmp_path / "ev" / "robustness.csv")
    np.testing.assert_allclose(rob.iloc[0, 3:].to_numpy(float),
                               small_result.robustness.iloc[0, 3:].to_numpy(float), atol=0.05)
    settings = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    assert settings["partner"] == "novice" and settings["episodes"] == 40
    assert settings["noise_cm"] == list(NOISE_CM) and settings["seed"] == 3
    page = index.read_text()
    assert "<script" not in page and "http" not in page
    assert page.count("<table>") == 3 and "&gt;= 12 cm" in page
    assert f"<td>{small_result.robustness.loc[0, '0.5 cm success %']:.1f}</td>" in page
    # a second evaluation replaces the first; a foreign folder is refused
    write_evaluation(small_result, tmp_path / "ev")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(SimStudyError, match=r"simstudy evaluate did not write \(notes\.txt\)"):
        write_evaluation(small_result, tmp_path / "mine")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


# ---------------------------------------------------------------------------- partners
def test_partners():
    assert partner("expert").profile == EXPERT
    novice, median = partner("novice"), partner("median")
    assert novice.profile == median.profile
    # sample_profiles centres skill0 at 0.25 (traits and noise at 0) and adds 0.45 for the
    # asymptote, with rate 0.35; 70 % react after one decision
    assert novice.profile.skill0 == pytest.approx(0.25, abs=0.005)
    assert novice.profile.skill_inf == pytest.approx(0.70, abs=0.01)
    assert novice.profile.rate == pytest.approx(0.35, abs=0.005)
    assert novice.profile.delay_steps == 1
    assert (novice.block, median.block) == (2, 12)
    assert median.profile.skill(12) > novice.profile.skill(2)


def test_median_partner_plays_the_last_test_block_of_the_main_study():
    pytest.importorskip("torch")
    from simstudy.protocol import PRESETS

    # run_study: familiarisation block 1, baseline 2, batch b trains in 2b+1 and tests in 2b+2
    assert partner("median").block == 2 * PRESETS["thesis-main"].protocol.batches + 2


# ---------------------------------------------------------------------------- errors
@pytest.mark.parametrize(("kwargs", "message"), [
    ({"partner": "pro"}, "unknown partner 'pro'; choose one of expert, novice, median"),
    ({"episodes": 0}, "episodes must be a whole number of at least 1, got 0"),
    ({"episodes": 2.5}, "episodes must be a whole number"),
    ({"seed": -1}, "seed must be a whole number >= 0"),
    ({"noise_cm": ()}, "noise_cm is empty"),
    ({"noise_cm": (1.0, -2.0)}, "noise levels must be finite and >= 0 cm"),
    ({"noise_cm": (1.0, 1.0)}, "noise levels repeat"),
    ({"noise_cm": ("a",)}, "noise_cm must be a list of numbers"),
    ({"backend": "bullet"}, "backend must be kinematic or mujoco, got 'bullet'"),
    ({"distance_bins_cm": (0.0, 8.0, 6.0)}, "distance_bins_cm must start at 0 and increase"),
])
def test_bad_options(policy_file, kwargs, message):
    with pytest.raises(SimStudyError, match="^" + re.escape(message)):
        evaluate(policy_file, **kwargs)


def test_bad_targets(tmp_path):
    with pytest.raises(SimStudyError, match="does not exist"):
        evaluate(tmp_path / "nowhere")
    with pytest.raises(SimStudyError, match=r"folder without study\.toml"):
        evaluate(tmp_path)
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    with pytest.raises(SimStudyError, match="not a simstudy policy file"):
        evaluate(tmp_path / "x.npz")
    wide = Policy(((np.zeros((2, 5)), np.zeros(2)), (np.zeros((3, 2)), np.zeros(3))), "relu")
    wide.save(tmp_path / "wide.npz")
    with pytest.raises(SimStudyError, match="maps 5 inputs to 3 actions"):
        evaluate(tmp_path / "wide.npz")


def test_a_group_named_like_an_agent_keeps_its_own_row(tmp_path):
    folder = _study(tmp_path / "s", GameConfig(), {"A": _idle(), "S02": _controller()},
                    {"A": "A", "S02": "A"})
    res = evaluate(folder, partner="expert", seed=0, episodes=4, noise_cm=(1.0,))
    assert res.robustness["row"].tolist() == ["A", "S02", "group A"]
    assert res.robustness["1 cm success %"].tolist()[0] == 0.0


def test_noise_levels_in_any_order_give_the_same_tables(policy_file):
    a = evaluate(policy_file, partner="expert", seed=2, episodes=8, noise_cm=(0.5, 5.0))
    b = evaluate(policy_file, partner="expert", seed=2, episodes=8, noise_cm=(5, 0.5))
    pd.testing.assert_frame_equal(a.robustness, b.robustness)
    pd.testing.assert_frame_equal(a.episodes, b.episodes)


def test_a_participant_without_id_is_refused(tmp_path, study):
    folder = tmp_path / "noid"
    shutil.copytree(study, folder)
    toml = (folder / "study.toml").read_text().replace('id = "S02"\n', "")
    (folder / "study.toml").write_text(toml)
    with pytest.raises(SimStudyError, match=r"study\.toml \[\[participants\]\] entry 2 has no "
                       "'id'; give every team a unique code$"):
        evaluate(folder)


def test_a_study_without_policies_is_refused(tmp_path, study):
    folder = tmp_path / "old"
    folder.mkdir()
    (folder / "study.toml").write_text((study / "study.toml").read_text())
    (folder / "simulation.json").write_text((study / "simulation.json").read_text())
    with pytest.raises(SimStudyError, match=r"no policy file for S01, S02, S03 \(expected "
                       r"policies/<participant>\.npz\)"):
        evaluate(folder)
    assert tomllib.loads((folder / "study.toml").read_text())["participants"]
    (folder / "simulation.json").write_text('{"config": {"game": {"warp": 9}}}')
    (folder / "policies").mkdir()
    for pid in ("S01", "S02", "S03"):
        _idle().save(folder / "policies" / f"{pid}.npz")
    with pytest.raises(SimStudyError, match=r"cannot read the game configuration \(1 game "
                       r"setting that simstudy's game does not have; its settings are \["):
        evaluate(folder)


def test_mujoco_backend_runs_the_same_episodes(policy_file):
    pytest.importorskip("mujoco")
    kin = evaluate(policy_file, partner="expert", seed=0, episodes=3, noise_cm=(1.0,))
    arm = evaluate(policy_file, partner="expert", seed=0, episodes=3, noise_cm=(1.0,),
                   backend="mujoco")
    cols = ["start_x", "start_y"]
    pd.testing.assert_frame_equal(kin.episodes[cols], arm.episodes[cols])
    assert arm.settings["backend"] == "mujoco"
    assert arm.episodes["success"].all() and kin.episodes["success"].all()
    # the arm lags the command by at most about 2 mm, which can move a win by a decision or
    # two; measured: the same steps (8, 15, 46) with both backends
    assert np.abs(arm.episodes["steps"] - kin.episodes["steps"]).max() <= 3


@pytest.mark.slow
def test_a_simulated_study_round_trips(tmp_path):
    """The folder ``simstudy run`` writes (smoke preset, kinematic) is read as written."""
    pytest.importorskip("torch")
    from simstudy.protocol import preset, run_study

    folder = run_study(preset("smoke", backend="kinematic"), tmp_path / "study", seed=3)
    manifest = tomllib.loads((folder / "study.toml").read_text())
    people = [(p["id"], p["group"]) for p in manifest["participants"]]
    res = evaluate(folder, partner="expert", seed=0, episodes=10, noise_cm=(1.0,))
    rows = res.robustness[["row", "kind", "group"]].values.tolist()
    assert rows[:len(people)] == [[pid, "participant", g] for pid, g in people]
    assert rows[len(people)] == ["expert", "reference", "reference"]
    assert [r[0] for r in rows[len(people) + 1:]] == list(dict.fromkeys(g for _, g in people))
    for pid, _ in people:  # each agent as from its own policy file (the smoke game is the
        # thesis' game, which a policy file alone is played in)
        alone = evaluate(folder / "policies" / f"{pid}.npz", partner="expert", seed=0,
                         episodes=10, noise_cm=(1.0,))
        mine = res.episodes[res.episodes["row"] == pid].reset_index(drop=True)
        pd.testing.assert_series_equal(mine["steps"], alone.episodes["steps"])
