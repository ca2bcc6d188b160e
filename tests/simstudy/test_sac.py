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


@pytest.mark.parametrize(("dtype", "atol"), [(torch.float32, 2e-7), (torch.float64, 4e-16)])
def test_hidden_layer_tanh_is_torch_tanh_within_its_stated_error(dtype, atol):
    # the update's tanh is 2 sigmoid(2 z) - 1 with 2 z from the GEMM's alpha and beta;
    # relu is exact
    from simstudy.sac import _hidden

    gen = torch.Generator().manual_seed(3)
    w = torch.randn(5, 32, 32, generator=gen, dtype=dtype) * 0.6
    b = torch.randn(5, 32, 1, generator=gen, dtype=dtype)
    x = torch.rand(5, 32, 64, generator=gen, dtype=dtype) * 2 - 1
    z = torch.baddbmm(b, w, x)
    assert z.abs().max() > 4 and (z.abs() < 1e-2).any()  # saturated and near-zero values
    out = torch.empty_like(z)
    h = _hidden(x, (w, b), "tanh", out)
    assert h is out
    assert (h - torch.tanh(z)).abs().max() <= atol
    assert (h.abs() <= 1).all()
    assert torch.equal(_hidden(x, (w, b), "relu"), torch.relu(z))


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_hand_written_backward_equals_autograd_through_the_same_forward(activation):
    # _forward / _backward of a batched 4-32-32-3 MLP, with and without the scratch buffers,
    # against autograd through the same forward written with torch's own ops
    from simstudy.sac import _backward, _forward

    gen = torch.Generator().manual_seed(4)
    sizes = [(32, 4), (32, 32), (3, 32)]
    layers = [(torch.randn(6, o, i, generator=gen, dtype=torch.float64) * 0.4,
               torch.randn(6, o, 1, generator=gen, dtype=torch.float64) * 0.1)
              for o, i in sizes]
    x = torch.randn(6, 4, 40, generator=gen, dtype=torch.float64)
    g = torch.randn(6, 3, 40, generator=gen, dtype=torch.float64)
    out = [torch.empty(6, 32, 40, dtype=torch.float64) for _ in range(2)] + [
        torch.empty(6, 3, 40, dtype=torch.float64)]
    scratch = (torch.empty(6, 32, 40, dtype=torch.float64),
               torch.empty(6, 32, 40, dtype=torch.float64))
    xs, y = _forward(layers, x, activation, out)
    grads = _backward(layers, xs, g, activation, scratch)
    xs_fresh, y_fresh = _forward(layers, x, activation)
    fresh = _backward(layers, xs_fresh, g, activation)
    assert torch.equal(y, y_fresh)
    assert all(torch.equal(a, b) for a, b in zip(grads, fresh, strict=True))
    params = [t.clone().requires_grad_(True) for layer in layers for t in layer]
    h = x
    for k in range(2):  # tanh(z) = 2 sigmoid(2 z) - 1, the GEMM giving 2 z
        if activation == "tanh":
            u = torch.baddbmm(params[2 * k + 1], params[2 * k], h, beta=2.0, alpha=2.0)
            h = torch.sigmoid(u) * 2.0 - 1.0
        else:
            h = torch.relu(torch.baddbmm(params[2 * k + 1], params[2 * k], h))
    h = torch.baddbmm(params[5], params[4], h)
    assert torch.equal(h.detach(), y)
    (h * g).sum().backward()
    for mine, param in zip(grads, params, strict=True):
        torch.testing.assert_close(mine, param.grad, rtol=1e-12, atol=1e-13)
    assert all(p.grad.abs().max() > 1e-3 for p in params)


def test_adam_step_equals_torch_adam_step():
    from simstudy.sac import _adam_step

    gen = torch.Generator().manual_seed(5)
    mine = [torch.randn(7, 32, 4, generator=gen, requires_grad=True) for _ in range(3)]
    theirs = [t.detach().clone().requires_grad_(True) for t in mine]
    opts = [torch.optim.Adam(p, lr=3e-4, eps=1e-4, fused=True) for p in (mine, theirs)]
    for _ in range(6):
        grads = [torch.randn(7, 32, 4, generator=gen) for _ in range(3)]
        for a, b, g in zip(mine, theirs, grads, strict=True):
            a.grad, b.grad = g.clone(), g.clone()
        _adam_step(opts[0])
        opts[1].step()
    for a, b in zip(mine, theirs, strict=True):
        assert torch.equal(a, b)
        for key in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(opts[0].state[a][key], opts[1].state[b][key]), key
    assert float(opts[0].state[mine[0]]["step"]) == 6.0


def test_training_after_a_checkpoint_or_new_networks_uses_them():
    # the update keeps views of the parameters and gradients between updates: restoring a
    # state, replacing an agent's networks or dropping the gradients must still train exactly
    # what a fresh model given the same tensors trains
    cfg = SACConfig(dtype="float64", batch_size=32)

    def model(seeds):
        m = DiscreteSAC(3, cfg, [np.random.default_rng(s) for s in seeds])
        _fill(m, np.arange(3), 20, 50)
        return m

    source, reused = model((1, 2, 3)), model((4, 5, 6))
    source.train(6)
    reused.train(4)  # its update's views now exist
    reused.load_state(source.state())
    reused.set_networks(1, source.networks(2))
    for p in reused._all_parameters():
        p.grad = None
    fresh = model((7, 8, 9))
    fresh.load_state(source.state())
    fresh.set_networks(1, source.networks(2))
    reused.train(5)
    fresh.train(5)
    for name in ("actor", "critic", "target"):
        for a, b in zip(getattr(reused, name).parameters(), getattr(fresh, name).parameters(),
                        strict=True):
            assert torch.equal(a.detach(), b.detach()), name
    assert torch.equal(reused.log_alpha.detach(), fresh.log_alpha.detach())


def test_a_state_is_a_snapshot_that_training_does_not_change():
    # torch's Optimizer.load_state_dict keeps the moment tensors it is given: without copies,
    # two models restored from one state (or the model it came from) trained on each other's
    # Adam moments
    cfg = SACConfig(dtype="float64", batch_size=32)

    def model(seeds):
        m = DiscreteSAC(3, cfg, [np.random.default_rng(s) for s in seeds])
        _fill(m, np.arange(3), 20, 50)
        return m

    source = model((1, 2, 3))
    source.train(6)
    state = source.state()
    source.train(2)
    restored = [model((4, 5, 6)), model((7, 8, 9))]
    for m in restored:
        m.load_state(state)
    for m in restored:
        m.train(2)
    for name in ("actor", "critic", "target"):
        for a, b, c in zip(*(getattr(m, name).parameters() for m in (source, *restored)),
                           strict=True):
            assert torch.equal(a.detach(), b.detach()) and torch.equal(b.detach(),
                                                                       c.detach()), name
