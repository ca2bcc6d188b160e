"""Checkpoints without pickle: nested state as ``.npz`` arrays plus JSON, loading no code.

A checkpoint file is an ``.npz`` archive (a zip of ``.npy`` members, as :func:`numpy.savez`
writes) with one more member, ``state.json``: the state's structure and every plain value.
Arrays and tensors are the ``.npy`` members, read back with ``allow_pickle=False``, so opening a
checkpoint never runs code from the file, whoever wrote it.

What a state may hold (what :meth:`simstudy.session.Session.state` returns: counters, records,
the agents' ``state()`` with torch optimiser ``state_dict()`` s, random generators' states):

=========================  ==================================================================
value                      stored as
=========================  ==================================================================
``None``, bool, str        JSON
int                        JSON (any size: a PCG64 state is a 128-bit integer)
float                      JSON (``repr`` round-trips exactly); NaN and infinities tagged
list                       JSON array
tuple                      ``{"__tuple__": [...]}``
dict with str keys         JSON object (keys starting with ``__`` force the next form)
other dict                 ``{"__items__": [[key, value], ...]}`` (optimisers' int keys)
numpy array                ``{"__array__": i}``: member ``arrays/i.npy``
numpy scalar               ``{"__scalar__": i}``: a 0-d array member, read back as the scalar
torch tensor               ``{"__tensor__": i, "device": ..., "requires_grad": ...}``
=========================  ==================================================================

:func:`load_checkpoint` returns the state exactly as it was saved (the same types, dtypes,
devices and bits), so a run resumed from it continues bit for bit. A damaged or truncated file
is one :class:`CheckpointError` line naming the file and what to do.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import torch

from simstudy.errors import SimStudyError, disk_error

__all__ = ["CheckpointError", "load_checkpoint", "read_checkpoint_meta", "save_checkpoint"]

_STATE = "state.json"
_TAGS = ("__tuple__", "__items__", "__array__", "__scalar__", "__tensor__", "__float__")


class CheckpointError(SimStudyError):
    """A checkpoint file cannot be read back (damaged, truncated, or not a checkpoint)."""


# ---------------------------------------------------------------------------- encoding
class _Encoder:
    def __init__(self) -> None:
        self.arrays: list[np.ndarray] = []

    def _member(self, array: np.ndarray, where: str) -> int:
        if array.dtype.hasobject:
            raise TypeError(f"{where}: an array of Python objects cannot be checkpointed")
        self.arrays.append(array)
        return len(self.arrays) - 1

    def encode(self, value: Any, where: str = "state") -> Any:
        if isinstance(value, np.generic):  # first: np.float64 is also a float
            return {"__scalar__": self._member(np.asarray(value), where)}
        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, int):
            return int(value)
        if isinstance(value, float):
            if math.isfinite(value):
                return float(value)
            return {"__float__": repr(float(value))}
        if isinstance(value, list):
            return [self.encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, tuple):
            return {"__tuple__": [self.encode(v, f"{where}[{i}]") for i, v in enumerate(value)]}
        if isinstance(value, dict):
            if all(isinstance(k, str) and not k.startswith("__") for k in value):
                return {k: self.encode(v, f"{where}[{k!r}]") for k, v in value.items()}
            return {"__items__": [[self.encode(k, f"{where} key"),
                                   self.encode(v, f"{where}[{k!r}]")] for k, v in value.items()]}
        if isinstance(value, np.ndarray):
            return {"__array__": self._member(value, where)}
        if isinstance(value, torch.Tensor):
            t = value.detach()
            return {"__tensor__": self._member(t.cpu().numpy(), where), "device": str(t.device),
                    "requires_grad": bool(value.requires_grad)}
        raise TypeError(f"{where}: a {type(value).__name__} cannot be checkpointed")


def _decode(value: Any, arrays: Any) -> Any:
    if isinstance(value, list):
        return [_decode(v, arrays) for v in value]
    if not isinstance(value, dict):
        return value
    if len(value) >= 1 and next(iter(value)) in _TAGS:
        tag, body = next(iter(value.items()))
        if tag == "__tuple__":
            return tuple(_decode(v, arrays) for v in body)
        if tag == "__items__":
            return {_decode(k, arrays): _decode(v, arrays) for k, v in body}
        if tag == "__float__":
            return float(body)
        array = arrays[f"arrays/{int(body)}"]
        if not isinstance(array, np.ndarray):
            raise ValueError(f"member arrays/{body} is not an array")
        array = np.array(array, copy=True, order="K")  # writable, as it was saved
        if tag == "__array__":
            return array
        if tag == "__scalar__":
            return array[()]
        tensor = torch.from_numpy(array).to(value["device"])
        return tensor.requires_grad_() if value["requires_grad"] else tensor
    return {k: _decode(v, arrays) for k, v in value.items()}


# ---------------------------------------------------------------------------- files
def save_checkpoint(path: str | os.PathLike[str], state: Any, *,
                    meta: dict[str, Any] | None = None) -> Path:
    """Write ``state`` (and ``meta``, plain JSON values) to ``path`` atomically: the file is
    complete or absent, never half-written (a temporary file renamed over it).

    Raises
    ------
    simstudy.errors.SimStudyError
        The disk refuses (full, read-only, no permission): one line naming the file; the
        temporary file is removed and an earlier checkpoint at ``path`` is left as it was.
    """
    path = Path(path)
    encoder = _Encoder()
    doc = {"meta": meta or {}, "state": encoder.encode(state)}
    text = json.dumps(doc, allow_nan=False, separators=(",", ":"))
    tmp = path.with_name(path.name + ".tmp")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as z:
            z.writestr(_STATE, text.encode("utf-8"))
            for i, array in enumerate(encoder.arrays):
                buf = io.BytesIO()
                np.lib.format.write_array(buf, array, allow_pickle=False)
                z.writestr(f"arrays/{i}.npy", buf.getvalue())
        os.replace(tmp, path)
    except OSError as e:
        _discard(tmp)
        raise disk_error(path, e) from None
    except BaseException:
        _discard(tmp)
        raise
    return path


def _discard(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:  # the disk refuses even that; nothing was written then
        pass


def _damaged(path: Path, reason: str) -> CheckpointError:
    return CheckpointError(
        f"{path}: the checkpoint is damaged or truncated ({reason}); delete it to rerun "
        "without resuming (the run starts again from the beginning)")


def _reason(e: BaseException) -> str:
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def read_checkpoint_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``meta`` of a checkpoint, without reading its arrays."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            meta = json.loads(z.read(_STATE))["meta"]
        if not isinstance(meta, dict):
            raise ValueError("no meta table")
        return meta
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error, KeyError, ValueError,
            TypeError) as e:
        raise _damaged(path, _reason(e)) from None


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, Any], Any]:
    """``(meta, state)`` of a checkpoint written by :func:`save_checkpoint`.

    Every member's CRC is checked as it is read (one pass over the file); arrays are read
    with ``allow_pickle=False``.
    Raises :class:`CheckpointError` (one line) when the file is damaged or truncated.
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:  # ZipFile.read checks each member's CRC
            doc = json.loads(z.read(_STATE))
            arrays = {name.removesuffix(".npy"): np.lib.format.read_array(
                          io.BytesIO(z.read(name)), allow_pickle=False)
                      for name in z.namelist() if name.startswith("arrays/")}
        return doc["meta"], _decode(doc["state"], arrays)
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error, KeyError, ValueError,
            TypeError, IndexError, RuntimeError) as e:
        raise _damaged(path, _reason(e)) from None
