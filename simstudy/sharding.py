"""Process-sharded training of :class:`~simstudy.sac.DiscreteSAC`: P cores, the same bits.

The agents of a :class:`~simstudy.sac.DiscreteSAC` are independent (each group of agents is a
batched model of its own agents), so an offline session can train them split into P contiguous
shards, each in its own process with one torch thread, and give the bits one process gives.
Threads do not do this job: torch's intra-op threads change the last bits of some kernels,
and a thread pool over the groups of agents scaled badly (Python's lock between
hundreds of small kernels).

Shard 0 trains in the calling process; the others in worker processes started once (``spawn``,
one torch thread each) and reused by every later session and model of the process. A worker
keeps nothing between calls: it receives the shard's packed replay rows, parameters, optimiser
states and generator states, runs the session, and sends back what changed. The first half of
this module knows only processes (:func:`run_shards` runs any module-level function over
payloads); the second half is what a shard of a :class:`~simstudy.sac.DiscreteSAC` carries
there and back (:func:`train_sharded`, called by :meth:`~simstudy.sac.DiscreteSAC.train`). The
replay buffers and the acting path never leave the calling process.

Where child processes cannot be started (a daemonic process such as a dask worker, whose
cores the cluster already schedules) or the model is not on the CPU, training runs in one
process, with no error. If a worker process dies, its shard is trained again in the calling
process (the shard's state was not changed there, so the bits are the same).
"""

from __future__ import annotations

import atexit
import itertools
import multiprocessing
import os
import threading
import warnings
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch

if TYPE_CHECKING:
    from simstudy.sac import DiscreteSAC, TrainingSession

__all__ = ["can_start_processes", "run_shards", "shard_bounds", "shutdown_workers",
           "train_sharded", "usable_cores", "worker_pids"]


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity, where the system reports one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def can_start_processes() -> bool:
    """Whether this process may start child processes (a daemonic one, such as a dask
    worker's, may not)."""
    return not multiprocessing.current_process().daemon


def shard_bounds(n_agents: int, processes: int | Literal["auto"],
                 device: torch.device | str = "cpu") -> list[tuple[int, int]]:
    """The agent ranges ``(lo, hi)`` of the shards: ``processes`` (``"auto"``: the usable
    cores) contiguous shards of nearly equal size, at most one per agent; one shard where
    child processes cannot be started or ``device`` is not the CPU."""
    p = usable_cores() if processes == "auto" else int(processes)
    if torch.device(device).type != "cpu" or not can_start_processes():
        p = 1
    p = max(1, min(p, n_agents))
    edges = np.linspace(0, n_agents, p + 1).round().astype(int)
    return [(int(lo), int(hi)) for lo, hi in itertools.pairwise(edges)]


# ------------------------------------------------------------------ the worker processes
_lock = threading.Lock()
_pool: ProcessPoolExecutor | None = None
_pool_size = 0


def _init_worker() -> None:
    torch.set_num_threads(1)


def _executor(workers: int) -> ProcessPoolExecutor:
    """The shared pool of at least ``workers`` worker processes (started on first use)."""
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < workers:
            if _pool is not None:
                _pool.shutdown()
            _pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_init_worker)
            _pool_size = workers
        return _pool


def worker_pids() -> list[int]:
    """Process ids of the running worker processes (for benchmarks that count their CPU)."""
    with _lock:
        if _pool is None:
            return []
        # the executor's own table of its processes (pid -> Process); None once shut down
        return sorted(int(pid) for pid in _pool._processes or {})


def shutdown_workers() -> None:
    """Stop the worker processes (also done at interpreter exit); the next sharded session
    starts new ones."""
    global _pool, _pool_size
    with _lock:
        if _pool is not None:
            _pool.shutdown()
        _pool, _pool_size = None, 0


atexit.register(shutdown_workers)


def _discard_broken_pool(pool: ProcessPoolExecutor) -> None:
    global _pool, _pool_size
    with _lock:
        if _pool is pool:
            _pool.shutdown(wait=False, cancel_futures=True)
            _pool, _pool_size = None, 0


def run_shards(train: Callable[..., dict[str, Any]], payloads: list[dict[str, Any]],
               on_chunk: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """``train(payload)`` of every shard: the first in this process (``on_chunk`` reports its
    progress), the others in the worker processes at the same time; returns the results in
    the order of ``payloads``. ``train`` is a module-level function (the workers import it by
    name) taking ``(payload, on_chunk=None)``. A shard whose worker process
    died is trained again in this process."""
    pool = _executor(len(payloads) - 1)
    futures: list[Future[dict[str, Any]]] = [pool.submit(train, p) for p in payloads[1:]]
    results = [train(payloads[0], on_chunk)]
    for payload, future in zip(payloads[1:], futures, strict=True):
        try:
            results.append(future.result())
        except BrokenProcessPool:
            warnings.warn("a training worker process died; its shard is trained again in "
                          "this process", RuntimeWarning, stacklevel=2)
            _discard_broken_pool(pool)
            results.append(train(payload))
    return results


# ------------------------------------------------------------------ SAC's shards
# What a shard of a DiscreteSAC carries to a worker process and back.
def _twin_rows(lo: int, hi: int, n: int) -> np.ndarray:
    return np.r_[lo:hi, n + lo : n + hi]


def _denormals_flushed() -> bool:
    """Whether this thread flushes denormal numbers to zero (``torch.set_flush_denormal``),
    which the workers must copy: it changes results."""
    return bool((torch.tensor([1e-310], dtype=torch.float64) * 1.0).item() == 0.0)


def _payload(model: DiscreteSAC, lo: int, hi: int, session: TrainingSession) -> dict[str, Any]:
    """Everything shard ``lo .. hi - 1`` needs to train, as NumPy arrays (plain pickles)."""
    n = model.n
    rows = {False: np.arange(lo, hi), True: _twin_rows(lo, hi, n)}
    opts: list[dict[str, Any] | None] = []
    for opt, twins in model.optimisers():
        params = opt.param_groups[0]["params"]
        if not opt.state:
            opts.append(None)
            continue
        states = [opt.state[p] for p in params]
        opts.append({"step": states[0]["step"].cpu().numpy(),
                     "moments": [(s["exp_avg"][rows[twins]].cpu().numpy(),
                                  s["exp_avg_sq"][rows[twins]].cpu().numpy())
                                 for s in states]})
    losses = model.losses
    return {
        "config": model.cfg,
        "target_entropy": model.target_entropy[lo:hi].cpu().numpy(),
        "losses": (losses.margin_weight[lo:hi], losses.nstep_weight[lo:hi],
                   losses.l2_weight[lo:hi], losses.margin, losses.nstep),
        "tensors": [[t.detach()[rows[twins]].cpu().numpy() for t in tensors]
                    for tensors, twins in model.trained_tensors()],
        "optimisers": opts,
        "rngs": [model.rngs[i].bit_generator.state for i in range(lo, hi)],
        "session": (session.data[lo:hi].numpy(), session.m_own, session.sizes[lo:hi],
                    session.demo_sizes[lo:hi], session.share[lo:hi], session.updates,
                    session.chunk),
        "flush_denormal": _denormals_flushed(),
    }


def _train_shard(payload: dict[str, Any],
                 on_chunk: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Train one shard as a model of its own agents; returns its new tensors, optimiser
    states, generator states and statistics (the worker processes' entry point)."""
    from simstudy.sac import DiscreteSAC, DQfDLosses, TrainingSession  # sac imports this module

    torch.set_flush_denormal(payload["flush_denormal"])  # the caller's setting (no-op there)
    m = len(payload["rngs"])
    model = DiscreteSAC(m, payload["config"], [np.random.default_rng(0) for _ in range(m)],
                        payload["target_entropy"])
    margin_w, nstep_w, l2_w, margin, nstep = payload["losses"]
    model.losses = DQfDLosses(margin_w, nstep_w, l2_w, margin=margin, nstep=nstep)
    with torch.no_grad():
        for (tensors, _), arrays in zip(model.trained_tensors(), payload["tensors"],
                                        strict=True):
            for t, a in zip(tensors, arrays, strict=True):
                t.copy_(torch.from_numpy(a))
    for (opt, _), saved in zip(model.optimisers(), payload["optimisers"], strict=True):
        if saved is None:
            continue
        for p, (avg, avg_sq) in zip(opt.param_groups[0]["params"], saved["moments"],
                                    strict=True):
            opt.state[p] = {"step": torch.from_numpy(saved["step"].copy()),
                            "exp_avg": torch.from_numpy(avg),
                            "exp_avg_sq": torch.from_numpy(avg_sq)}
    for r, state in zip(model.rngs, payload["rngs"], strict=True):
        r.bit_generator.state = state
    data, m_own, sizes, demo_sizes, share, updates, chunk = payload["session"]
    session = TrainingSession(torch.from_numpy(data), m_own, sizes, demo_sizes, share, updates,
                              chunk)
    sums = model.run_session(session, on_chunk)
    out_opts = []
    for opt, _ in model.optimisers():
        states = [opt.state[p] for p in opt.param_groups[0]["params"]]
        out_opts.append({"step": states[0]["step"].numpy(),
                         "moments": [(s["exp_avg"].numpy(), s["exp_avg_sq"].numpy())
                                     for s in states]})
    return {"tensors": [[t.detach().numpy() for t in tensors]
                        for tensors, _ in model.trained_tensors()],
            "optimisers": out_opts, "rngs": [r.bit_generator.state for r in model.rngs],
            "sums": sums.numpy()}


@torch.no_grad()
def _absorb(model: DiscreteSAC, lo: int, hi: int, result: dict[str, Any]) -> None:
    """Write a trained shard back into the rows ``lo .. hi - 1`` of ``model``."""
    n = model.n
    rows = {False: torch.arange(lo, hi), True: torch.from_numpy(_twin_rows(lo, hi, n))}
    for (tensors, twins), arrays in zip(model.trained_tensors(), result["tensors"],
                                        strict=True):
        for t, a in zip(tensors, arrays, strict=True):
            t[rows[twins]] = torch.from_numpy(a).to(t.device)
    for (opt, twins), saved in zip(model.optimisers(), result["optimisers"], strict=True):
        params = opt.param_groups[0]["params"]
        for p, (avg, avg_sq) in zip(params, saved["moments"], strict=True):
            if p not in opt.state:  # the session was the model's first
                opt.state[p] = {"step": torch.zeros((), dtype=torch.from_numpy(
                                    saved["step"]).dtype),
                                "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                                "exp_avg_sq": torch.zeros_like(p,
                                                               memory_format=torch.preserve_format)}
            state = opt.state[p]
            state["step"].copy_(torch.from_numpy(saved["step"]))
            state["exp_avg"][rows[twins]] = torch.from_numpy(avg).to(p.device)
            state["exp_avg_sq"][rows[twins]] = torch.from_numpy(avg_sq).to(p.device)
    for i, state in zip(range(lo, hi), result["rngs"], strict=True):
        model.rngs[i].bit_generator.state = state


def train_sharded(model: DiscreteSAC, bounds: list[tuple[int, int]], session: TrainingSession,
                  on_chunk: Callable[[int, int], None] | None = None) -> torch.Tensor:
    """One session of ``model`` with its agents split into the shards ``bounds``: shard 0 in
    this process (which reports the progress), the others in worker processes
    (:func:`run_shards`); returns the ``[4, N]`` statistic sums of
    :meth:`~simstudy.sac.DiscreteSAC.run_session`."""
    payloads = [_payload(model, lo, hi, session) for lo, hi in bounds]
    results = run_shards(_train_shard, payloads, on_chunk)
    for (lo, hi), result in zip(bounds, results, strict=True):
        _absorb(model, lo, hi, result)
    return torch.from_numpy(np.concatenate([r["sums"] for r in results], 1)).to(model.device)
