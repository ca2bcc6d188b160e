"""Questionnaire instruments: load and validate the definitions in ``questionnaires/*.toml``.

An instrument is data, not code: its response scale (points and anchors in English and Greek),
its items (id, texts, key, type), its subscales (item lists, or derived from other subscales),
its scoring rule (mean or sum, minimum number of answered items) and the reliabilities its
authors published. ``questionnaires/README.md`` describes the file format.

The built-in files ship inside the wheel; :func:`load_instrument` also reads a file of your own
(for example one that ``extends`` a built-in instrument with the item texts of your form).

Modules: :mod:`.text` (normalisation for matching), :mod:`.model` (the data classes),
:mod:`.validation` (a file's table to an :class:`Instrument`, one function per part),
:mod:`.loading` (ids, files, ``extends``), :mod:`.forms` (forms as labs administer them).
"""

from hrcstats.instruments.forms import (
    FORM_FORMATS,
    FORM_ROLES,
    Form,
    available_forms,
    forms_dir,
    load_form,
)
from hrcstats.instruments.loading import (
    available_instruments,
    load_instrument,
    validate_instrument_file,
)
from hrcstats.instruments.model import (
    Anchor,
    Category,
    Instrument,
    Item,
    Published,
    Scale,
    Subscale,
)
from hrcstats.instruments.text import normalize_label, normalize_text
from hrcstats.instruments.validation import FORMATS

__all__ = [
    "FORMATS",
    "FORM_FORMATS",
    "FORM_ROLES",
    "Anchor",
    "Category",
    "Form",
    "Instrument",
    "Item",
    "Published",
    "Scale",
    "Subscale",
    "available_forms",
    "available_instruments",
    "forms_dir",
    "load_form",
    "load_instrument",
    "normalize_label",
    "normalize_text",
    "validate_instrument_file",
]
