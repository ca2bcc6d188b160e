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
states and generator states, runs the session, and sends back what changed (what a shard
carries is the model's business: :func:`simstudy.sac._train_shard`; this module only knows
processes, so that it imports nothing of the models). The replay buffers
and the acting path never leave the calling process.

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
from typing import Any, Literal

import numpy as np
import torch

__all__ = ["can_start_processes", "run_shards", "shard_bounds", "shutdown_workers",
           "usable_cores", "worker_pids"]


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
