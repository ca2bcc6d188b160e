"""The figure maker of the report: one style, deterministic bytes, stable names.

A section hands :meth:`FigureMaker.make` a function that draws on a fresh
:class:`matplotlib.figure.Figure` (with the functions of :mod:`hrcstats.plots`). When every
section is built, :meth:`FigureMaker.render` draws the figures: each is laid out once and saved
as SVG (embedded in the page) and PNG (for slides and papers) from the same figure. SVG and PNG
are two renderers (vector and raster), so each figure is rendered twice; that is most of the
report's time, and the figures are independent, so they are drawn in parallel on the machine's
CPUs (forked worker processes, largest figure first). The bytes do not depend on the number of
workers: each figure is drawn start to end by one process.
"""

from __future__ import annotations

import gc
import io
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from typing import Any, Literal

import matplotlib
from matplotlib.figure import Figure
from matplotlib.typing import RcKeyType

from hrcstats.report.views import FigureView, Section

__all__ = ["COLUMN_WIDTH_IN", "FIGURE_FORMATS", "ONE_AND_HALF_WIDTH_IN", "PAGE_HEIGHT_IN",
           "PAGE_WIDTH_IN", "PNG_DPI", "STYLE", "FigureMaker", "available_cpus"]

COLUMN_WIDTH_IN = 3.5
"""One journal column (85-90 mm in the Elsevier, Springer Nature and IEEE author guides)."""

ONE_AND_HALF_WIDTH_IN = 5.5
"""One and a half columns (Elsevier's 140 mm): the single-panel figures."""

PAGE_WIDTH_IN = 7.2
"""Two columns (175-183 mm): the widest a figure may be, so that its 7-9 pt text keeps its size
in print."""

PAGE_HEIGHT_IN = 9.0
"""The tallest a figure may be: a journal page's text height (about 240 mm) less room for the
caption."""

STYLE: dict[RcKeyType, Any] = {
    "svg.hashsalt": "hrcstats",
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": 100,
    "text.parse_math": False,
}
"""The matplotlib settings of every report figure. Text is 8-9 pt at the figure's size (no
figure is wider than :data:`PAGE_WIDTH_IN`, so none is shrunk in print). Text stays text,
which a journal's editor or Inkscape can edit: SVG ``<text>`` elements in DejaVu Sans,
TrueType fonts embedded in the PDF (``pdf.fonttype`` 42; never Type 3); a fixed hash salt
keeps the SVG bytes the same on every run. Text is never parsed as mathtext: the figures show
ids, group names and titles of the study, and a ``$`` in one of them (``$x^$``) would
otherwise stop the whole report."""

PNG_DPI = 300
"""Resolution of the PNG files (print quality: a 3.3-inch journal column is 990 pixels)."""

FIGURE_FORMATS = ("svg", "png", "pdf")
"""The formats a report can write its figures in (``hrcstats report --figures``); the page
embeds the SVG whatever is chosen."""


@dataclass(frozen=True, slots=True)
class _Job:
    """A figure to draw: what :meth:`FigureMaker.make` was given."""

    name: str
    draw: Callable[[Figure], None]
    size: tuple[float, float]
    layout: Literal["constrained"] | None
    pdf: bool = False


def _render(job: _Job) -> tuple[bytes, bytes, bytes]:
    """Draw one figure and return its SVG, PNG and (if asked) PDF bytes (the same on every
    run)."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=job.size, layout=job.layout)
        job.draw(fig)
        svg = io.BytesIO()
        fig.savefig(svg, format="svg", metadata={"Date": None, "Creator": None})
        fig.set_layout_engine("none")  # keep the positions found for the SVG: lay out once
        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=PNG_DPI, metadata={"Software": None})
        pdf = io.BytesIO()
        if job.pdf:
            fig.savefig(pdf, format="pdf", metadata={"CreationDate": None, "ModDate": None,
                                                      "Creator": None, "Producer": None})
    data = svg.getvalue()
    start = data.find(b"<svg")
    return (data[start:] if start > 0 else data), png.getvalue(), pdf.getvalue()


_PENDING: tuple[_Job, ...] = ()
"""The jobs of the running :func:`_render_all` call, inherited by its forked workers (the
drawing functions are closures over the study's tables and cannot be pickled)."""


def _render_pending(index: int) -> tuple[bytes, bytes, bytes]:
    return _render(_PENDING[index])


def available_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _render_all(jobs: Sequence[_Job]) -> list[tuple[bytes, bytes, bytes]]:
    """Render every job, on several CPUs where the machine has them and processes can be forked
    (each figure is drawn by one process from start to end, so the bytes do not depend on how
    many there are)."""
    global _PENDING
    workers = min(len(jobs), available_cpus())
    if (workers < 2 or "fork" not in multiprocessing.get_all_start_methods()
            or multiprocessing.current_process().daemon):  # a daemon may not have children
        return [_render(job) for job in jobs]
    # the largest figures first, so that no worker is left with a large one at the end
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i].size[0] * jobs[i].size[1])
    _PENDING = tuple(jobs)
    gc.freeze()  # the workers' collector then leaves the inherited objects (and pages) alone
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            done = dict(zip(order, pool.map(_render_pending, order), strict=True))
    except (BrokenProcessPool, OSError):  # a worker killed, or no process to be had
        return [_render(job) for job in jobs]
    finally:
        gc.unfreeze()
        _PENDING = ()
    return [done[i] for i in range(len(jobs))]


class FigureMaker:
    """Collects the report's figures and draws them all at the end; each name is used once."""

    def __init__(self, pdf: bool = False) -> None:
        self._jobs: dict[str, _Job] = {}
        self.pdf = pdf
        """Draw every figure as PDF too."""

    def make(self, name: str, caption: Any, alt: str, draw: Callable[[Figure], None],
             size: tuple[float, float] = (ONE_AND_HALF_WIDTH_IN, 3.4),
             layout: Literal["constrained"] | None = "constrained") -> FigureView:
        """Register one figure; its images are drawn by :meth:`render`.

        Parameters
        ----------
        name
            File name stem (``figures/<name>.svg``) and element id (``figure-<name>``).
        caption, alt
            The caption (may be trusted markup) and the alternative text.
        draw
            Draws the figure's content on the figure it is given.
        size
            Width and height in inches; at most :data:`PAGE_WIDTH_IN` x
            :data:`PAGE_HEIGHT_IN`.
        layout
            ``"constrained"``, or None when ``draw`` places the Axes itself.

        Returns
        -------
        FigureView
            The figure without its images (``svg`` and ``png`` are empty until
            :meth:`render`).
        """
        if name in self._jobs:
            raise AssertionError(f"figure name {name!r} used twice")  # internal invariant
        if size[0] > PAGE_WIDTH_IN + 1e-9 or size[1] > PAGE_HEIGHT_IN + 1e-9:
            raise AssertionError(f"figure {name!r} is {size[0]:.2f} x {size[1]:.2f} in, more "
                                 f"than a page's {PAGE_WIDTH_IN} x {PAGE_HEIGHT_IN} in"
                                 )  # internal invariant
        self._jobs[name] = _Job(name, draw, size, layout, self.pdf)
        return FigureView(id=f"figure-{name}", caption=caption, alt=alt, svg=b"", png=b"",
                          name=name)

    def render(self, sections: Sequence[Section]) -> list[Section]:
        """Draw every registered figure and return ``sections`` with their images filled in."""
        jobs = list(self._jobs.values())
        images = dict(zip((j.name for j in jobs), _render_all(jobs), strict=True))
        self._jobs.clear()
        return [replace(s, figures=tuple(replace(f, svg=images[f.name][0], png=images[f.name][1],
                                                 pdf=images[f.name][2])
                                         for f in s.figures)) for s in sections]
