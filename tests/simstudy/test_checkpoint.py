"""Checkpoints as .npz arrays plus JSON: exact round trips of nested agent state, no pickle, and
one clear line for a damaged or truncated file."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from simstudy.checkpoint import (  # noqa: E402
    CheckpointError,
    load_checkpoint,
    read_checkpoint_meta,
    save_checkpoint,
)
from simstudy.config import preset  # noqa: E402
from simstudy.protocol import run_study  # noqa: E402


def _same(a, b) -> None:
    """Equal in type, dtype, device and bits, recursively."""
    assert type(a) is type(b), (type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    elif isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and a.device == b.device and a.shape == b.shape
        assert a.requires_grad == b.requires_grad
        assert torch.equal(a.detach().view(-1).view(torch.uint8) if a.numel() else a.detach(),
                           b.detach().view(-1).view(torch.uint8) if b.numel() else b.detach())
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.flags.writeable
        assert a.tobytes() == b.tobytes()
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b)
    else:
        assert a == b


def _agent_state() -> dict:
    """A state like TeamAgents.state(): parameters, an Adam state_dict with int keys, buffers,
    generator states, and the odd values around them."""
    layer = torch.nn.Linear(4, 3)
    opt = torch.optim.Adam(layer.parameters(), lr=3e-4, eps=1e-4)
    layer(torch.randn(5, 4)).sum().backward()
    opt.step()
    rng = np.random.default_rng(12345)
    rng.random(7)
    return {
        "sac": {
            "actor": [t.detach().clone() for t in layer.parameters()],
            "log_alpha": torch.tensor(-0.5, dtype=torch.float64),
            "opt": [opt.state_dict()],
            "buffer": {"obs": rng.random((3, 4, 2)).astype(np.float32),
                       "fortran": np.asfortranarray(rng.random((3, 2))),
                       "sizes": np.array([3, 0], np.int64), "cursor": np.int64(2),
                       "flags": np.array([True, False])},
            "rngs": [rng.bit_generator.state],
        },
        "amac": None,
        "scalars": [np.float64(0.1), np.float32(1 / 3), 0.1, -0.0, float("inf"),
                    float("nan"), 2**100, True, "Λ \"quoted\" \\", ""],
        "backend": (np.zeros((2, 2)), np.ones((2, 2))),
        "odd": {1: "int key", (2, 3): "tuple key", "__tuple__": "a tag as a key"},
    }


def test_nested_state_round_trips_exactly(tmp_path):
    state = _agent_state()
    path = save_checkpoint(tmp_path / "c.npz", state, meta={"fingerprint": "abc", "stage": 2})
    meta, again = load_checkpoint(path)
    assert meta == {"fingerprint": "abc", "stage": 2}
    assert read_checkpoint_meta(path) == meta
    _same(state, again)
    # the optimiser loads the restored state_dict
    layer = torch.nn.Linear(4, 3)
    opt = torch.optim.Adam(layer.parameters(), lr=1.0)
    opt.load_state_dict(again["sac"]["opt"][0])
    assert opt.state_dict()["param_groups"][0]["betas"] == (0.9, 0.999)
    # and the generator continues where it stopped
    a, b = np.random.default_rng(), np.random.default_rng()
    a.bit_generator.state = state["sac"]["rngs"][0]
    b.bit_generator.state = again["sac"]["rngs"][0]
    assert a.random() == b.random()


def test_the_file_is_an_npz_of_arrays_and_json_without_pickles(tmp_path):
    path = save_checkpoint(tmp_path / "c.npz", _agent_state())
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        doc = json.loads(z.read("state.json"))
    assert names[0] == "state.json" and all(n.startswith("arrays/") for n in names[1:])
    assert doc["state"]["sac"]["rngs"][0]["bit_generator"] == "PCG64"
    with np.load(path, allow_pickle=False) as z:  # every array member loads without pickle
        assert all(isinstance(z[n], np.ndarray) for n in z.files if n != "state.json")


def test_what_cannot_be_stored_is_refused(tmp_path):
    with pytest.raises(TypeError, match=r"state\['x'\]: a object cannot be checkpointed"):
        save_checkpoint(tmp_path / "c.npz", {"x": object()})
    with pytest.raises(TypeError, match="an array of Python objects"):
        save_checkpoint(tmp_path / "c.npz", {"x": np.array([None])})
    assert not (tmp_path / "c.npz").exists()


def _damaged_line(path: Path) -> str:
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: the checkpoint is damaged")
    assert "delete it to rerun without resuming" in message
    return message


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.99])
def test_a_truncated_checkpoint_is_one_line(tmp_path, keep):
    path = save_checkpoint(tmp_path / "c.npz", _agent_state())
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    _damaged_line(path)


def test_every_flipped_byte_is_one_line_or_an_identical_state(tmp_path):
    state = _agent_state()
    path = save_checkpoint(tmp_path / "c.npz", state)
    data = path.read_bytes()
    refused = 0
    for pos in range(0, len(data), 7):  # every 7th byte, members, headers and directory alike
        mutant = bytearray(data)
        mutant[pos] ^= 0x10
        path.write_bytes(bytes(mutant))
        try:
            _, again = load_checkpoint(path)
        except CheckpointError as e:
            assert "\n" not in str(e) and "delete it" in str(e)
            refused += 1
        else:  # a byte the reader never uses (e.g. a timestamp of the zip directory)
            _same(state, again)
    # the rest are zip header fields that the reader does not use (times, versions, the local
    # copies of directory entries); measured: 755 of 887 flips refused
    assert refused > 0.75 * len(range(0, len(data), 7))


def test_a_run_refuses_a_damaged_checkpoint_in_one_line(tmp_path):
    cfg = preset("smoke", backend="kinematic")
    partial = run_study(cfg, tmp_path / "s", seed=4, stop_after=1)
    checkpoint = partial / "checkpoint.npz"
    checkpoint.write_bytes(checkpoint.read_bytes()[:-100])
    with pytest.raises(CheckpointError, match=r"checkpoint\.npz: the checkpoint is damaged"):
        run_study(cfg, tmp_path / "s", seed=4)
