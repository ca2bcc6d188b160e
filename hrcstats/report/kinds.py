"""Report kinds: a folder in ``reports/`` with a template and a ``report.toml`` section list.

A kind is data, not code, so that a lab can add one without writing Python::

    reports/
      _shared/            base template, section templates, report.css
      thesis/
        report.toml       title, template, options, [[sections]]
        index.html.j2     the page (usually extends "_shared/base.html.j2")

``report.toml``::

    title = "Results of a co-learning study"
    template = "index.html.j2"          # relative to the kind's folder

    [options]                           # defaults for every section
    distance_normalization = "block_max"

    [[sections]]
    id = "learning_curves"              # one of SECTION_IDS
    title = "Learning curves"           # optional; a default title otherwise
    individual = true                   # options of this section (hrcstats.report.options)
    intro = "A paragraph shown above the section's content."

A key of ``[options]`` is a report-wide option or a default of every section that has an option
of that name; any other key, anywhere, is an error naming the file, the section and the key.

A kind is named by its folder in :func:`hrcstats.resources.reports_dir` (``"thesis"``), or given
as the path of any folder holding a ``report.toml`` (whose templates may extend the shared ones).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrcstats.errors import HrcStatsError
from hrcstats.report.options import (
    SECTION_OPTIONS,
    OptionError,
    ReportOptions,
    report_options,
    section_options,
)
from hrcstats.resources import read_toml, reports_dir

__all__ = ["SECTION_IDS", "KindError", "ReportKind", "SectionSpec", "available_kinds",
           "load_kind"]

SECTION_IDS: tuple[str, ...] = tuple(SECTION_OPTIONS)
"""The section ids a kind may list."""

_ENTRY_KEYS = ("id", "title", "intro", "template")


class KindError(HrcStatsError, ValueError):
    """A report kind cannot be found or its ``report.toml`` is invalid."""


@dataclass(frozen=True, slots=True)
class SectionSpec:
    """One entry of ``[[sections]]``.

    Attributes
    ----------
    id
        The section (one of :data:`SECTION_IDS`).
    title
        Its heading ("" = the section's default title).
    options
        Its options (the frozen dataclass of :data:`hrcstats.report.options.SECTION_OPTIONS`
        for ``id``): the entry's own keys on top of the kind's ``[options]``; None: the
        defaults.
    intro
        A paragraph shown above the section's content ("" for none).
    template
        The template that shows the section ("" = ``sections/<id>.html.j2`` of the kind, of
        ``reports/_shared``, or the generic one).
    """

    id: str
    title: str = ""
    options: Any = None
    intro: str = ""
    template: str = ""

    def resolved_options(self) -> Any:
        """The options, the section's defaults when none were given."""
        return self.options if self.options is not None else SECTION_OPTIONS[self.id]()


@dataclass(frozen=True, slots=True)
class ReportKind:
    """A report kind read from its ``report.toml``.

    Attributes
    ----------
    name
        The kind's name (its folder name).
    folder
        The folder holding ``report.toml`` and its templates.
    title
        The report's heading.
    description
        One paragraph under the heading ("" for none).
    template
        The page template, relative to ``folder``.
    options
        The report-wide options of ``[options]``.
    sections
        The sections in display order.
    defaults
        ``[options]`` as written: the defaults of every section's options (a section added by
        ``--compare`` takes its options from here).
    """

    name: str
    folder: Path
    title: str
    description: str
    template: str
    options: ReportOptions
    sections: tuple[SectionSpec, ...]
    defaults: dict[str, Any] = field(default_factory=dict)

    def spec(self, section: str) -> SectionSpec:
        """A section this kind does not list, with the kind's ``[options]`` as its options."""
        return SectionSpec(section, options=section_options(section, self.defaults, {}, ""))


def available_kinds() -> tuple[str, ...]:
    """The names of the built-in kinds (folders of ``reports/`` with a ``report.toml``)."""
    root = reports_dir()
    return tuple(sorted(p.parent.name for p in root.glob("*/report.toml")
                        if not p.parent.name.startswith("_")))


def _sections(entries: Any, defaults: dict[str, Any], problems: list[str]
              ) -> list[SectionSpec]:
    """The ``[[sections]]`` entries with their options checked; problems are appended."""
    sections = []
    seen: set[str] = set()
    for i, entry in enumerate(entries if isinstance(entries, list) else [entries], start=1):
        if not isinstance(entry, dict) or not isinstance(entry.get("id"), str):
            problems.append(f"[[sections]] entry {i} has no id")
            continue
        sid = entry["id"]
        if sid not in SECTION_OPTIONS:
            problems.append(
                f"[[sections]] entry {i}: unknown section id {sid!r}; known ids are "
                f"{', '.join(SECTION_IDS)}"
            )
            continue
        if sid in seen:
            problems.append(f"[[sections]] entry {i}: section {sid!r} is listed twice; a "
                            "report shows each section once")
            continue
        seen.add(sid)
        where = f"[[sections]] entry {i} (id = {sid!r})"
        texts = {k: entry.get(k, "") for k in ("title", "intro", "template")}
        bad = [k for k, v in texts.items() if not isinstance(v, str)]
        if bad:
            problems.append(f"{where}: {bad[0]} must be a text")
            continue
        own = {k: v for k, v in entry.items() if k not in _ENTRY_KEYS}
        try:
            options = section_options(sid, defaults, own, where)
        except OptionError as e:
            problems.append(str(e))
            continue
        sections.append(SectionSpec(sid, texts["title"], options, texts["intro"],
                                    texts["template"]))
    return sections


def load_kind(kind: str | Path) -> ReportKind:
    """Read a report kind by name or folder path, checking every option.

    Parameters
    ----------
    kind
        A built-in kind's name (``"thesis"``, ``"summary"``) or a folder with a ``report.toml``.

    Raises
    ------
    KindError
        The kind does not exist or its ``report.toml`` is invalid: not TOML, no template, an
        unknown section id, an unknown option key or a value of the wrong type (the message
        names the file, the section and the key).
    """
    folder = Path(kind)
    if not (folder / "report.toml").is_file():
        folder = reports_dir() / str(kind)
    manifest = folder / "report.toml"
    if not manifest.is_file():
        raise KindError(
            f"report kind {str(kind)!r} not found: it is neither a built-in kind "
            f"({', '.join(available_kinds())}) nor a folder containing report.toml"
        )
    raw = read_toml(manifest, KindError)
    problems = []
    template = raw.get("template", "index.html.j2")
    if not isinstance(template, str) or not (folder / template).is_file():
        problems.append(f"template = {template!r} is not a file in {folder}")
    defaults = raw.get("options", {})
    if not isinstance(defaults, dict):
        problems.append("[options] must be a table")
        defaults = {}
    options = ReportOptions()
    try:
        options = report_options(defaults)
    except OptionError as e:
        problems.append(str(e))
    sections = _sections(raw.get("sections", []), defaults, problems)
    if not sections and not problems:
        problems.append("the kind lists no [[sections]]")
    if problems:
        raise KindError(f"{manifest}: " + "; ".join(problems))
    return ReportKind(
        name=folder.name,
        folder=folder.resolve(),
        title=str(raw.get("title", "Report")),
        description=str(raw.get("description", "")),
        template=template,
        options=options,
        sections=tuple(sections),
        defaults=dict(defaults),
    )
