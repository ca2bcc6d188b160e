"""Asymmetric multi-critic actor-critic with a GAIL discriminator (seed 001), for N agents at once.

The 2025 paper (J. National University of Defense Technology 47(4), doi 10.11887/j.issn.1001-
2486.24120032; only its English abstract and tables are legible) trains *one actor with several
critics*, gives the critics an *intrinsic reward from GAIL*, and learns in *two stages*:
imitation first, then reinforcement learning. Everything else is left open by the abstract; here
it is adapted to the discrete co-learning game, and every open choice is a field of
:class:`AMACConfig` with its default and the reason for it.

Reads top to bottom like ``simstudy/sac.py`` (cleanrl's ``sac_atari.py``): the config, the
statistics, the networks, the replay buffer with the human's key, then stage 1 (``# IMITATION``)
and stage 2 (``# DISCRIMINATOR training``, ``# CRITIC training``, ``# ACTOR training``,
``# TEMPERATURE training``). Nothing runs at import.

The method on the game
----------------------
* **Actor** ``pi(a | s)`` on the agent's observation ``s = [x, y, vx, vy]``, the same 4-32-32-3
  network as SAC's (so :meth:`AMACAgents.policy` is a :class:`~simstudy.policy.Policy`, and
  :meth:`AMACAgents.set_actor` starts it from a SAC agent's actor).
* **Critics**, one per reward stream ``j``: ``game`` (the game's reward, -1 a step, +10 at the
  goal) and ``gail`` (the intrinsic reward below); each is SAC's (twin, dueling) critic. They are
  *asymmetric*: besides ``s`` they see the human's latched key ``k`` in {-1, 0, 1}, which the
  actor does not (the person's key is private to the person in the real game; the critics are
  only needed in training, where the simulator knows it). The goal, the other candidate the
  issue names, is the same point in every game, so as an input it would be a constant column and
  adds nothing: it is left out.
* **Which key.** ``add(..., human_key)`` stores the key in force *during* the transition
  ``s -> s'`` (the key the human chose at the decision of ``s``). The critic's state at ``s`` is
  ``(s, k_before)``, the key latched *before* that decision (0 at a game's first step, because
  every game starts with the keys released; the buffer keeps it per agent); at ``s'`` it is
  ``(s', k)``, the stored key, which is exactly the key latched when ``s'`` is observed. So the
  soft Bellman target needs no guess of the human's next key: it is part of what happens after
  ``s'``, like the environment's dynamics. This needs the transitions of a game added in play
  order from its first step (the protocol adds whole training games).
* **Discriminator** ``D(s, a) = sigmoid(z(s)[a])``, a 4-32-32-3 network (one logit per action)
  on the agent's observation, trained with binary cross-entropy to tell the expert's
  demonstrations (label 1) from the agent's own transitions (label 0). It does not see the key:
  the demonstrations were played by the expert with another partner, so the key would separate
  the two partners rather than the two policies. The intrinsic reward of a transition is
  ``r_gail = f(D(s, a))`` with ``f`` from :data:`GailReward` (default ``-log(1 - D)``).
* **Actor objective**: ``sum_a pi(a|s) [alpha log pi(a|s) - sum_j w_j min_t Q_j,t(s, k, a)]``,
  with ``w = (1, gail_weight)``; the temperature ``alpha`` is trained as SAC's, to the target
  entropy.
* **Critic targets** per stream: ``y_j = r_j + gamma (1 - done) sum_a pi(a|s') [min_t
  Q_targ_j,t(s', k', a) - alpha_j log pi(a|s')]`` with ``alpha_j = alpha`` for the streams in
  ``entropy_streams`` (default the game's only) and 0 for the others.
* **Stage 1** (:meth:`AMACAgents.pretrain`): behaviour cloning of the actor on the
  demonstrations (``pretrain="bc"``), or GAIL only (``"gail"``, see :meth:`~AMACAgents.pretrain`).
* **Stage 2** (:meth:`AMACAgents.train`): inside each offline session of the protocol, SAC-style
  updates of the actor, every critic, the temperature and the discriminator.

Batched model as in :mod:`simstudy.sac`, from the same pieces (:mod:`simstudy.networks`): every
network holds all N agents (``W: [N, out, in]``, ``torch.baddbmm``), losses are sums of per-agent
means, the optimisers are fused Adam, and each agent has its own generator (initial weights,
replay sampling), so N agents trained together are bit-identical in float64 to the same agents
trained one at a time (``tests/simstudy/test_amac.py``: batches of 16, 32, and the defaults' 256
and 128, with one torch thread). That equality rests on torch's CPU kernels doing the same
arithmetic for a ``[1, ...]`` and an ``[N, ...]`` stack, which they do not for every size: with a
discriminator batch of 8, 12, 20 or 24, or a critic batch of 24 or 40, the last bits differ after
a few updates; and with two intra-op threads at batch 256 SAC's own batched model differs too
(``DiscreteSAC``, torch 2.13, checked while writing these tests). Keep batch sizes multiples of 16
and one thread where the equality matters.

Known limits: the GAIL stream ends with the game's win (``done``) like the game stream, so with
the positive ``-log(1 - D)`` reward it favours longer games (the absorbing-state bias of
Kostrikov et al. 2019); the small default ``gail_weight`` keeps the step penalty dominant, and
``"log(D)"`` is the option with the opposite bias.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from simstudy.errors import SimStudyError
from simstudy.networks import StackedMLP, draw_actions, mlp, q_values
from simstudy.policy import Policy
from simstudy.sac import ReplayBuffer, SACConfig

__all__ = [
    "AMACAgents",
    "AMACConfig",
    "AMACStats",
    "GailReward",
    "KeyedReplayBuffer",
    "gail_reward",
]

GailReward = Literal["-log(1-D)", "log(D)", "log(D)-log(1-D)"]
"""Intrinsic reward from ``D = D(s, a)``: ``-log(1 - D)`` (GAIL's usual choice, Ho and Ermon
2016 as implemented in most libraries: positive, a survival bonus), ``log(D)`` (negative, a
per-step cost) or ``log(D) - log(1 - D)`` (the logit, AIRL's reward: both signs)."""
Pretrain = Literal["bc", "gail"]
EntropyStreams = Literal["game", "all"]
STREAMS = ("game", "gail")
"""The reward streams, in the order of the critics."""

_ACCURACY_CHUNK = 64
"""Columns per GEMM of the discriminator's held-out accuracy (:meth:`AMACAgents._accuracy`)."""


def _held_out_rows(sizes: np.ndarray, hold: np.ndarray, column: np.ndarray) -> np.ndarray:
    """Row of each agent's ``column``-th held-out row (0 = the oldest of its newest ``hold``
    rows, of ``sizes`` in all); columns past ``hold`` repeat a valid row (they are masked)."""
    return np.clip(sizes[:, None] - hold[:, None] + column, 0, np.maximum(sizes[:, None] - 1, 0))


@dataclass(frozen=True)
class AMACConfig:
    """The choices the paper's abstract leaves open (the rest is :class:`~simstudy.sac.SACConfig`:
    networks, learning rates, gamma, tau, batch size, update order, dtype).

    Bad values are a :class:`~simstudy.errors.SimStudyError` naming the field.
    """

    gail_reward: GailReward = "-log(1-D)"
    """intrinsic reward of a transition from ``D(s, a)``; GAIL's usual ``-log(1 - D)`` (the
    issue's default); ``"log(D)"`` and ``"log(D)-log(1-D)"`` are the options"""
    gail_weight: float = 0.1
    """weight ``w`` of the GAIL critic in the actor's objective (the game critic weighs 1).
    Why 0.1: the game's reward is -1 a step; ``-log(1 - D)`` is 0.69 at ``D = 0.5`` and 2.3 at
    ``D = 0.9``, so with ``w = 0.1`` the weighted bonus stays well below the step penalty and
    cannot make the agent prefer long games to reaching the goal, while it still ranks actions
    by how expert-like they are. Chosen from these magnitudes, not tuned on any study"""
    entropy_streams: EntropyStreams = "game"
    """streams whose soft targets carry the entropy term ``-alpha log pi``. ``"game"``: the
    weighted sum of the critics is then the soft Q of the combined reward ``r + w r_gail`` under
    one temperature, so ``alpha`` and the target entropy mean what they mean in SAC; ``"all"``
    counts the entropy bonus ``1 + w`` times"""
    critic_key: bool = True
    """the critics see the human's latched key beside the state (the asymmetric part); ``False``
    gives symmetric critics on the actor's 4-d observation (an ablation)"""
    twin_critics: bool = True
    """twin critics per stream with the minimum in targets and actor loss, as SAC; ``False``:
    one critic per stream"""
    pretrain: Pretrain = "bc"
    """stage 1: ``"bc"`` behaviour cloning (cross-entropy of the expert's actions), the
    abstract's "imitation learning gives a pre-trained behaviour policy" in its simplest form;
    ``"gail"``: GAIL only (discriminator and actor, no critics; see ``AMACAgents.pretrain``)"""
    disc_hidden: int = 32
    """units of each of the discriminator's two hidden layers (as the actor's; its activation
    is ``SACConfig.activation``, its input the raw 4-d state as the actor's)"""
    disc_lr: float = 3e-4
    """Adam learning rate of the discriminator (as the actor's and critics')"""
    disc_batch_size: int = 128
    """expert rows and agent rows (as many of each) in the discriminator's mini-batch of an
    update: half of SAC's 256, since the demonstrations are only a few hundred rows"""
    holdout_share: float = 0.2
    """share of the demonstrations held out of the discriminator's training: the newest
    ``h = ceil(holdout_share * D_i)`` of agent i's ``D_i`` demonstration rows (the expert's last
    demonstration games), and the same number ``h`` of the agent's newest transitions; the
    session's ``discriminator_accuracy`` is the balanced accuracy on these rows. 0 holds nothing
    out (accuracy NaN)"""
    bc_weight: float = 0.0
    """weight of a behaviour-cloning term (cross-entropy on the discriminator's expert rows) in
    the stage-2 actor loss; 0: stage 2 learns from the critics only, as the abstract describes"""

    def __post_init__(self) -> None:
        choices: dict[str, tuple[Any, ...]] = {
            "gail_reward": ("-log(1-D)", "log(D)", "log(D)-log(1-D)"),
            "entropy_streams": ("game", "all"), "pretrain": ("bc", "gail"),
            "critic_key": (True, False), "twin_critics": (True, False)}
        for name, allowed in choices.items():
            value = getattr(self, name)
            if not any(value is a or (isinstance(a, str) and value == a) for a in allowed):
                raise SimStudyError(f"AMACConfig.{name}={value!r} is not one of {allowed}; "
                                    "choose one of them")
        for name in ("gail_weight", "bc_weight"):
            _check_number(name, getattr(self, name), low=0.0)
        _check_number("disc_lr", self.disc_lr, low=0.0, low_open=True)
        _check_number("holdout_share", self.holdout_share, low=0.0, high=1.0)
        for name in ("disc_hidden", "disc_batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise SimStudyError(f"AMACConfig.{name}={value!r} must be a whole number >= 1")

    @property
    def n_streams(self) -> int:
        return len(STREAMS)

    @property
    def n_twins(self) -> int:
        return 2 if self.twin_critics else 1


def _check_number(name: str, value: Any, low: float, low_open: bool = False,
                  high: float | None = None) -> None:
    ok = isinstance(value, int | float | np.floating) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (value > low if low_open else value >= low)
    ok = ok and (high is None or value < high)
    if not ok:
        where = (f"> {low}" if low_open else f">= {low}") + ("" if high is None
                                                             else f" and < {high}")
        raise SimStudyError(f"AMACConfig.{name}={value!r} must be a finite number {where}")


@dataclass(frozen=True)
class AMACStats:
    """Statistics of a stage-1 or stage-2 session, one value per agent.

    Losses, ``alpha`` and ``entropy`` are means over the session's last 100 updates (as
    :class:`~simstudy.sac.SessionStats`); a quantity the session did not train is NaN (the
    critics in stage 1, the discriminator in behaviour cloning).

    Attributes
    ----------
    updates
        Gradient updates of the session.
    critic_loss
        Game-stream critic loss: the sum over the twins of the mean squared TD error.
    gail_critic_loss
        The same for the GAIL stream.
    actor_loss
        Stage 2: the actor's loss (see the module docstring); stage 1: the cross-entropy of the
        expert's actions (``"bc"``) or the GAIL actor loss (``"gail"``).
    alpha
        Temperature.
    entropy
        Mean policy entropy (nats) on the actor's mini-batch states.
    discriminator_loss
        Binary cross-entropy of the discriminator, summed over its expert and agent halves.
    discriminator_accuracy
        Balanced accuracy of the discriminator after the session's last update on the held-out
        rows (``AMACConfig.holdout_share``): the mean of the share of held-out expert rows with
        ``D > 0.5`` and the share of held-out agent rows with ``D < 0.5``. In ``"gail"``
        pre-training, where the agent's rows are the policy's actions on held-out expert states,
        the second share is its expectation under the policy.
    """

    updates: int
    critic_loss: np.ndarray
    gail_critic_loss: np.ndarray
    actor_loss: np.ndarray
    alpha: np.ndarray
    entropy: np.ndarray
    discriminator_loss: np.ndarray
    discriminator_accuracy: np.ndarray


_STAT_FIELDS = ("critic_loss", "gail_critic_loss", "actor_loss", "alpha", "entropy",
                "discriminator_loss")


def gail_reward(logits: torch.Tensor, kind: GailReward) -> torch.Tensor:
    """The intrinsic reward ``f(D)`` of discriminator logits ``z`` (``D = sigmoid(z)``).

    Written in the logits for numerical stability: ``-log(1 - D) = softplus(z)``, ``log D =
    -softplus(-z)``, ``log D - log(1 - D) = z``.
    """
    if kind == "-log(1-D)":
        return torch.nn.functional.softplus(logits)
    if kind == "log(D)":
        return -torch.nn.functional.softplus(-logits)
    if kind == "log(D)-log(1-D)":
        return logits
    raise SimStudyError(f"unknown GAIL reward {kind!r}; use '-log(1-D)', 'log(D)' or "
                        "'log(D)-log(1-D)'")


# ---------------------------------------------------------------- replay buffer with the key
class KeyedReplayBuffer(ReplayBuffer):
    """Per-agent uniform replay of ``(s, a, r, s', done)`` plus the human's latched keys.

    :class:`~simstudy.sac.ReplayBuffer` plus ``key`` (the key in force during the transition,
    the critic's key at ``s'``) and ``key_before`` (the key latched before the transition's
    decision, the critic's key at ``s``: the previous transition's key within a game, 0 at a
    game's first transition). Rows are kept in play order; ``end`` marks a game's last
    transition (won or timed out), after which the latched key is back to 0.
    """

    _ARRAYS: tuple[str, ...] = (*ReplayBuffer._ARRAYS, "key", "key_before")
    key: np.ndarray
    key_before: np.ndarray

    def __init__(self, n_agents: int, obs_dim: int, capacity: int) -> None:
        super().__init__(n_agents, obs_dim, capacity)
        self.latched = np.zeros(n_agents, np.float64)
        """each agent's human key latched at the end of its last stored transition"""

    def add(self, agents: np.ndarray, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
            next_obs: np.ndarray, done: np.ndarray, end: np.ndarray | None = None,
            human_key: np.ndarray | None = None) -> None:
        """Store one transition for each of ``agents``; ``end``: the game ended with it;
        ``human_key``: the human's latched key (-1, 0 or 1) in force during it."""
        if end is None or human_key is None:
            raise SimStudyError("KeyedReplayBuffer.add needs end and human_key")
        agents = np.asarray(agents, np.int64)
        key = np.asarray(human_key, np.float64)
        if np.any((key != -1) & (key != 0) & (key != 1)):
            raise SimStudyError(f"human_key must be -1, 0 or 1 (the latched key, not its "
                                f"acceleration); got {np.unique(key)}")
        pos = self.cursor[agents]
        super().add(agents, obs, action, reward, next_obs, done, end)
        self.key[agents, pos] = key
        self.key_before[agents, pos] = self.latched[agents]
        self.latched[agents] = np.where(np.asarray(end, float) > 0, 0.0, key)

    def packed_with_keys(self, dtype: torch.dtype) -> torch.Tensor:
        """All rows as ``[N, M, 2 d + 5]``: s, a, r, s', done, key_before, key."""
        m = int(self.sizes.max())
        parts = [self.obs[:, :m], self.action[:, :m, None], self.reward[:, :m, None],
                 self.next_obs[:, :m], self.done[:, :m, None], self.key_before[:, :m, None],
                 self.key[:, :m, None]]
        return torch.as_tensor(np.concatenate(parts, axis=2), dtype=dtype)

    def state(self) -> dict[str, np.ndarray]:
        return {**super().state(), "latched": self.latched.copy()}


def _age_order(packed: torch.Tensor, buffer: ReplayBuffer) -> torch.Tensor:
    """The rows of ``packed: [N, M, W]`` (a buffer's ``packed()``) reordered oldest first: an
    agent's row of age ``j`` is at ``(oldest + j) % capacity`` once its buffer has wrapped."""
    m = packed.shape[1]
    oldest = (buffer.cursor - buffer.sizes) % buffer.capacity
    pos = np.minimum((oldest[:, None] + np.arange(m)[None, :]) % buffer.capacity, m - 1)
    index = torch.as_tensor(pos)[..., None].expand(-1, -1, packed.shape[2])
    return packed.gather(1, index)


# ---------------------------------------------------------------- the agents
class AMACAgents:
    """N agents of the asymmetric multi-critic GAIL method, trained as one batched model.

    Parameters
    ----------
    n_agents
        Number of agents N.
    sac_config
        Networks and SAC hyperparameters shared with :class:`~simstudy.sac.DiscreteSAC`.
    config
        The method's own choices.
    rngs
        One generator per agent: initial weights (the actor's drawn first, exactly as a
        :class:`~simstudy.sac.DiscreteSAC` with the same generator draws its actor) and replay
        sampling.
    target_entropy
        Target entropy of each agent (nats); default ``sac_config.entropy_target``.

    Attributes
    ----------
    n
        N.
    buffer
        The agents' own transitions with the human's key (:class:`KeyedReplayBuffer`).
    demos
        The expert's demonstrations of each agent (:class:`~simstudy.sac.ReplayBuffer`, filled
        as for LfD); the discriminator, behaviour cloning and the held-out accuracy use them.
    """

    def __init__(self, n_agents: int, sac_config: SACConfig, config: AMACConfig,
                 rngs: list[np.random.Generator],
                 target_entropy: np.ndarray | None = None) -> None:
        if len(rngs) != n_agents:
            raise SimStudyError(f"AMACAgents needs one generator per agent: {n_agents} agents, "
                                f"{len(rngs)} rngs")
        entropy = (np.full(n_agents, sac_config.entropy_target) if target_entropy is None
                   else np.asarray(target_entropy, float))
        if entropy.shape != (n_agents,):
            raise SimStudyError(f"target_entropy needs one value per agent ({n_agents}), got "
                                f"shape {entropy.shape}")
        self.n = n_agents
        self.sac = sac_config
        self.cfg = config
        self.rngs = rngs
        self.dtype = torch.float64 if sac_config.dtype == "float64" else torch.float32
        self.act_fn = torch.relu if sac_config.activation == "relu" else torch.tanh
        h, o, a = sac_config.hidden, sac_config.obs_dim, sac_config.n_actions
        # actor: o-h-h-a on the agent's observation, drawn first from the agent's own generator
        self.actor = StackedMLP([(o, h), (h, h), (h, a)], rngs, self.dtype)
        # critics: S streams x T twins, stacked stream-major on the agent axis: row
        # (j * T + t) * N + i is agent i's twin t of stream j; each row has its own generator,
        # spawned from the agent's, so an agent's draws do not depend on N
        self.n_rows = config.n_streams * config.n_twins
        children = [r.spawn(self.n_rows + 1) for r in rngs]
        critic_rngs = [children[i][row] for row in range(self.n_rows) for i in range(n_agents)]
        self.critic_in = o + (1 if config.critic_key else 0)
        critic_sizes = [(self.critic_in, h), (h, h), (h, a)] + (
            [(h, 1)] if sac_config.dueling else [])
        self.critic = StackedMLP(critic_sizes, critic_rngs, self.dtype)
        self.target = StackedMLP(critic_sizes, [np.random.default_rng(0)] * len(critic_rngs),
                             self.dtype)
        with torch.no_grad():
            for t, s in zip(self.target.parameters(), self.critic.parameters(), strict=True):
                t.requires_grad_(False)
                t.copy_(s)
        # discriminator: logits z(s)[a] of D(s, a), o-hd-hd-a
        hd = config.disc_hidden
        self.disc = StackedMLP([(o, hd), (hd, hd), (hd, a)], [c[-1] for c in children], self.dtype)
        self.log_alpha = torch.zeros(n_agents, dtype=self.dtype, requires_grad=True)
        self.target_entropy = torch.tensor(entropy, dtype=self.dtype)
        eps = sac_config.adam_eps
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=sac_config.actor_lr,
                                          eps=eps, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=sac_config.critic_lr,
                                           eps=eps, fused=True)
        self.disc_opt = torch.optim.Adam(self.disc.parameters(), lr=config.disc_lr, eps=eps,
                                         fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=sac_config.alpha_lr, eps=eps,
                                          fused=True)
        self.buffer = KeyedReplayBuffer(n_agents, o, sac_config.buffer_size)
        self.demos = ReplayBuffer(n_agents, o, sac_config.buffer_size)
        self.stream_weight = torch.tensor([1.0, config.gail_weight], dtype=self.dtype)

    # ------------------------------------------------------------------ forward passes
    def _policy(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logp = torch.log_softmax(mlp(self.actor.layers, obs, self.act_fn), 1)
        return logp.exp(), logp

    def _logits(self, obs: torch.Tensor) -> torch.Tensor:
        """Discriminator logits ``z(s)`` for every action, ``[N, A, B]``."""
        return mlp(self.disc.layers, obs, self.act_fn)

    def _critic_input(self, obs: torch.Tensor, key: torch.Tensor) -> torch.Tensor:
        """``[N, d(+1), B]``: the state, and the human's key when the critics see it."""
        return torch.cat([obs, key[:, None, :]], 1) if self.cfg.critic_key else obs

    def _q(self, net: StackedMLP, x: torch.Tensor) -> list[torch.Tensor]:
        """Q of every critic row block for inputs ``x: [N, in, B]``: a list over streams of the
        minimum over the twins, each ``[N, A, B]``, and the twins' values (for the loss)."""
        q = q_values(net.layers, torch.cat([x] * self.n_rows, 0), self.act_fn, self.sac.dueling)
        return list(q.split(self.n, 0))  # row block j * T + t

    def _min_q(self, qs: list[torch.Tensor]) -> list[torch.Tensor]:
        t = self.cfg.n_twins
        out = []
        for j in range(self.cfg.n_streams):
            block = qs[j * t : (j + 1) * t]
            out.append(torch.min(block[0], block[1]) if t == 2 else block[0])
        return out

    def probabilities(self, obs: np.ndarray) -> np.ndarray:
        """Action probabilities of every agent for its own state, ``obs: [N, obs_dim]``."""
        with torch.no_grad():
            p, _ = self._policy(torch.as_tensor(obs, dtype=self.dtype)[:, :, None])
        return p[:, :, 0].to(torch.float64).numpy()

    def discriminator(self, obs: np.ndarray) -> np.ndarray:
        """``D(s, a)`` of every agent for its own state and every action, ``[N, A]``."""
        with torch.no_grad():
            z = self._logits(torch.as_tensor(obs, dtype=self.dtype)[:, :, None])
        return torch.sigmoid(z[:, :, 0]).to(torch.float64).numpy()

    def sample_actions(self, obs: np.ndarray, agents: np.ndarray,
                       rngs: list[np.random.Generator]) -> np.ndarray:
        """Sample actions from the stochastic policy for ``agents`` (as DiscreteSAC's)."""
        full = np.zeros((self.n, self.sac.obs_dim))
        full[agents] = obs
        return draw_actions(self.probabilities(full)[agents], [rngs[i] for i in agents])

    def policy(self, agent: int, **meta: Any) -> Policy:
        """Agent ``agent``'s actor as a :class:`~simstudy.policy.Policy` (float64 copy);
        ``meta`` goes to the file's header (``method="amac"`` is added unless given)."""
        layers = tuple((w.detach()[agent].to(torch.float64).numpy().copy(),
                        b.detach()[agent, : w.shape[1], 0].to(torch.float64).numpy().copy())
                       for w, b in self.actor.layers)
        return Policy(layers, self.sac.activation, {"method": "amac", **meta})

    def set_actor(self, agent: int, arrays: dict[str, np.ndarray]) -> None:
        """Give ``agent`` the actor of :meth:`simstudy.sac.DiscreteSAC.networks` (keys
        ``actor.0`` .. ``actor.5``: ``w [1, out, in]``, padded ``b [1, pad, 1]``); the critics,
        the discriminator and the optimisers' states stay as they are."""
        params = self.actor.parameters()
        with torch.no_grad():
            for k, t in enumerate(params):
                name = f"actor.{k}"
                if name not in arrays:
                    raise SimStudyError(f"set_actor needs the keys actor.0 .. actor."
                                        f"{len(params) - 1} of DiscreteSAC.networks(); "
                                        f"{name} is missing")
                value = np.asarray(arrays[name])
                if value.shape != (1, *t.shape[1:]):
                    raise SimStudyError(f"set_actor: {name} has shape {value.shape}, this model "
                                        f"needs {(1, *t.shape[1:])}; use a SAC agent of the same "
                                        "SACConfig (hidden, obs_dim, n_actions)")
                t[[agent]] = torch.as_tensor(value, dtype=self.dtype)

    # ------------------------------------------------------------------ data
    def _holdout(self) -> np.ndarray:
        """Held-out rows per agent: ``ceil(holdout_share * D_i)`` (demonstrations and the
        agent's newest transitions alike)."""
        return np.ceil(self.cfg.holdout_share * self.demos.sizes - 1e-9).astype(np.int64)

    def _demo_rows(self) -> torch.Tensor:
        """Demonstrations in age order (oldest first), ``[N, D, d + 1]``: s, a."""
        d = self.sac.obs_dim
        return _age_order(self.demos.packed(self.dtype)[:, :, : d + 1], self.demos)

    def _check_demos(self, hold: np.ndarray) -> None:
        for i in range(self.n):
            if self.demos.sizes[i] - hold[i] < 1:
                raise SimStudyError(
                    f"agent {i} has {self.demos.sizes[i]} demonstration rows, {hold[i]} of them "
                    "held out; AMAC needs the expert's demonstrations in AMACAgents.demos (add "
                    "them as for LfD), or a smaller AMACConfig.holdout_share")

    def _draw(self, chunk: int, parts: list[tuple[int, np.ndarray]]) -> list[np.ndarray]:
        """Per agent, in order, ``rng.integers(0, high_i, (chunk, rows))`` for each part
        ``(rows, high)``: ``[chunk, N, rows]`` each."""
        out = [np.zeros((chunk, self.n, rows), np.int64) for rows, _ in parts]
        for i, r in enumerate(self.rngs):
            for k, (rows, high) in enumerate(parts):
                out[k][:, i] = r.integers(0, int(high[i]), size=(chunk, rows))
        return out

    @staticmethod
    def _gather(rows: torch.Tensor, idx: np.ndarray) -> torch.Tensor:
        """Rows ``idx: [N, B]`` (per agent) of ``rows: [N, M, W]``, as ``[N, W, B]``."""
        n, m, w = rows.shape
        flat = torch.from_numpy((idx + np.arange(n)[:, None] * m).reshape(-1))
        b = rows.reshape(n * m, w).index_select(0, flat).view(n, idx.shape[1], w)
        return b.transpose(1, 2).contiguous()

    def _stats(self, updates: int, sums: torch.Tensor, logged: int,
               accuracy: np.ndarray, trained: tuple[str, ...]) -> AMACStats:
        mean = (sums / max(logged, 1)).numpy()
        values = {}
        for k, name in enumerate(_STAT_FIELDS):
            values[name] = mean[k] if name in trained else np.full(self.n, np.nan)
        if "alpha" not in trained or updates == 0:
            values["alpha"] = np.exp(self.log_alpha.detach().to(torch.float64).numpy())
        return AMACStats(updates=updates, discriminator_accuracy=accuracy, **values)

    # ------------------------------------------------------------------ stage 1: IMITATION
    def pretrain(self, updates: int, chunk: int = 500,
                 on_chunk: Callable[[int, int], None] | None = None) -> AMACStats:
        """Stage 1: ``updates`` imitation updates of every agent on its demonstrations.

        ``pretrain="bc"``: the actor minimises the cross-entropy ``-log pi(a_E | s_E)`` of
        ``batch_size`` demonstration rows drawn uniformly (all demonstrations; the held-out rows
        matter only to the discriminator); the temperature is not trained.

        ``"gail"`` (GAIL only, offline): the protocol's stage 1 has no games to play, so the
        "agent's transitions" are the policy's own actions on the expert's states. On
        ``batch_size`` rows of the training part of the demonstrations, the discriminator
        separates ``(s_E, a_E)`` (label 1) from ``(s_E, a ~ pi)`` (label 0, the cross-entropy's
        exact expectation over ``pi``), and the actor maximises the one-step objective
        ``sum_a pi(a|s_E) [r_gail(s_E, a) - alpha log pi(a|s_E)]`` (a bandit: without the
        environment there is no next state to bootstrap from), the temperature as SAC's.
        """
        hold = self._holdout()
        self._check_demos(hold)
        if updates <= 0:
            return self._stats(0, torch.zeros(len(_STAT_FIELDS), self.n), 0,
                               np.full(self.n, np.nan), ())
        demo = self._demo_rows()
        d = self.sac.obs_dim
        gail = self.cfg.pretrain == "gail"
        high = self.demos.sizes - hold if gail else self.demos.sizes
        bs = self.sac.batch_size
        sums = torch.zeros(len(_STAT_FIELDS), self.n, dtype=torch.float64)
        logged = min(updates, 100)
        done = 0
        while done < updates:
            k = min(chunk, updates - done)
            (idx,) = self._draw(k, [(bs, high)])
            for j in range(k):
                b = self._gather(demo, idx[j])
                obs, action = b[:, :d], b[:, d].long()[:, None, :]
                stats = self._gail_pretrain_update(obs, action) if gail else \
                    self._bc_update(obs, action)
                if done + j >= updates - logged:
                    sums += stats
            done += k
            if on_chunk is not None:
                on_chunk(done, updates)
        trained = ("actor_loss", "entropy", "alpha", "discriminator_loss") if gail else (
            "actor_loss", "entropy")
        accuracy = self._accuracy(demo, hold, None) if gail else np.full(self.n, np.nan)
        return self._stats(updates, sums, logged, accuracy, trained)

    def _bc_update(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        p, logp = self._policy(obs)
        bc_loss = -logp.gather(1, action)[:, 0].mean(-1)  # [N]
        entropy = -(p * logp).sum(1).mean(-1)
        self.actor_opt.zero_grad(set_to_none=True)
        bc_loss.sum().backward()
        self.actor_opt.step()
        z = torch.zeros_like(bc_loss)
        return torch.stack([z, z, bc_loss.detach(), z, entropy.detach(), z]).to(torch.float64)

    def _gail_pretrain_update(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        alpha = self.log_alpha.detach().exp()[:, None]  # [N, 1]
        # DISCRIMINATOR training: expert actions vs the policy's (exact expectation)
        z = self._logits(obs)  # [N, A, B]
        p, logp = self._policy(obs)
        expert_loss = torch.nn.functional.softplus(-z.gather(1, action)[:, 0]).mean(-1)
        policy_loss = (p.detach() * torch.nn.functional.softplus(z)).sum(1).mean(-1)
        disc_loss = expert_loss + policy_loss
        # ACTOR training on the one-step GAIL reward
        r = gail_reward(z.detach(), self.cfg.gail_reward)
        actor_loss = (p * (alpha[..., None] * logp - r)).sum(1).mean(-1)
        entropy = -(p * logp).sum(1).mean(-1)
        # TEMPERATURE training
        alpha_loss = -(self.log_alpha * (self.target_entropy - entropy.detach()))
        for opt in (self.disc_opt, self.actor_opt, self.alpha_opt):
            opt.zero_grad(set_to_none=True)
        (disc_loss.sum() + actor_loss.sum() + alpha_loss.sum()).backward()
        for opt in (self.disc_opt, self.actor_opt, self.alpha_opt):
            opt.step()
        zero = torch.zeros_like(actor_loss)
        return torch.stack([zero, zero, actor_loss.detach(), alpha[:, 0], entropy.detach(),
                            disc_loss.detach()]).to(torch.float64)

    def _accuracy(self, demo: torch.Tensor, hold: np.ndarray,
                  own: torch.Tensor | None) -> np.ndarray:
        """Balanced accuracy on the held-out rows: the newest ``hold[i]`` demonstrations, and
        the newest ``hold[i]`` of the agent's transitions (``own`` in age order) or, with
        ``own=None``, the policy's actions on the held-out demonstration states.

        The rows are evaluated in chunks of ``_ACCURACY_CHUNK`` columns, every agent's from its
        own first held-out row: a GEMM's columns can round differently with the matrix's width,
        and a sum's with its length, so an agent's accuracy must not depend on how many rows the
        other agents of the model hold out."""
        h = int(hold.max()) if self.n else 0
        if h == 0:
            return np.full(self.n, np.nan)
        d = self.sac.obs_dim
        right = torch.zeros(self.n, dtype=self.dtype)
        for start in range(0, h, _ACCURACY_CHUNK):
            column = start + np.arange(_ACCURACY_CHUNK)[None, :]  # 0 = the oldest held-out row
            mask = torch.as_tensor(column < hold[:, None], dtype=self.dtype)
            with torch.no_grad():
                b = self._gather(demo, _held_out_rows(self.demos.sizes, hold, column))
                obs, action = b[:, :d], b[:, d].long()[:, None, :]
                z = self._logits(obs)
                right_expert = (z.gather(1, action)[:, 0] > 0).to(self.dtype)
                if own is None:
                    p, _ = self._policy(obs)
                    right_agent = (p * (z < 0).to(self.dtype)).sum(1)
                else:
                    b = self._gather(own, _held_out_rows(self.buffer.sizes, hold, column))
                    obs, action = b[:, :d], b[:, d].long()[:, None, :]
                    right_agent = (self._logits(obs).gather(1, action)[:, 0] < 0).to(self.dtype)
                right = right + ((right_expert * mask).sum(-1) + (right_agent * mask).sum(-1))
        count = torch.as_tensor(np.maximum(hold, 1), dtype=self.dtype)
        out = (0.5 * right / count).to(torch.float64).numpy().copy()
        out[hold == 0] = np.nan
        return out

    # ------------------------------------------------------------------ stage 2
    def _own_rows(self) -> torch.Tensor:
        """The agents' transitions in age order (oldest first), ``[N, M, 2 d + 5]``."""
        return _age_order(self.buffer.packed_with_keys(self.dtype), self.buffer)

    def train(self, updates: int, chunk: int = 500,
              on_chunk: Callable[[int, int], None] | None = None) -> AMACStats:
        """Stage 2: ``updates`` updates of every agent's actor, critics, temperature and
        discriminator (one offline session of the protocol).

        Per update and agent: ``batch_size`` of its own transitions (all of them, uniformly with
        replacement) for the critics and the actor; ``disc_batch_size`` demonstration rows and
        as many of its own transitions, both outside the held-out rows, for the discriminator
        (and the optional behaviour-cloning term). Indices are drawn ``chunk`` updates at a time
        from the agent's generator; ``on_chunk(done, updates)`` is called after each chunk.
        """
        hold = self._holdout()
        self._check_demos(hold)
        for i in range(self.n):
            if self.buffer.sizes[i] - hold[i] < 1:
                raise SimStudyError(
                    f"agent {i} has {self.buffer.sizes[i]} transitions of its own, and AMAC "
                    f"holds out its newest {hold[i]} for the discriminator's accuracy; play "
                    "training games first (or lower AMACConfig.holdout_share)")
        if updates <= 0:
            return self._stats(0, torch.zeros(len(_STAT_FIELDS), self.n), 0,
                               np.full(self.n, np.nan), ())
        own, demo = self._own_rows(), self._demo_rows()
        bs, bd = self.sac.batch_size, self.cfg.disc_batch_size
        sums = torch.zeros(len(_STAT_FIELDS), self.n, dtype=torch.float64)
        logged = min(updates, 100)
        done = 0
        while done < updates:
            k = min(chunk, updates - done)
            idx_q, idx_agent, idx_expert = self._draw(k, [
                (bs, self.buffer.sizes), (bd, self.buffer.sizes - hold),
                (bd, self.demos.sizes - hold)])
            for j in range(k):
                stats = self._update(self._gather(own, idx_q[j]),
                                     self._gather(own, idx_agent[j]),
                                     self._gather(demo, idx_expert[j]))
                if done + j >= updates - logged:
                    sums += stats
            done += k
            if on_chunk is not None:
                on_chunk(done, updates)
        return self._stats(updates, sums, logged, self._accuracy(demo, hold, own), _STAT_FIELDS)

    def _unpack(self, b: torch.Tensor) -> dict[str, torch.Tensor]:
        d = self.sac.obs_dim
        return {"obs": b[:, :d], "action": b[:, d].long(), "reward": b[:, d + 1],
                "next_obs": b[:, d + 2 : 2 * d + 2], "done": b[:, 2 * d + 2],
                "key_before": b[:, 2 * d + 3], "key": b[:, 2 * d + 4]}

    def _stream_targets(self, t: dict[str, torch.Tensor], alpha: torch.Tensor
                        ) -> list[torch.Tensor]:
        """Soft Bellman targets ``y_j`` of every stream, ``[N, B]`` each, for the transitions
        ``t`` (:meth:`_unpack`) with the current discriminator and target critics."""
        with torch.no_grad():
            r_gail = gail_reward(self._logits(t["obs"]).gather(1, t["action"][:, None, :])[:, 0],
                                 self.cfg.gail_reward)
            next_p, next_logp = self._policy(t["next_obs"])
            q_next = self._min_q(self._q(self.target,
                                         self._critic_input(t["next_obs"], t["key"])))
            out = []
            for j, reward in enumerate((t["reward"], r_gail)):
                soft = j == 0 or self.cfg.entropy_streams == "all"
                value = q_next[j] - alpha[..., None] * next_logp if soft else q_next[j]
                out.append(reward + self.sac.gamma * (1.0 - t["done"])
                           * (next_p * value).sum(1))
        return out

    def _update(self, b: torch.Tensor, agent_b: torch.Tensor,
                expert_b: torch.Tensor) -> torch.Tensor:
        """One update of every agent: ``b`` the critics' and actor's rows, ``agent_b`` and
        ``expert_b`` the discriminator's (all ``[N, width, B]``)."""
        cfg, sac = self.cfg, self.sac
        d = sac.obs_dim
        t = self._unpack(b)
        alpha = self.log_alpha.detach().exp()[:, None]  # [N, 1]
        # DISCRIMINATOR training: expert rows label 1, the agent's own rows label 0
        z_expert = self._logits(expert_b[:, :d]).gather(1, expert_b[:, d].long()[:, None, :])
        z_agent = self._logits(agent_b[:, :d]).gather(1, agent_b[:, d].long()[:, None, :])
        disc_loss = (torch.nn.functional.softplus(-z_expert[:, 0]).mean(-1)
                     + torch.nn.functional.softplus(z_agent[:, 0]).mean(-1))  # [N]
        # CRITIC training: one soft Bellman target per stream (pre-update discriminator)
        ys = self._stream_targets(t, alpha)
        x = self._critic_input(t["obs"], t["key_before"])
        qs = self._q(self.critic, x)
        a = t["action"][:, None, :]
        losses = []
        for j, y in enumerate(ys):
            block = qs[j * cfg.n_twins : (j + 1) * cfg.n_twins]
            loss = ((block[0].gather(1, a)[:, 0] - y) ** 2).mean(-1)
            if len(block) == 2:
                loss = loss + ((block[1].gather(1, a)[:, 0] - y) ** 2).mean(-1)
            losses.append(loss)
        critic_loss = losses[0] + losses[1]
        if sac.update_order == "sequential":
            self.critic_opt.zero_grad(set_to_none=True)
            critic_loss.sum().backward()
            self.critic_opt.step()
            with torch.no_grad():
                qs = self._q(self.critic, x)
        # ACTOR training: the weighted sum of the critics' values (detached), SAC's entropy term
        q_min = self._min_q(qs)
        q_sum = (q_min[0] * self.stream_weight[0] + q_min[1] * self.stream_weight[1]).detach()
        p, logp = self._policy(t["obs"])
        actor_loss = (p * (alpha[..., None] * logp - q_sum)).sum(1).mean(-1)  # [N]
        if cfg.bc_weight > 0:
            _, logp_e = self._policy(expert_b[:, :d])
            bc = -logp_e.gather(1, expert_b[:, d].long()[:, None, :])[:, 0].mean(-1)
            actor_loss = actor_loss + cfg.bc_weight * bc
        entropy = -(p * logp).sum(1).mean(-1)
        # TEMPERATURE training
        alpha_loss = -(self.log_alpha * (self.target_entropy - entropy.detach()))
        if sac.update_order == "joint":
            for opt in (self.critic_opt, self.actor_opt, self.alpha_opt, self.disc_opt):
                opt.zero_grad(set_to_none=True)
            (critic_loss.sum() + actor_loss.sum() + alpha_loss.sum() + disc_loss.sum()).backward()
            self.critic_opt.step()
        else:
            for opt in (self.actor_opt, self.alpha_opt, self.disc_opt):
                opt.zero_grad(set_to_none=True)
            (actor_loss.sum() + alpha_loss.sum() + disc_loss.sum()).backward()
        self.actor_opt.step()
        self.alpha_opt.step()
        self.disc_opt.step()
        # target critics follow by Polyak averaging after every update
        with torch.no_grad():
            torch._foreach_lerp_(self.target.parameters(), self.critic.parameters(), sac.tau)
        return torch.stack([losses[0].detach(), losses[1].detach(), actor_loss.detach(),
                            alpha[:, 0], entropy.detach(), disc_loss.detach()]).to(torch.float64)

    # ------------------------------------------------------------------ checkpoints
    _NETS = ("actor", "critic", "target", "disc")

    def state(self) -> dict[str, Any]:
        """Everything needed to continue training bit for bit (tensors, optimisers, buffers,
        generators)."""
        opts = (self.actor_opt, self.critic_opt, self.disc_opt, self.alpha_opt)
        return {
            **{name: [t.detach().clone() for t in getattr(self, name).parameters()]
               for name in self._NETS},
            "log_alpha": self.log_alpha.detach().clone(),
            "opt": [copy.deepcopy(o.state_dict()) for o in opts],  # Adam's state is live
            "buffer": self.buffer.state(),
            "demos": self.demos.state(),
            "rngs": [r.bit_generator.state for r in self.rngs],
        }

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state`."""
        with torch.no_grad():
            for name in self._NETS:
                for t, v in zip(getattr(self, name).parameters(), state[name], strict=True):
                    t.copy_(v)
            self.log_alpha.copy_(state["log_alpha"])
        opts = (self.actor_opt, self.critic_opt, self.disc_opt, self.alpha_opt)
        for o, s in zip(opts, state["opt"], strict=True):
            o.load_state_dict(s)
        self.buffer.load_state(state["buffer"])
        self.demos.load_state(state["demos"])
        for r, s in zip(self.rngs, state["rngs"], strict=True):
            r.bit_generator.state = s
