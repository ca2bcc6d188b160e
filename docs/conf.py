"""Sphinx configuration of the hrcstats documentation.

Built as pingouin, seaborn and statsmodels build theirs: Sphinx with numpydoc for the
docstrings, the PyData theme, MyST markdown for the pages and myst-nb for the tutorial notebook,
which the build executes (a failing cell fails the build). CI builds with warnings as errors::

    sphinx-build -W --keep-going -b html docs OUT
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
# The tutorial notebook runs in a kernel of its own: it must import this checkout too.
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)

from hrcstats import __version__  # noqa: E402

project = "hrcstats"
author = "the hrcstats developers"
copyright = "2026, the hrcstats developers"
version = release = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
]

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
root_doc = "index"
# questionnaires/README.md, included in the user guide, shows the file formats as TOML with
# "..." standing for the elided entries; Pygments cannot lex those, and says so.
suppress_warnings = ["misc.highlighting_failure"]

# -- autodoc and numpydoc ------------------------------------------------------------------
# Each public name of hrcstats.stats has a page of its own (docs/api/stats/, committed); the
# summary tables link to them, so autosummary writes no files.
autosummary_generate = False
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True

# -- MyST and the notebook -----------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "force"
nb_execution_raise_on_error = True
nb_execution_timeout = 600
nb_merge_streams = True

# -- HTML ----------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"hrcstats {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_static_path: list[str] = []
html_last_updated_fmt = None
