"""Timing of a simulated study and the training throughput of batched SAC.

Prints, for one run of ``simstudy`` (preset, participants and physics configurable), the wall
time spent in physics, action selection, the simulated humans and training; then agent-updates
per second of the batched model (:class:`simstudy.sac.DiscreteSAC`) for 16, 24 and 96 agents
at 1 and 2 torch threads and with 2 processes of one torch thread each (the sharded training of
:mod:`simstudy.sharding`), the ratio to training the agents one after another with a plain
per-agent PyTorch implementation (cleanrl layout: ``nn.Module`` networks, three Adam
optimisers, a per-parameter Polyak loop), and the configuration the simulator uses. With
``--profile``: where each millisecond of an update goes, by op family (GEMMs, activations,
element-wise, data movement, optimiser, Python overhead = wall minus op time), for 24 agents
and for one process's shard of them. Every figure has the foreign CPU load beside it (cores
kept busy by other processes: the system's CPU counters minus the CPU time of this process
and of its training worker processes), because on a shared 2-core machine it changes every
number; only figures with a foreign load near 0 are fit to quote.

Usage (from the repository root)::

    python benchmarks/bench_sim.py [--preset smoke] [--participants N]
        [--backend mujoco|kinematic] [--agents 16 24 96] [--threads 1 2] [--updates 300]
        [--repeats 3] [--plain-agents 24] [--plain-updates 100] [--skip-run] [--profile]
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from _load import ForeignLoad
from torch import nn

if TYPE_CHECKING:
    from simstudy.sac import DiscreteSAC


# --------------------------------------------------------------- the plain per-agent baseline
class _Actor(nn.Module):
    def __init__(self, act: type[nn.Module]) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(4, 32), act(), nn.Linear(32, 32), act(),
                                 nn.Linear(32, 3))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = self.net(x)
        return torch.softmax(logits, -1), torch.log_softmax(logits, -1)


class _DuelingQ(nn.Module):
    def __init__(self, act: type[nn.Module]) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.Linear(4, 32), act(), nn.Linear(32, 32), act())
        self.adv, self.val = nn.Linear(32, 3), nn.Linear(32, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.body(x)
        a = self.adv(h)
        return self.val(h) + a - a.mean(-1, keepdim=True)


class PlainSAC:
    """One discrete-SAC agent, cleanrl style (the per-agent baseline of the benchmark)."""

    def __init__(self, seed: int, buffer: list[np.ndarray], target_entropy: float) -> None:
        torch.manual_seed(seed)
        act = nn.Tanh
        self.actor, self.q1, self.q2 = _Actor(act), _DuelingQ(act), _DuelingQ(act)
        self.q1_t, self.q2_t = _DuelingQ(act), _DuelingQ(act)
        self.q1_t.load_state_dict(self.q1.state_dict())
        self.q2_t.load_state_dict(self.q2.state_dict())
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.q_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=3e-4,
                                      eps=1e-4)
        self.a_opt = torch.optim.Adam(self.actor.parameters(), lr=3e-4, eps=1e-4)
        self.t_opt = torch.optim.Adam([self.log_alpha], lr=2e-3, eps=1e-4)
        self.data = [torch.as_tensor(b) for b in buffer]
        self.target_entropy = target_entropy
        self.rng = np.random.default_rng(seed)

    def update(self) -> None:
        idx = torch.from_numpy(self.rng.integers(0, len(self.data[0]), 256))
        s, a, r, s2, d = (t[idx] for t in self.data)
        alpha = self.log_alpha.exp().detach()
        # CRITIC training
        with torch.no_grad():
            p2, lp2 = self.actor(s2)
            q_t = torch.min(self.q1_t(s2), self.q2_t(s2))
            y = r + 0.99 * (1 - d) * (p2 * (q_t - alpha * lp2)).sum(-1)
        q1, q2 = self.q1(s), self.q2(s)
        q_loss = (nn.functional.mse_loss(q1.gather(1, a[:, None])[:, 0], y)
                  + nn.functional.mse_loss(q2.gather(1, a[:, None])[:, 0], y))
        self.q_opt.zero_grad()
        q_loss.backward()
        self.q_opt.step()
        # ACTOR training
        p, lp = self.actor(s)
        with torch.no_grad():
            q = torch.min(self.q1(s), self.q2(s))
        a_loss = (p * (alpha * lp - q)).sum(-1).mean()
        self.a_opt.zero_grad()
        a_loss.backward()
        self.a_opt.step()
        # TEMPERATURE training
        entropy = -(p.detach() * lp.detach()).sum(-1)
        t_loss = -(self.log_alpha * (self.target_entropy - entropy).mean())
        self.t_opt.zero_grad()
        t_loss.backward()
        self.t_opt.step()
        with torch.no_grad():
            for net, tgt in ((self.q1, self.q1_t), (self.q2, self.q2_t)):
                for p_, t_ in zip(net.parameters(), tgt.parameters(), strict=True):
                    t_.mul_(0.995).add_(0.005 * p_)


def _buffers(n: int, size: int, rng: np.random.Generator) -> list[list[np.ndarray]]:
    out = []
    for _ in range(n):
        s = (rng.standard_normal((size, 4)) * 0.05).astype(np.float32)
        out.append([s, rng.integers(0, 3, size), -np.ones(size, np.float32),
                    s + np.float32(0.01), (rng.random(size) < 0.02).astype(np.float32)])
    return out


def _batched_model(data: list[list[np.ndarray]], processes: int = 1) -> DiscreteSAC:
    from simstudy.sac import DiscreteSAC, SACConfig

    n = len(data)
    model = DiscreteSAC(n, SACConfig(), [np.random.default_rng(i) for i in range(n)],
                        processes=processes)
    agents = np.arange(n)
    for k in range(len(data[0][0])):  # one transition of every agent at a time, as in a run
        model.buffer.add(agents, *(np.stack([d[j][k] for d in data]) for j in range(5)))
    return model


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (0 if it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (float(fields[11]) + float(fields[12])) / os.sysconf("SC_CLK_TCK")


class _Load:
    """:class:`ForeignLoad` that counts the CPU of the training worker processes
    (:mod:`simstudy.sharding`, alive and not waited for) as this benchmark's own."""

    def __enter__(self) -> _Load:
        from simstudy.sharding import worker_pids

        self._pids = worker_pids()
        self._cpu0 = sum(_cpu_seconds(p) for p in self._pids)
        self._load = ForeignLoad().__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._load.__exit__(*exc)
        self.wall = self._load.wall
        workers = sum(_cpu_seconds(p) for p in self._pids) - self._cpu0
        self.foreign = max(0.0, self._load.foreign - workers / self.wall)


def _median(results: list[_Load]) -> _Load:
    return sorted(results, key=lambda r: r.wall)[len(results) // 2]


def _modes(thread_counts: list[int]) -> list[tuple[str, int, int]]:
    """(label, torch threads, processes): each thread count as torch's own intra-op threads
    and, above one, as that many processes of one torch thread each (the sharded training of
    :mod:`simstudy.sharding`, the same bits as one process)."""
    modes = []
    for t in thread_counts:
        modes.append((f"{t} torch thread{'s' if t > 1 else ''}", t, 1))
    for t in thread_counts:
        if t > 1:
            modes.append((f"{t} processes x 1 torch thread", 1, t))
    return modes


def training_grid(agent_counts: list[int], thread_counts: list[int], updates: int,
                  repeats: int, plain_agents: int, plain_updates: int) -> None:
    """Agent-updates per second of the batched model for every agent count and mode (runs of
    the modes interleaved, so that they see the same load), and the plain one-by-one baseline
    at ``plain_agents`` agents, each beside its foreign load."""
    from simstudy.sharding import usable_cores

    torch.set_flush_denormal(True)  # as protocol.run_study does, for both implementations
    print(f"\ntraining throughput: batch 256, 7,500 transitions per agent, {updates} updates "
          f"per run, median of {repeats} runs (min-max), the modes' runs interleaved; foreign "
          "load = cores other processes kept busy (the training worker processes count as "
          "this benchmark's own)")
    print(f"  {'agents':>6s} {'mode':>30s} {'ms/update':>10s} {'agent-updates/s':>24s} "
          f"{'foreign load (cores)':>21s}")
    best: dict[int, tuple[float, str]] = {}
    rng = np.random.default_rng(0)
    data = {n: _buffers(n, 7500, rng) for n in sorted(set(agent_counts) | {plain_agents})}
    batched_rate: dict[tuple[int, str], float] = {}
    modes = _modes(thread_counts)
    threads0 = torch.get_num_threads()
    for n in agent_counts:
        model = _batched_model(data[n])
        runs: dict[str, list[_Load]] = {label: [] for label, _, _ in modes}
        for _label, threads, processes in modes:  # warm-up (and start the worker processes)
            torch.set_num_threads(threads)
            model.train(20, processes=processes)
        for _ in range(repeats):
            for label, threads, processes in modes:
                torch.set_num_threads(threads)
                with _Load() as load:
                    model.train(updates, processes=processes)
                runs[label].append(load)
        for label, _, _ in modes:
            med = _median(runs[label])
            rate = n * updates / med.wall
            rates = sorted(n * updates / r.wall for r in runs[label])
            batched_rate[(n, label)] = rate
            if rate > best.get(n, (0.0, ""))[0]:
                best[n] = (rate, label)
            loads = ", ".join(f"{r.foreign:.2f}" for r in runs[label])
            print(f"  {n:6d} {label:>30s} {med.wall / updates * 1e3:10.2f} "
                  f"{rate:8.0f} ({rates[0]:5.0f}-{rates[-1]:5.0f}) "
                  f"{med.foreign:10.2f} (runs: {loads})")
    torch.set_num_threads(threads0)
    print(f"\nplain one-by-one baseline (cleanrl layout), {plain_agents} agents x "
          f"{plain_updates} updates each")
    cfg_entropy = 0.98 * np.log(3)
    plain_rate = {}
    for threads in thread_counts:
        torch.set_num_threads(threads)
        plain = [PlainSAC(i, data[plain_agents][i], cfg_entropy) for i in range(plain_agents)]
        for p in plain:
            for _ in range(5):
                p.update()
        with _Load() as lp:
            for p in plain:
                for _ in range(plain_updates):
                    p.update()
        plain_rate[threads] = plain_agents * plain_updates / lp.wall
        print(f"  {threads} torch thread(s): {lp.wall / plain_updates / plain_agents * 1e3:6.2f} "
              f"ms per agent-update ({plain_rate[threads]:5.0f} agent-updates/s; foreign load "
              f"{lp.foreign:.2f} cores)")
    torch.set_num_threads(threads0)
    fastest = max(plain_rate, key=lambda t: plain_rate[t])
    print(f"batched / plain at {plain_agents} agents (plain at its fastest, {fastest} torch "
          "thread(s)): " + ", ".join(
              f"{label} {rate / plain_rate[fastest]:.1f}x"
              for (n, label), rate in batched_rate.items() if n == plain_agents))
    print("\nfastest per agent count: " + "; ".join(
        f"{n} agents: {label} ({r:.0f}/s)" for n, (r, label) in sorted(best.items())))
    _print_configured(usable_cores(), agent_counts)


def _print_configured(cores: int, agent_counts: list[int]) -> None:
    import inspect

    from simstudy.config import StudyConfig
    from simstudy.protocol import run_study
    from simstudy.sac import AUTO_SHARD_MIN_UPDATES

    threads = StudyConfig.__dataclass_fields__["torch_threads"].default
    default = inspect.signature(run_study).parameters["train_processes"].default
    print(f"simulator: run_study(train_processes={default!r}) (simstudy run --train-processes): "
          f"processes = usable cores ({cores} here), at most one per agent "
          f"({', '.join(f'{n} agents: {min(cores, n)}' for n in agent_counts)}), one for "
          f"sessions under {AUTO_SHARD_MIN_UPDATES:,} updates and inside dask workers; "
          f"StudyConfig.torch_threads = {threads} each; chosen because processes of one "
          "torch thread do not change the bits of the results (torch's own threads do, see "
          "benchmarks/results/training_threads.txt) and measured fastest above")


_FAMILIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("GEMMs", ("bmm", "baddbmm", "mm", "addmm", "matmul")),
    ("activations", ("tanh", "tanh_backward", "clamp_min", "threshold_backward", "relu")),
    ("optimiser", ("_fused_adam_", "_foreach_lerp_", "lerp_")),
    ("data movement", ("cat", "copy_", "index_select", "contiguous", "clone", "_to_copy",
                       "to", "fill_", "zero_", "zeros", "zeros_like", "empty", "new_empty",
                       "empty_like", "repeat", "index_put_", "stack", "full_like", "ones",
                       "new_ones", "resize_", "empty_strided", "full", "scatter_",
                       "scatter_add_", "gather", "_index_put_impl_", "index")),
    ("views and dispatch", ("slice", "view", "transpose", "select", "as_strided", "unsqueeze",
                            "expand", "alias", "detach", "t", "reshape", "_unsafe_view",
                            "lift_fresh", "squeeze", "permute", "narrow", "unbind",
                            "_reshape_alias", "item", "_local_scalar_dense", "result_type")),
)
"""op families of the profile (aten op names); every other op counts as element-wise
arithmetic and reductions"""


def profile_update(n_agents: int, updates: int) -> None:
    """Where each millisecond of an update of ``n_agents`` agents goes, by op family, with one
    torch thread: wall time without the profiler, self CPU time of each op family with it (the
    same run), and Python overhead = wall minus op time."""
    from torch.profiler import ProfilerActivity, profile

    threads0 = torch.get_num_threads()
    torch.set_num_threads(1)
    model = _batched_model(_buffers(n_agents, 7500, np.random.default_rng(0)))
    model.train(20)
    with _Load() as load:
        model.train(updates)
    with profile(activities=[ProfilerActivity.CPU]) as prof, _Load() as pload:
        model.train(updates)
    torch.set_num_threads(threads0)
    family_of = {op: fam for fam, ops in _FAMILIES for op in ops}
    ms: dict[str, float] = {}
    calls: dict[str, int] = {}
    top: dict[str, list[tuple[float, str, int]]] = {}
    for ev in prof.key_averages():
        if not ev.key.startswith("aten::"):
            continue
        op = ev.key.removeprefix("aten::")
        fam = family_of.get(op, "element-wise and reductions")
        t = ev.self_cpu_time_total / 1e3 / updates  # ms per update
        ms[fam] = ms.get(fam, 0.0) + t
        calls[fam] = calls.get(fam, 0) + ev.count
        top.setdefault(fam, []).append((t, op, ev.count))
    wall = load.wall / updates * 1e3
    op_total = sum(ms.values())
    print(f"\nprofile: one update of {n_agents} agents, one torch thread, {updates} updates: "
          f"{wall:.2f} ms per update without the profiler (foreign load {load.foreign:.2f} "
          f"cores), {pload.wall / updates * 1e3:.2f} ms with it (foreign load "
          f"{pload.foreign:.2f}); op times = self CPU time under the profiler")
    print(f"  {'family':28s} {'ms/update':>9s} {'share':>6s} {'ops/update':>10s}  largest ops")
    for fam in [f for f, _ in _FAMILIES[:4]] + ["element-wise and reductions",
                                                 "views and dispatch"]:
        t = ms.get(fam, 0.0)
        biggest = ", ".join(f"{op} {v * 1e3:.0f} us ({c // updates})" for v, op, c in
                            sorted(top.get(fam, []), reverse=True)[:4])
        print(f"  {fam:28s} {t:9.3f} {100 * t / wall:5.1f}% {calls.get(fam, 0) / updates:10.0f}"
              f"  {biggest}")
    print(f"  {'Python overhead (wall - ops)':28s} {wall - op_total:9.3f} "
          f"{100 * (wall - op_total) / wall:5.1f}%")


def run_timing(preset_name: str, participants: int | None, backend: str | None) -> None:
    from simstudy import protocol

    cfg = protocol.preset(preset_name, participants=participants,
                          backend=backend)  # type: ignore[arg-type]
    with tempfile.TemporaryDirectory() as tmp, ForeignLoad() as load:
        protocol.run_study(cfg, Path(tmp) / "study", seed=0)
    t = protocol.run_timing
    other = load.wall - sum(t.values())
    print(f"run: preset {cfg.name}, {cfg.participants} participants, {cfg.backend} physics: "
          f"{load.wall:.1f} s wall (foreign load {load.foreign:.2f} cores)")
    for name in ("physics", "action", "human", "training"):
        print(f"  {name:9s} {t[name]:8.2f} s  ({100 * t[name] / load.wall:4.1f} %)")
    print(f"  {'other':9s} {other:8.2f} s  (set-up, logging, writing the folder)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="smoke")
    ap.add_argument("--participants", type=int)
    ap.add_argument("--backend", choices=["mujoco", "kinematic"])
    ap.add_argument("--agents", type=int, nargs="+", default=[16, 24, 96])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--updates", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--plain-agents", type=int, default=24)
    ap.add_argument("--plain-updates", type=int, default=100)
    ap.add_argument("--skip-run", action="store_true")
    ap.add_argument("--profile", action="store_true",
                    help="also show where each millisecond of an update goes (24 agents, and "
                         "one process's shard of them)")
    args = ap.parse_args()
    if not args.skip_run:
        run_timing(args.preset, args.participants, args.backend)
    training_grid(args.agents, args.threads, args.updates, args.repeats, args.plain_agents,
                  args.plain_updates)
    if args.profile:
        from simstudy.sharding import usable_cores

        profile_update(24, 100)
        shard = math.ceil(24 / min(usable_cores(), 24))
        if shard != 24:
            profile_update(shard, 100)  # what each process computes with the sharding


if __name__ == "__main__":
    main()
