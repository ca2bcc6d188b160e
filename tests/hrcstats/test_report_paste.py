"""The report's tables as LaTeX and Word (hrcstats.report.paste).

References: the report's own HTML tables (the same cells through the same formatting), read
back from the .docx with python-docx; the .tex is compiled with Debian's pdflatex
(texlive-latex-recommended) when it is installed.
"""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from markupsafe import Markup

sys.path.insert(0, str(Path(__file__).parent))
from _report_support import write_tiny_study

from hrcstats import load_study
from hrcstats.report import build_report
from hrcstats.report.context import build_context
from hrcstats.report.formatting import fmt_cell
from hrcstats.report.kinds import load_kind
from hrcstats.report.paste import docx_document, latex_table, plain_text, runs_of
from hrcstats.report.views import TableView, num, text


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, list[TableView]]:
    root = write_tiny_study(tmp_path_factory.mktemp("paste") / "study", per_group=3, blocks=4)
    study = load_study(root)
    out = build_report(study, out_dir=root / "report")
    context = build_context(study, load_kind("thesis"))
    return out.parent, [t for s in context.sections for t in s.tables]


def test_runs_keep_italics_subscripts_and_text():
    assert runs_of(Markup("<i>r</i><sub>rb</sub> = .62")) == [("r", "i"), ("rb", "sub"),
                                                               (" = .62", "")]
    assert runs_of(Markup("<i>SD</i> (<i>n</i> &minus; 1)")) == [
        ("SD", "i"), (" (", ""), ("n", "i"), (" \u2212 1)", "")]
    assert runs_of("a < b & c") == [("a < b & c", "")]


def test_latex_escapes_what_latex_would_read_as_commands():
    view = TableView("table-x_y", "50% of #1 & $2", (Markup("<i>M</i> \u00b1 <i>SD</i>"), "p"),
                     ((text("a_b {c} ~ \\d"), num(0.5)),), note="\u03b1 \u2264 .05")
    tex = latex_table(view)
    assert r"\caption{50\% of \#1 \& \$2}" in tex and r"\label{tab:x-y}" in tex
    assert r"\textit{M} \ensuremath{\pm} \textit{SD} & p \\" in tex
    assert r"a\_b \{c\} \textasciitilde{} \textbackslash{}d & 0.50 \\" in tex
    assert r"\textit{Note.} \ensuremath{\alpha} \ensuremath{\leq} .05" in tex
    assert r"\begin{tabular}{lr}" in tex


def test_the_docx_holds_every_table_with_the_reports_cells(report):
    import docx

    folder, views = report
    document = docx.Document(io.BytesIO((folder / "tables" / "tables.docx").read_bytes()))
    assert len(document.tables) == len(views)
    for grid, view in zip(document.tables, views, strict=True):
        got = [[c.text for c in row.cells] for row in grid.rows]
        assert got[0] == [plain_text(h) for h in view.header]
        assert got[1:] == [[plain_text(fmt_cell(c)) for c in row] for row in view.rows]
    captions = [p.text for p in document.paragraphs if p.text.startswith("Table ")]
    assert captions == [f"Table {v.number}" for v in views]


def test_the_same_tables_give_the_same_bytes(report):
    _, views = report
    assert docx_document(views, "t") == docx_document(views, "t")


@pytest.mark.skipif(shutil.which("pdflatex") is None,
                    reason="pdflatex not installed (apt-get install texlive-latex-recommended)")
def test_the_latex_document_compiles(report, tmp_path):
    folder, _ = report
    shutil.copy(folder / "tables" / "tables.tex", tmp_path / "tables.tex")
    run = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error",
                          "tables.tex"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stdout[-3000:]
    assert (tmp_path / "tables.pdf").stat().st_size > 1000
    log = (tmp_path / "tables.log").read_text(errors="replace")
    assert "Missing character" not in log
