"""The documentation in docs/ against the code: every key of ``study.toml`` the parser accepts is
in the user guide's tables with its default, the API reference documents every public name, and
the tutorial notebook runs from a study folder to the report.

The HTML build itself (``sphinx-build -W``, which also executes the notebook) runs in .ci/run.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

import nbclient
import nbformat
import pytest

import hrcstats
import hrcstats.manifest as manifest_module
import hrcstats.scoring.study_surveys as study_surveys_module
from hrcstats.manifest import Design, Manifest

REPO = Path(__file__).resolve().parent.parent
DOCS = REPO / "docs"
STUDY_FOLDERS_PAGE = DOCS / "user_guide" / "study_folders.md"


# ---- every key of study.toml ----------------------------------------------------------------

def _key_tables(page: Path) -> dict[str, dict[str, str]]:
    """``{heading: {key: default}}`` of the key tables (``| `key` | default | checked |``) under
    each ``###`` heading of the page."""
    tables: dict[str, dict[str, str]] = {}
    heading = ""
    for line in page.read_text(encoding="utf-8").splitlines():
        if line.startswith("### "):
            heading = line[4:].strip()
            tables[heading] = {}
            continue
        row = re.fullmatch(r"\| `([a-z_]+)` \| (.*?) \| .* \|", line)
        if heading and row:
            tables[heading][row.group(1)] = row.group(2)
    return tables


@pytest.fixture(scope="module")
def key_tables() -> dict[str, dict[str, str]]:
    return _key_tables(STUDY_FOLDERS_PAGE)


def test_the_docs_list_every_key_the_parser_accepts(key_tables):
    # the sets the parser checks entries against (unknown keys are errors or notes)
    assert set(key_tables["Top level"]) == manifest_module._TOP_KEYS
    assert set(key_tables["`[design]`"]) == {f.name for f in fields(Design)}
    assert set(key_tables["`[source]`"]) == {"kind"}
    assert set(key_tables["`[[participants]]` and `[[reference]]`"]) == manifest_module._TEAM_KEYS
    assert set(key_tables["`[[surveys]]`"]) == study_surveys_module._SURVEY_KEYS


def _as_toml(value: Any) -> Any:
    return [_as_toml(v) for v in value] if isinstance(value, tuple) else value


def test_the_design_defaults_are_the_code_s(key_tables):
    defaults = Design()
    for key, text in key_tables["`[design]`"].items():
        if text == "(required)":
            continue
        documented = tomllib.loads(f"value = {text.strip('`')}")["value"]
        assert documented == _as_toml(getattr(defaults, key)), key


def test_the_source_default_is_the_code_s(key_tables):
    default = next(f.default for f in fields(Manifest) if f.name == "source")
    assert key_tables["`[source]`"]["kind"] == f'`"{default}"`'


# ---- the API reference ----------------------------------------------------------------------

_DIRECTIVE = re.compile(r"^\.\. (automodule|autofunction|autoclass|currentmodule):: (\S+)$")
_OPTION = re.compile(r"^   :([a-z-]+):(.*)$")
_NOT_IN_THE_API_REFERENCE = {"hrcstats.cli", "hrcstats.cli_score", "simstudy.cli"}
"""The command lines, documented by their --help and the user guide's command line page."""


def _documented_objects() -> set[int]:
    """The ids of the objects the pages of docs/api document."""
    documented: set[int] = set()
    for page in sorted((DOCS / "api").rglob("*.rst")):
        current = ""
        directives: list[tuple[str, str, dict[str, str]]] = []
        for line in page.read_text(encoding="utf-8").splitlines():
            if match := _DIRECTIVE.match(line):
                directives.append((match.group(1), match.group(2), {}))
            elif (match := _OPTION.match(line)) and directives:
                directives[-1][2][match.group(1)] = match.group(2).strip()
        for kind, target, options in directives:
            if kind == "currentmodule":
                current = target
            elif kind == "automodule":
                module = importlib.import_module(target)
                if "no-members" in options:
                    continue
                excluded = {n.strip() for n in options.get("exclude-members", "").split(",")}
                for name in getattr(module, "__all__", ()):
                    obj = getattr(module, name)
                    own = getattr(obj, "__module__", target) == target
                    if name not in excluded and (own or "imported-members" in options):
                        documented.add(id(obj))
            else:
                documented.add(id(getattr(importlib.import_module(current), target)))
    return documented


def _public_modules() -> list[str]:
    """The modules whose ``__all__`` is the public API: the packages, their modules and every
    subpackage. A subpackage's own modules are its implementation, re-exported by its
    ``__init__`` (``hrcstats.stats.robust`` by ``hrcstats.stats``)."""
    import simstudy

    names = []
    for package in (hrcstats, simstudy):
        names.append(package.__name__)
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            private = any(part.startswith("_") for part in info.name.split("."))
            if not private and (info.ispkg or info.name.count(".") == 1):
                names.append(info.name)
    return [n for n in names if n not in _NOT_IN_THE_API_REFERENCE]


def test_the_api_reference_documents_every_public_name():
    pytest.importorskip("torch", reason="the simstudy pages need the [sim] extra")
    documented = _documented_objects()
    missing = []
    for name in _public_modules():
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr)
            defined_here = getattr(obj, "__module__", "").split(".")[0] in {"hrcstats",
                                                                            "simstudy"}
            if defined_here and (inspect.isclass(obj) or inspect.isfunction(obj)) and id(
                    obj) not in documented:
                missing.append(f"{name}.{attr}")
    assert missing == []


def test_every_name_of_hrcstats_stats_has_its_page():
    import hrcstats.stats

    pages = {p.stem for p in (DOCS / "api" / "stats").glob("*.rst")}
    assert pages == set(hrcstats.stats.__all__)


# ---- the tutorial -------------------------------------------------------------------------

@pytest.mark.slow
def test_the_tutorial_runs_from_a_study_folder_to_the_report(tmp_path, monkeypatch):
    notebook = nbformat.read(DOCS / "tutorial.ipynb", as_version=4)
    assert all(not cell.get("outputs") for cell in notebook.cells if cell.cell_type == "code"), \
        "commit the tutorial without outputs: the docs build executes it"
    # the kernel is a process of its own: it must import this checkout too
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p))
    nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    text = "\n".join(
        str(out.get("text", "")) + str(out.get("data", {}).get("text/plain", ""))
        for cell in notebook.cells if cell.cell_type == "code" for out in cell.outputs)
    assert hrcstats.__version__ in text
    assert "report/index.html" in text
    assert 'run = "games_info/70K_every10_uniform_200ms_expert_LfD_TL_1"' in text
    assert "group:block" in text                       # the robust mixed ANOVA's table
    assert "rank_biserial" in text                     # the Mann-Whitney test's table
    assert list(tmp_path.iterdir()) == []              # it wrote nothing where it ran
