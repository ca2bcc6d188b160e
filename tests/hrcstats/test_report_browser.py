"""The report in a real browser: Debian's headless chromium (skipped when it is missing).

Renders the thesis report of a synthetic study with every section filled in, then checks the
DOM chromium built (every section present), a screenshot (the page is not blank and the figures
were drawn) and a print to PDF (pages counted).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))
from _report_support import write_tiny_study, write_tiny_surveys

from hrcstats import load_study
from hrcstats.report import build_report, load_kind

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars"]


def chromium(*args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args],
                              capture_output=True, timeout=120, check=False)


def pdf_pages(pdf: bytes) -> int:
    return len(re.findall(rb"/Type\s*/Page[^s]", pdf))


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("browser")
    folder = write_tiny_study(root / "study", per_group=3, blocks=4)
    write_tiny_surveys(folder, blocks=4)
    study = load_study(folder)
    return build_report(study, out_dir=root / "report")


def test_every_section_is_in_the_rendered_dom(report):
    done = chromium("--virtual-time-budget=5000", "--dump-dom", report.as_uri())
    dom = done.stdout.decode("utf-8", errors="replace")
    assert done.returncode == 0, done.stderr[-2000:]
    expected = [s.id for s in load_kind("thesis").sections]
    found = re.findall(r'<section id="section-([a-z_]+)"', dom)
    assert found == expected
    for sid in ("learning_curves", "heatmaps", "mann_whitney", "personality"):
        body = dom.split(f'id="section-{sid}"')[1].split("</section>")[0]
        assert 'class="note"' not in body, sid  # filled in, not the data-absent line


def test_screenshot_shows_the_figures_and_print_to_pdf(report, tmp_path):
    shot = tmp_path / "shot.png"
    done = chromium("--window-size=1280,3000", "--virtual-time-budget=5000",
                    f"--screenshot={shot}", report.as_uri())
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=np.int16)
    non_white = (pixels.sum(axis=2) < 740).mean()
    coloured = (np.abs(pixels[..., 0] - pixels[..., 2]) > 60).mean()  # the group colours
    assert non_white > 0.03
    assert coloured > 0.002
    pdf = tmp_path / "report.pdf"
    done = chromium("--no-pdf-header-footer", f"--print-to-pdf={pdf}", report.as_uri())
    assert done.returncode == 0 and pdf.is_file(), done.stderr[-2000:]
    pages = pdf_pages(pdf.read_bytes())
    assert 5 <= pages <= 40
