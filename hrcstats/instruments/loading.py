"""Finding and loading instrument files (built-in ids or files of your own, ``extends``)."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from hrcstats.errors import DataError
from hrcstats.instruments.model import Instrument
from hrcstats.instruments.validation import build_instrument
from hrcstats.resources import questionnaires_dir, read_toml

__all__ = ["available_instruments", "load_instrument", "read_toml", "validate_instrument_file"]


def available_instruments() -> tuple[str, ...]:
    """Ids of the built-in instruments (the files of ``questionnaires/``)."""
    return tuple(sorted(p.stem for p in questionnaires_dir().glob("*.toml")))


def load_instrument(name: str | os.PathLike[str]) -> Instrument:
    """Load a built-in instrument by id, or an instrument file by path.

    Parameters
    ----------
    name
        A built-in id (``"ipip50"``; see :func:`available_instruments`) or the path of a TOML
        file. A file may start with ``extends = "<built-in id>"`` and then only add item texts,
        aliases and notes (for instruments whose texts are not shipped), or change the scale.

    Returns
    -------
    Instrument

    Raises
    ------
    DataError
        Unknown id, unreadable file, or a definition that does not validate (every problem is
        listed).

    Examples
    --------
    >>> from hrcstats.instruments import load_instrument
    >>> ipip = load_instrument("ipip50")
    >>> ipip.subscale("ES").name, len(ipip.subscale("ES").items)
    ('Emotional Stability', 10)
    >>> ipip.item("ipip04").key
    -1
    """
    path = _find(name)
    return _load_path(path.resolve(), path.stat().st_mtime_ns)


def _find(name: str | os.PathLike[str]) -> Path:
    text = os.fspath(name)
    candidate = Path(text)
    if candidate.suffix.lower() == ".toml" or os.sep in text or "/" in text:
        if not candidate.is_file():
            raise DataError(f"instrument file {text!r} does not exist")
        return candidate
    path = questionnaires_dir() / f"{text}.toml"
    if not path.is_file():
        raise DataError(
            f"unknown instrument {text!r}; built-in instruments are "
            f"{', '.join(available_instruments())} (or give the path of your own .toml file)"
        )
    return path


@lru_cache(maxsize=64)
def _load_path(path: Path, _mtime: int) -> Instrument:
    raw = read_toml(path)
    if "extends" in raw:
        base_name = raw["extends"]
        if not isinstance(base_name, str):
            raise DataError(f"{path}: extends must be the id of a built-in instrument")
        base_path = _find(base_name)
        if base_path.resolve() == path:
            raise DataError(f"{path}: an instrument cannot extend itself")
        raw = _merge(read_toml(base_path), raw, path)
    problems: list[str] = []
    inst = build_instrument(raw, path, problems)
    if problems or inst is None:
        raise DataError(f"{path.name} is not a valid instrument definition:\n"
                        + "\n".join(f"  - {p}" for p in problems))
    return inst


def validate_instrument_file(path: str | os.PathLike[str]) -> list[str]:
    """Every problem of an instrument file, one sentence each (empty when it is valid)."""
    path = Path(path)
    try:
        raw = read_toml(path)
        if "extends" in raw:
            raw = _merge(read_toml(_find(raw["extends"])), raw, path)
    except DataError as e:
        return [str(e)]
    problems: list[str] = []
    build_instrument(raw, path, problems)
    return problems


def _merge(base: dict[str, Any], over: dict[str, Any], path: Path) -> dict[str, Any]:
    """A user file extending a built-in one: item fields merge by id, other keys replace."""
    merged = dict(base)
    for key, value in over.items():
        if key in ("extends", "items", "format"):
            continue
        if key == "notes":
            merged["notes"] = [*base.get("notes", []), *value]
        else:
            merged[key] = value
    items = {it.get("id"): dict(it) for it in base.get("items", [])}
    for it in over.get("items", []):
        iid = it.get("id") if isinstance(it, dict) else None
        if iid not in items:
            raise DataError(
                f"{path}: item {iid!r} is not an item of {base.get('id')!r}; an extending file "
                "can only add texts and aliases to existing items"
            )
        for k, v in it.items():
            if k in ("key", "number"):
                if v != items[iid].get(k):
                    raise DataError(f"{path}: item {iid!r} changes {k!r}; keys and numbers of a "
                                    "built-in instrument cannot be changed by extending it")
            items[iid][k] = v
    merged["items"] = list(items.values())
    if over.get("items"):
        merged["item_text"] = "included"
    return merged

