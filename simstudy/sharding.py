"""Process-sharded training of :class:`~simstudy.sac.DiscreteSAC`: P cores, the same bits.

The agents of a :class:`~simstudy.sac.DiscreteSAC` are independent (each group of agents is a
batched model of its own agents), so an offline session can train them split into P contiguous
shards, each in its own process with one torch thread, and give the bits one process gives.
Threads do not do this job: torch's intra-op threads change the last bits of some kernels,
and a thread pool over the groups of agents scaled badly (Python's lock between
hundreds of small kernels).

Shard 0 trains in the calling process; the others in worker processes started once (``spawn``,
one torch thread each, the caller's flushing of denormal numbers) and reused by every later
session and model of the process. A worker keeps nothing between calls: it receives the shard's
packed replay rows, parameters, optimiser states and generator states, runs the session, and
sends back what changed. This module knows processes (:func:`run_shards` runs a module-level
function over payloads) and the rows of a stacked model's tensors, Adam states and generators
(:func:`shard_state` there, :func:`load_shard_state`, :func:`whole_state`,
:func:`absorb_shard_state` back), and imports nothing of the models; what else a shard of a
:class:`~simstudy.sac.DiscreteSAC` carries (its config, losses, replay rows) is the model's
business (``DiscreteSAC._train_sharded``). The replay buffers and the acting path never leave
the calling process.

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
from typing import Any, Literal, TypeAlias

import numpy as np
import torch

__all__ = ["StackedOptimisers", "StackedTensors", "absorb_shard_state", "can_start_processes",
           "load_shard_state", "run_shards", "shard_bounds", "shard_state", "shutdown_workers",
           "usable_cores", "whole_state", "worker_pids"]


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


def _denormals_flushed() -> bool:
    """Whether this thread flushes denormal numbers to zero (``torch.set_flush_denormal``),
    which the workers must copy: it changes results."""
    return bool((torch.tensor([1e-310], dtype=torch.float64) * 1.0).item() == 0.0)


def _in_worker(train: Callable[[dict[str, Any]], dict[str, Any]], payload: dict[str, Any],
               flush_denormal: bool) -> dict[str, Any]:
    torch.set_flush_denormal(flush_denormal)  # the caller's setting
    return train(payload)


def run_shards(train: Callable[..., dict[str, Any]], payloads: list[dict[str, Any]],
               on_chunk: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """``train(payload)`` of every shard: the first in this process (``on_chunk`` reports its
    progress), the others in the worker processes at the same time, with this thread's
    flushing of denormal numbers; returns the results in the order of ``payloads``. ``train``
    is a module-level function (the workers import it by name) taking
    ``(payload, on_chunk=None)``. A shard whose worker process died is trained again in this
    process."""
    pool = _executor(len(payloads) - 1)
    flush = _denormals_flushed()
    futures: list[Future[dict[str, Any]]] = [pool.submit(_in_worker, train, p, flush)
                                             for p in payloads[1:]]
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


# ------------------------------------------------------------------ stacked models' shards
# The rows of agents lo .. hi - 1 of a batched model's tensors and Adam states, as NumPy arrays
# (plain pickles), there and back. A model describes its tensors as (tensors, twin-stacked)
# pairs: a twin-stacked [2N, ...] tensor holds critic 1 of every agent, then critic 2.
StackedTensors: TypeAlias = list[tuple[list[torch.Tensor], bool]]
"""a model's tensors, network by network, each with whether it is twin-stacked"""
StackedOptimisers: TypeAlias = list[tuple[torch.optim.Optimizer, bool]]
"""a model's optimisers, each with whether its parameters are twin-stacked"""


def _rows(lo: int, hi: int, n: int, twins: bool) -> np.ndarray:
    return np.r_[lo:hi, n + lo : n + hi] if twins else np.arange(lo, hi)


def shard_state(tensors: StackedTensors, optimisers: StackedOptimisers,
                rngs: list[np.random.Generator], lo: int, hi: int) -> dict[str, Any]:
    """The rows of agents ``lo .. hi - 1`` of a model of ``len(rngs)`` agents: its tensors,
    its optimisers' moments and step counts (``None`` for one that has not stepped yet) and
    its agents' generator states."""
    n = len(rngs)
    opts: list[dict[str, Any] | None] = []
    for opt, twins in optimisers:
        if not opt.state:
            opts.append(None)
            continue
        rows = _rows(lo, hi, n, twins)
        states = [opt.state[p] for p in opt.param_groups[0]["params"]]
        opts.append({"step": states[0]["step"].cpu().numpy(),
                     "moments": [(s["exp_avg"][rows].cpu().numpy(),
                                  s["exp_avg_sq"][rows].cpu().numpy()) for s in states]})
    return {"tensors": [[t.detach()[_rows(lo, hi, n, twins)].cpu().numpy() for t in ts]
                        for ts, twins in tensors],
            "optimisers": opts, "rngs": [rngs[i].bit_generator.state for i in range(lo, hi)]}


def load_shard_state(tensors: StackedTensors, optimisers: StackedOptimisers,
                     rngs: list[np.random.Generator], state: dict[str, Any]) -> None:
    """Give a new model of the shard's agents (in a worker process) a :func:`shard_state`."""
    with torch.no_grad():
        for (ts, _), arrays in zip(tensors, state["tensors"], strict=True):
            for t, a in zip(ts, arrays, strict=True):
                t.copy_(torch.from_numpy(a))
    for (opt, _), saved in zip(optimisers, state["optimisers"], strict=True):
        if saved is None:
            continue
        for p, (avg, avg_sq) in zip(opt.param_groups[0]["params"], saved["moments"],
                                    strict=True):
            opt.state[p] = {"step": torch.from_numpy(saved["step"].copy()),
                            "exp_avg": torch.from_numpy(avg),
                            "exp_avg_sq": torch.from_numpy(avg_sq)}
    for r, rng_state in zip(rngs, state["rngs"], strict=True):
        r.bit_generator.state = rng_state


def whole_state(tensors: StackedTensors, optimisers: StackedOptimisers,
                rngs: list[np.random.Generator]) -> dict[str, Any]:
    """All rows of a shard's model after training (in a worker process), as
    :func:`shard_state` gives them."""
    out_opts = []
    for opt, _ in optimisers:
        states = [opt.state[p] for p in opt.param_groups[0]["params"]]
        out_opts.append({"step": states[0]["step"].numpy(),
                         "moments": [(s["exp_avg"].numpy(), s["exp_avg_sq"].numpy())
                                     for s in states]})
    return {"tensors": [[t.detach().numpy() for t in ts] for ts, _ in tensors],
            "optimisers": out_opts, "rngs": [r.bit_generator.state for r in rngs]}


@torch.no_grad()
def absorb_shard_state(tensors: StackedTensors, optimisers: StackedOptimisers,
                       rngs: list[np.random.Generator], lo: int, hi: int,
                       state: dict[str, Any]) -> None:
    """Write a trained shard's :func:`whole_state` back into the rows ``lo .. hi - 1`` of the
    model of ``len(rngs)`` agents it was cut from."""
    n = len(rngs)
    for (ts, twins), arrays in zip(tensors, state["tensors"], strict=True):
        rows = torch.from_numpy(_rows(lo, hi, n, twins))
        for t, a in zip(ts, arrays, strict=True):
            t[rows] = torch.from_numpy(a).to(t.device)
    for (opt, twins), saved in zip(optimisers, state["optimisers"], strict=True):
        rows = torch.from_numpy(_rows(lo, hi, n, twins))
        for p, (avg, avg_sq) in zip(opt.param_groups[0]["params"], saved["moments"],
                                    strict=True):
            if p not in opt.state:  # the session was the model's first
                opt.state[p] = {"step": torch.zeros((), dtype=torch.from_numpy(
                                    saved["step"]).dtype),
                                "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                                "exp_avg_sq": torch.zeros_like(p,
                                                               memory_format=torch.preserve_format)}
            opt_state = opt.state[p]
            opt_state["step"].copy_(torch.from_numpy(saved["step"]))
            opt_state["exp_avg"][rows] = torch.from_numpy(avg).to(p.device)
            opt_state["exp_avg_sq"][rows] = torch.from_numpy(avg_sq).to(p.device)
    for i, rng_state in zip(range(lo, hi), state["rngs"], strict=True):
        rngs[i].bit_generator.state = rng_state
