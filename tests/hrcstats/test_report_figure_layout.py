"""The report's figures fit a journal page and their text never overlaps.

Every figure of the report is drawn as the report draws it (its size, layout and style), then
the drawn text (titles, axis labels, the tick labels inside the view, legends, annotations such
as the participant ids at the ends of the lines) is measured with the Agg renderer: no two
pieces of text overlap by more than a pixel (at 100 dpi), none leaves the figure, and the
figure is at most a page wide and high with text of 7-9 pt. Reference for the sizes:
../shared/reference/publishing.md (one column 85-90 mm, two columns 175-183 mm, text 7-9 pt).
"""

from __future__ import annotations

import itertools

import matplotlib
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text

import hrcstats.report.figures as figures
from hrcstats.report import build_report


def _drawn_texts(fig: Figure) -> list[Text]:
    """The pieces of text the renderer draws: tick labels only where their tick is in view."""
    ticklabels, drawn = set(), []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            eps = (hi - lo) * 1e-9
            for tick in axis.get_major_ticks():  # the report's figures label no minor tick
                for label in (tick.label1, tick.label2):
                    ticklabels.add(label)
                    if (label.get_visible() and label.get_text().strip()
                            and lo - eps <= tick.get_loc() <= hi + eps):
                        drawn.append(label)
    drawn.extend(t for t in fig.findobj(Text) if t not in ticklabels and t.get_visible()
                 and t.get_text().strip())
    return drawn


def _layout_problems(job) -> list[str]:
    problems = []
    width, height = job.size
    if width > figures.PAGE_WIDTH_IN + 1e-9 or height > figures.PAGE_HEIGHT_IN + 1e-9:
        problems.append(f"{width:.2f} x {height:.2f} in is larger than a page")
    with matplotlib.rc_context(figures.STYLE):
        fig = Figure(figsize=job.size, layout=job.layout)
        job.draw(fig)
        FigureCanvasAgg(fig).draw()
        renderer = fig.canvas.get_renderer()
        texts = _drawn_texts(fig)
        # Text's own extent: an annotation's would include its connecting line
        boxes = [(t, Text.get_window_extent(t, renderer)) for t in texts]
        for t, _ in boxes:
            if not 7 <= t.get_fontsize() <= 9:
                problems.append(f"{t.get_text()[:30]!r} is {t.get_fontsize():g} pt")
        for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
            w = min(ba.x1, bb.x1) - max(ba.x0, bb.x0)
            h = min(ba.y1, bb.y1) - max(ba.y0, bb.y0)
            if w > 1 and h > 1:
                problems.append(f"{a.get_text()[:30]!r} overlaps {b.get_text()[:30]!r}")
        for t, box in boxes:
            if (box.x0 < -1 or box.y0 < -1 or box.x1 > fig.bbox.width + 1
                    or box.y1 > fig.bbox.height + 1):
                problems.append(f"{t.get_text()[:30]!r} is cut off at the figure's edge")
    return problems


def _report_layout(monkeypatch, tmp_path, study, **kwargs) -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    render_all = figures._render_all

    def checked(jobs):
        for job in jobs:
            found[job.name] = _layout_problems(job)
        return render_all(jobs)

    monkeypatch.setattr(figures, "_render_all", checked)
    build_report(study, out_dir=tmp_path / "report", **kwargs)
    return found


def test_example_report_figures_fit_a_page_without_overlapping_text(monkeypatch, tmp_path):
    from hrcstats.datasets import example_study_path, make_example_study

    other = make_example_study(tmp_path / "other", seed=11, participants_per_group=5)
    found = _report_layout(monkeypatch, tmp_path, example_study_path(), compare=other)
    assert {"heatmaps", "participants_mean_score", "personality_pvq21", "agents",
            "comparison_mean_score"} <= set(found)
    assert {name: p for name, p in found.items() if p} == {}


@pytest.mark.realdata
def test_real_main_report_figures_fit_a_page_without_overlapping_text(
        monkeypatch, tmp_path, real_study_path):
    found = _report_layout(monkeypatch, tmp_path, real_study_path("main"))
    assert {"heatmaps", "participants_mean_score", "agents"} <= set(found)
    assert {name: p for name, p in found.items() if p} == {}
