"""What the report templates see: plain frozen dataclasses, built by the sections, only displayed.

A :class:`Section` holds paragraphs (trusted markup assembled in Python), :class:`TableView`
rows of :class:`Cell` and :class:`FigureView` images; :class:`ReportContext` is the whole page.
The small constructors :func:`num`, :func:`integer`, :func:`text` and :func:`html` make the
cells the sections need.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import pandas as pd
from markupsafe import Markup

__all__ = [
    "Cell",
    "CellStyle",
    "FigureView",
    "ReportContext",
    "Section",
    "TableView",
    "html",
    "integer",
    "num",
    "number_sections",
    "text",
]

CellStyle = Literal["text", "html", "num", "int", "r", "p", "df"]
"""How a cell prints: ``"text"`` (escaped by the template), ``"html"`` (trusted markup),
``"num"`` (``digits`` decimals), ``"int"``, ``"r"`` (no leading zero), ``"p"`` (APA p) or
``"df"`` (degrees of freedom)."""


@dataclass(frozen=True, slots=True)
class Cell:
    """One table cell: a raw value and how to print it (the ``fmt_cell`` filter of
    :mod:`hrcstats.report.formatting` formats it).

    Attributes
    ----------
    value
        The raw value.
    style
        See :data:`CellStyle`.
    digits
        Decimals of ``"num"`` and ``"r"`` cells.
    align
        Text alignment in the table.
    """

    value: Any
    style: CellStyle = "text"
    digits: int = 2
    align: Literal["left", "right"] = "left"


def num(value: Any, digits: int = 2) -> Cell:
    """A number with ``digits`` decimals, right-aligned."""
    return Cell(value, "num", digits, "right")


def integer(value: Any) -> Cell:
    """A whole number (a half stays: U = 45.5), right-aligned."""
    return Cell(value, "int", 0, "right")


def text(value: Any) -> Cell:
    """Plain text (escaped by the template); None prints as an en dash."""
    return Cell(value, "text")


def html(value: Any) -> Cell:
    """Trusted markup built in Python."""
    return Cell(value if isinstance(value, Markup) else Markup(value), "html", 0, "left")


@dataclass(frozen=True, slots=True)
class TableView:
    """A table as shown: caption, header, formatted rows, and the CSV it is also written to.

    Attributes
    ----------
    id
        Stable element id (``table-<section>-<name>``).
    caption
        What the table shows.
    header
        Column headings (may contain trusted markup).
    rows
        One tuple of :class:`Cell` per row.
    csv
        Relative path of the CSV holding the raw values (``tables/<name>.csv``), or "".
    note
        A line under the table (method, n, conventions).
    number
        Its number in the report (assigned when the report is assembled).
    """

    id: str
    caption: str
    header: tuple[Any, ...]
    rows: tuple[tuple[Cell, ...], ...]
    csv: str = ""
    note: Any = ""
    number: int = 0


@dataclass(frozen=True, slots=True)
class FigureView:
    """A figure: its caption, alt text and the files it is written to.

    Attributes
    ----------
    id
        Stable element id (``figure-<name>``).
    caption
        What the figure shows.
    alt
        Alternative text.
    svg, png, pdf
        The image bytes (written to ``figures/<name>.svg``, ``.png`` and ``.pdf``; ``pdf`` is
        empty unless the report asks for PDF figures).
    name
        File name stem.
    number
        Its number in the report.
    """

    id: str
    caption: Any
    alt: str
    svg: bytes
    png: bytes
    name: str
    number: int = 0
    pdf: bytes = b""

    @property
    def src(self) -> str:
        """The SVG as a ``data:`` URI (the HTML embeds it, so the file opens offline)."""
        return "data:image/svg+xml;base64," + base64.b64encode(self.svg).decode("ascii")

    @property
    def svg_path(self) -> str:
        return f"figures/{self.name}.svg"

    @property
    def png_path(self) -> str:
        return f"figures/{self.name}.png"

    @property
    def pdf_path(self) -> str:
        return f"figures/{self.name}.pdf"


@dataclass(frozen=True, slots=True)
class Section:
    """One section of the report.

    Attributes
    ----------
    id
        The section id; also the element id (``section-<id>``).
    title
        Heading.
    note
        One line shown *instead of* the content when the data are absent ("" otherwise).
    paragraphs
        Text blocks (trusted markup built in Python).
    figures, tables
        Content, in display order (figures first).
    remarks
        Lines shown after the content (caveats, tests that could not be computed and why).
    template
        The template that renders the section (chosen by :mod:`hrcstats.report.render`).
    number
        Its number in the report.
    csv_tables
        ``{name: DataFrame}`` written to ``tables/<name>.csv``.
    """

    id: str
    title: str
    note: str = ""
    paragraphs: tuple[Any, ...] = ()
    figures: tuple[FigureView, ...] = ()
    tables: tuple[TableView, ...] = ()
    remarks: tuple[Any, ...] = ()
    template: str = ""
    number: int = 0
    csv_tables: dict[str, pd.DataFrame] = field(default_factory=dict)

    @property
    def anchor(self) -> str:
        return f"section-{self.id}"


@dataclass(frozen=True, slots=True)
class ReportContext:
    """Everything a report template displays.

    Attributes
    ----------
    title
        The report's heading (the kind's title).
    study_title
        The study's title.
    description
        The kind's description.
    kind
        The kind's name.
    facts
        ``(label, value)`` pairs describing the study and the run of the report.
    sections
        The sections in order.
    version
        The hrcstats version.
    generated_at
        ISO timestamp, or "" (the default keeps reruns byte-identical).
    css
        The stylesheet (trusted).
    """

    title: str
    study_title: str
    description: str
    kind: str
    facts: tuple[tuple[str, Any], ...]
    sections: tuple[Section, ...]
    version: str
    generated_at: str = ""
    css: Any = ""
    figure_formats: tuple[str, ...] = ("svg", "png")

    @property
    def figures(self) -> tuple[FigureView, ...]:
        return tuple(f for s in self.sections for f in s.figures)

    @property
    def csv_tables(self) -> dict[str, pd.DataFrame]:
        out: dict[str, pd.DataFrame] = {}
        for s in self.sections:
            out.update(s.csv_tables)
        return out


def number_sections(sections: list[Section]) -> tuple[Section, ...]:
    """Number the sections, and their figures and tables through the whole report."""
    out, fig_no, tab_no = [], 0, 0
    for i, s in enumerate(sections, start=1):
        figures, tables = [], []
        for f in s.figures:
            fig_no += 1
            figures.append(replace(f, number=fig_no))
        for t in s.tables:
            tab_no += 1
            tables.append(replace(t, number=tab_no))
        out.append(replace(s, figures=tuple(figures), tables=tuple(tables), number=i))
    return tuple(out)
