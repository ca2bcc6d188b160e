"""Read questionnaire exports as the survey tools write them, and match their columns to items.

Each survey tool is one :class:`Dialect` in a registry (:mod:`.dialects`); the built-in ones
are, in detection order:

``qualtrics``
    CSV with three header rows (export tags, labels in the survey language, ``ImportId`` JSON);
    numeric-value and choice-text downloads alike.
``qualtrics-legacy``
    The pre-2017 CSV with two header rows (``V1 ...`` over ``ResponseID ...``).
``limesurvey``
    CSV of responses (code or full headings; an unquoted empty cell = not shown, ``""`` = shown
    but not answered).
``sosci``
    SoSci Survey CSV/TSV (``CASE, SERIAL, QUESTNNR ...``; ``-9`` and ``-1`` are missing codes).
``redcap``
    REDCap raw CSV (``record_id``, ``redcap_event_name`` as the occasion, ``*_complete``).
``google-forms``
    CSV or XLSX from Google Forms / Sheets: one header row, a localised ``Timestamp`` first,
    grid questions as ``Title [Row]``.
``long``
    Columns ``participant, item, value`` (optional ``occasion``, ``instrument``).
``wide``
    Any table with one row per participant (and occasion) and one column per item.

A new tool is one :func:`register_dialect` call. Encodings (:mod:`.decoding`): UTF-8 with or
without BOM, UTF-16 with BOM, and Windows-1253 (a Greek Excel re-save, usually with ``;``
separators and decimal commas); the delimiter is sniffed. A UTF-8 file with a few stray bytes
of another encoding is read as UTF-8 and every cell holding such a byte is a
:class:`ReadProblem` naming its row, column and byte offset; a file that is neither UTF-8 nor
Windows-1253 is refused with the offset of the first byte that fits neither. A CSV row with
more or fewer fields than the header is a :class:`ReadProblem` and is left out (its answers
would be shifted by a column).
"""

from hrcstats.sources.surveys.dialects import (
    DIALECTS,
    Dialect,
    HeaderRows,
    Preview,
    dialect_names,
    get_dialect,
    long_to_wide,
    register_dialect,
    unregister_dialect,
)
from hrcstats.sources.surveys.forms import FormMatch, detect_form, match_form
from hrcstats.sources.surveys.matching import (
    ColumnMatch,
    MatchedColumn,
    find_participant_column,
    match_columns,
)
from hrcstats.sources.surveys.reader import read_survey
from hrcstats.sources.surveys.table import ReadProblem, SurveyTable

__all__ = [
    "DIALECTS",
    "ColumnMatch",
    "Dialect",
    "FormMatch",
    "HeaderRows",
    "MatchedColumn",
    "Preview",
    "ReadProblem",
    "SurveyTable",
    "detect_form",
    "dialect_names",
    "find_participant_column",
    "get_dialect",
    "long_to_wide",
    "match_columns",
    "match_form",
    "read_survey",
    "register_dialect",
    "unregister_dialect",
]
