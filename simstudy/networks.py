"""Batched networks for N agents at once, shared by :mod:`simstudy.sac` and :mod:`simstudy.amac`.

Every layer holds the weights of all N agents, ``W: [N, out, in]``, and runs as one
``torch.baddbmm`` on feature-major activations ``[N, features, batch]``: the long batch axis is
then the GEMM's contiguous output dimension, which on a CPU is several times faster for the
3-action and 1-value heads than ``x @ W`` (the batch as the rows of a 3-column output).

Two ways through the same parameters:

* :func:`mlp` and :func:`q_values`, plain torch operations that autograd differentiates: acting,
  the saved policies, AMAC's update and the autograd reference of SAC's update
  (:mod:`simstudy.sac_reference`);
* :func:`forward_pass` and :func:`backward_pass`, the forward pass into reused buffers and its
  gradients written out by hand, which :class:`~simstudy.sac.DiscreteSAC`'s fast update runs
  (``tests/simstudy/test_networks.py`` checks them against autograd), with
  :func:`fused_adam_step` for its optimisers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeAlias

import numpy as np
import torch

__all__ = ["PAD_ENTRIES", "Layer", "StackedMLP", "backward_pass", "draw_actions", "forward_pass",
           "fused_adam_step", "hidden_layer", "linear", "mlp", "q_values"]

Layer: TypeAlias = tuple[torch.Tensor, torch.Tensor]
"""a batched layer: weights ``[M, out, in]`` and bias ``[M, out (padded), 1]``"""

Activation = Callable[[torch.Tensor], torch.Tensor]

PAD_ENTRIES = 32
"""every agent's block of a bias (and of SAC's log alpha) is padded to a multiple of this many
entries (see :class:`StackedMLP`)"""


def _xavier_uniform(rngs: list[np.random.Generator], fan_in: int, fan_out: int) -> np.ndarray:
    bound = math.sqrt(6.0 / (fan_in + fan_out))
    return np.stack([r.uniform(-bound, bound, size=(fan_in, fan_out)) for r in rngs])


class StackedMLP:
    """Parameters of an MLP for N agents: a list of (W [N,out,in], b [N,out,1]) leaf tensors.

    Weights are Xavier-uniform, drawn from each agent's generator, biases 0.01, as the original
    code's.

    Parameters
    ----------
    sizes
        ``(fan_in, fan_out)`` of every layer.
    rngs
        One generator per agent (row of the stack).
    dtype, device
        Of the parameters.
    """

    def __init__(self, sizes: list[tuple[int, int]], rngs: list[np.random.Generator],
                 dtype: torch.dtype, device: torch.device | str = "cpu") -> None:
        self.layers: list[Layer] = []
        for fan_in, fan_out in sizes:
            w = torch.tensor(_xavier_uniform(rngs, fan_in, fan_out).transpose(0, 2, 1).copy(),
                             dtype=dtype, device=device, requires_grad=True)
            # Biases are stored padded to 32 entries per agent (only the first fan_out are used)
            # so that every agent's block of every parameter is a whole number of SIMD vectors:
            # element-wise kernels (Adam, Polyak) then treat an agent's numbers the same way
            # whatever N is; a 3-entry bias would fall in the vector body for one N and in the
            # scalar tail for another, which differs in the last bit (fused multiply-add).
            b = torch.zeros((len(rngs), PAD_ENTRIES * math.ceil(fan_out / PAD_ENTRIES), 1),
                            dtype=dtype, device=device)
            b[:, :fan_out] = 0.01
            b.requires_grad_(True)
            self.layers.append((w, b))

    def parameters(self) -> list[torch.Tensor]:
        return [t for layer in self.layers for t in layer]


# ------------------------------------------------------------------ autograd forward passes
def linear(x: torch.Tensor, layer: Layer) -> torch.Tensor:
    """``W x + b`` of a batched layer on ``x: [M, in, B]``, ``[M, out, B]``."""
    w, b = layer
    return torch.baddbmm(b[:, : w.shape[1]], w, x)


def mlp(layers: list[Layer], x: torch.Tensor, act: Activation) -> torch.Tensor:
    """A batched MLP on ``x: [M, in, B]``: ``act`` after every layer but the last."""
    for layer in layers[:-1]:
        x = act(linear(x, layer))
    return linear(x, layers[-1])


def q_values(layers: list[Layer], x: torch.Tensor, act: Activation,
             dueling: bool) -> torch.Tensor:
    """Q of a batched critic on ``x: [M, in, B]``, ``[M, A, B]``: two hidden layers, then the
    advantage head, and with ``dueling`` the value head, ``Q = V + A - mean(A)``."""
    h = act(linear(act(linear(x, layers[0])), layers[1]))
    adv = linear(h, layers[2])
    if not dueling:
        return adv
    return linear(h, layers[3]) + adv - adv.mean(1, keepdim=True)


def draw_actions(probabilities: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
    """One action per row of ``probabilities: [k, A]`` by inverse-CDF sampling, with one
    uniform draw from each row's generator in ``rngs``."""
    u = np.array([r.random() for r in rngs])
    cum = np.cumsum(probabilities, axis=1)
    return np.minimum((u[:, None] >= cum).sum(axis=1), probabilities.shape[1] - 1)


# ------------------------------------------------------------------ hand-written passes
def hidden_layer(x: torch.Tensor, layer: Layer, act: str,
                 out: torch.Tensor | None = None) -> torch.Tensor:
    """One hidden layer ``act(W x + b)`` of a batched MLP on ``x: [M, in, B]``, ``[M, out, B]``
    (into ``out`` if given); ``layer``'s bias is unpadded (``[M, out, 1]``).

    tanh is computed as ``2 sigmoid(2 z) - 1``, with ``2 z`` exact from the GEMM's ``alpha``
    and ``beta`` (a power of two): torch's tanh kernel cost 3-10 ns per element on the AMD
    EPYC machine (57 % of an update), the sigmoid about 1 ns. It differs from ``torch.tanh``
    by at most 1.8e-7 in float32 (3e-16 in float64), an absolute error: near 0 the sigmoid's
    rounding at 0.5 dominates. Every agent's element goes through the same element-wise
    kernels whatever the batch, so batched and one-by-one training stay the same bits.
    """
    w, b = layer
    if act == "tanh":
        h = torch.baddbmm(b, w, x, beta=2.0, alpha=2.0, out=out)
        torch.sigmoid(h, out=h)
        return h.mul_(2.0).sub_(1.0)
    return torch.baddbmm(b, w, x, out=out).clamp_min_(0.0)


def _hidden_layer_backward(g: torch.Tensor, h: torch.Tensor, act: str) -> torch.Tensor:
    """The gradient at a hidden layer's pre-activation from the gradient ``g`` at its output
    ``h``, in place of ``g`` (tanh: ``g (1 - h^2)``; relu: ``g`` where ``h > 0``)."""
    if act == "tanh":
        return torch.ops.aten.tanh_backward.grad_input(g, h, grad_input=g)
    return torch.ops.aten.threshold_backward.grad_input(g, h, 0.0, grad_input=g)


def forward_pass(layers: list[Layer], x: torch.Tensor, act: str,
                 out: list[torch.Tensor] | None = None
                 ) -> tuple[list[torch.Tensor], torch.Tensor]:
    """A batched MLP on ``x: [M, in, B]`` (:func:`hidden_layer` layers, a linear output layer;
    unpadded biases), into the buffers ``out`` (one per layer) if given; returns every layer's
    input and the output."""
    buffers = out if out is not None else [None] * len(layers)
    xs = [x]
    for layer, buffer in zip(layers[:-1], buffers, strict=False):
        xs.append(hidden_layer(xs[-1], layer, act, buffer))
    w, b = layers[-1]
    return xs, torch.baddbmm(b, w, xs[-1], out=buffers[-1])


def backward_pass(layers: list[Layer], xs: list[torch.Tensor], g: torch.Tensor, act: str,
                  scratch: tuple[torch.Tensor, torch.Tensor] | None = None
                  ) -> list[torch.Tensor]:
    """Gradients of every layer of :func:`forward_pass` from the gradient ``g`` of its output:
    weight ``[M, out, in]``, bias ``[M, out, 1]`` of each layer in turn. No gradient is
    taken at the input (the states). The gradients at the hidden layers go into the two
    ``[M, hidden, B]`` buffers ``scratch`` in turn, if given."""
    grads: list[torch.Tensor] = []
    for k in reversed(range(len(layers))):
        x = xs[k]
        grads[:0] = [torch.bmm(g, x.transpose(1, 2)), g.sum(-1, keepdim=True)]
        if k:
            buffer = None if scratch is None else scratch[k % 2]
            g = _hidden_layer_backward(torch.bmm(layers[k][0].transpose(1, 2), g, out=buffer),
                                       x, act)
    return grads


def fused_adam_step(opt: torch.optim.Optimizer) -> None:
    """``opt.step()`` of a one-group fused Adam as a call of torch's fused kernel: the same
    arithmetic on the same state tensors (a test compares them bit for bit), without
    ``Optimizer.step``'s hooks and bookkeeping (a third of a millisecond per update of three
    optimisers) and the functional ``adam``'s grouping of the tensors (another 60 us)."""
    group = opt.param_groups[0]
    params = group["params"]
    if not opt.state:  # the first step creates the state (moments and step counts)
        opt.step()
        return
    states = [opt.state[p] for p in params]
    steps = [s["step"] for s in states]
    torch._foreach_add_(steps, 1.0)
    beta1, beta2 = group["betas"]
    torch._fused_adam_(params, [p.grad for p in params], [s["exp_avg"] for s in states],
                       [s["exp_avg_sq"] for s in states], [], steps, lr=group["lr"],
                       beta1=beta1, beta2=beta2, weight_decay=group["weight_decay"],
                       eps=group["eps"], amsgrad=False, maximize=False)
