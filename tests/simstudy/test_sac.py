"""Discrete SAC: batched N agents equal N separate agents bit for bit in float64, and the fast
update equals the autograd reference (:mod:`simstudy.sac_reference`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from _sac_support import assert_same_training_state  # noqa: E402

from simstudy.sac import DiscreteSAC, DQfDLosses, SACConfig  # noqa: E402
from simstudy.sac_reference import reference_update  # noqa: E402


def _fill(agent: DiscreteSAC, agents: np.ndarray, seed: int, n_rows: int) -> None:
    data = np.random.default_rng(seed)
    for _ in range(n_rows):
        k = len(agents)
        obs = data.normal(size=(k, 4)) * 0.05
        agent.buffer.add(agents, obs, data.integers(0, 3, k), -np.ones(k),
                         obs + 0.01, (data.random(k) < 0.05).astype(float))


def _filled_model(seeds) -> DiscreteSAC:
    """Three float64 agents (batch 32) with 50 transitions each."""
    model = DiscreteSAC(3, SACConfig(dtype="float64", batch_size=32),
                        [np.random.default_rng(s) for s in seeds])
    _fill(model, np.arange(3), 20, 50)
    return model


@pytest.mark.parametrize("activation", ["relu", "tanh"])
@pytest.mark.parametrize("order", ["joint", "sequential"])
@pytest.mark.parametrize("dueling", [True, False])
def test_batched_equals_separate_float64(order, dueling, activation):
    cfg = SACConfig(dtype="float64", update_order=order, dueling=dueling, batch_size=16,
                    activation=activation)
    seeds = [11, 12, 13]
    batched = DiscreteSAC(3, cfg, [np.random.default_rng(s) for s in seeds])
    singles = [DiscreteSAC(1, cfg, [np.random.default_rng(s)]) for s in seeds]
    for i in range(3):
        _fill(batched, np.array([i]), 100 + i, 40 + 7 * i)  # different buffer sizes
        _fill(singles[i], np.array([0]), 100 + i, 40 + 7 * i)
    stats = batched.train(25, chunk=10)
    single_stats = [s.train(25, chunk=10) for s in singles]
    for i, single in enumerate(singles):
        for name in ("actor", "critic", "target"):
            b_params = getattr(batched, name).parameters()
            s_params = getattr(single, name).parameters()
            for b, s in zip(b_params, s_params, strict=True):
                rows = [i, 3 + i] if name != "actor" else [i]
                assert torch.equal(b.detach()[rows], s.detach()), name
        assert torch.equal(batched.log_alpha.detach()[i], single.log_alpha.detach()[0])
        assert stats.critic_loss[i] == single_stats[i].critic_loss[0]


def test_update_changes_parameters_and_temperature():
    cfg = SACConfig(dtype="float64", batch_size=8, target_entropy=0.4)
    agent = DiscreteSAC(2, cfg, [np.random.default_rng(1), np.random.default_rng(2)])
    _fill(agent, np.array([0, 1]), 5, 30)
    before = [t.detach().clone() for t in agent.actor.parameters()]
    stats = agent.train(5)
    assert stats.updates == 5
    after = agent.actor.parameters()
    assert all(not torch.equal(a, b.detach()) for a, b in zip(before, after, strict=True))
    # near-uniform initial policy: entropy above the 0.4-nat target, so log(alpha) falls
    assert np.all(agent.log_alpha.detach().numpy() < 0)
    assert cfg.entropy_target == 0.4
    assert SACConfig().entropy_target == pytest.approx(0.98 * math.log(3))


def test_sample_actions_follow_probabilities():
    agent = DiscreteSAC(1, SACConfig(), [np.random.default_rng(3)])
    obs = np.zeros((1, 4))
    p = agent.probabilities(obs)[0]
    rng = np.random.default_rng(4)
    acts = np.array([agent.sample_actions(obs, np.array([0]), [rng])[0] for _ in range(3000)])
    freq = np.bincount(acts, minlength=3) / len(acts)
    np.testing.assert_allclose(freq, p, atol=0.03)


@pytest.mark.parametrize("order", ["joint", "sequential"])
@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("dueling", [True, False])
def test_fast_update_equals_the_autograd_reference(order, activation, dueling):
    # DQfD's losses all on (agent 1 only: the others must get exactly the plain SAC gradient),
    # demonstration rows, padding rows of weight 0 and a per-agent target entropy; the reference
    # is simstudy.sac_reference (torch's autograd, torch.tanh), the fast path computes tanh as
    # 2 sigmoid(2z) - 1 (3e-16 apart in float64)
    cfg = SACConfig(dtype="float64", batch_size=32, activation=activation, dueling=dueling,
                    update_order=order)
    rngs = [np.random.default_rng(s) for s in (31, 32, 33)]
    model = DiscreteSAC(3, cfg, rngs, np.array([0.4, 0.7, 1.0]))
    on = np.array([0.0, 1.0, 0.0])
    model.losses = DQfDLosses(on * 0.5, on * 0.7, on * 1e-2, nstep=4)
    _fill(model, np.arange(3), 7, 60)
    model.train(20)  # away from the initial weights, with Adam state
    data = model.buffer.packed(model.dtype, cfg.gamma, nstep=4)
    pick = torch.from_numpy(np.random.default_rng(8).integers(0, 60, (3, 32)))
    b = torch.stack([data[i, pick[i]] for i in range(3)]).transpose(1, 2).contiguous()
    b[:, 2 * 4 + 3, :12] = 1.0  # the first 12 rows of every agent are demonstrations
    weight = torch.full((3, 32), 1 / 30.0, dtype=torch.float64)
    weight[:, 30:] = 0.0
    ref = DiscreteSAC(3, cfg, [np.random.default_rng(0) for _ in range(3)],
                      np.array([0.4, 0.7, 1.0]))
    ref.losses = model.losses
    ref.load_state(model.state())
    actor_before = model.actor.parameters()[0].detach().clone()
    ref_stats = reference_update(ref, b, weight)
    stats = model._update(b, weight)
    for name in ("actor", "critic"):
        for mine, theirs in zip(getattr(model, name).parameters(),
                                getattr(ref, name).parameters(), strict=True):
            np.testing.assert_allclose(mine.grad.numpy(), theirs.grad.numpy(), rtol=1e-9,
                                       atol=1e-13)
    np.testing.assert_allclose(model._alpha_param.grad[:, 0].numpy(),
                               ref._alpha_param.grad[:, 0].numpy(), rtol=1e-12)
    assert np.abs(model.critic.parameters()[0].grad.numpy()).max() > 1e-3  # not all zero
    # the steps that follow: Adam on every parameter, Polyak on the targets
    for name in ("actor", "critic", "target"):
        for mine, theirs in zip(getattr(model, name).parameters(),
                                getattr(ref, name).parameters(), strict=True):
            np.testing.assert_allclose(mine.detach().numpy(), theirs.detach().numpy(),
                                       rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(model.log_alpha.detach().numpy(), ref.log_alpha.detach().numpy(),
                               rtol=1e-12)
    np.testing.assert_allclose(stats.numpy(), ref_stats.numpy(), rtol=1e-9)
    assert not torch.equal(actor_before, model.actor.parameters()[0])  # the update stepped


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize(("dtype", "rtol"), [("float64", 1e-9), ("float32", 1e-3)])
def test_cuda_agrees_with_cpu(dtype, rtol):
    cfg = SACConfig(dtype=dtype, batch_size=64)
    models = {}
    for device in ("cpu", "cuda"):
        model = DiscreteSAC(3, cfg, [np.random.default_rng(s) for s in (41, 42, 43)],
                            device=device)
        _fill(model, np.arange(3), 9, 80)
        stats = model.train(15, chunk=4)
        models[device] = (model, stats)
    (cpu, cpu_stats), (gpu, gpu_stats) = models["cpu"], models["cuda"]
    assert gpu.actor.parameters()[0].is_cuda
    for i in range(3):
        for key, value in cpu.networks(i).items():
            np.testing.assert_allclose(gpu.networks(i)[key], value, rtol=rtol, atol=rtol * 1e-2)
    np.testing.assert_allclose(gpu_stats.critic_loss, cpu_stats.critic_loss, rtol=rtol)
    obs = np.zeros((3, 4))
    np.testing.assert_allclose(gpu.probabilities(obs), cpu.probabilities(obs), rtol=rtol)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_a_gpu_model_is_one_group():
    # the CPU splits 96 agents into 4 groups for its caches; a GPU would only launch 4x the
    # kernels
    cfg = SACConfig()
    rngs = [np.random.default_rng(s) for s in range(96)]
    assert len(DiscreteSAC(96, cfg, rngs)._parts) == 4
    assert DiscreteSAC(96, cfg, rngs, device="cuda")._parts == [(0, 96)]


def test_same_seed_same_bits_run_to_run():
    cfg = SACConfig(batch_size=64)

    def run():
        model = DiscreteSAC(4, cfg, [np.random.default_rng(s) for s in (51, 52, 53, 54)])
        _fill(model, np.arange(4), 10, 70)
        stats = model.train(12, chunk=5)
        return [t.detach().clone() for t in model.actor.parameters()], stats

    (first, s1), (second, s2) = run(), run()
    assert all(torch.equal(a, b) for a, b in zip(first, second, strict=True))
    np.testing.assert_array_equal(s1.critic_loss, s2.critic_loss)
    np.testing.assert_array_equal(s1.entropy, s2.entropy)


@pytest.mark.parametrize("order", ["joint", "sequential"])
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_groups_give_the_same_bits(order, dtype, monkeypatch):
    # groups of agents (computed one after another) are batched models of their own agents:
    # with one torch thread per kernel the results are the bits of
    # a single group
    from simstudy import sac

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = SACConfig(dtype=dtype, update_order=order, batch_size=64)
        runs = []
        per_agent = 4 * (cfg.hidden + 1) * cfg.batch_size * (8 if dtype == "float64" else 4)
        for groups in (1, 2, 3, 5):  # 5: one agent per group
            monkeypatch.setattr(sac, "_GROUP_BYTES", math.ceil(5 * per_agent / groups))
            model = DiscreteSAC(5, cfg, [np.random.default_rng(60 + i) for i in range(5)],
                                np.linspace(0.4, 1.0, 5))
            assert len(model._parts) == groups
            on = np.array([0.0, 1.0, 0.0, 0.5, 1.0])
            model.losses = DQfDLosses(on, on * 0.3, on * 1e-3, nstep=3)
            _fill(model, np.arange(5), 11, 50)
            model.demos.add(np.arange(5), np.zeros((5, 4)), np.zeros(5, int), np.ones(5),
                            np.zeros((5, 4)) + 0.01, np.ones(5))
            stats = model.train(8, chunk=3, demo_share=np.array([0.0, 0.5, 0.0, 0.25, 0.5]))
            runs.append((model, stats))
        (first, s1), *others = runs
        for model, stats in others:
            assert_same_training_state(first, model)
            np.testing.assert_array_equal(s1.critic_loss, stats.critic_loss)
            np.testing.assert_array_equal(s1.entropy, stats.entropy)
    finally:
        torch.set_num_threads(threads)


def test_training_after_a_checkpoint_or_new_networks_uses_them():
    # the update keeps views of the parameters and gradients between updates: restoring a
    # state, replacing an agent's networks or dropping the gradients must still train exactly
    # what a fresh model given the same tensors trains
    source, reused = _filled_model((1, 2, 3)), _filled_model((4, 5, 6))
    source.train(6)
    reused.train(4)  # its update's views now exist
    reused.load_state(source.state())
    reused.set_networks(1, source.networks(2))
    for p in reused._all_parameters():
        p.grad = None
    fresh = _filled_model((7, 8, 9))
    fresh.load_state(source.state())
    fresh.set_networks(1, source.networks(2))
    reused.train(5)
    fresh.train(5)
    assert_same_training_state(reused, fresh)


def test_a_state_is_a_snapshot_that_training_does_not_change():
    # torch's Optimizer.load_state_dict keeps the moment tensors it is given: without copies,
    # two models restored from one state (or the model it came from) trained on each other's
    # Adam moments
    source = _filled_model((1, 2, 3))
    source.train(6)
    state = source.state()
    source.train(2)
    restored = [_filled_model((4, 5, 6)), _filled_model((7, 8, 9))]
    for m in restored:
        m.load_state(state)
    for m in restored:
        m.train(2)
    assert_same_training_state(source, restored[0])
    assert_same_training_state(restored[0], restored[1])
