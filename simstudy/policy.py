"""A trained agent's policy as a file: the actor's weights in ``.npz`` plus a JSON header.

Study folders keep every agent's final policy as ``policies/<participant>.npz`` (and the expert's
as ``policies/expert.npz``); PPR reads the expert's from there, and ``simstudy evaluate`` plays
them. The format loads no code (``numpy.load(..., allow_pickle=False)``):

``meta``
    a 0-d unicode array holding JSON: ``{"format": "simstudy-policy/1", "activation": "relu" |
    "tanh", "obs_dim": 4, "n_actions": 3, "hidden": 32, "participant": ..., "condition": ...,
    ...}``;
``w0, b0, w1, b1, w2, b2``
    the actor's layers, float64, ``w: [out, in]`` and ``b: [out]``; the policy is
    ``softmax(w2 act(w1 act(w0 s + b0) + b1) + b2)`` on the raw state ``s = [x, y, vx, vy]``.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simstudy.errors import SimStudyError

__all__ = ["POLICY_FORMAT", "Policy", "save_npz"]

POLICY_FORMAT = "simstudy-policy/1"


@dataclass(frozen=True)
class Policy:
    """A discrete-SAC actor, evaluated in NumPy (float64).

    Attributes
    ----------
    layers
        ``(w, b)`` per layer, ``w: [out, in]``, ``b: [out]``.
    activation
        Hidden activation, ``"relu"`` or ``"tanh"``.
    meta
        Everything else of the header (participant, condition, preset, seed ...).
    """

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    activation: str
    meta: dict[str, Any] = field(default_factory=dict)

    def probabilities(self, obs: np.ndarray) -> np.ndarray:
        """Action probabilities for states ``obs: [k, obs_dim]``, shape ``[k, n_actions]``."""
        x = np.asarray(obs, float)
        act = np.tanh if self.activation == "tanh" else (lambda z: np.maximum(z, 0.0))
        for i, (w, b) in enumerate(self.layers):
            x = x @ w.T + b
            if i < len(self.layers) - 1:
                x = act(x)
        x = x - x.max(axis=1, keepdims=True)
        e = np.exp(x)
        return e / e.sum(axis=1, keepdims=True)

    def sample(self, obs: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Actions for ``obs`` from uniform draws ``u: [k]`` (inverse-CDF sampling)."""
        cum = np.cumsum(self.probabilities(obs), axis=1)
        return np.minimum((np.asarray(u)[:, None] >= cum).sum(axis=1), cum.shape[1] - 1)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the policy to ``path`` (``.npz``); byte-identical for identical policies."""
        w0 = self.layers[0][0]
        header = {"format": POLICY_FORMAT, "activation": self.activation,
                  "obs_dim": int(w0.shape[1]), "n_actions": int(self.layers[-1][0].shape[0]),
                  "hidden": int(w0.shape[0]), **self.meta}
        arrays: dict[str, np.ndarray] = {"meta": np.array(json.dumps(header, sort_keys=True))}
        for i, (w, b) in enumerate(self.layers):
            arrays[f"w{i}"] = np.ascontiguousarray(w, dtype=np.float64)
            arrays[f"b{i}"] = np.ascontiguousarray(b, dtype=np.float64)
        save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Policy:
        """Read a policy written by :meth:`save`; a damaged or foreign file is a
        :class:`~simstudy.errors.SimStudyError` naming it and what is wrong (never quoting
        the file's content)."""
        path = Path(path)
        header, arrays = _read_members(path)
        if not isinstance(header, dict):
            raise SimStudyError(f"{path}: the policy's meta is not a table of settings; "
                                f"{_EXPECTED}")
        if header.get("format") != POLICY_FORMAT:
            raise SimStudyError(f"{path}: the policy's format is not {POLICY_FORMAT!r}, the one "
                                "this simstudy reads")
        n_layers = sum(1 for k in arrays if k.startswith("w"))
        if n_layers == 0 or set(arrays) != {f"{c}{i}" for i in range(n_layers) for c in "wb"}:
            raise SimStudyError(f"{path}: the policy's arrays are not w0, b0, w1, b1, ...; "
                                f"{_EXPECTED}")
        layers = tuple((arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(n_layers))
        if any(w.ndim != 2 or b.shape != (w.shape[0],) for w, b in layers):
            raise SimStudyError(f"{path}: the policy's layer shapes do not fit together")
        for (w, _), (w_next, _) in itertools.pairwise(layers):
            if w_next.shape[1] != w.shape[0]:
                raise SimStudyError(f"{path}: the policy's layer shapes do not fit together")
        for name, array in arrays.items():
            if not np.isfinite(array).all():
                raise SimStudyError(f"{path}: the policy's weights {name} hold NaN or infinite "
                                    "values; the agent's training diverged or the file is "
                                    "damaged")
        meta = {k: v for k, v in header.items()
                if k not in ("format", "activation", "obs_dim", "n_actions", "hidden")}
        activation = header.get("activation")
        if activation not in ("relu", "tanh"):
            raise SimStudyError(f"{path}: the policy's activation must be relu or tanh")
        return cls(layers, activation, meta)


_EXPECTED = ("a simstudy policy is an .npz archive of a JSON header 'meta' and the float "
             "layers w0, b0, w1, b1, ... (simstudy run writes them to policies/<id>.npz)")

_MAX_POLICY_VALUES = 10_000_000
"""Largest number of weights a policy file may hold (the study's actors have about 1,300)."""


_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0,
                   (2, 0): np.lib.format.read_array_header_2_0}
"""The ``.npy`` header versions a policy may have (``save_npz`` writes 1.0)."""


def _read_members(path: Path) -> tuple[Any, dict[str, np.ndarray]]:
    """The header and the float arrays of a policy file, without loading code or quoting it."""
    not_policy = f"{path}: not a simstudy policy file; {_EXPECTED}"
    try:
        if not zipfile.is_zipfile(path):
            if not path.is_file():
                raise SimStudyError(f"{path}: no such policy file")
            raise SimStudyError(not_policy)
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            if "meta.npy" not in names or not all(n.endswith(".npy") for n in names):
                raise SimStudyError(not_policy)
            arrays: dict[str, np.ndarray] = {}
            total = 0
            for name in names:
                with z.open(name) as f:
                    version = np.lib.format.read_magic(f)
                    if version not in _HEADER_READERS:
                        raise SimStudyError(not_policy)
                    shape, _, dtype = _HEADER_READERS[version](f)
                key = name.removesuffix(".npy")
                size = math.prod(shape)
                total += size
                if total > _MAX_POLICY_VALUES:
                    raise SimStudyError(f"{path}: the policy holds more than "
                                        f"{_MAX_POLICY_VALUES:,} values; {_EXPECTED}")
                wanted = "U" if key == "meta" else "fiu"
                if dtype.kind not in wanted or dtype.hasobject:
                    raise SimStudyError(f"{path}: member {key} is not an array of "
                                        f"{'text' if key == 'meta' else 'numbers'}; {_EXPECTED}")
                array = np.lib.format.read_array(io.BytesIO(z.read(name)), allow_pickle=False)
                arrays[key] = array if key == "meta" else np.array(array, float)
    except SimStudyError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error,
            NotImplementedError, RuntimeError):
        raise SimStudyError(f"{path}: a damaged policy file (it cannot be read back); "
                            f"{_EXPECTED}") from None
    meta = arrays.pop("meta")
    if meta.shape != ():
        raise SimStudyError(not_policy)
    try:
        header = json.loads(str(meta[()]))
    except ValueError:
        raise SimStudyError(f"{path}: the policy's meta is not JSON; {_EXPECTED}") from None
    return header, arrays


def save_npz(path: str | os.PathLike[str], arrays: dict[str, np.ndarray]) -> None:
    """``numpy.savez_compressed`` with fixed zip entry times, so that equal arrays give equal
    bytes (``numpy`` stamps the entries with the current time); loads with
    ``numpy.load(path, allow_pickle=False)``."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(2024, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w") as f:
                np.lib.format.write_array(f, np.asarray(value), allow_pickle=False)
