"""Timing of a simulated study and the training throughput of batched SAC.

Prints, for one run of ``simstudy`` (preset, participants and physics configurable), the wall
time spent in physics, action selection, the simulated humans and training; then agent-updates
per second of the batched model (:class:`simstudy.sac.DiscreteSAC`) for 16, 24 and 96 agents
at 1 and 2 torch threads and with 2 processes of one torch thread each (the sharded training of
:mod:`simstudy.sharding`), for this working tree's ``simstudy`` and, beside it in the same run,
for the ``simstudy`` of an earlier commit (``--baseline``, default: the last commit before the
update of issue 23; its package is taken out of git into a temporary folder). Each
implementation trains in a process of its own (started once, its models built and warmed up
there), the runs of both and of every mode interleaved so that they see the same load. Then
the ratio to training the agents one after another with a plain per-agent PyTorch
implementation (cleanrl layout: ``nn.Module`` networks, three Adam optimisers, a per-parameter
Polyak loop), and the configuration the simulator uses. With ``--profile``: where each
millisecond of an update goes, by op family (GEMMs, activations, element-wise, data movement,
optimiser, Python overhead = wall minus op time), for 24 agents and for one process's shard of
them, for both implementations. Every figure has the foreign CPU load beside it (cores kept
busy by other processes: the system's CPU counters minus the CPU time of the measuring process
and of its training worker processes), because on a shared 2-core machine it changes every
number; only figures with a foreign load near 0 are fit to quote.

Usage (from the repository root)::

    python benchmarks/bench_sim.py [--preset smoke] [--participants N]
        [--backend mujoco|kinematic] [--agents 16 24 96] [--threads 1 2] [--updates 300]
        [--repeats 3] [--baseline COMMIT | --no-baseline] [--plain-agents 24]
        [--plain-updates 100] [--skip-run] [--profile]
"""

from __future__ import annotations

import argparse
import io
import math
import multiprocessing
import os
import subprocess
import sys
import tarfile
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np
import torch
from _load import ForeignLoad
from torch import nn

if TYPE_CHECKING:
    from simstudy.sac import DiscreteSAC

REPO = Path(__file__).resolve().parents[1]

BASELINE = "55742717abe479d3ebe50dd8a5422596313f15c3"
"""the last commit before issue 23's faster update (``simstudy/sac.py`` as of db2a2bd)"""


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


def _own_cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


class _Load:
    """:class:`ForeignLoad` that counts the CPU of the training worker processes
    (:mod:`simstudy.sharding`, alive and not waited for) as this benchmark's own; ``cpu`` is
    the CPU seconds of this process and those workers (less sensitive to a foreign load than
    the wall time: it misses the time spent waiting for a core, not the caches shared with
    the other processes)."""

    def __enter__(self) -> _Load:
        from simstudy.sharding import worker_pids

        self._pids = worker_pids()
        self._workers0 = sum(_cpu_seconds(p) for p in self._pids)
        self._own0 = _own_cpu_seconds()
        self._load = ForeignLoad().__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._load.__exit__(*exc)
        self.wall = self._load.wall
        workers = sum(_cpu_seconds(p) for p in self._pids) - self._workers0
        self.cpu = workers + _own_cpu_seconds() - self._own0
        self.foreign = max(0.0, self._load.foreign - workers / self.wall)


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


# ------------------------------------------------ an implementation in a process of its own
_models: dict[int, DiscreteSAC] = {}
"""the models of an implementation's process, by agent count (built on first use)"""


def _use_package(root: str) -> None:
    """Initialiser of an implementation's process: import ``simstudy`` from ``root``."""
    sys.path.insert(0, root)
    torch.set_flush_denormal(True)  # as protocol.run_study does, for every implementation


def _model(n: int, modes: list[tuple[str, int, int]]) -> DiscreteSAC:
    """The model of ``n`` agents of this process, warmed up in every mode on first use (which
    also starts the training worker processes)."""
    if n not in _models:
        # 7,500 transitions per agent, the same for every implementation
        _models[n] = _batched_model(_buffers(n, 7500, np.random.default_rng(n)))
        for _, threads, processes in modes:
            torch.set_num_threads(threads)
            _models[n].train(20, processes=processes)
    return _models[n]


def _timed_training(n: int, threads: int, processes: int, updates: int,
                    modes: list[tuple[str, int, int]]) -> tuple[float, float, float]:
    """Wall seconds of ``updates`` updates of this process's model of ``n`` agents, the CPU
    seconds of this process and its training workers, and the foreign load meanwhile."""
    model = _model(n, modes)
    torch.set_num_threads(threads)
    with _Load() as load:
        model.train(updates, processes=processes)
    return load.wall, load.cpu, load.foreign


def _stop_training_workers() -> None:
    """Stop this process's training worker processes: a ``multiprocessing`` child waits for
    its own children at exit and runs no ``atexit`` handler, so they would keep it alive."""
    from simstudy.sharding import shutdown_workers

    shutdown_workers()


def _profile_in_process(n_agents: int, updates: int) -> str:
    out = io.StringIO()
    profile_update(n_agents, updates, out)
    return out.getvalue()


class Implementation:
    """``simstudy`` from a source folder, in a process of its own (``spawn``: nothing of the
    other implementation is imported there)."""

    def __init__(self, label: str, root: Path) -> None:
        self.label = label
        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_use_package, initargs=(str(root),))

    def time(self, n: int, threads: int, processes: int, updates: int,
             modes: list[tuple[str, int, int]]) -> tuple[float, float, float]:
        return self._pool.submit(_timed_training, n, threads, processes, updates,
                                 modes).result()

    def profile(self, n_agents: int, updates: int) -> str:
        return self._pool.submit(_profile_in_process, n_agents, updates).result()

    def close(self) -> None:
        self._pool.submit(_stop_training_workers).result()
        self._pool.shutdown()


def _checkout(commit: str, into: Path) -> Path:
    """The ``simstudy`` and ``hrcstats`` packages of ``commit`` in the folder ``into``."""
    try:
        sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify",
                              f"{commit}^{{commit}}"], capture_output=True, text=True,
                             check=True).stdout.strip()
        tar = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", sha,
                              "simstudy", "hrcstats"], capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        raise SystemExit(f"--baseline {commit!r} is not a commit of {REPO} with simstudy/ and "
                         "hrcstats/ (give a commit hash, e.g. the default "
                         f"{BASELINE[:7]})") from None
    with tarfile.open(fileobj=io.BytesIO(tar)) as archive:
        archive.extractall(into, filter="data")
    return into


def training_grid(agent_counts: list[int], thread_counts: list[int], updates: int,
                  repeats: int, plain_agents: int, plain_updates: int,
                  implementations: list[Implementation]) -> None:
    """Agent-updates per second of the batched model of every implementation for every agent
    count and mode (the runs of all interleaved, so that they see the same load), the ratio
    of the first implementation to the others, and the plain one-by-one baseline at
    ``plain_agents`` agents, each beside its foreign load."""
    from simstudy.sharding import usable_cores

    print(f"\ntraining throughput: batch 256, 7,500 transitions per agent, {updates} updates "
          f"per run, median of {repeats} runs by wall time (min-max), the runs of every "
          "implementation and mode interleaved; cpu = CPU ms per update of the measuring "
          "process and its training workers; foreign load = cores other processes kept busy "
          "(the training worker processes count as the measured process's own)")
    print(f"  {'agents':>6s} {'implementation':>16s} {'mode':>30s} {'ms/update':>10s} "
          f"{'agent-updates/s':>24s} {'cpu':>7s} {'foreign load (cores)':>21s}")
    modes = _modes(thread_counts)
    best: dict[int, tuple[float, str]] = {}
    rate: dict[tuple[int, str, str], tuple[float, float]] = {}  # wall, CPU agent-updates/s
    for n in agent_counts:
        runs: dict[tuple[str, str], list[tuple[float, float, float]]] = {
            (impl.label, label): [] for impl in implementations for label, _, _ in modes}
        for _ in range(repeats):
            for impl in implementations:
                for label, threads, processes in modes:
                    runs[(impl.label, label)].append(
                        impl.time(n, threads, processes, updates, modes))
        for impl in implementations:
            for label, _, _ in modes:
                walls = sorted(runs[(impl.label, label)])
                wall, cpu, foreign = walls[len(walls) // 2]
                rate[(n, impl.label, label)] = (n * updates / wall, n * updates / cpu)
                if impl is implementations[0] and n * updates / wall > best.get(n, (0.0, ""))[0]:
                    best[n] = (n * updates / wall, label)
                loads = ", ".join(f"{f:.2f}" for *_, f in runs[(impl.label, label)])
                print(f"  {n:6d} {impl.label:>16s} {label:>30s} {wall / updates * 1e3:10.2f} "
                      f"{n * updates / wall:8.0f} ({n * updates / walls[-1][0]:5.0f}-"
                      f"{n * updates / walls[0][0]:5.0f}) {cpu / updates * 1e3:7.2f} "
                      f"{foreign:10.2f} (runs: {loads})")
        first = implementations[0].label
        for other in implementations[1:]:
            ratios = [(rate[(n, first, label)][0] / rate[(n, other.label, label)][0],
                       rate[(n, first, label)][1] / rate[(n, other.label, label)][1])
                      for label, _, _ in modes]
            print(f"  {first} / {other.label} at {n} agents (wall; CPU time): " + ", ".join(
                f"{label} {w:.2f}x; {c:.2f}x"
                for (label, _, _), (w, c) in zip(modes, ratios, strict=True)))
    print(f"\nplain one-by-one baseline (cleanrl layout), {plain_agents} agents x "
          f"{plain_updates} updates each")
    torch.set_flush_denormal(True)  # as protocol.run_study does
    threads0 = torch.get_num_threads()
    data = _buffers(plain_agents, 7500, np.random.default_rng(plain_agents))
    cfg_entropy = 0.98 * np.log(3)
    plain_rate = {}
    for threads in thread_counts:
        torch.set_num_threads(threads)
        plain = [PlainSAC(i, data[i], cfg_entropy) for i in range(plain_agents)]
        for p in plain:
            for _ in range(5):
                p.update()
        with ForeignLoad() as lp:
            for p in plain:
                for _ in range(plain_updates):
                    p.update()
        plain_rate[threads] = plain_agents * plain_updates / lp.wall
        print(f"  {threads} torch thread(s): {lp.wall / plain_updates / plain_agents * 1e3:6.2f} "
              f"ms per agent-update ({plain_rate[threads]:5.0f} agent-updates/s; foreign load "
              f"{lp.foreign:.2f} cores)")
    torch.set_num_threads(threads0)
    fastest = max(plain_rate, key=lambda t: plain_rate[t])
    if plain_agents in agent_counts:
        for impl in implementations:
            ratios = [rate[(plain_agents, impl.label, label)][0] / plain_rate[fastest]
                      for label, _, _ in modes]
            print(f"{impl.label}: batched / plain at {plain_agents} agents (plain at its "
                  f"fastest, {fastest} torch thread(s)): " + ", ".join(
                      f"{label} {r:.1f}x" for (label, _, _), r in zip(modes, ratios, strict=True)))
    print(f"\nfastest per agent count ({implementations[0].label}): " + "; ".join(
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


def profile_update(n_agents: int, updates: int, out: TextIO = sys.stdout) -> None:
    """Where each millisecond of an update of ``n_agents`` agents goes, by op family, with one
    torch thread: wall time without the profiler, self CPU time of each op family with it (the
    same run), and Python overhead = wall minus op time; printed to ``out``."""
    from torch.profiler import ProfilerActivity, profile

    threads0 = torch.get_num_threads()
    torch.set_num_threads(1)
    model = _batched_model(_buffers(n_agents, 7500, np.random.default_rng(n_agents)))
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
    print(f"profile: one update of {n_agents} agents, one torch thread, {updates} updates: "
          f"{wall:.2f} ms per update without the profiler (foreign load {load.foreign:.2f} "
          f"cores), {pload.wall / updates * 1e3:.2f} ms with it (foreign load "
          f"{pload.foreign:.2f}); op times = self CPU time under the profiler", file=out)
    print(f"  {'family':28s} {'ms/update':>9s} {'share':>6s} {'ops/update':>10s}  largest ops",
          file=out)
    for fam in [f for f, _ in _FAMILIES[:4]] + ["element-wise and reductions",
                                                 "views and dispatch"]:
        t = ms.get(fam, 0.0)
        biggest = ", ".join(f"{op} {v * 1e3:.0f} us ({c // updates})" for v, op, c in
                            sorted(top.get(fam, []), reverse=True)[:4])
        print(f"  {fam:28s} {t:9.3f} {100 * t / wall:5.1f}% {calls.get(fam, 0) / updates:10.0f}"
              f"  {biggest}", file=out)
    print(f"  {'Python overhead (wall - ops)':28s} {wall - op_total:9.3f} "
          f"{100 * (wall - op_total) / wall:5.1f}%", file=out)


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
    ap.add_argument("--baseline", default=BASELINE,
                    help="commit whose simstudy trains beside this tree's (default: the last "
                         "commit before issue 23's faster update)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="time this tree's simstudy only")
    ap.add_argument("--plain-agents", type=int, default=24)
    ap.add_argument("--plain-updates", type=int, default=100)
    ap.add_argument("--skip-run", action="store_true")
    ap.add_argument("--profile", action="store_true",
                    help="also show where each millisecond of an update goes (24 agents, and "
                         "one process's shard of them), for every implementation")
    args = ap.parse_args()
    if not args.skip_run:
        run_timing(args.preset, args.participants, args.backend)
    with tempfile.TemporaryDirectory() as tmp:
        implementations = [Implementation("this tree", REPO)]
        if not args.no_baseline:
            root = _checkout(args.baseline, Path(tmp))
            implementations.append(Implementation(args.baseline[:7], root))
        try:
            training_grid(args.agents, args.threads, args.updates, args.repeats,
                          args.plain_agents, args.plain_updates, implementations)
            if args.profile:
                from simstudy.sharding import usable_cores

                shard = math.ceil(24 / min(usable_cores(), 24))
                for n in sorted({24, shard}, reverse=True):  # shard: what each process computes
                    for impl in implementations:
                        print(f"\n{impl.label}: " + impl.profile(n, 100), end="")
        finally:
            for impl in implementations:
                impl.close()


if __name__ == "__main__":
    main()
