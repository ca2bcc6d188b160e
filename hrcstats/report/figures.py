"""The figure maker of the report: one style, deterministic bytes, stable names.

A section hands :meth:`FigureMaker.make` a function that draws on a fresh
:class:`matplotlib.figure.Figure` (with the functions of :mod:`hrcstats.plots`); the maker lays
the figure out once and writes it as SVG (embedded in the page) and PNG (for slides and papers).
"""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any, Literal

import matplotlib
from matplotlib.figure import Figure
from matplotlib.typing import RcKeyType

from hrcstats.report.views import FigureView

__all__ = ["STYLE", "FigureMaker"]

STYLE: dict[RcKeyType, Any] = {
    "svg.hashsalt": "hrcstats",
    "svg.fonttype": "path",
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": 100,
}
"""The matplotlib settings of every report figure (a fixed hash salt and fonts drawn as paths
make the SVG bytes the same on every machine)."""

PNG_DPI = 110
"""Resolution of the PNG files."""


class FigureMaker:
    """Makes the report's figures; each name may be used once."""

    def __init__(self) -> None:
        self.names: set[str] = set()

    def make(self, name: str, caption: Any, alt: str, draw: Callable[[Figure], None],
             size: tuple[float, float] = (6.4, 3.6),
             layout: Literal["constrained"] | None = "constrained") -> FigureView:
        """Draw one figure and return it as SVG and PNG bytes.

        Parameters
        ----------
        name
            File name stem (``figures/<name>.svg``) and element id (``figure-<name>``).
        caption, alt
            The caption (may be trusted markup) and the alternative text.
        draw
            Draws the figure's content on the figure it is given.
        size
            Width and height in inches.
        layout
            ``"constrained"``, or None when ``draw`` places the Axes itself.
        """
        if name in self.names:
            raise AssertionError(f"figure name {name!r} used twice")  # internal invariant
        self.names.add(name)
        with matplotlib.rc_context(STYLE):
            fig = Figure(figsize=size, layout=layout)
            draw(fig)
            svg = io.BytesIO()
            fig.savefig(svg, format="svg", metadata={"Date": None, "Creator": None})
            fig.set_layout_engine("none")  # keep the positions found for the SVG: lay out once
            png = io.BytesIO()
            fig.savefig(png, format="png", dpi=PNG_DPI, metadata={"Software": None})
        data = svg.getvalue()
        start = data.find(b"<svg")
        return FigureView(id=f"figure-{name}", caption=caption, alt=alt,
                          svg=data[start:] if start > 0 else data, png=png.getvalue(), name=name)
