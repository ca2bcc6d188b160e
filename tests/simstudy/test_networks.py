"""The batched networks shared by SAC and AMAC: the autograd passes, the hand-written ones
against autograd, and the fused Adam step against torch's."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from simstudy.networks import (  # noqa: E402
    PAD_ENTRIES,
    StackedMLP,
    backward_pass,
    draw_actions,
    forward_pass,
    fused_adam_step,
    hidden_layer,
    linear,
    mlp,
    q_values,
)


def test_stacked_mlp_draws_each_agent_from_its_own_generator():
    # Xavier-uniform weights, biases 0.01 padded to whole blocks of PAD_ENTRIES; an agent's
    # weights do not depend on how many agents are stacked
    sizes = [(4, 32), (32, 32), (32, 3)]
    three = StackedMLP(sizes, [np.random.default_rng(s) for s in (1, 2, 3)], torch.float64)
    alone = StackedMLP(sizes, [np.random.default_rng(2)], torch.float64)
    for (w, b), (w1, b1), (fan_in, fan_out) in zip(three.layers, alone.layers, sizes,
                                                    strict=True):
        assert w.shape == (3, fan_out, fan_in) and w.requires_grad
        assert torch.equal(w[1:2], w1) and torch.equal(b[1:2], b1)
        assert w.abs().max() <= math.sqrt(6 / (fan_in + fan_out))
        assert b.shape == (3, PAD_ENTRIES, 1)
        assert torch.all(b[:, :fan_out] == 0.01) and torch.all(b[:, fan_out:] == 0)
    assert len(three.parameters()) == 6


def test_mlp_and_q_values_are_the_layers_written_out():
    gen = torch.Generator().manual_seed(2)
    net = StackedMLP([(4, 8), (8, 8), (8, 3), (8, 1)], [np.random.default_rng(7)] * 2,
                     torch.float64)
    x = torch.randn(2, 4, 5, generator=gen, dtype=torch.float64)
    (w0, b0), (w1, b1), (w2, b2), (w3, b3) = net.layers
    h = torch.tanh(w1 @ torch.tanh(w0 @ x + b0[:, :8]) + b1[:, :8])
    adv, value = w2 @ h + b2[:, :3], w3 @ h + b3[:, :1]
    torch.testing.assert_close(mlp(net.layers[:3], x, torch.tanh), adv, rtol=1e-14, atol=0)
    torch.testing.assert_close(q_values(net.layers, x, torch.tanh, dueling=True),
                               value + adv - adv.mean(1, keepdim=True), rtol=1e-14, atol=1e-15)
    assert torch.equal(q_values(net.layers, x, torch.tanh, dueling=False),
                       mlp(net.layers[:3], x, torch.tanh))
    assert torch.equal(linear(x, net.layers[0]), torch.baddbmm(b0[:, :8], w0, x))



def test_draw_actions_inverts_the_cumulative_probabilities():
    # one uniform u from each row's generator; the action is the first a with u < P(A <= a)
    probs = np.array([[0.2, 0.5, 0.3], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.1, 0.1, 0.8]])
    u = [np.random.default_rng(s).random() for s in range(4)]
    expected = [int(np.searchsorted(np.cumsum(p), x, side="right")) for p, x in zip(probs, u,
                                                                                     strict=True)]
    got = draw_actions(probs, [np.random.default_rng(s) for s in range(4)])
    assert got.tolist() == expected
    assert got.tolist() == [1, 2, 0, 0]  # u = 0.637, 0.512, 0.262, 0.086

@pytest.mark.parametrize(("dtype", "atol"), [(torch.float32, 2e-7), (torch.float64, 4e-16)])
def test_hidden_layer_tanh_is_torch_tanh_within_its_stated_error(dtype, atol):
    # the update's tanh is 2 sigmoid(2 z) - 1 with 2 z from the GEMM's alpha and beta;
    # relu is exact
    gen = torch.Generator().manual_seed(3)
    w = torch.randn(5, 32, 32, generator=gen, dtype=dtype) * 0.6
    b = torch.randn(5, 32, 1, generator=gen, dtype=dtype)
    x = torch.rand(5, 32, 64, generator=gen, dtype=dtype) * 2 - 1
    z = torch.baddbmm(b, w, x)
    assert z.abs().max() > 4 and (z.abs() < 1e-2).any()  # saturated and near-zero values
    out = torch.empty_like(z)
    h = hidden_layer(x, (w, b), "tanh", out)
    assert h is out
    assert (h - torch.tanh(z)).abs().max() <= atol
    assert (h.abs() <= 1).all()
    assert torch.equal(hidden_layer(x, (w, b), "relu"), torch.relu(z))


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_hand_written_backward_equals_autograd_through_the_same_forward(activation):
    # forward_pass / backward_pass of a batched 4-32-32-3 MLP, with and without the scratch buffers,
    # against autograd through the same forward written with torch's own ops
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
    xs, y = forward_pass(layers, x, activation, out)
    grads = backward_pass(layers, xs, g, activation, scratch)
    xs_fresh, y_fresh = forward_pass(layers, x, activation)
    fresh = backward_pass(layers, xs_fresh, g, activation)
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


def test_adam_step_equals_torchfused_adam_step():
    gen = torch.Generator().manual_seed(5)
    mine = [torch.randn(7, 32, 4, generator=gen, requires_grad=True) for _ in range(3)]
    theirs = [t.detach().clone().requires_grad_(True) for t in mine]
    opts = [torch.optim.Adam(p, lr=3e-4, eps=1e-4, fused=True) for p in (mine, theirs)]
    for _ in range(6):
        grads = [torch.randn(7, 32, 4, generator=gen) for _ in range(3)]
        for a, b, g in zip(mine, theirs, grads, strict=True):
            a.grad, b.grad = g.clone(), g.clone()
        fused_adam_step(opts[0])
        opts[1].step()
    for a, b in zip(mine, theirs, strict=True):
        assert torch.equal(a, b)
        for key in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(opts[0].state[a][key], opts[1].state[b][key]), key
    assert float(opts[0].state[mine[0]]["step"]) == 6.0
