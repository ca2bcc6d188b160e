"""hrcstats: analyse human-robot co-learning studies.

Open a study folder with :func:`load_study`, derive the objective measures with
:mod:`hrcstats.measures`, and (from the command line) ``hrcstats report STUDY``. Scripts that
write output folders or CSV tables use :mod:`hrcstats.outputs` (folders owned by their writer,
spreadsheet-safe CSV).
"""

from hrcstats._version import __version__
from hrcstats.errors import DataError, DesignError, HrcStatsError, OutputError, StudyError
from hrcstats.study import Design, Participant, Study, load_study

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
