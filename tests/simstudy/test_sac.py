"""Discrete SAC: batched N agents equal N separate agents bit for bit in float64."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from simstudy.sac import DiscreteSAC, SACConfig  # noqa: E402


def _fill(agent: DiscreteSAC, agents: np.ndarray, seed: int, n_rows: int) -> None:
    data = np.random.default_rng(seed)
    for _ in range(n_rows):
        k = len(agents)
        obs = data.normal(size=(k, 4)) * 0.05
        agent.buffer.add(agents, obs, data.integers(0, 3, k), -np.ones(k),
                         obs + 0.01, (data.random(k) < 0.05).astype(float))


@pytest.mark.parametrize("order", ["joint", "sequential"])
@pytest.mark.parametrize("dueling", [True, False])
def test_batched_equals_separate_float64(order, dueling):
    cfg = SACConfig(dtype="float64", update_order=order, dueling=dueling, batch_size=16,
                    activation="relu")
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


def _autograd_losses(model: DiscreteSAC, b, weight):
    """The losses of one joint update with torch's autograd, written as cleanrl would (the
    reference for the hand-written gradients of ``DiscreteSAC._update``)."""
    from simstudy.sac import _linear

    act = torch.relu if model.cfg.activation == "relu" else torch.tanh
    n, d, gamma = model.n, model.cfg.obs_dim, model.cfg.gamma

    def policy(x):
        for layer in model.actor.layers[:-1]:
            x = act(_linear(x, layer))
        logp = torch.log_softmax(_linear(x, model.actor.layers[-1]), 1)
        return logp.exp(), logp

    def q(net, x):
        x = torch.cat([x, x])
        x = act(_linear(act(_linear(x, net.layers[0])), net.layers[1]))
        adv = _linear(x, net.layers[2])
        out = _linear(x, net.layers[3]) + adv - adv.mean(1, keepdim=True) if model.cfg.dueling \
            else adv
        return out[:n], out[n:]

    def soft_value(x, alpha):
        p, logp = policy(x)
        q1, q2 = q(model.target, x)
        return (p * (torch.min(q1, q2) - alpha * logp)).sum(1)

    obs, action, reward = b[:, :d], b[:, d].long(), b[:, d + 1]
    next_obs, done, is_demo = b[:, d + 2 : 2 * d + 2], b[:, 2 * d + 2], b[:, 2 * d + 3]
    c = 2 * d + 4
    ret, end_obs, end_done, discount = b[:, c], b[:, c + 1 : c + 1 + d], b[:, c + 1 + d], \
        b[:, c + 2 + d]
    alpha = model.log_alpha.detach().exp()[:, None, None]
    lam_margin, lam_n, lam_l2 = (torch.as_tensor(getattr(model.losses, k)) for k in
                                 ("margin_weight", "nstep_weight", "l2_weight"))
    with torch.no_grad():
        y = reward + gamma * (1 - done) * soft_value(next_obs, alpha)
        y_n = ret + discount * (1 - end_done) * soft_value(end_obs, alpha)
    q1, q2 = q(model.critic, obs)
    a = action[:, None]
    q1_a, q2_a = q1.gather(1, a)[:, 0], q2.gather(1, a)[:, 0]
    critic = (((q1_a - y) ** 2 + (q2_a - y) ** 2) * weight).sum(-1)
    critic = critic + lam_n * (((q1_a - y_n) ** 2 + (q2_a - y_n) ** 2) * weight).sum(-1)
    demo_w = is_demo * (weight > 0)
    margin = torch.full_like(q1, model.losses.margin).scatter_(1, a, 0.0)
    j_e = (q1 + margin).amax(1) - q1_a + (q2 + margin).amax(1) - q2_a
    critic = critic + lam_margin * (j_e * demo_w).sum(-1) / demo_w.sum(-1).clamp(min=1)
    sq = sum((w ** 2).sum((1, 2)) for w, _ in model.critic.layers)
    critic = critic + lam_l2 * (sq[:n] + sq[n:])
    p, logp = policy(obs)
    actor = ((p * (alpha * logp - torch.min(q1, q2).detach())).sum(1) * weight).sum(-1)
    entropy = (-(p * logp).sum(1) * weight).sum(-1)
    temperature = -(model.log_alpha * (model.target_entropy - entropy.detach()))
    return critic.sum() + actor.sum() + temperature.sum()


@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("dueling", [True, False])
def test_hand_written_gradients_equal_autograd(activation, dueling):
    # DQfD's losses all on (agent 1 only: the others must get exactly the plain SAC gradient),
    # demonstration rows, padding rows of weight 0 and a per-agent target entropy
    cfg = SACConfig(dtype="float64", batch_size=32, activation=activation, dueling=dueling)
    rngs = [np.random.default_rng(s) for s in (31, 32, 33)]
    model = DiscreteSAC(3, cfg, rngs, np.array([0.4, 0.7, 1.0]))
    on = np.array([0.0, 1.0, 0.0])
    from simstudy.sac import DQfDLosses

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
    _autograd_losses(ref, b, weight).backward()
    model._update(b, weight)
    for name in ("actor", "critic"):
        for mine, theirs in zip(getattr(model, name).parameters(),
                                getattr(ref, name).parameters(), strict=True):
            np.testing.assert_allclose(mine.grad.numpy(), theirs.grad.numpy(), rtol=1e-9,
                                       atol=1e-13)
    np.testing.assert_allclose(model._alpha_param.grad[:, 0].numpy(),
                               ref._alpha_param.grad[:, 0].numpy(), rtol=1e-12)
    assert np.abs(model.critic.parameters()[0].grad.numpy()).max() > 1e-3  # not all zero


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
    from simstudy.sac import DQfDLosses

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
            for name in ("actor", "critic", "target"):
                for a, b in zip(getattr(first, name).parameters(),
                                getattr(model, name).parameters(), strict=True):
                    assert torch.equal(a.detach(), b.detach()), name
            assert torch.equal(first.log_alpha.detach(), model.log_alpha.detach())
            np.testing.assert_array_equal(s1.critic_loss, stats.critic_loss)
            np.testing.assert_array_equal(s1.entropy, stats.entropy)
    finally:
        torch.set_num_threads(threads)
