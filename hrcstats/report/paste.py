"""Every table of a report as LaTeX (booktabs) and as a Word document, to paste into a paper.

The tables are the report's own (:class:`~hrcstats.report.views.TableView`): the same cells
formatted by the same functions as the HTML page, so a number reads the same in all three. The
layout follows APA 7: the table number in bold, its title in italics on the next line, rules
above and below the header and at the bottom only, and the note under the table after an
italic *Note.*

* :func:`latex_document` gives a compilable document (``booktabs``; pdflatex), one
  ``table`` environment per table; :func:`latex_table` one environment to ``\\input``.
* :func:`docx_document` gives a ``.docx`` (python-docx) whose bytes depend only on the tables:
  its creation time and the zip entries' times are fixed.

Italics, subscripts and superscripts of the headers (``<i>M</i>``, ``r<sub>rb</sub>``) carry
over; other markup is dropped to its text.
"""

from __future__ import annotations

import io
import re
import zipfile
from collections.abc import Sequence
from datetime import datetime
from html.parser import HTMLParser
from typing import Any

from hrcstats.report.formatting import fmt_cell
from hrcstats.report.views import TableView

__all__ = ["docx_document", "latex_document", "latex_table", "plain_text", "runs_of"]

Run = tuple[str, str]
"""A piece of text and its style: ``""``, ``"i"`` (italic), ``"sub"`` or ``"sup"``."""


class _Runs(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.style: list[str] = []
        self.out: list[Run] = []

    def handle_starttag(self, tag: str, attrs: Any) -> None:
        if tag in ("i", "em", "sub", "sup"):
            self.style.append("i" if tag in ("i", "em") else tag)
        elif tag == "br":
            self.out.append((" ", ""))

    def handle_endtag(self, tag: str) -> None:
        want = "i" if tag in ("i", "em") else tag
        if want in ("i", "sub", "sup") and want in self.style:
            del self.style[len(self.style) - 1 - self.style[::-1].index(want)]

    def handle_data(self, data: str) -> None:
        if data:
            self.out.append((data, self.style[-1] if self.style else ""))


def runs_of(value: Any) -> list[Run]:
    """The text runs of a header or a formatted cell (markup, or plain text)."""
    if hasattr(value, "__html__"):
        parser = _Runs()
        parser.feed(str(value.__html__()))
        parser.close()
        runs = parser.out
    else:
        runs = [(str(value), "")]
    merged: list[Run] = []
    for text, style in runs:
        if merged and merged[-1][1] == style:
            merged[-1] = (merged[-1][0] + text, style)
        else:
            merged.append((text, style))
    return [(re.sub(r"\s+", " ", t), s) for t, s in merged if t]


# ------------------------------------------------------------------------------------- LaTeX

_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                  "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                  "^": r"\textasciicircum{}", "<": r"\textless{}", ">": r"\textgreater{}"}
_LATEX_UNICODE = {
    "\u00b1": r"\ensuremath{\pm}", "\u2212": r"\ensuremath{-}", "\u2013": "--",
    "\u2014": "---", "\u00d7": r"\ensuremath{\times}", "\u2264": r"\ensuremath{\leq}",
    "\u2265": r"\ensuremath{\geq}", "\u2248": r"\ensuremath{\approx}", "\u2026": r"\ldots{}",
    "\u00a0": "~", "\u2018": "`", "\u2019": "'", "\u201c": "``", "\u201d": "''",
    "\u00b2": r"\textsuperscript{2}", "\u00b3": r"\textsuperscript{3}",
    "\u00b0": r"\ensuremath{^\circ}",
    "\u03b1": r"\ensuremath{\alpha}", "\u03b2": r"\ensuremath{\beta}",
    "\u03b3": r"\ensuremath{\gamma}", "\u03b4": r"\ensuremath{\delta}",
    "\u03b5": r"\ensuremath{\varepsilon}", "\u03b7": r"\ensuremath{\eta}",
    "\u03b8": r"\ensuremath{\theta}", "\u03bb": r"\ensuremath{\lambda}",
    "\u03bc": r"\ensuremath{\mu}", "\u03c0": r"\ensuremath{\pi}",
    "\u03c1": r"\ensuremath{\rho}", "\u03c3": r"\ensuremath{\sigma}",
    "\u03c4": r"\ensuremath{\tau}", "\u03c7": r"\ensuremath{\chi}",
    "\u03c8": r"\ensuremath{\psi}", "\u03c9": r"\ensuremath{\omega}",
    "\u0394": r"\ensuremath{\Delta}",
}


def _latex_text(text: str) -> str:
    out = []
    for ch in text:
        if ch in _LATEX_SPECIAL:
            out.append(_LATEX_SPECIAL[ch])
        elif ch in _LATEX_UNICODE:
            out.append(_LATEX_UNICODE[ch])
        else:
            out.append(ch)
    return "".join(out)


def _latex(value: Any) -> str:
    parts = []
    for text, style in runs_of(value):
        body = _latex_text(text)
        parts.append({"i": rf"\textit{{{body}}}", "sub": rf"\textsubscript{{{body}}}",
                      "sup": rf"\textsuperscript{{{body}}}"}.get(style, body))
    return "".join(parts)


def _label(view: TableView) -> str:
    return "tab:" + re.sub(r"[^A-Za-z0-9:-]", "-", view.id.removeprefix("table-"))


def latex_table(view: TableView) -> str:
    """One ``table`` environment (booktabs rules; the note in a ``threeparttable``-free
    paragraph under it), for ``\\input`` into a paper that loads ``booktabs``."""
    n = len(view.header)
    aligns = ["l"] * n
    if view.rows:
        aligns = ["r" if getattr(c, "align", "left") == "right" else "l" for c in view.rows[0]]
    lines = [r"\begin{table}[htbp]", r"\centering", r"\small",
             rf"\caption{{{_latex(view.caption)}}}", rf"\label{{{_label(view)}}}",
             rf"\begin{{tabular}}{{{''.join(aligns)}}}", r"\toprule",
             " & ".join(_latex(h) for h in view.header) + r" \\", r"\midrule"]
    for row in view.rows:
        lines.append(" & ".join(_latex(fmt_cell(c)) for c in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if view.note:
        lines += [r"\par\smallskip",
                  rf"{{\footnotesize\textit{{Note.}} {_latex(view.note)}\par}}"]
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def latex_document(tables: Sequence[TableView], title: str = "") -> str:
    """A standalone document holding every table (``pdflatex`` with ``booktabs``); the
    tables are numbered as in the report."""
    head = [r"\documentclass{article}", r"\usepackage[utf8]{inputenc}",
            r"\usepackage[T1]{fontenc}", r"\usepackage{textcomp}", r"\usepackage{booktabs}",
            r"\usepackage[margin=2cm,landscape]{geometry}",
            r"\usepackage{caption}", r"\captionsetup[table]{labelfont=bf,textfont=it,"
            r"labelsep=newline,justification=raggedright,singlelinecheck=false}",
            r"\begin{document}"]
    if title:
        head.append(rf"\section*{{{_latex(title)}}}")
    body = []
    for view in tables:
        if view.number:
            body.append(rf"\setcounter{{table}}{{{view.number - 1}}}")
        body.append(latex_table(view))
    return "\n".join([*head, *body, r"\end{document}"]) + "\n"


# -------------------------------------------------------------------------------------- Word

_FIXED_TIME = datetime(2000, 1, 1)
"""The creation and modification time written into every .docx (so the bytes are stable)."""


def _add_runs(paragraph: Any, value: Any, *, italic: bool = False, bold: bool = False) -> None:
    for text, style in runs_of(value):
        run = paragraph.add_run(text)
        run.italic = italic or style == "i"
        run.bold = bold or None
        if style == "sub":
            run.font.subscript = True
        elif style == "sup":
            run.font.superscript = True


def _rules(table: Any, header_rows: int = 1) -> None:
    """APA rules: the table's top and bottom, and under the header; no vertical lines."""
    from docx.oxml import OxmlElement
    from docx.oxml.ns import qn

    def border(cell: Any, side: str) -> None:
        pr = cell._tc.get_or_add_tcPr()
        borders = pr.find(qn("w:tcBorders"))
        if borders is None:
            borders = OxmlElement("w:tcBorders")
            pr.append(borders)
        el = OxmlElement(f"w:{side}")
        for key, value in (("w:val", "single"), ("w:sz", "8"), ("w:space", "0"),
                           ("w:color", "000000")):
            el.set(qn(key), value)
        borders.append(el)

    rows = table.rows
    for cell in rows[0].cells:
        border(cell, "top")
    for cell in rows[header_rows - 1].cells:
        border(cell, "bottom")
    for cell in rows[len(rows) - 1].cells:
        border(cell, "bottom")


def docx_document(tables: Sequence[TableView], title: str = "") -> bytes:
    """A Word document holding every table in APA style; the same tables give the same
    bytes."""
    from docx import Document
    from docx.enum.section import WD_ORIENT
    from docx.enum.text import WD_ALIGN_PARAGRAPH
    from docx.shared import Pt

    doc = Document()
    section = doc.sections[0]
    section.orientation = WD_ORIENT.LANDSCAPE
    section.page_width, section.page_height = section.page_height, section.page_width
    doc.styles["Normal"].font.name = "Times New Roman"
    doc.styles["Normal"].font.size = Pt(11)
    props = doc.core_properties
    props.created = props.modified = _FIXED_TIME
    props.last_modified_by = props.author = "hrcstats"
    props.revision = 1
    props.title = title
    if title:
        doc.add_heading(title, level=1)
    for view in tables:
        label = doc.add_paragraph()
        label.add_run(f"Table {view.number}" if view.number else "Table").bold = True
        _add_runs(doc.add_paragraph(), view.caption, italic=True)
        grid = doc.add_table(rows=1 + len(view.rows), cols=len(view.header))
        for j, head in enumerate(view.header):
            cell = grid.rows[0].cells[j]
            _add_runs(cell.paragraphs[0], head)
        for i, row in enumerate(view.rows, start=1):
            for j, value in enumerate(row):
                paragraph = grid.rows[i].cells[j].paragraphs[0]
                _add_runs(paragraph, fmt_cell(value))
                if getattr(value, "align", "left") == "right":
                    paragraph.alignment = WD_ALIGN_PARAGRAPH.RIGHT
        _rules(grid)
        if view.note:
            note = doc.add_paragraph()
            note.add_run("Note.").italic = True
            note.add_run(" ")
            _add_runs(note, view.note)
    buffer = io.BytesIO()
    doc.save(buffer)
    return _stable_zip(buffer.getvalue())


def _stable_zip(data: bytes) -> bytes:
    """The same zip with every entry's time fixed (python-docx stamps the current time)."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, \
            zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            fixed = zipfile.ZipInfo(info.filename, date_time=(1980, 1, 1, 0, 0, 0))
            fixed.compress_type = zipfile.ZIP_DEFLATED
            fixed.external_attr = 0o600 << 16
            dst.writestr(fixed, src.read(info.filename))
    return out.getvalue()


def plain_text(value: Any) -> str:
    """The text of a header or cell without its styles (what a reader of the .docx sees)."""
    return "".join(t for t, _ in runs_of(value))

