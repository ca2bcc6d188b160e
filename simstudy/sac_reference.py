"""One update of :class:`~simstudy.sac.DiscreteSAC` with torch's autograd, as cleanrl writes it.

This is the reference for the hand-written gradients of the fast update
(``DiscreteSAC._update``), which computes the same losses with one stacked forward pass and
backward passes written out by hand; ``tests/simstudy/test_sac.py`` holds the two together
(gradients, parameters after the step and statistics, in float64, for both update orders, with
and without dueling heads and DQfD's losses). It reads like cleanrl's ``sac_atari.py``: the
soft Bellman target, ``# CRITIC training``, ``# ACTOR training``, ``# TEMPERATURE training``,
then the optimiser steps and the Polyak update of the target critics. Training does not use it:
it runs a forward pass per use (critics, targets, policy at s and s') where the fast update
runs one stacked pass.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from simstudy.networks import StackedMLP, mlp, q_values
from simstudy.sac import DiscreteSAC

__all__ = ["reference_update"]


def reference_update(model: DiscreteSAC, batch: torch.Tensor,
                     weight: torch.Tensor) -> torch.Tensor:
    """One update of every agent of ``model`` with autograd, in place.

    Parameters
    ----------
    model
        The agents; their networks, temperature and optimiser states are updated, and the
        gradients of the update are left in the parameters' ``.grad`` (the critics' from the
        critic loss, the actor's and the temperature's from theirs).
    batch
        ``[N, width, B]``: the columns of :meth:`~simstudy.sac.ReplayBuffer.packed` for B
        transitions of each agent (s, a, r, s', done, the demonstration flag, and the n-step
        columns when ``model.losses`` uses the n-step loss).
    weight
        ``[N, B]``: the weight of each row in the agent's means (0 for padding rows).

    Returns
    -------
    torch.Tensor
        ``[4, N]`` float64: each agent's critic loss (both twins), actor loss, temperature
        before the update and policy entropy, as ``DiscreteSAC._update`` returns them.
    """
    cfg = model.cfg
    obs = batch[:, : cfg.obs_dim]
    alpha = model.log_alpha.detach().exp()[:, None, None]  # [N, 1, 1]

    # CRITIC training
    critic_loss, (q1, q2) = _critic_loss(model, batch, weight, alpha)
    if cfg.update_order == "sequential":  # cleanrl: the actor sees the critics after their step
        model.critic_opt.zero_grad()
        critic_loss.sum().backward()
        model.critic_opt.step()
        with torch.no_grad():
            q1, q2 = _twin_q(model, model.critic, obs)

    # ACTOR training: Q held fixed (the original code's gradient)
    p, logp = _policy(model, obs)
    min_q = torch.min(q1, q2).detach()
    actor_loss = ((p * (alpha * logp - min_q)).sum(1) * weight).sum(-1)  # [N]
    entropy = (-(p * logp).sum(1) * weight).sum(-1)

    # TEMPERATURE training
    alpha_loss = -(model.log_alpha * (model.target_entropy - entropy.detach()))

    if cfg.update_order == "joint":  # the original code: every loss from the same parameters
        for opt in (model.critic_opt, model.actor_opt, model.alpha_opt):
            opt.zero_grad()
        (critic_loss.sum() + actor_loss.sum() + alpha_loss.sum()).backward()
        model.critic_opt.step()
    else:
        model.actor_opt.zero_grad()
        model.alpha_opt.zero_grad()
        (actor_loss.sum() + alpha_loss.sum()).backward()
    model.actor_opt.step()
    model.alpha_opt.step()
    # the target critics follow by Polyak averaging after every update
    with torch.no_grad():
        for target, critic in zip(model.target.parameters(), model.critic.parameters(),
                                  strict=True):
            target.lerp_(critic, cfg.tau)
    return torch.stack([critic_loss.detach(), actor_loss.detach(), alpha[:, 0, 0],
                        entropy.detach()]).to(torch.float64)


def _activation(model: DiscreteSAC) -> Callable[[torch.Tensor], torch.Tensor]:
    return torch.relu if model.cfg.activation == "relu" else torch.tanh


def _policy(model: DiscreteSAC, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``pi(.|x)`` and ``log pi(.|x)``, ``[N, A, B]``."""
    logp = torch.log_softmax(mlp(model.actor.layers, x, _activation(model)), 1)
    return logp.exp(), logp


def _twin_q(model: DiscreteSAC, net: StackedMLP,
            x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Q of the twin-stacked ``net`` (rows: critic 1 of every agent, then critic 2) at x."""
    q = q_values(net.layers, torch.cat([x, x]), _activation(model), model.cfg.dueling)
    return q[: model.n], q[model.n :]


@torch.no_grad()
def _soft_value(model: DiscreteSAC, x: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """``sum_a pi(a|x) [min Q_targ(x, a) - alpha log pi(a|x)]``, ``[N, B]``."""
    p, logp = _policy(model, x)
    q1_targ, q2_targ = _twin_q(model, model.target, x)
    return (p * (torch.min(q1_targ, q2_targ) - alpha * logp)).sum(1)


def _critic_loss(model: DiscreteSAC, batch: torch.Tensor, weight: torch.Tensor,
                 alpha: torch.Tensor) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
    """Each agent's critic loss ``[N]`` (both twins, with DQfD's terms where its weights are
    on) and the twins' Q at s."""
    cfg, losses, n, d = model.cfg, model.losses, model.n, model.cfg.obs_dim
    obs, action, reward = batch[:, :d], batch[:, d].long(), batch[:, d + 1]
    next_obs, done, is_demo = batch[:, d + 2 : 2 * d + 2], batch[:, 2 * d + 2], batch[:, 2 * d + 3]
    use_margin, use_nstep, use_l2 = losses.active

    def per_agent(weights: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(weights, dtype=model.dtype, device=model.device)

    y = reward + cfg.gamma * (1.0 - done) * _soft_value(model, next_obs, alpha)
    q1, q2 = _twin_q(model, model.critic, obs)
    q1_a, q2_a = q1.gather(1, action[:, None])[:, 0], q2.gather(1, action[:, None])[:, 0]
    loss = (((q1_a - y) ** 2 + (q2_a - y) ** 2) * weight).sum(-1)
    if use_nstep:  # DQfD's n-step soft TD loss
        c = 2 * d + 4
        ret, end_obs = batch[:, c], batch[:, c + 1 : c + 1 + d]
        end_done, discount = batch[:, c + 1 + d], batch[:, c + 2 + d]
        y_n = ret + discount * (1.0 - end_done) * _soft_value(model, end_obs, alpha)
        loss = loss + per_agent(losses.nstep_weight) * (
            ((q1_a - y_n) ** 2 + (q2_a - y_n) ** 2) * weight).sum(-1)
    if use_margin:  # DQfD's large-margin loss on the demonstration rows
        demo_w = is_demo * (weight > 0)
        margin = torch.full_like(q1, losses.margin).scatter_(1, action[:, None], 0.0)
        j_e = (q1 + margin).amax(1) - q1_a + (q2 + margin).amax(1) - q2_a
        loss = loss + per_agent(losses.margin_weight) * (
            (j_e * demo_w).sum(-1) / demo_w.sum(-1).clamp(min=1.0))
    if use_l2:  # DQfD's L2 loss on the critics' weights
        sq = torch.stack([(w ** 2).sum((1, 2)) for w, _ in model.critic.layers]).sum(0)
        loss = loss + per_agent(losses.l2_weight) * (sq[:n] + sq[n:])
    return loss, (q1, q2)
