"""Discrete Soft Actor-Critic for N agents at once, as one batched model.

Reads top to bottom like cleanrl's ``sac_atari.py``: the config, the replay buffer, then the
algorithm, :class:`DiscreteSAC` (its networks, acting, the training loop, and the update with
``# CRITIC training``, ``# ACTOR training`` and ``# TEMPERATURE training``); last, the buffers
that the fast update reuses. It is not a script: nothing runs at import, and :class:`DiscreteSAC`
is called by the protocol.

Batched model. Every layer holds the weights of all N agents (:mod:`simstudy.networks`); the
loss is the *sum* of the agents' own mean losses, so each agent's gradient is exactly its own and
Adam (element-wise) updates each agent as if it were alone. With one random generator per agent
(initialisation and replay sampling), N agents trained together are bit-identical in float64 to
the same agents trained one at a time (``tests/simstudy/test_sac.py``). The update's gradients are
written out by hand, so that one stacked forward pass serves every loss and the backward passes
cover only what needs a gradient; :func:`simstudy.sac_reference.reference_update` is the same
update with autograd, as cleanrl writes it, and the tests hold the two together. In the update,
tanh is evaluated as ``2 sigmoid(2z) - 1`` (:func:`~simstudy.networks.hidden_layer`, within
1.8e-7 of ``torch.tanh`` in float32), three times as fast on the AMD EPYC machine; acting and the
saved policies use ``tanh`` itself. Sessions can be sharded over processes
(:mod:`simstudy.sharding`).

The original code (StavrouNi/hrc_study_tsitosetal, ``scripts/sac_discrete_agent.py``):

* actor 4-32-32-3 with softmax; twin *dueling* critics (``Q = V + A - mean(A)``) and their
  targets, Polyak ``tau = 0.005`` after every update; Xavier-uniform weights, biases 0.01;
* Adam with ``eps = 1e-4``; lr 3e-4 (actor, critics), 0.002 for the temperature (hard-coded;
  Table 5.1 of the thesis says 1e-3); ``log_alpha`` starts at 0;
* target ``y = r + gamma (1 - d) sum_a pi(a|s') [min Q_targ(s', a) - alpha log pi(a|s')]``;
* all three losses from the same pre-update parameters, then stepped in turn (``"joint"``).
  The original's policy loss backpropagates into critic weights already stepped in place, which
  fails on torch >= 1.5; detaching Q in the policy loss gives the identical actor gradient.
  ``"sequential"`` is cleanrl's order (critics first, actor on the updated critics).
* uniform replay with replacement.

Learning from demonstrations (thesis 5.2.2) is per agent: each agent may hold a demonstration
buffer beside its own, and a session's mini-batches take ``int(B p)`` demonstration and
``int(B (1 - p))`` own transitions for the agent's demonstration share ``p`` (so a batch may hold
one transition fewer than ``B``: every loss is a weighted mean over the rows each agent really
drew, and padding rows weigh zero). DQfD's extra losses (Hester et al. 2018: large-margin
classification on demonstration rows, n-step TD, L2 on the critics) are per-agent weights, all 0
by default as in the thesis. The target entropy may differ between agents too.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
import torch

from simstudy.networks import (
    PAD_ENTRIES,
    Layer,
    StackedMLP,
    backward_pass,
    draw_actions,
    forward_pass,
    fused_adam_step,
    mlp,
)
from simstudy.policy import Policy
from simstudy.sharding import (
    StackedOptimisers,
    StackedTensors,
    absorb_shard_state,
    load_shard_state,
    run_shards,
    shard_bounds,
    shard_state,
    whole_state,
)

__all__ = ["DQfDLosses", "DiscreteSAC", "ReplayBuffer", "SACConfig", "SessionStats"]

Activation = Literal["relu", "tanh"]
UpdateOrder = Literal["joint", "sequential"]


@dataclass(frozen=True)
class SACConfig:
    """Hyperparameters of discrete SAC (defaults: thesis Table 5.1 and the original code)."""

    obs_dim: int = 4
    """state size: EE x, y, vx, vy"""
    n_actions: int = 3
    """agent actions: 0, +a, -a"""
    hidden: int = 32
    """units of each of the two hidden layers"""
    activation: Activation = "tanh"
    """hidden activation (main study: tanh; Tsitos and the follow-up: relu)"""
    dueling: bool = True
    """dueling critic heads, as the original code"""
    gamma: float = 0.99
    """discount factor"""
    tau: float = 0.005
    """Polyak coefficient for the target critics, applied after every update"""
    batch_size: int = 256
    """transitions per update, sampled uniformly with replacement"""
    buffer_size: int = 1_000_000
    """replay capacity per agent (the oldest transitions are overwritten beyond it)"""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor"""
    critic_lr: float = 3e-4
    """Adam learning rate of the twin critics"""
    alpha_lr: float = 0.002
    """Adam learning rate of log(alpha) (the original's hard-coded value)"""
    adam_eps: float = 1e-4
    """Adam epsilon of all optimisers"""
    target_entropy: float | None = None
    """target policy entropy in nats; ``None``: ``target_entropy_ratio * ln(n_actions)``"""
    target_entropy_ratio: float = 0.98
    """target entropy as a fraction of ln(n_actions) (main study 0.98; follow-up: 0.4 nats)"""
    update_order: UpdateOrder = "joint"
    """``"joint"``: all losses from pre-update parameters (original); ``"sequential"``: cleanrl"""
    dtype: Literal["float32", "float64"] = "float32"
    """floating-point type of the networks"""

    @property
    def entropy_target(self) -> float:
        if self.target_entropy is not None:
            return float(self.target_entropy)
        return self.target_entropy_ratio * math.log(self.n_actions)


@dataclass(frozen=True)
class DQfDLosses:
    """DQfD's extra losses (Hester et al. 2018), as weights per agent (0: off, the thesis).

    Attributes
    ----------
    margin_weight
        Weight ``lambda_2`` of the large-margin loss ``max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)``
        on demonstration rows (both twin critics).
    nstep_weight
        Weight ``lambda_1`` of the n-step soft TD loss (both twin critics, all rows).
    l2_weight
        Weight ``lambda_3`` of the squared L2 norm of the agent's critic weights.
    margin
        The margin ``l(a_E, a)`` for ``a != a_E`` (0.8 in DQfD).
    nstep
        ``n`` of the n-step return (10 in DQfD); returns stop at the end of a game.
    """

    margin_weight: np.ndarray
    nstep_weight: np.ndarray
    l2_weight: np.ndarray
    margin: float = 0.8
    nstep: int = 10

    @property
    def active(self) -> tuple[bool, bool, bool]:
        return (bool(np.any(self.margin_weight)), bool(np.any(self.nstep_weight)),
                bool(np.any(self.l2_weight)))


@dataclass(frozen=True)
class SessionStats:
    """Means over the last 100 updates of an offline session, one value per agent."""

    updates: int
    critic_loss: np.ndarray
    actor_loss: np.ndarray
    alpha: np.ndarray
    entropy: np.ndarray


# ------------------------------------------------------------------ replay buffer
class ReplayBuffer:
    """Per-agent uniform replay of (s, a, r, s', done), stored as NumPy arrays ``[N, M, ...]``.

    Rows are kept in the order they were played; ``end`` marks the last transition of a game
    (won or timed out), which n-step returns need.
    """

    def __init__(self, n_agents: int, obs_dim: int, capacity: int) -> None:
        self.n = n_agents
        self.obs_dim = obs_dim
        self.capacity = capacity
        self.sizes = np.zeros(n_agents, np.int64)
        self.cursor = np.zeros(n_agents, np.int64)
        self._alloc(256)

    _ARRAYS: tuple[str, ...] = ("obs", "next_obs", "action", "reward", "done", "end")
    obs: np.ndarray
    next_obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    end: np.ndarray

    def _alloc(self, m: int) -> None:
        """Room for ``m`` rows per agent in every array of ``_ARRAYS`` (states ``[N, m, d]``,
        actions int64, everything else float64), keeping the rows already stored."""
        n, d = self.n, self.obs_dim
        for name in self._ARRAYS:
            shape = (n, m, d) if name in ("obs", "next_obs") else (n, m)
            new = np.zeros(shape, np.int64 if name == "action" else np.float64)
            old = getattr(self, name, None)
            if old is not None:
                new[:, : old.shape[1]] = old
            setattr(self, name, new)

    def add(self, agents: np.ndarray, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            next_obs: np.ndarray, done: np.ndarray, end: np.ndarray | None = None) -> None:
        """Store one transition for each of ``agents``; ``end``: the game ended with it
        (default: ``done``)."""
        pos = self.cursor[agents]
        self._store(agents, pos, obs, action, reward, next_obs, done,
                    done if end is None else end)
        self.sizes[agents] = np.minimum(self.sizes[agents] + 1, self.capacity)
        self.cursor[agents] = (pos + 1) % self.capacity

    def extend(self, agent: int, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
               next_obs: np.ndarray, done: np.ndarray, end: np.ndarray) -> None:
        """Store ``k`` transitions of one agent in play order (what ``k`` calls of :meth:`add`
        store), e.g. the expert's demonstrations."""
        k = len(action)
        if k > self.capacity:
            raise ValueError(f"{k} transitions do not fit a buffer of {self.capacity}")
        pos = (self.cursor[agent] + np.arange(k)) % self.capacity
        self._store(agent, pos, obs, action, reward, next_obs, done, end)
        self.sizes[agent] = min(int(self.sizes[agent]) + k, self.capacity)
        self.cursor[agent] = (int(self.cursor[agent]) + k) % self.capacity

    def _store(self, agents: np.ndarray | int, pos: np.ndarray, obs: np.ndarray,
               action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray, done: np.ndarray,
               end: np.ndarray) -> None:
        """Write transitions at the rows ``pos`` of ``agents`` (growing the arrays first if
        needed)."""
        need = int(pos.max()) + 1 if pos.size else 0
        if need > self.obs.shape[1]:
            self._alloc(min(self.capacity, max(need, 2 * self.obs.shape[1])))
        self.obs[agents, pos] = obs
        self.action[agents, pos] = action
        self.reward[agents, pos] = reward
        self.next_obs[agents, pos] = next_obs
        self.done[agents, pos] = done
        self.end[agents, pos] = end

    def packed(self, dtype: torch.dtype, gamma: float = 0.99, nstep: int = 0,
               demo: bool = False) -> torch.Tensor:
        """All transitions as one tensor ``[N, M, width]``: s, a, r, s', done, a demonstration
        flag (``demo``), and with ``nstep > 0`` the n-step return, its end state, whether that
        ended the game, and ``gamma`` to the number of rewards summed."""
        m = int(self.sizes.max())
        parts = [self.obs[:, :m], self.action[:, :m, None], self.reward[:, :m, None],
                 self.next_obs[:, :m], self.done[:, :m, None],
                 np.full((self.n, m, 1), 1.0 if demo else 0.0)]
        if nstep > 0:
            parts += self._nstep(m, gamma, nstep)
        return torch.as_tensor(np.concatenate(parts, axis=2), dtype=dtype)

    def _nstep(self, m: int, gamma: float, nstep: int) -> list[np.ndarray]:
        if np.any((self.sizes == self.capacity) & (self.cursor != 0)):
            raise ValueError("n-step returns need the replay buffer in play order; it has "
                             "wrapped around (raise buffer_size)")
        t = np.arange(m)
        ret = np.zeros((self.n, m))
        end_obs = self.next_obs[:, :m].copy()
        end_done = self.done[:, :m].copy()
        discount = np.ones((self.n, m))
        alive = np.ones((self.n, m), bool)
        for k in range(nstep):
            src = t + k
            inside = (src[None, :] < self.sizes[:, None]) & alive
            src = np.minimum(src, m - 1)
            r = np.take_along_axis(self.reward[:, :m], np.broadcast_to(src, (self.n, m)), 1)
            ret += np.where(inside, gamma ** k * r, 0.0)
            rows = np.broadcast_to(src, (self.n, m))
            end_obs = np.where(inside[..., None],
                               np.take_along_axis(self.next_obs[:, :m], rows[..., None], 1),
                               end_obs)
            end_done = np.where(inside, np.take_along_axis(self.done[:, :m], rows, 1), end_done)
            discount = np.where(inside, gamma ** (k + 1), discount)
            alive = inside & (np.take_along_axis(self.end[:, :m], rows, 1) == 0)
        return [ret[..., None], end_obs, end_done[..., None], discount[..., None]]

    def state(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k).copy() for k in (*self._ARRAYS, "sizes", "cursor")}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        for k, v in state.items():
            setattr(self, k, np.array(v))


# ------------------------------------------------------------------ the algorithm
AUTO_SHARD_MIN_UPDATES = 2_000
"""``processes="auto"`` trains a session of fewer updates in one process (a worker process
takes about 2 s to start; the thesis's sessions have 14,000 updates)."""

_GROUP_BYTES = 3_300_000
"""largest stacked activation (critics and targets, one layer) of one group of agents, bytes"""


@dataclass(frozen=True)
class _Session:
    """The data of one offline session of :meth:`DiscreteSAC.train` (or of a shard of it)."""

    data: torch.Tensor
    """every agent's packed rows ``[N, M + D, width]``: its own, then its demonstrations"""
    m_own: int
    """where the demonstration rows start"""
    sizes: np.ndarray
    """transitions of each agent's own"""
    demo_sizes: np.ndarray
    """demonstrations of each agent"""
    share: np.ndarray
    """each agent's demonstration share"""
    updates: int
    """gradient updates of the session"""
    chunk: int
    """updates whose replay indices are drawn at a time"""


def _interleave_twins(rngs: list[np.random.Generator]) -> list[np.random.Generator]:
    """Generators for the stacked twin critics: critic 1 of every agent, then critic 2.

    Two children are spawned from each agent's generator, so that the draws of an agent do not
    depend on how many agents are stacked.
    """
    first, second = [], []
    for r in rngs:
        c1, c2 = r.spawn(2)
        first.append(c1)
        second.append(c2)
    return first + second


class DiscreteSAC:
    """N discrete-SAC agents trained as one batched model.

    Parameters
    ----------
    n_agents
        Number of agents N.
    config
        Hyperparameters shared by all agents.
    rngs
        One generator per agent: initial weights and replay sampling are drawn from it, which is
        what makes batched and separate training identical.
    target_entropy
        Target entropy of each agent (nats); default: ``config.entropy_target`` for all.
    device
        Where the networks live and train (``"cpu"``, ``"cuda"``); replay buffers stay in
        NumPy and every array handed out is a NumPy array, so callers do not see the device.
        On a GPU the results agree with the CPU's within float tolerance, not bit for bit.
    processes
        Processes that :meth:`train` shards the agents over, one torch thread each
        (:mod:`simstudy.sharding`): the same bits as one process, about P times as fast on P
        idle cores. ``"auto"``: the usable cores, at most one per agent. One process wherever
        child processes cannot be started (a daemonic process such as a dask worker) or the
        model is not on the CPU.

    Notes
    -----
    An update computes the gradients group by group, each group a batched model of at most
    :data:`_GROUP_BYTES` of activations per layer (24 agents at the default sizes in float32;
    one group on a GPU):
    on the reference machine (2 MB L2 per core) one group of 96 agents took 63-82 ms per
    update, four groups of 24 32-50 ms and eight of 12 35-45 ms, while at 24 agents one group
    was a little faster than two of 12 (one thread, interleaved runs under the same load).
    The optimiser steps then update all agents at once. Since every group is a batched model
    of its own agents, the results are the same bits for any grouping and any number of
    processes, provided torch runs one thread per kernel (``torch.set_num_threads(1)``): with
    more, the kernels themselves may split a sum differently and change the last bits
    (``benchmarks/results/training_threads.txt``).
    """

    def __init__(self, n_agents: int, config: SACConfig,
                 rngs: list[np.random.Generator],
                 target_entropy: np.ndarray | None = None,
                 device: torch.device | str = "cpu",
                 processes: int | Literal["auto"] = 1) -> None:
        if len(rngs) != n_agents:
            raise ValueError(f"need one generator per agent: {n_agents} agents, {len(rngs)} rngs")
        self.n = n_agents
        self.cfg = config
        self.rngs = rngs
        entropy = (np.full(n_agents, config.entropy_target) if target_entropy is None
                   else np.asarray(target_entropy, float))
        if entropy.shape != (n_agents,):
            raise ValueError(f"need one target entropy per agent, got shape {entropy.shape}")
        self.losses = DQfDLosses(np.zeros(n_agents), np.zeros(n_agents), np.zeros(n_agents))
        self.dtype = torch.float64 if config.dtype == "float64" else torch.float32
        self.device = torch.device(device)
        if processes != "auto" and (isinstance(processes, bool) or not isinstance(processes, int)
                                    or processes < 1):
            raise ValueError(f"processes must be a whole number >= 1 or 'auto', got "
                             f"{processes!r}")
        self.processes = processes
        """processes that :meth:`train` shards the agents over (:mod:`simstudy.sharding`)"""
        per_agent = (4 * (config.hidden + 1) * config.batch_size
                     * torch.finfo(self.dtype).bits // 8)  # critics + targets, one layer
        # the groups keep a CPU core's caches warm; on a GPU they would only multiply the
        # kernel launches (benchmarks/results/gpu_projection.md), so it runs one group
        groups = math.ceil(n_agents * per_agent / _GROUP_BYTES) if self.device.type == "cpu" \
            else 1
        bounds = np.linspace(0, n_agents, min(groups, n_agents) + 1).round().astype(int)
        self._parts = [(int(lo), int(hi)) for lo, hi in itertools.pairwise(bounds)]
        """the agent groups ``(lo, hi)``, each computed as one batched model"""
        h, o, a = config.hidden, config.obs_dim, config.n_actions
        self.act_fn = torch.relu if config.activation == "relu" else torch.tanh
        eye = torch.eye(a, dtype=self.dtype, device=self.device)
        # the update's lookup table by action: its one-hot and, with dueling heads, the
        # derivative of the head's outputs (advantages, then value) by Q(s, a)
        self._action_codes = torch.cat([eye, eye - 1.0 / a, eye.new_ones(1, a)]
                                       if config.dueling else [eye])
        self._workspaces: dict[tuple[int, int, int, int], _Workspace] = {}
        # actor: o-h-h-a; critics: shared o-h-h, advantage head h-a, value head h-1 (dueling)
        self.actor = StackedMLP([(o, h), (h, h), (h, a)], rngs, self.dtype, self.device)
        critic_sizes = [(o, h), (h, h), (h, a)] + ([(h, 1)] if config.dueling else [])
        # twin critics stacked on the agent axis: rows 0..N-1 critic 1, N..2N-1 critic 2
        self.critic = StackedMLP(critic_sizes, _interleave_twins(rngs), self.dtype, self.device)
        self.target = StackedMLP(critic_sizes, [np.random.default_rng(0)] * (2 * n_agents),
                             self.dtype, self.device)
        with torch.no_grad():
            for t, s in zip(self.target.parameters(), self.critic.parameters(), strict=True):
                t.requires_grad_(False)
                t.copy_(s)
        # log(alpha) of agent i is ``_alpha_param[i, 0]``; the row is padded to PAD_ENTRIES entries
        # for the reason the biases are (a lone [N] vector puts some agents in the fused Adam
        # kernel's vector body and others in its scalar tail, which differ in the last bit)
        self._alpha_param = torch.zeros((n_agents, PAD_ENTRIES), dtype=self.dtype,
                                        device=self.device, requires_grad=True)
        eps = config.adam_eps
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, eps=eps,
                                          fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr,
                                           eps=eps, fused=True)
        self.alpha_opt = torch.optim.Adam([self._alpha_param], lr=config.alpha_lr, eps=eps,
                                          fused=True)
        self.target_entropy = torch.tensor(entropy, dtype=self.dtype, device=self.device)
        self.buffer = ReplayBuffer(n_agents, config.obs_dim, config.buffer_size)
        self.demos = ReplayBuffer(n_agents, config.obs_dim, config.buffer_size)
        """demonstration transitions of each agent (empty without LfD)"""

    @property
    def log_alpha(self) -> torch.Tensor:
        """log(alpha) of every agent, ``[N]`` (a view of the trained, padded parameter)."""
        return self._alpha_param[:, 0]

    # ------------------------------------------------------------------ forward passes
    def _policy(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logp = torch.log_softmax(mlp(self.actor.layers, obs, self.act_fn), 1)
        return logp.exp(), logp

    def probabilities(self, obs: np.ndarray) -> np.ndarray:
        """Action probabilities of every agent for its own state, ``obs: [N, obs_dim]``."""
        with torch.no_grad():
            p, _ = self._policy(torch.as_tensor(obs, dtype=self.dtype,
                                                device=self.device)[:, :, None])
        return p[:, :, 0].to(torch.float64).cpu().numpy()

    def sample_actions(self, obs: np.ndarray, agents: np.ndarray,
                       rngs: list[np.random.Generator]) -> np.ndarray:
        """Sample actions from the stochastic policy for ``agents`` (test games included)."""
        full = np.zeros((self.n, self.cfg.obs_dim))
        full[agents] = obs
        return draw_actions(self.probabilities(full)[agents], [rngs[i] for i in agents])

    def networks(self, agent: int) -> dict[str, np.ndarray]:
        """Agent ``agent``'s networks and temperature as arrays (actor, both twin critics,
        their targets, log alpha), in the model's dtype: what :meth:`set_networks` takes."""
        out: dict[str, np.ndarray] = {}
        for name in ("actor", "critic", "target"):
            rows = [agent] if name == "actor" else [agent, self.n + agent]
            for k, t in enumerate(getattr(self, name).parameters()):
                out[f"{name}.{k}"] = t.detach()[rows].cpu().numpy().copy()
        out["log_alpha"] = self.log_alpha.detach()[[agent]].cpu().numpy().copy()
        return out

    def set_networks(self, agent: int, arrays: dict[str, np.ndarray]) -> None:
        """Give ``agent`` the networks of :meth:`networks` (of this or another model); its
        optimiser state stays fresh, as when the original code loaded a saved model into a new
        agent."""
        with torch.no_grad():
            for name in ("actor", "critic", "target"):
                rows = [agent] if name == "actor" else [agent, self.n + agent]
                for k, t in enumerate(getattr(self, name).parameters()):
                    t[rows] = torch.as_tensor(arrays[f"{name}.{k}"], dtype=self.dtype,
                                              device=self.device)
            self._alpha_param[[agent], 0] = torch.as_tensor(
                arrays["log_alpha"], dtype=self.dtype, device=self.device)

    def policy(self, agent: int, **meta: Any) -> Policy:
        """Agent ``agent``'s actor as a :class:`~simstudy.policy.Policy` (float64 copy)."""
        layers = tuple((w.detach()[agent].to(torch.float64).cpu().numpy().copy(),
                        b.detach()[agent, : w.shape[1], 0].to(torch.float64).cpu().numpy()
                        .copy())
                       for w, b in self.actor.layers)
        return Policy(layers, self.cfg.activation, dict(meta))

    # ------------------------------------------------------------------ training
    def train(self, updates: int, chunk: int = 500,
              on_chunk: Callable[[int, int], None] | None = None,
              demo_share: np.ndarray | None = None,
              processes: int | Literal["auto"] | None = None) -> SessionStats:
        """Run ``updates`` gradient updates of every agent on its own replay buffer.

        ``demo_share`` (one value per agent, default 0) is the share ``p`` of the agent's
        mini-batch drawn from its demonstration buffer: ``int(B p)`` demonstration and
        ``int(B (1 - p))`` own transitions. Replay indices are drawn ``chunk`` updates at a
        time; ``on_chunk(done, updates)`` is called after each chunk (for progress displays).
        ``processes`` overrides the model's :attr:`processes` for this session.
        """
        share = np.zeros(self.n) if demo_share is None else np.asarray(demo_share, float)
        if share.shape != (self.n,) or np.any((share < 0) | (share > 1)):
            raise ValueError(f"demo_share needs one value in [0, 1] per agent, got {share}")
        if updates <= 0:
            z = np.zeros(self.n)
            return SessionStats(0, z, z, np.exp(self.log_alpha.detach().cpu().numpy()), z)
        bs = self.cfg.batch_size
        n_demo = (bs * share).astype(np.int64)
        n_own = (bs * (1.0 - share)).astype(np.int64)
        sizes, demo_sizes = self.buffer.sizes, self.demos.sizes
        for i in range(self.n):
            if n_own[i] and sizes[i] == 0:
                raise ValueError(f"agent {i} has no transitions of its own to train on")
            if n_demo[i] and demo_sizes[i] == 0:
                raise ValueError(f"agent {i} has a demonstration share but no demonstrations")
        nstep = self.losses.nstep if self.losses.active[1] else 0
        own = self.buffer.packed(self.dtype, self.cfg.gamma, nstep, demo=False)
        demo = self.demos.packed(self.dtype, self.cfg.gamma, nstep, demo=True)
        # [N, M + D, width]: own rows, then demonstrations
        session = _Session(torch.cat([own, demo], 1), own.shape[1], sizes.copy(),
                                  demo_sizes.copy(), share, updates, chunk)
        wanted = self.processes if processes is None else processes
        if wanted == "auto" and updates < AUTO_SHARD_MIN_UPDATES:
            wanted = 1  # starting the worker processes would cost more than it saves
        bounds = shard_bounds(self.n, wanted, self.device)
        if len(bounds) == 1:
            sums = self._run_session(session, on_chunk)
        else:
            sums = self._train_sharded(bounds, session, on_chunk)
        mean = (sums / min(updates, 100)).cpu().numpy()
        return SessionStats(updates, mean[0], mean[1], mean[2], mean[3])

    def _run_session(self, session: _Session,
                    on_chunk: Callable[[int, int], None] | None = None) -> torch.Tensor:
        """The updates of a session (:meth:`train`) for all agents of this model, in this
        process; returns the sums of their ``[4, N]`` statistics over the last 100 updates."""
        bs, updates, chunk = self.cfg.batch_size, session.updates, session.chunk
        n_demo = (bs * session.share).astype(np.int64)
        n_own = (bs * (1.0 - session.share)).astype(np.int64)
        sizes, demo_sizes, m_own = session.sizes, session.demo_sizes, session.m_own
        data = session.data.to(self.device)
        n, m_all, width = data.shape
        rows = data.reshape(n * m_all, width)  # agent i's rows are i*m_all .. i*m_all + m_all-1
        first_row = np.arange(n)[:, None] * m_all
        # each agent's rows count by 1 / (rows it drew); padding rows (beyond them) weigh 0
        drawn = n_demo + n_own
        weight = torch.zeros(n, bs, dtype=self.dtype, device=self.device)
        for i in range(n):
            weight[i, : drawn[i]] = 1.0 / float(drawn[i])
        sums = torch.zeros(4, n, dtype=torch.float64, device=self.device)
        logged = min(updates, 100)  # the session's statistics: means over its last 100 updates
        picked = rows.new_empty(n * bs, width)  # each update's rows, then as [N, width, B]
        batch = rows.new_empty(n, width, bs)
        done_updates = 0
        while done_updates < updates:
            k = min(chunk, updates - done_updates)
            idx = np.zeros((k, n, bs), np.int64)
            for i, r in enumerate(self.rngs):
                if n_own[i]:
                    idx[:, i, : n_own[i]] = r.integers(0, int(sizes[i]), size=(k, n_own[i]))
                if n_demo[i]:
                    idx[:, i, n_own[i] : drawn[i]] = m_own + r.integers(
                        0, int(demo_sizes[i]), size=(k, n_demo[i]))
            flat_idx = torch.from_numpy((idx + first_row).reshape(k, n * bs)).to(self.device)
            for j in range(k):
                torch.index_select(rows, 0, flat_idx[j], out=picked)
                batch.copy_(picked.view(n, bs, width).transpose(1, 2))
                stats = self._update(batch, weight)
                if done_updates + j >= updates - logged:
                    sums += stats
            done_updates += k
            if on_chunk is not None:
                on_chunk(done_updates, updates)
        return sums

    def _soft_value(self, p: torch.Tensor, logp: torch.Tensor, q_targ: torch.Tensor,
                    alpha: torch.Tensor) -> torch.Tensor:
        """``sum_a pi(a|s') [min Q_targ(s', a) - alpha log pi(a|s')]``, ``[N, B]``, from the
        policy at s' and the target twins' ``[2N, A, B]`` values there."""
        n = q_targ.shape[0] // 2
        min_q = torch.min(q_targ[:n], q_targ[n:])
        return (p * (min_q - alpha * logp)).sum(1)

    @torch.no_grad()
    def _update(self, b: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """One update of every agent on a batch ``b: [N, width, B]`` (the columns of
        :meth:`ReplayBuffer.packed`) whose rows weigh ``weight: [N, B]``; returns the agents'
        critic loss, actor loss, alpha and entropy ``[4, N]``.

        The gradients are written out by hand (:func:`~simstudy.networks.backward_pass`),
        which lets one forward pass serve every use: the actor runs once over the columns
        ``[s | s']``, and the twin critics on s and the target twins on s' (and the n-step end
        state) run as one stacked network of ``(2 + 2k) N`` rows; the backward passes then
        cover only the rows and columns that carry a gradient (critics on s, actor on s). The
        agents' groups (:attr:`_parts`) are computed one after another; the optimiser steps then
        update all agents at once.
        """
        if any(p.grad is None for p in self._all_parameters()):
            for p in self._all_parameters():  # biases: the padding rows keep a zero gradient
                p.grad = torch.zeros_like(p)
            self._workspaces.clear()  # they hold views of the gradients
        parts = [(lo, hi, b[lo:hi], weight[lo:hi]) for lo, hi in self._parts]
        if self.cfg.update_order == "joint":
            stats = [self._actor_part(self._critic_part(*part)) for part in parts]
            fused_adam_step(self.critic_opt)
        else:  # cleanrl: critics first, actor on the updated critics
            passes = [self._critic_part(*part) for part in parts]
            fused_adam_step(self.critic_opt)
            stats = [self._actor_part(c, self._new_q(c)) for c in passes]
        fused_adam_step(self.actor_opt)
        fused_adam_step(self.alpha_opt)
        # target critics follow by Polyak averaging after every update
        torch._foreach_lerp_(self.target.parameters(), self.critic.parameters(), self.cfg.tau)
        return torch.cat(stats, 1).to(torch.float64)

    @torch.no_grad()
    def _critic_part(self, lo: int, hi: int, b: torch.Tensor,
                     weight: torch.Tensor) -> _CriticPass:
        """Forward passes and the critic gradients of agents ``lo .. hi - 1`` (written into
        the critics' ``.grad``); returns what the actor's part needs."""
        cfg, n, act = self.cfg, hi - lo, self.cfg.activation
        d, a = cfg.obs_dim, cfg.n_actions
        bs = b.shape[2]
        obs, reward = b[:, :d], b[:, d + 1]
        next_obs, done, is_demo = b[:, d + 2 : 2 * d + 2], b[:, 2 * d + 2], b[:, 2 * d + 3]
        use_margin, use_nstep, use_l2 = self.losses.active
        alpha = self.log_alpha.detach()[lo:hi].exp()[:, None, None]  # [n, 1, 1]
        value_obs = [next_obs]
        if use_nstep:  # the n-step end state s_n (columns: ReplayBuffer.packed)
            value_obs.append(b[:, 2 * d + 5 : 3 * d + 5])
        ws = self._workspace(lo, hi, len(value_obs), bs)
        # the stacked weights and inputs, in one call: [s | s'] for the actor; [s; s; s'; s'
        # (; s_n; s_n)] for the critics and target twins
        torch._foreach_copy_(ws.destinations, [*ws.sources, obs, next_obs, obs, obs,
                                               *(v for v in value_obs for _ in range(2))])
        # (every layer's input is a buffer of the workspace: ws.actor_x, ws.critic_x)
        _, logits = forward_pass(ws.actor, ws.actor_in, act, ws.actor_out)
        logp_all = torch.log_softmax(logits, 1)
        p_all = logp_all.exp()
        _, out = forward_pass(ws.critic, ws.critic_in, act, ws.critic_out)
        q_all = self._dueling(out, ws.q)
        q = q_all[: 2 * n]  # the twin critics on s
        # rows of the action one-hot and of d loss / d (head output) per unit d loss / d Q(s, a)
        codes = self._action_codes[:, b[:, d].long()].transpose(0, 1).contiguous()
        onehot, head_grad = codes[:, :a], codes[:, a:] if cfg.dueling else codes
        # CRITIC training
        y = reward + cfg.gamma * (1.0 - done) * self._soft_value(
            p_all[:, :, bs : 2 * bs], logp_all[:, :, bs : 2 * bs], q_all[2 * n : 4 * n], alpha)
        # twin-stacked quantities as [2, n, ...] views, so that per-agent ones broadcast
        q_a = (q.view(2, n, a, bs) * onehot).sum(2)  # [2, n, B]
        td = q_a - y
        g_qa = 2.0 * weight * td  # d critic_loss / d q_a
        critic_loss = (td ** 2 * weight).sum(-1)  # [2, n]: critic 1's, critic 2's
        if use_nstep:
            loss_n, g_qa_n = self._nstep_loss(ws, b, q_a, q_all[4 * n :], weight, alpha, lo, hi)
            critic_loss = critic_loss + loss_n
            g_qa = g_qa + g_qa_n
        g_out = (g_qa[:, :, None] * head_grad).reshape(2 * n, -1, bs)
        if use_margin:
            loss_m, g_out_m = self._margin_loss(q, q_a, onehot, is_demo, weight, lo, hi)
            critic_loss = critic_loss + loss_m
            g_out = g_out + g_out_m
        grads = backward_pass(ws.critic_rows, ws.critic_x, g_out, act, ws.scratch["critic"])
        if cfg.dueling:  # the advantage head, then the value head
            grads = [*grads[:4], grads[4][:, :a], grads[5][:, :a], grads[4][:, a:],
                     grads[5][:, a:]]
        if use_l2:
            critic_loss = critic_loss + self._l2_loss(grads, lo, hi)
        if (lo, hi) != (0, self.n):  # critic 1's rows and critic 2's go to separate places
            grads = [piece for g in grads for piece in (g[:n], g[n:])]
        torch._foreach_copy_(ws.critic_grads, grads)
        return _CriticPass(lo, hi, ws, weight, alpha, q, p_all[:, :, :bs], logp_all[:, :, :bs],
                           critic_loss[0] + critic_loss[1])

    @torch.no_grad()
    def _new_q(self, critics: _CriticPass) -> torch.Tensor:
        """The twin critics' values on s after the critics' step (sequential order)."""
        ws, rows = critics.workspace, 2 * (critics.hi - critics.lo)
        torch._foreach_copy_(ws.destinations[: ws.critic_copies],
                             ws.sources[: ws.critic_copies])
        return self._dueling(forward_pass([(w[:rows], b[:rows]) for w, b in ws.critic],
                                          ws.critic_in[:rows], self.cfg.activation)[1])

    @torch.no_grad()
    def _actor_part(self, critics: _CriticPass, q: torch.Tensor | None = None) -> torch.Tensor:
        """Actor and temperature gradients of the agents of ``critics`` (written into
        ``.grad``), with Q (default: ``critics.q``) held fixed (the original's gradient);
        returns their ``[4, n]`` statistics."""
        lo, hi, weight, alpha = critics.lo, critics.hi, critics.weight, critics.alpha
        q = critics.q if q is None else q
        n = hi - lo
        # ACTOR training
        p, logp = critics.p, critics.logp
        f = alpha * logp - torch.min(q[:n], q[n:])
        pf = p * f
        pf_sum = pf.sum(1, keepdim=True)
        # d/dz of sum_a pi_a (alpha log pi_a - Q_a) through the softmax: pi (f - E_pi f)
        g_logits = weight[:, None] * (pf - p * pf_sum)
        ws = critics.workspace
        actor_grads = backward_pass(ws.actor, ws.actor_x, g_logits, self.cfg.activation,
                                    ws.scratch["actor"])
        entropy = (-(p * logp).sum(1) * weight).sum(-1)  # [n], mean over the drawn rows
        # TEMPERATURE training: d/d log_alpha of -log_alpha (H_target - H)
        torch._foreach_copy_(ws.actor_grads, [*actor_grads,
                                              (entropy - self.target_entropy[lo:hi])[:, None]])
        actor_loss = (pf_sum[:, 0] * weight).sum(-1)  # [n]
        return torch.stack([critics.critic_loss, actor_loss, alpha[:, 0, 0], entropy])

    # DQfD's extra critic losses (Hester et al. 2018), as terms of the twins' [2, n] losses
    def _nstep_loss(self, ws: _Workspace, b: torch.Tensor, q_a: torch.Tensor,
                    q_n_targ: torch.Tensor, weight: torch.Tensor, alpha: torch.Tensor, lo: int,
                    hi: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The n-step soft TD loss of agents ``lo .. hi - 1`` and its gradient by ``Q(s, a)``,
        from the target twins' values ``q_n_targ`` at the n-step end state."""
        d = self.cfg.obs_dim
        c = 2 * d + 4  # n-step return, its end state, whether it ended the game, gamma^k
        ret, end_obs = b[:, c], b[:, c + 1 : c + 1 + d]
        end_done, discount = b[:, c + 1 + d], b[:, c + 2 + d]
        # the actor's pass on s_n is a GEMM of its own: a float64 GEMM's columns can round
        # differently with the matrix's width (seen on AMD EPYC), and the agents without
        # n-step losses must compute what they compute alone
        logp_n = torch.log_softmax(forward_pass(ws.actor, end_obs, self.cfg.activation)[1], 1)
        y_n = ret + discount * (1.0 - end_done) * self._soft_value(
            logp_n.exp(), logp_n, q_n_targ, alpha)
        td_n = q_a - y_n
        lam = self._weights("nstep_weight")[lo:hi]
        return lam * (td_n ** 2 * weight).sum(-1), 2.0 * lam[:, None] * weight * td_n

    def _margin_loss(self, q: torch.Tensor, q_a: torch.Tensor, onehot: torch.Tensor,
                     is_demo: torch.Tensor, weight: torch.Tensor, lo: int,
                     hi: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The large-margin classification loss on the demonstration rows and its gradient by
        the critic head's output."""
        n, a, bs = hi - lo, self.cfg.n_actions, q.shape[2]
        demo_w = is_demo * (weight > 0)
        per_row = (self._weights("margin_weight")[lo:hi, None] * demo_w
                   / demo_w.sum(-1, keepdim=True).clamp(min=1.0))  # [n, B]
        q_m = q.view(2, n, a, bs) + (1.0 - onehot) * self.losses.margin
        best = q_m.amax(2, keepdim=True)
        loss = ((best[:, :, 0] - q_a) * per_row).sum(-1)
        ties = (q_m == best).to(q.dtype)  # amax's gradient is shared among equal maxima
        g_margin = per_row[:, None] * (ties / ties.sum(2, keepdim=True) - onehot)
        return loss, self._head_gradient(g_margin.reshape(2 * n, a, bs))

    def _l2_loss(self, grads: list[torch.Tensor], lo: int, hi: int) -> torch.Tensor:
        """The L2 loss of the critics' weights; adds its gradient to the weights' ``grads``."""
        n = hi - lo
        lam = self._weights("l2_weight")[lo:hi]
        weights = [_twins(w.detach(), lo, hi, self.n) for w, _ in self.critic.layers]
        sq = torch.stack([(w ** 2).sum((1, 2)) for w in weights]).sum(0)
        lam2 = 2.0 * lam.repeat(2)[:, None, None]
        for g, w in zip(grads[::2], weights, strict=True):
            g.add_(lam2 * w)
        return lam * sq.view(2, n)

    def _workspace(self, lo: int, hi: int, k: int, bs: int) -> _Workspace:
        """The :class:`_Workspace` of agents ``lo .. hi - 1`` with ``k`` target passes on
        batches of ``bs`` transitions (made on first use)."""
        key = (lo, hi, k, bs)
        if key not in self._workspaces:
            self._workspaces[key] = _Workspace.of(self, lo, hi, k, bs)
        return self._workspaces[key]

    def _dueling(self, out: torch.Tensor, into: torch.Tensor | None = None) -> torch.Tensor:
        """Q from the critic head's output (into ``into`` if given)."""
        a = self.cfg.n_actions
        if not self.cfg.dueling:
            return out
        adv = out[:, :a]
        return torch.add(out[:, a:], adv, out=into).sub_(adv.mean(1, keepdim=True))

    def _head_gradient(self, g_q: torch.Tensor) -> torch.Tensor:
        """d loss / d (critic head output) from ``g_q = d loss / d Q`` (dueling: the advantage
        rows, then the value row)."""
        if not self.cfg.dueling:  # Q = V + A - mean(A)
            return g_q
        return torch.cat([g_q - g_q.mean(1, keepdim=True), g_q.sum(1, keepdim=True)], 1)

    def _all_parameters(self) -> list[torch.Tensor]:
        return [*self.actor.parameters(), *self.critic.parameters(), self._alpha_param]

    def _weights(self, name: str) -> torch.Tensor:
        return torch.as_tensor(getattr(self.losses, name), dtype=self.dtype, device=self.device)

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> dict[str, Any]:
        """Everything needed to continue training bit for bit (tensors, optimisers, buffer), as
        copies: training on changes none of them."""
        return {
            "actor": [t.detach().clone() for t in self.actor.parameters()],
            "critic": [t.detach().clone() for t in self.critic.parameters()],
            "target": [t.detach().clone() for t in self.target.parameters()],
            "log_alpha": self.log_alpha.detach().clone(),
            "opt": [copy.deepcopy(o.state_dict())
                    for o in (self.actor_opt, self.critic_opt, self.alpha_opt)],
            "buffer": self.buffer.state(),
            "demos": self.demos.state(),
            "rngs": [r.bit_generator.state for r in self.rngs],
        }

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state` (copied: training on changes nothing of ``state``)."""
        with torch.no_grad():
            for name in ("actor", "critic", "target"):
                for t, v in zip(getattr(self, name).parameters(), state[name], strict=True):
                    t.copy_(v)
            self._alpha_param[:, 0] = state["log_alpha"]
        for o, s in zip((self.actor_opt, self.critic_opt, self.alpha_opt), state["opt"],
                        strict=True):
            o.load_state_dict(copy.deepcopy(s))  # torch keeps the moment tensors it is given
        self.buffer.load_state(state["buffer"])
        self.demos.load_state(state["demos"])
        for r, s in zip(self.rngs, state["rngs"], strict=True):
            r.bit_generator.state = s

    # ------------------------------------------------------------------ process shards
    def _train_sharded(self, bounds: list[tuple[int, int]], session: _Session,
                       on_chunk: Callable[[int, int], None] | None = None) -> torch.Tensor:
        """One session with the agents split into the shards ``bounds``: shard 0 in this
        process (which reports the progress), the others in worker processes
        (:func:`simstudy.sharding.run_shards`); returns the ``[4, N]`` statistic sums of
        :meth:`_run_session`."""
        tensors, optimisers, losses = self._trained_tensors(), self._optimisers(), self.losses
        payloads = [{**shard_state(tensors, optimisers, self.rngs, lo, hi), "config": self.cfg,
                     "target_entropy": self.target_entropy[lo:hi].cpu().numpy(),
                     "losses": replace(losses, margin_weight=losses.margin_weight[lo:hi],
                                       nstep_weight=losses.nstep_weight[lo:hi],
                                       l2_weight=losses.l2_weight[lo:hi]),
                     "rows": session.data[lo:hi].numpy(),
                     "session": (session.m_own, session.sizes[lo:hi], session.demo_sizes[lo:hi],
                                 session.share[lo:hi], session.updates, session.chunk)}
                    for lo, hi in bounds]
        results = run_shards(_train_shard, payloads, on_chunk)
        for (lo, hi), result in zip(bounds, results, strict=True):
            absorb_shard_state(tensors, optimisers, self.rngs, lo, hi, result)
        return torch.from_numpy(np.concatenate([r["sums"] for r in results], 1)).to(self.device)

    def _trained_tensors(self) -> StackedTensors:
        """Every tensor that training changes, network by network (actor, critics, targets,
        the padded log alpha), each with whether it is twin-stacked ``[2N, ...]``."""
        return [(self.actor.parameters(), False), (self.critic.parameters(), True),
                (self.target.parameters(), True), ([self._alpha_param], False)]

    def _optimisers(self) -> StackedOptimisers:
        return [(self.actor_opt, False), (self.critic_opt, True), (self.alpha_opt, False)]


def _train_shard(payload: dict[str, Any],
                 on_chunk: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Train one process shard as a model of its own agents (the worker processes' entry
    point); returns its :func:`~simstudy.sharding.whole_state` and statistic sums."""
    m = len(payload["rngs"])
    model = DiscreteSAC(m, payload["config"], [np.random.default_rng(0) for _ in range(m)],
                        payload["target_entropy"])
    model.losses = payload["losses"]
    load_shard_state(model._trained_tensors(), model._optimisers(), model.rngs, payload)
    session = _Session(torch.from_numpy(payload["rows"]), *payload["session"])
    sums = model._run_session(session, on_chunk)
    return {**whole_state(model._trained_tensors(), model._optimisers(), model.rngs),
            "sums": sums.numpy()}


# ------------------------------------------------------------------ the fast update's buffers
def _twins(t: torch.Tensor, lo: int, hi: int, n: int) -> torch.Tensor:
    """Rows of agents ``lo .. hi - 1`` of a twin-stacked ``[2N, ...]`` tensor: critic 1's,
    then critic 2's."""
    if (lo, hi) == (0, n):
        return t
    return torch.cat([t[lo:hi], t[n + lo : n + hi]])


def _grad_rows(params: list[torch.Tensor], widths: list[int], lo: int, hi: int, n: int,
               twins: bool) -> list[torch.Tensor]:
    """Where the gradients of agents ``lo .. hi - 1`` go: their rows of every parameter's
    ``.grad``, its first ``widths[i]`` entries on axis 1 (a padded bias's padding keeps a zero
    gradient); for twin-stacked ``[2N, ...]`` parameters critic 1's rows, then critic 2's
    (one block when the group is every agent)."""
    dst = []
    for p, width in zip(params, widths, strict=True):
        assert p.grad is not None
        grad = p.grad[:, :width]
        if not twins:
            dst.append(grad[lo:hi])
        elif (lo, hi) == (0, n):
            dst.append(grad)
        else:
            dst += [grad[lo:hi], grad[n + lo : n + hi]]
    return dst


@dataclass(frozen=True)
class _Workspace:
    """The tensors one agent group's update reuses from update to update: the stacked inputs
    and layers of its forward passes, and the copies that fill them (one
    ``torch._foreach_copy_`` per update instead of a ``torch.cat`` per tensor)."""

    actor: list[Layer]
    """the group's actor layers (views of the parameters)"""
    actor_in: torch.Tensor
    """``[n, d, 2B]``: the states s, then s'"""
    critic: list[Layer]
    """the stacked critic pass of ``(2 + 2k) n`` rows: the twin critics, then ``k`` times the
    target twins (on s', and the n-step end state); a dueling head is one layer of A + 1
    outputs (the advantages, then the value)"""
    critic_in: torch.Tensor
    """``[(2 + 2k) n, d, B]``: s for the critics, s' (and s_n) for the target twins"""
    destinations: list[torch.Tensor]
    """what the update's copy fills: the critics' rows of :attr:`critic`, the targets' rows,
    then :attr:`actor_in` (s, s') and :attr:`critic_in` (s, s, s', s' (, s_n, s_n))"""
    sources: list[torch.Tensor]
    """the weights copied into the first ``len(sources)`` destinations (views of the
    parameters); the states follow from each batch"""
    critic_copies: int
    """the first destinations and sources that are the critics' (not the targets')"""
    actor_out: list[torch.Tensor]
    """the outputs of the actor's layers on ``[s | s']``"""
    critic_out: list[torch.Tensor]
    """the outputs of the layers of the stacked critic pass"""
    q: torch.Tensor
    """``[(2 + 2k) n, A, B]``: Q of the stacked critic pass (its output with dueling heads)"""
    scratch: dict[str, tuple[torch.Tensor, torch.Tensor]]
    """the backward passes' gradients at the hidden layers (``"critic"``: ``[2n, h, B]``,
    ``"actor"``: ``[n, h, B]``)"""
    critic_rows: list[Layer]
    """the twin critics' rows of :attr:`critic` (the part with a gradient)"""
    critic_x: list[torch.Tensor]
    """the twin critics' rows of every layer's input in the stacked pass"""
    actor_x: list[torch.Tensor]
    """every actor layer's input on s (the part with a gradient)"""
    critic_grads: list[torch.Tensor]
    """where the group's critic gradients go: its rows of the critics' ``.grad`` (each
    bias's first fan-out entries; critic 1's rows, then critic 2's, unless the group is
    every agent)"""
    actor_grads: list[torch.Tensor]
    """where the group's actor and temperature gradients go: its rows of their ``.grad``"""

    @classmethod
    def of(cls, model: DiscreteSAC, lo: int, hi: int, k: int, bs: int) -> _Workspace:
        n, cfg = hi - lo, model.cfg
        h, d, a = cfg.hidden, cfg.obs_dim, cfg.n_actions
        rows = (2 + 2 * k) * n

        def new(*shape: int) -> torch.Tensor:
            return torch.empty(shape, dtype=model.dtype, device=model.device)

        outs = [(h, d), (h, h), (a + int(cfg.dueling), h)]
        critic = [(new(rows, o, i), new(rows, o, 1)) for o, i in outs]
        # (stacked layer, its output rows) of every parameter layer of a critic
        places = [(0, slice(None)), (1, slice(None)), (2, slice(0, a)), (2, slice(a, a + 1))]
        # (first row in a block of the stack, first parameter row, rows) of critic 1 and
        # critic 2 of the group: one piece when the group is every agent
        twins = ([(0, 0, 2 * n)] if (lo, hi) == (0, model.n) else
                 [(0, lo, n), (n, model.n + lo, n)])
        dst: list[torch.Tensor] = []
        src: list[torch.Tensor] = []
        for block, net in enumerate([model.critic] + [model.target] * k):
            for first, start, count in twins:
                to_rows = slice(2 * n * block + first, 2 * n * block + first + count)
                from_rows = slice(start, start + count)
                for (layer, out_rows), (w, b) in zip(places[: len(net.layers)], net.layers,
                                                     strict=True):
                    stacked_w, stacked_b = critic[layer]
                    dst += [stacked_w[to_rows, out_rows], stacked_b[to_rows, out_rows]]
                    src += [w.detach()[from_rows], b.detach()[from_rows, : w.shape[1]]]
            if block == 0:
                critic_copies = len(dst)
        actor_in = new(n, d, 2 * bs)
        critic_in = new(rows, d, bs)
        dst += [actor_in[:, :, :bs], actor_in[:, :, bs:]]
        dst += [critic_in[j * n : (j + 1) * n] for j in range(2 + 2 * k)]
        actor_out = [new(n, h, 2 * bs), new(n, h, 2 * bs), new(n, a, 2 * bs)]
        critic_out = [new(rows, h, bs), new(rows, h, bs), new(rows, outs[-1][0], bs)]
        # each parameter's gradient rows: as many as its layer's outputs
        widths = [w.shape[1] for w, _ in model.critic.layers for _ in range(2)]
        actor_widths = [w.shape[1] for w, _ in model.actor.layers for _ in range(2)]
        return cls([(w.detach()[lo:hi], b.detach()[lo:hi, : w.shape[1]])
                    for w, b in model.actor.layers], actor_in, critic, critic_in, dst, src,
                   critic_copies, actor_out, critic_out, new(rows, a, bs),
                   {"critic": (new(2 * n, h, bs), new(2 * n, h, bs)),
                    "actor": (new(n, h, bs), new(n, h, bs))},
                   [(w[: 2 * n], b[: 2 * n]) for w, b in critic],
                   [x[: 2 * n] for x in (critic_in, *critic_out[:-1])],
                   [x[:, :, :bs] for x in (actor_in, *actor_out[:-1])],
                   _grad_rows(model.critic.parameters(), widths, lo, hi, model.n, twins=True),
                   _grad_rows([*model.actor.parameters(), model._alpha_param],
                              [*actor_widths, 1], lo, hi, model.n, twins=False))


@dataclass(frozen=True, slots=True)
class _CriticPass:
    """What the critics' part of an update (:meth:`DiscreteSAC._critic_part`) of one group of
    agents hands to the actor's part (built once per group and update)."""

    lo: int
    hi: int
    """the group: agents ``lo .. hi - 1``"""
    workspace: _Workspace
    """the group's buffers, which hold the actor's layer inputs on s"""
    weight: torch.Tensor
    """``[n, B]``: the weight of each row of the batch (0 for padding rows)"""
    alpha: torch.Tensor
    """``[n, 1, 1]``: the temperature before the update"""
    q: torch.Tensor
    """``[2n, A, B]``: the twin critics on s before their step"""
    p: torch.Tensor
    """``[n, A, B]``: the policy on s"""
    logp: torch.Tensor
    """``[n, A, B]``: its logarithm"""
    critic_loss: torch.Tensor
    """``[n]``: the critic loss of each agent (both twins)"""
