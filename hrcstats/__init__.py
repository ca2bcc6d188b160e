"""hrcstats: analyse human-robot co-learning studies.

Open a study folder with :func:`load_study`, derive the objective measures with
:mod:`hrcstats.measures`, test them with :mod:`hrcstats.stats`, and (from the command line)
``hrcstats report STUDY``. :mod:`hrcstats.datasets` writes the built-in example study. Scripts
that write output folders or CSV tables use :mod:`hrcstats.outputs` (folders owned by their
writer, spreadsheet-safe CSV).

``hrcstats.stats`` and ``hrcstats.datasets`` are listed by ``dir(hrcstats)`` and imported on
first use (PEP 562), so that ``import hrcstats`` does not pay for scipy's and statsmodels'
imports (about 3 s) in a script that only reads a study: ``hrcstats.stats.mann_whitney`` works
after a bare ``import hrcstats``.
"""

import importlib
from types import ModuleType
from typing import TYPE_CHECKING

from hrcstats._version import __version__
from hrcstats.errors import DataError, DesignError, HrcStatsError, OutputError, StudyError
from hrcstats.study import Design, Participant, Study, load_study

if TYPE_CHECKING:  # type checkers and editors see the lazily imported subpackages
    from hrcstats import datasets as datasets
    from hrcstats import stats as stats

__all__ = [
    "DataError",
    "Design",
    "DesignError",
    "HrcStatsError",
    "OutputError",
    "Participant",
    "Study",
    "StudyError",
    "__version__",
    "load_study",
]

_LAZY_SUBMODULES = ("datasets", "stats")
"""Subpackages imported on first attribute access rather than with ``hrcstats`` itself."""


def __getattr__(name: str) -> ModuleType:
    if name in _LAZY_SUBMODULES:
        return importlib.import_module(f"hrcstats.{name}")
    raise AttributeError(f"module 'hrcstats' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY_SUBMODULES})
