"""Locate the data folders that ship with hrcstats (``questionnaires/`` and ``reports/``) and
read their TOML files.

In a built wheel they are installed inside the package (``hrcstats/_data/...``); in a source
checkout (including an editable install) they are the top-level folders of the repository.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from hrcstats.errors import DataError, HrcStatsError

__all__ = ["questionnaires_dir", "read_toml", "reports_dir"]

_PACKAGE_DIR = Path(__file__).resolve().parent


def _locate(name: str) -> Path:
    for candidate in (_PACKAGE_DIR / "_data" / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"hrcstats cannot find its {name!r} folder (looked in {_PACKAGE_DIR / '_data'} and "
        f"{_PACKAGE_DIR.parent}); reinstall the package"
    )


def questionnaires_dir() -> Path:
    """The folder of instrument definitions (one TOML file per instrument)."""
    return _locate("questionnaires")


def reports_dir() -> Path:
    """The folder of report kinds (templates and section lists)."""
    return _locate("reports")


def read_toml(path: Path, error: type[HrcStatsError] = DataError) -> dict[str, Any]:
    """The TOML table of ``path`` (instrument, form, report kind, ``study.toml``); a file that
    cannot be read, is not UTF-8 or is not TOML is one ``error`` naming it. A BOM is
    harmless."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML ({e})") from None
    except UnicodeDecodeError as e:
        raise error(f"{path}: not UTF-8 text (at byte offset {e.start}); save it as UTF-8"
                    ) from None
    except OSError as e:
        raise error(f"{path}: cannot be read ({e.strerror or e})") from None
