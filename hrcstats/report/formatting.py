"""Number formatting for the report, in APA style.

These functions are registered as jinja2 filters by :mod:`hrcstats.report.render` (so templates
write ``{{ row.p_value | fmt_p }}``) and are used by :mod:`hrcstats.report.sections` where a
sentence is assembled in Python. They are pure and deterministic: the same value always gives
the same string, whatever the locale.

APA conventions followed (``../shared/reference/ecosystem.md`` section 4.3): no leading zero for
values bounded by 1 (*p*, *r*, proportions), *p* to three decimals and ``< .001`` below that,
degrees of freedom in parentheses, a minus sign (U+2212) for negative numbers, an en dash for
missing values.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

import pandas as pd
from markupsafe import Markup

__all__ = [
    "FILTERS",
    "MISSING",
    "apa_p",
    "apa_stat",
    "fmt_cell",
    "fmt_ci",
    "fmt_df",
    "fmt_int",
    "fmt_mean_sd",
    "fmt_num",
    "fmt_p",
    "fmt_r",
    "fmt_range",
    "is_missing",
    "sd_note",
]

MISSING = "\u2013"
"""What a missing or non-finite value prints as (an en dash)."""

_MINUS = "\u2212"


def is_missing(value: Any) -> bool:
    """True for ``None``, NaN, NA and infinities (everything that cannot be printed as a number)."""
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    try:
        return not math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _sign(text: str) -> str:
    return _MINUS + text[1:] if text.startswith("-") else text


def fmt_num(value: Any, digits: int = 2) -> str:
    """A number with a fixed number of decimals: ``fmt_num(3.14159) -> "3.14"``.

    Negative zero after rounding prints as ``0.00``; negative numbers use a true minus sign.
    """
    if is_missing(value):
        return MISSING
    text = f"{float(value):.{digits}f}"
    if float(text) == 0:
        text = text.lstrip("-")
    return _sign(text)


def fmt_int(value: Any) -> str:
    """A whole number: ``fmt_int(12.0) -> "12"``; a non-whole value keeps one decimal (U = 45.5)."""
    if is_missing(value):
        return MISSING
    v = float(value)
    if v == round(v):
        return _sign(f"{round(v):d}")
    return fmt_num(v, 1)


def fmt_r(value: Any, digits: int = 2) -> str:
    """A value bounded by 1 without its leading zero (APA): ``fmt_r(-0.4219) -> "\u2212.42"``."""
    if is_missing(value):
        return MISSING
    text = fmt_num(value, digits)
    if text.startswith(_MINUS + "0."):
        return _MINUS + text[2:]
    if text.startswith("0."):
        return text[1:]
    return text


def fmt_p(value: Any) -> str:
    """A p-value in APA style: ``"< .001"`` below .001, else three decimals without the zero.

    ``fmt_p(0.0379) -> ".038"``, ``fmt_p(0.00031) -> "< .001"``, ``fmt_p(1.0) -> "1.000"``.
    """
    if is_missing(value):
        return MISSING
    v = float(value)
    if v < 0.001:
        return "< .001"
    return fmt_r(v, 3)


def fmt_df(value: Any) -> str:
    """Degrees of freedom: whole numbers as such, Welch/Johansen-type df with two decimals."""
    if is_missing(value):
        return MISSING
    v = float(value)
    if abs(v - round(v)) < 1e-9:
        return f"{round(v):d}"
    return fmt_num(v, 2)


def fmt_mean_sd(mean: Any, sd: Any, digits: int = 2) -> str:
    """``"21.39 ± 2.66"``; an en dash for a missing part."""
    return f"{fmt_num(mean, digits)} \u00b1 {fmt_num(sd, digits)}"


def fmt_range(low: Any, high: Any, digits: int = 0) -> str:
    """``"16\u201331"`` (an en dash between the bounds)."""
    if is_missing(low) or is_missing(high):
        return MISSING
    return f"{fmt_num(low, digits)}\u2013{fmt_num(high, digits)}"


def fmt_ci(low: Any, high: Any, digits: int = 2, *, bounded: bool = False) -> str:
    """A confidence interval in brackets: ``fmt_ci(-0.5, 1.25) -> "[\u22120.50, 1.25]"``.

    ``bounded`` drops the leading zero (APA, for values bounded by 1 such as r and R^2:
    ``fmt_ci(-0.12, 0.64, bounded=True) -> "[\u2212.12, .64]"``); an unbounded end prints as
    ``\u2212\u221e`` or ``\u221e``, a missing one as an en dash.
    """

    def end(value: Any) -> str:
        if isinstance(value, Real) and math.isinf(float(value)):
            return "\u221e" if float(value) > 0 else _MINUS + "\u221e"
        return fmt_r(value, digits) if bounded else fmt_num(value, digits)

    return f"[{end(low)}, {end(high)}]"


_CELL_FORMATS = {
    "num": fmt_num,
    "int": lambda v, digits=0: fmt_int(v),
    "r": fmt_r,
    "p": lambda v, digits=3: fmt_p(v),
    "df": lambda v, digits=2: fmt_df(v),
}


def fmt_cell(cell: Any) -> str | Markup:
    """Format a table cell of :class:`hrcstats.report.views.Cell`: its value in its style.

    A cell whose style is ``"text"`` prints its value as text (escaped by the template); a cell
    whose style is ``"html"`` holds trusted markup built in Python.
    """
    style = getattr(cell, "style", "text")
    value = getattr(cell, "value", cell)
    if style == "html":
        return Markup(value)
    if style == "text":
        return MISSING if value is None or (isinstance(value, Real) and is_missing(value)) else str(
            value
        )
    try:
        formatter = _CELL_FORMATS[style]
    except KeyError:
        raise ValueError(f"unknown cell style {style!r}; use one of {sorted(_CELL_FORMATS)}, "
                         "'text' or 'html'") from None
    return formatter(value, getattr(cell, "digits", 2))


def sd_note(ddof: int) -> str:
    """The line under a table that says which standard deviation it prints."""
    if ddof == 1:
        return "SD = sample standard deviation (divisor n \u2212 1)"
    return "SD = population standard deviation (divisor n), as the thesis printed it"


def apa_stat(symbol: str | Markup, value: str) -> Markup:
    """An italic statistic symbol and its formatted value: ``<i>U</i> = 45.5``.

    ``symbol`` is escaped unless it is already :class:`~markupsafe.Markup` (for example
    ``Markup("r<sub>rb</sub>")``).
    """
    return Markup("<i>{}</i> = {}").format(symbol, value)


def apa_p(value: Any) -> Markup:
    """``<i>p</i> = .038`` or ``<i>p</i> < .001``."""
    text = fmt_p(value)
    if text.startswith("<"):
        return Markup("<i>p</i> {}").format(text)
    return Markup("<i>p</i> = {}").format(text)


FILTERS = {
    "fmt_num": fmt_num,
    "fmt_int": fmt_int,
    "fmt_r": fmt_r,
    "fmt_p": fmt_p,
    "fmt_df": fmt_df,
    "fmt_mean_sd": fmt_mean_sd,
    "fmt_range": fmt_range,
    "fmt_ci": fmt_ci,
    "fmt_cell": fmt_cell,
    "apa_p": apa_p,
    "apa_stat": apa_stat,
}
"""The filters :mod:`hrcstats.report.render` registers in its jinja2 environment."""
