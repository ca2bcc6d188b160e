"""Process-sharded training: P processes of one torch thread give the bits of one process."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from _sac_support import assert_same_training_state  # noqa: E402

from simstudy.sac import DiscreteSAC, DQfDLosses, SACConfig  # noqa: E402
from simstudy.sharding import shard_bounds, usable_cores  # noqa: E402


@pytest.fixture(autouse=True)
def _one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _model(n: int, dtype: str, order: str, processes: int) -> DiscreteSAC:
    """``n`` agents: plain SAC (no transfer, and what PPR trains), LfD with a demonstration
    share, LfD with DQfD's three losses on, each with its own target entropy and buffer size."""
    cfg = SACConfig(dtype=dtype, update_order=order, batch_size=64)  # type: ignore[arg-type]
    model = DiscreteSAC(n, cfg, [np.random.default_rng(70 + i) for i in range(n)],
                        np.linspace(0.4, 1.0, n), processes=processes)
    on = (np.arange(n) % 3 == 2).astype(float)
    model.losses = DQfDLosses(on * 0.5, on * 0.3, on * 1e-3, nstep=3)
    data = np.random.default_rng(12)
    for step in range(60):
        agents = np.arange(n)[np.arange(n) <= step % 11 + 40]  # different buffer sizes
        k = len(agents)
        obs = data.normal(size=(k, 4)) * 0.05
        model.buffer.add(agents, obs, data.integers(0, 3, k), -np.ones(k), obs + 0.01,
                         (data.random(k) < 0.05).astype(float))
    demo = np.random.default_rng(13)
    for _ in range(20):
        obs = demo.normal(size=(n, 4)) * 0.05
        model.demos.add(np.arange(n), obs, demo.integers(0, 3, n), np.ones(n), obs + 0.01,
                        (demo.random(n) < 0.1).astype(float))
    return model


def _share(n: int) -> np.ndarray:
    return np.where(np.arange(n) % 3 == 0, 0.0, 0.5 - 0.1 * (np.arange(n) % 2))


@pytest.mark.parametrize("order", ["joint", "sequential"])
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_shards_give_the_bits_of_one_process(dtype, order):
    n = 7
    runs = []
    for processes in (1, 2, 3):
        model = _model(n, dtype, order, processes)
        # the first session creates the optimiser states (in the shards), the second continues
        # them; then one more in this process only
        first = model.train(9, chunk=4, demo_share=_share(n))
        second = model.train(6, chunk=4, demo_share=_share(n))
        third = model.train(3, demo_share=_share(n), processes=1)
        runs.append((model, (first, second, third)))
    (reference, ref_stats), *others = runs
    for model, stats in others:
        assert_same_training_state(reference, model)
        for mine, theirs in zip(stats, ref_stats, strict=True):
            for field in ("critic_loss", "actor_loss", "alpha", "entropy"):
                np.testing.assert_array_equal(getattr(mine, field), getattr(theirs, field))


def test_24_agents_in_two_shards_of_12():
    # float32 at 24 agents: a lone [24] temperature vector would put agents 0-15 in the
    # fused Adam kernel's vector body and 16-23 in its scalar tail (a shard of 12: all in the
    # tail), which differ in the last bit; the padded temperature keeps every agent alike
    models = []
    for processes in (1, 2):
        cfg = SACConfig(batch_size=64)
        model = DiscreteSAC(24, cfg, [np.random.default_rng(90 + i) for i in range(24)],
                            processes=processes)
        data = np.random.default_rng(3)
        for _ in range(50):
            obs = data.normal(size=(24, 4)) * 0.05
            model.buffer.add(np.arange(24), obs, data.integers(0, 3, 24), -np.ones(24),
                             obs + 0.01, (data.random(24) < 0.05).astype(float))
        model.train(30)
        models.append(model)
    assert_same_training_state(*models)


def test_shard_bounds():
    assert shard_bounds(24, 2) == [(0, 12), (12, 24)]
    assert shard_bounds(7, 3) == [(0, 2), (2, 5), (5, 7)]
    assert shard_bounds(2, 5) == [(0, 1), (1, 2)]  # at most one shard per agent
    assert len(shard_bounds(100, "auto")) == usable_cores()
    assert shard_bounds(24, 2, device="cuda") == [(0, 24)]  # only the CPU is sharded
    with pytest.raises(ValueError, match="processes must be"):
        DiscreteSAC(2, SACConfig(), [np.random.default_rng(0)] * 2, processes=0)


def _train_in_daemon(processes: int) -> list[np.ndarray]:
    """Train with ``processes`` inside a daemonic process (a pool worker, as a dask worker)."""
    assert multiprocessing.current_process().daemon
    torch.set_num_threads(1)
    assert shard_bounds(24, processes) == [(0, 24)]
    model = _model(5, "float64", "joint", processes)
    model.train(5, demo_share=_share(5))
    return [t.detach().numpy() for t in model.actor.parameters()]


def test_daemonic_process_trains_in_one_process():
    # a daemonic process cannot start children: training falls back to one process, no error
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        inside = pool.apply(_train_in_daemon, (2,))
    model = _model(5, "float64", "joint", 1)
    model.train(5, demo_share=_share(5))
    for a, b in zip(inside, model.actor.parameters(), strict=True):
        np.testing.assert_array_equal(a, b.detach().numpy())


def test_a_study_folder_is_the_same_bytes_for_any_process_count(tmp_path):
    from simstudy.config import preset
    from simstudy.protocol import run_study

    cfg = preset("smoke", backend="kinematic")
    one = run_study(cfg, tmp_path / "one", seed=4, train_processes=1)
    two = run_study(cfg, tmp_path / "two", seed=4, train_processes=2)
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    for f in files:
        assert (one / f).read_bytes() == (two / f).read_bytes(), f


def test_auto_trains_a_short_session_in_one_process(monkeypatch):
    from simstudy import sac

    seen = []
    monkeypatch.setattr(sac, "shard_bounds", lambda n, p, device: seen.append(p) or [(0, n)])
    model = sac.DiscreteSAC(4, sac.SACConfig(batch_size=8),
                            [np.random.default_rng(i) for i in range(4)], processes="auto")
    for i in range(4):
        model.buffer.add(np.array([i]), np.zeros((1, 4)), np.array([0]), np.array([-1.0]),
                         np.zeros((1, 4)), np.array([0.0]))
    model.train(10)
    assert seen == [1]
