"""APA number formatting of the report (hrcstats.report.formatting)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from markupsafe import Markup

from hrcstats.report.formatting import (
    MISSING,
    apa_p,
    apa_stat,
    fmt_cell,
    fmt_ci,
    fmt_df,
    fmt_int,
    fmt_mean_sd,
    fmt_num,
    fmt_p,
    fmt_r,
    fmt_range,
)
from hrcstats.report.views import Cell


@pytest.mark.parametrize(
    ("value", "expected"),
    [(0.0379, ".038"), (0.1655, ".166"), (0.00031, "< .001"), (0.001, ".001"),
     (0.0009999, "< .001"), (1.0, "1.000"), (0.5, ".500"), (np.nan, MISSING), (None, MISSING)],
)
def test_fmt_p_apa(value, expected):
    assert fmt_p(value) == expected


@pytest.mark.parametrize(
    ("value", "digits", "expected"),
    [(3.14159, 2, "3.14"), (-2.5, 1, "\u22122.5"), (-0.001, 2, "0.00"), (1e6, 0, "1000000"),
     (math.inf, 2, MISSING), (pd.NA, 2, MISSING)],
)
def test_fmt_num(value, digits, expected):
    assert fmt_num(value, digits) == expected


def test_fmt_r_drops_leading_zero_and_keeps_sign():
    assert fmt_r(0.4219) == ".42"
    assert fmt_r(-0.4219) == "\u2212.42"
    assert fmt_r(1.0) == "1.00"
    assert fmt_r(0.0) == ".00"


def test_fmt_int_and_df():
    assert fmt_int(12.0) == "12"
    assert fmt_int(45.5) == "45.5"
    assert fmt_df(5.0) == "5"
    assert fmt_df(7.325656) == "7.33"


def test_mean_sd_and_range():
    assert fmt_mean_sd(21.3712, 2.6797, 1) == "21.4 \u00b1 2.7"
    assert fmt_range(16, 31) == "16\u201331"
    assert fmt_range(np.nan, 3) == MISSING


def test_apa_markup_escapes_values_but_not_trusted_symbols():
    assert apa_p(0.038) == Markup("<i>p</i> = .038")
    assert apa_p(1e-5) == Markup("<i>p</i> &lt; .001")
    assert apa_stat("U", "45.5") == Markup("<i>U</i> = 45.5")
    assert apa_stat(Markup("r<sub>rb</sub>"), ".42") == Markup("<i>r<sub>rb</sub></i> = .42")
    assert "&lt;b&gt;" in apa_stat("<b>", "1")


def test_fmt_cell_styles():
    assert fmt_cell(Cell(0.0379, "p")) == ".038"
    assert fmt_cell(Cell(3.14159, "num", 3)) == "3.142"
    assert fmt_cell(Cell(-0.42, "r")) == "\u2212.42"
    assert fmt_cell(Cell(None, "text")) == MISSING
    assert fmt_cell(Cell("TL", "text")) == "TL"
    assert isinstance(fmt_cell(Cell("<i>x</i>", "html")), Markup)
    with pytest.raises(ValueError, match="unknown cell style"):
        fmt_cell(Cell(1, "percent"))


def test_fmt_ci():
    assert fmt_ci(-0.5, 1.25) == "[\u22120.50, 1.25]"
    assert fmt_ci(-0.1234, 0.6449, bounded=True) == "[\u2212.12, .64]"
    assert fmt_ci(0.1, 0.25, 3) == "[0.100, 0.250]"
    assert fmt_ci(-np.inf, -2.335) == "[\u2212\u221e, \u22122.33]"
    assert fmt_ci(np.float64(0.5), np.inf) == "[0.50, \u221e]"
    assert fmt_ci(np.nan, None) == f"[{MISSING}, {MISSING}]"
