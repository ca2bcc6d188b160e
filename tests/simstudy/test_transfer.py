"""The transfer conditions: LfD's batches and losses, PPR's schedule, the expert's session,
the initialised agents, and batched training that equals one-by-one training for every
condition."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from simstudy import transfer  # noqa: E402
from simstudy.config import Condition, PPRConfig, preset  # noqa: E402
from simstudy.errors import SimStudyError  # noqa: E402
from simstudy.policy import Policy  # noqa: E402
from simstudy.sac import DiscreteSAC, DQfDLosses, SACConfig  # noqa: E402
from simstudy.transfer import select_demonstrations  # noqa: E402


def _episodes(agent: DiscreteSAC, buffer, slot: int, seed: int, games: int) -> None:
    """Fill ``buffer`` of ``slot`` with ``games`` games of 5-12 steps, the last one ending."""
    data = np.random.default_rng(seed)
    one = np.array([slot])
    for _ in range(games):
        n = int(data.integers(5, 13))
        won = data.random() < 0.5
        for k in range(n):
            obs = data.normal(size=(1, 4)) * 0.05
            last = k == n - 1
            buffer.add(one, obs, data.integers(0, 3, 1), np.array([10.0 if last and won else -1.0]),
                       obs + 0.01, np.array([float(last and won)]), np.array([float(last)]))


def _agents(n, cfg, seeds, entropy):
    return DiscreteSAC(n, cfg, [np.random.default_rng(s) for s in seeds], np.asarray(entropy))


@pytest.mark.parametrize("extra_losses", [False, True])
def test_batched_equals_one_by_one_for_every_condition(extra_losses):
    # agent 0: no transfer; 1: LfD (demonstration share 0.6 -> 153 + 102 = 255 rows); 2: PPR
    # (its buffer holds the expert's actions like any others: training is plain SAC); each
    # with its own target entropy
    cfg = SACConfig(dtype="float64", batch_size=16, activation="relu")
    seeds, entropy, share = [21, 22, 23], [0.4, 0.5, 0.6], np.array([0.0, 0.6, 0.0])
    weights = (np.array([0.0, 1.0, 0.0]) if extra_losses else np.zeros(3))
    batched = _agents(3, cfg, seeds, entropy)
    singles = [_agents(1, cfg, [s], [e]) for s, e in zip(seeds, entropy, strict=True)]
    batched.losses = DQfDLosses(weights, weights, weights * 1e-3, nstep=3)
    for i, single in enumerate(singles):
        single.losses = DQfDLosses(weights[[i]], weights[[i]], weights[[i]] * 1e-3, nstep=3)
        for model, slot in ((batched, i), (single, 0)):
            _episodes(model, model.buffer, slot, 100 + i, 4 + i)
            if share[i]:
                _episodes(model, model.demos, slot, 200 + i, 3)
    stats = batched.train(12, chunk=5, demo_share=share)
    single_stats = [s.train(12, chunk=5, demo_share=share[[i]]) for i, s in enumerate(singles)]
    for i, single in enumerate(singles):
        for name in ("actor", "critic", "target"):
            for b, s in zip(getattr(batched, name).parameters(),
                            getattr(single, name).parameters(), strict=True):
                rows = [i] if name == "actor" else [i, 3 + i]
                assert torch.equal(b.detach()[rows], s.detach()), (name, i)
        assert torch.equal(batched.log_alpha.detach()[i], single.log_alpha.detach()[0])
        assert stats.critic_loss[i] == single_stats[i].critic_loss[0]


def test_demonstration_share_draws_int_b_p_rows_of_each_kind():
    # a demonstration buffer whose rewards are +5 and own rows with reward -1: the weighted
    # mean reward of a batch is (int(B p) 5 - int(B (1 - p))) / (int(B p) + int(B (1 - p)))
    cfg = SACConfig(dtype="float64", batch_size=256)
    agent = _agents(1, cfg, [1], [0.4])
    one = np.array([0])
    for _ in range(50):
        agent.buffer.add(one, np.zeros((1, 4)), np.array([0]), np.array([-1.0]), np.zeros((1, 4)),
                         np.zeros(1))
        agent.demos.add(one, np.zeros((1, 4)), np.array([1]), np.array([5.0]), np.zeros((1, 4)),
                        np.zeros(1))
    seen = []
    original = agent._update

    def spy(b, weight):
        seen.append(float((b[:, 5] * weight).sum()))  # column 5: reward
        return original(b, weight)

    agent._update = spy  # type: ignore[method-assign]
    for p in (0.8, 0.6, 0.4, 0.1):
        seen.clear()
        agent.train(1, demo_share=np.array([p]))
        n_demo, n_own = int(256 * p), int(256 * (1 - p))
        assert seen == [pytest.approx((5 * n_demo - n_own) / (n_demo + n_own), abs=1e-12)]
    empty = _agents(1, cfg, [2], [0.4])
    empty.buffer.add(one, np.zeros((1, 4)), np.array([0]), np.array([-1.0]), np.zeros((1, 4)),
                     np.zeros(1))
    with pytest.raises(ValueError, match="no demonstrations"):
        empty.train(1, demo_share=np.array([0.5]))


def test_nstep_returns_stop_at_the_end_of_a_game():
    agent = _agents(1, SACConfig(dtype="float64"), [1], [0.4])
    one = np.array([0])
    rewards = [-1.0, -1.0, 10.0, -1.0, -1.0]  # a won game of 3 steps, then 2 steps of the next
    for k, r in enumerate(rewards):
        agent.buffer.add(one, np.full((1, 4), k), np.array([0]), np.array([r]),
                         np.full((1, 4), k + 1.0), np.array([float(k == 2)]),
                         np.array([float(k == 2)]))
    packed = agent.buffer.packed(torch.float64, gamma=0.9, nstep=3)[0].numpy()
    ret, end_x, end_done, disc = packed[:, 12], packed[:, 13], packed[:, 17], packed[:, 18]
    np.testing.assert_allclose(ret, [-1 - 0.9 + 8.1, -1 + 9.0, 10.0, -1 - 0.9, -1.0])
    np.testing.assert_array_equal(end_x, [3, 3, 3, 5, 5])  # s' of the last summed step
    np.testing.assert_array_equal(end_done, [1, 1, 1, 0, 0])
    np.testing.assert_allclose(disc, [0.9**3, 0.9**2, 0.9, 0.9**2, 0.9])


def test_ppr_schedule_is_tsitos():
    c = PPRConfig()
    assert [c.psi(g, 0) for g in (1, 2, 10, 69, 70, 71)] == pytest.approx(
        [0.69, 0.68, 0.60, 0.01, 0.0, 0.0])
    decayed = PPRConfig(within_episode_decay=0.95)
    assert decayed.psi(10, 4) == pytest.approx(0.60 * 0.95**4)


def _demo_games():
    def g(phase, block, game, outcome):
        return {"phase": phase, "block": block, "game": game, "outcome": outcome}

    games = [g("test", 1, 1, "win"), g("train", 1, 1, "win"), g("train", 2, 2, "loss"),
             g("train", 2, 3, "win"), g("train", 3, 4, "win"), g("train", 3, 5, "win"),
             g("train", 3, 6, "win"), g("train", 4, 7, "win")]
    steps = [np.tile(np.arange(14.0), (k + 2, 1)) for k in range(len(games))]
    return games, steps


def test_demonstrations_first_wins_with_the_shortfall_carried():
    games, steps = _demo_games()
    # block 1 gives none (share 0), block 2 owes 2 and has 1: the shortfall moves to block 3,
    # which then gives 1 + 2; block 4 owes nothing
    demos = select_demonstrations(games, steps, (0, 2, 2), "first", "carry")
    assert sorted(set(demos["game"])) == [3, 4, 5, 6]
    assert len(demos["action"]) == sum(k + 2 for k in (3, 4, 5, 6))
    ends = np.flatnonzero(demos["end"])
    assert list(demos["done"][ends]) == [1.0] * 4 and demos["done"].sum() == 4
    with pytest.raises(SimStudyError, match="won none"):
        select_demonstrations([g for g in games if g["outcome"] == "loss"], steps[:1], (1,),
                              "first")


def test_demonstrations_as_the_original_script_a_short_block_gives_what_it_has():
    # ExperttoDemoBufferTestFunc.py: min(k, wins) per block, no carry-over
    games, steps = _demo_games()
    first = select_demonstrations(games, steps, (0, 2, 2), "first", "skip")
    assert sorted(set(first["game"])) == [3, 4, 5]
    # the longest wins of block 3 are its games 6 and 5 (indices 6 and 5: 8 and 7 rows)
    longest = select_demonstrations(games, steps, (0, 2, 2), "longest", "skip")
    assert sorted(set(longest["game"])) == [3, 5, 6]
    # random: two of block 3's three wins, reproducible from the generator, in played order
    picks = [tuple(sorted(set(select_demonstrations(
        games, steps, (0, 2, 2), "random", "skip", np.random.default_rng(s))["game"])))
        for s in range(20)]
    assert all(p[0] == 3 and len(p) == 3 and set(p[1:]) <= {4, 5, 6} for p in picks)
    assert len(set(picks)) == 3  # every pair of block 3 is drawn for some seed
    again = select_demonstrations(games, steps, (0, 2, 2), "random", "skip",
                                  np.random.default_rng(7))
    np.testing.assert_array_equal(
        again["game"], select_demonstrations(games, steps, (0, 2, 2), "random", "skip",
                                             np.random.default_rng(7))["game"])
    assert list(again["game"]) == sorted(again["game"])
    with pytest.raises(ValueError, match="needs a generator"):
        select_demonstrations(games, steps, (0, 2, 2), "random")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    from simstudy.protocol import run_study

    return run_study(preset("smoke", backend="kinematic"),
                     tmp_path_factory.mktemp("tl") / "study", seed=7)


def _steps(study, participant):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (study / "logs" / f"{participant}.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [m for _, _, _, m in reader.iter_decoded_messages(topics=["/game/step"])]


def test_ppr_acts_only_in_the_ppr_groups_training_games(smoke):
    sim = json.loads((smoke / "simulation.json").read_text())
    groups = {p["id"]: p["group"] for p in sim["participants"]}
    assert sorted(groups.values()) == ["AMAC", "LfD", "NoTL", "PPR"]
    for pid, group in groups.items():
        steps = _steps(smoke, pid)
        acted = [s for s in steps if s.expert_acted]
        if group == "PPR":
            assert acted and all(s.phase == "train" for s in acted)
            train = [s for s in steps if s.phase == "train"]
            # psi is 0.69 and 0.68 in the first two training games: most decisions are the expert's
            assert len([s for s in acted if s.game <= 2]) > 0.5 * len(
                [s for s in train if s.game <= 2])
        else:
            assert not acted


def test_expert_is_the_reference_team_with_its_artefacts(smoke):
    from hrcstats import load_study

    study = load_study(smoke)
    assert [t.id for t in study.references] == ["expert"]
    assert set(study.reference_games["phase"]) == {"test", "train"}
    demos = np.load(smoke / "transfer" / "demonstrations.npz", allow_pickle=False)
    wins = study.reference_games[(study.reference_games["phase"] == "train")
                                 & (study.reference_games["outcome"] == "win")]
    # smoke: one winning training game (drawn at random) of each training block that has one
    chosen_games = sorted(set(demos["game"].tolist()))
    by_block = wins.set_index("game")["block"]
    assert len(chosen_games) == wins["block"].nunique()
    assert sorted(by_block.loc[chosen_games].tolist()) == sorted(set(wins["block"]))
    assert len(demos["action"]) == wins.set_index("game").loc[chosen_games, "steps"].sum()
    ranking = (smoke / "transfer" / "initialised_agents.csv").read_text().splitlines()
    assert ranking[0] == "agent,mean_score,wins,rank,chosen" and len(ranking) == 4
    chosen = [r.split(",") for r in ranking[1:] if r.endswith("true")]
    assert len(chosen) == 1 and chosen[0][3] == "2"  # the median of three
    for pid in ("S01", "S02", "S03", "S04", "expert"):
        policy = Policy.load(smoke / "policies" / f"{pid}.npz")
        p = policy.probabilities(np.zeros((2, 4)))
        np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert Policy.load(smoke / "policies" / "S02.npz").meta["condition"] == "LfD"
    assert Policy.load(smoke / "policies" / "S04.npz").meta["method"] == "amac"


def test_sessions_log_the_demonstration_share(smoke):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    shares = {}
    accuracy = {}
    for pid in ("S01", "S02", "S03", "S04"):
        with (smoke / "logs" / f"{pid}.mcap").open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            sessions = [m for _, _, _, m in
                        reader.iter_decoded_messages(topics=["/agent/training"])]
        shares[pid] = [m.demo_share for m in sessions]
        accuracy[pid] = [m.discriminator_accuracy for m in sessions]
    assert shares == {"S01": [0.0, 0.0], "S02": [0.8, 0.4], "S03": [0.0, 0.0],
                      "S04": [0.0, 0.0]}
    # the AMAC agent logs its discriminator's held-out accuracy; the others have none
    assert all(np.isnan(accuracy[p]).all() for p in ("S01", "S02", "S03"))
    assert all(0.0 <= a <= 1.0 for a in accuracy["S04"])
    sim = json.loads((smoke / "simulation.json").read_text())
    assert [("imitation" in p) for p in sim["participants"]] == [False, False, False, True]


def test_cached_transfer_gives_the_same_folder(tmp_path, smoke):
    from simstudy.protocol import run_study

    again = run_study(preset("smoke", backend="kinematic"), tmp_path / "again", seed=7)
    files = sorted(p.relative_to(smoke) for p in smoke.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for f in files:
        assert (smoke / f).read_bytes() == (again / f).read_bytes(), f


def test_presets_follow_the_studies():
    main, follow = preset("thesis-main"), preset("thesis-followup")
    ppr, tuning = preset("tsitos-ppr"), preset("entropy-tuning")
    assert main.groups == follow.groups == ("NoTL", "LfD")
    assert main.condition("LfD").lfd.demo_shares == (0.8, 0.6, 0.4, 0.2, 0.1)
    assert follow.condition("LfD").lfd.demo_shares == (0.8, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)
    # agents that play their first training block at random (the real logs), LfD pre-trained
    # on the demonstrations (the thesis's text, benchmarks/lfd_pretraining.py), random winning
    # games as demonstrations, time-outs terminal; the 15 initialised agents are still ranked
    # (Figure 5.3)
    assert not any(c.initialised_agent for c in main.conditions + follow.conditions)
    assert main.initialised_agents == follow.initialised_agents == 15
    for cfg in (main, follow):
        lfd = cfg.condition("LfD").lfd
        assert (lfd.margin_weight, lfd.nstep_weight, lfd.l2_weight) == (0.0, 0.0, 0.0)
        assert lfd.pretrain == "shared" and lfd.pretrain_updates == 14_000
        assert cfg.protocol.timeout_terminal
        assert cfg.expert is not None
        assert (cfg.expert.demo_selection, cfg.expert.demo_shortfall) == ("random", "skip")
    comparison = preset("transfer-comparison")
    assert all(c.initialised_agent for c in comparison.conditions)
    assert comparison.condition("LfD").lfd.pretrain == "shared"
    assert ppr.groups == ("NoTL", "PPR") and ppr.protocol.batches == 7
    assert ppr.condition("PPR").ppr == PPRConfig(0.70, 0.01, None)
    assert not any(c.initialised_agent for c in ppr.conditions)
    assert ppr.game.goal == (-0.264, 0.242)
    assert [c.target_entropy for c in tuning.conditions] == pytest.approx(
        [0.98 * math.log(3), 0.75 * math.log(3), 0.4])
    assert tuning.participant_profile == "expert" and tuning.expert is None
    for cfg in (main, follow, ppr, tuning):
        assert cfg.notes  # every preset says where it follows the text and where the code


def test_timeouts_are_terminal_only_where_the_protocol_says():
    from simstudy.game import TeamGame
    from simstudy.session import Session, make_backend

    base = replace(preset("smoke", backend="kinematic"), participants=2,
                   conditions=(Condition("NoTL"),), expert=None, initialised_agents=0)
    for terminal in (False, True):
        cfg = replace(base, protocol=replace(base.protocol, timeout_terminal=terminal,
                                             games_per_block=6))
        session = Session(cfg, np.random.SeedSequence(3))
        game = TeamGame(2, make_backend(cfg, 2), replace(cfg.game, max_steps=12))
        session.play(game, "train", 6, 3, True, 1)
        buf = session.agent.sac.buffer
        rows = np.arange(buf.done.shape[1])[None, :] < buf.sizes[:, None]
        done, end, reward = buf.done[rows], buf.end[rows], buf.reward[rows]
        won = end.astype(bool) & (reward == cfg.game.win_reward)
        assert end.sum() == 12 and (~won & end.astype(bool)).any()  # some games timed out
        np.testing.assert_array_equal(done.astype(bool), end.astype(bool) if terminal else won)


def test_a_pretrained_agent_starts_with_a_fresh_temperature():
    from simstudy.session import Session

    cfg = preset("smoke", backend="kinematic")
    kit = transfer.prepare_transfer(cfg, seed=5)
    assert kit is not None and kit.pretrained is not None
    nets = kit.pretrained["LfD"]
    assert nets["log_alpha"][0] != 0.0  # the pre-training moved the temperature
    session = Session(cfg, np.random.SeedSequence(5), expert_policy=kit.expert_policy)
    kit.equip(session)
    slot = next(i for i, c in enumerate(session.conditions) if c.transfer == "lfd")
    got = session.agent.networks(slot)
    # the participant's agent has the pre-trained networks, and alpha = 1 (a reload in the
    # original code kept the networks only)
    for key in nets:
        expected = np.zeros_like(nets[key]) if key == "log_alpha" else nets[key]
        np.testing.assert_array_equal(got[key], expected, err_msg=key)


def test_an_expert_session_short_of_demonstrations_is_played_again():
    # smoke, kinematic, seed 0: the expert's first session wins 1 training game where the
    # demonstrations ask for one game from each of blocks 2 and 3 (found by scanning seeds);
    # the second session (the next random stream) gives both
    cfg = preset("smoke", backend="kinematic")
    kit = transfer.prepare_transfer(cfg, seed=0)
    assert kit is not None and kit.expert_sessions is not None
    assert [(s["session"], s["demonstration_games"], s["used"]) for s in kit.expert_sessions] \
        == [(1, 1, False), (2, 2, True)]
    assert len(np.unique(kit.demonstrations["game"])) == 2
    won = {g["game"] for g in kit.expert.games[0] if g["phase"] == "train"
           and g["outcome"] == "win"}
    assert set(np.unique(kit.demonstrations["game"]).tolist()) <= won  # the used session's
    again = transfer.prepare_transfer(cfg, seed=0)  # from the cache
    assert again is not None and again.expert_sessions == kit.expert_sessions


def test_an_expert_who_never_wins_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(transfer, "MAX_EXPERT_SESSIONS", 2)
    cfg = preset("smoke", backend="kinematic")
    cfg = replace(cfg, game=replace(cfg.game, max_steps=1))  # no game can be won in one step
    with pytest.raises(transfer.NoDemonstrationsError, match=r"in 2 sessions .* won none"):
        transfer.prepare_transfer(cfg, seed=1)


def test_the_pretraining_has_dqfds_margin_loss_and_records_whether_it_stayed_bounded(
        monkeypatch):
    seen = []
    train = DiscreteSAC.train

    def spy(self, updates, *args, **kwargs):
        seen.append((updates, self.losses.margin_weight.tolist()))
        return train(self, updates, *args, **kwargs)

    monkeypatch.setattr(DiscreteSAC, "train", spy)
    cfg = preset("smoke", backend="kinematic")
    lfd = cfg.condition("LfD").lfd
    cfg = replace(cfg, conditions=tuple(
        replace(c, lfd=replace(lfd, margin_weight=0.0, pretrain_margin_weight=0.5))
        if c.transfer == "lfd" else c for c in cfg.conditions))
    kit = transfer.prepare_transfer(cfg, seed=11)
    assert kit is not None and kit.pretraining is not None
    assert (lfd.pretrain_updates, [0.5]) in seen  # the pre-training's own weight
    stats = kit.pretraining["LfD"]
    assert stats["bounded"] is transfer.pretraining_bounded(stats["alpha"], stats["critic_loss"])
    assert 0.0 < stats["demonstrated_action_probability"] < 1.0
    assert preset("thesis-followup").condition("LfD").lfd.pretrain_margin_weight == 1.0
    assert transfer.pretraining_bounded(0.6, 40.0)
    assert not transfer.pretraining_bounded(5.0, 40.0)
    assert not transfer.pretraining_bounded(0.6, 328.0)
