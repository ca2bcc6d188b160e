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
A bare name is always a built-in kind, never a folder of the current directory: a folder of
one's own is given as a path (``./thesis``, ``labs/our_kind``). Its ``report.toml`` and every
template must be files inside it (symbolic links that leave it are refused), and its templates
render in a sandbox (:class:`hrcstats.report.render.TemplateSandbox`), so a kind cannot run
code.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hrcstats.errors import DesignError, HrcStatsError
from hrcstats.measures import grid_shape
from hrcstats.report.options import (
    SECTION_OPTIONS,
    OptionError,
    ReportOptions,
    report_options,
    section_options,
)
from hrcstats.resources import read_toml, reports_dir
from hrcstats.study import Study

__all__ = ["SECTION_IDS", "KindError", "ReportKind", "SectionSpec", "available_kinds",
           "check_kind_for_study", "load_kind"]

SECTION_IDS: tuple[str, ...] = tuple(SECTION_OPTIONS)
"""The section ids a kind may list."""

_ENTRY_KEYS = ("id", "title", "intro", "template")
_TEXT_KEYS = ("title", "description", "template")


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
    own_keys
        The option keys the entry sets itself (the others come from ``[options]`` or are the
        defaults), so that an error can name where a value was written.
    """

    id: str
    title: str = ""
    options: Any = None
    intro: str = ""
    template: str = ""
    own_keys: tuple[str, ...] = ()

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
                                    texts["template"], tuple(sorted(own))))
    return sections


def _inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` is a file inside ``folder`` once every symbolic link is followed."""
    return path.is_file() and path.resolve().is_relative_to(folder.resolve())


def _is_path(kind: str | Path) -> bool:
    """Whether ``kind`` names a folder (a path the user gave) rather than a built-in kind."""
    if isinstance(kind, Path):
        return True
    return kind.startswith(".") or "/" in kind or os.sep in kind or (
        os.altsep is not None and os.altsep in kind)


def _kind_folder(kind: str | Path) -> Path:
    if not _is_path(kind):
        if str(kind) in available_kinds():
            return reports_dir() / str(kind)
        raise KindError(
            f"report kind {str(kind)!r} not found: it is not a built-in kind "
            f"({', '.join(available_kinds())}); to use a folder of your own, give its path "
            f"(./{kind} or path/to/{kind})"
        )
    folder = Path(kind)
    if not (folder / "report.toml").is_file():
        raise KindError(f"report kind {str(kind)!r} not found: {folder} is not a folder "
                        "containing report.toml")
    if not _inside(folder / "report.toml", folder):
        raise KindError(f"{folder / 'report.toml'} is a symbolic link to a file outside the "
                        "kind's folder; copy the file into the folder instead")
    return folder


def load_kind(kind: str | Path) -> ReportKind:
    """Read a report kind by name or folder path, checking every option.

    Parameters
    ----------
    kind
        A built-in kind's name (``"thesis"``, ``"summary"``), or the path of a folder with a
        ``report.toml`` (a :class:`~pathlib.Path`, or a text that contains a path separator or
        starts with ``.``; a bare name is never looked up in the current folder).

    Raises
    ------
    KindError
        The kind does not exist or its ``report.toml`` is invalid: not TOML, a title that is not
        text, no template (or one outside the kind's folder), an unknown section id, an unknown
        option key, a value of the wrong type or out of its range (the message names the file,
        the section and the key).
    """
    folder = _kind_folder(kind)
    manifest = folder / "report.toml"
    raw = read_toml(manifest, KindError)
    problems = [f"{key} = {raw[key]!r} must be a text" for key in _TEXT_KEYS
                if key in raw and not isinstance(raw[key], str)]
    template = raw.get("template", "index.html.j2")
    if isinstance(template, str) and not _inside(folder / template, folder):
        problems.append(f"template = {template!r} is not a file inside {folder}")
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


def check_kind_for_study(kind: ReportKind, study: Study, compare: Study | None = None) -> None:
    """Check the options of ``kind`` that depend on the study: the groups that ``group_order``
    names and the size of the heatmaps' grid.

    Parameters
    ----------
    kind
        The report kind.
    study
        The study the report is about.
    compare
        The study compared with it (``--compare``), if any; the ``comparison`` section's
        ``group_order`` may name the groups of either study.

    Raises
    ------
    KindError
        A ``group_order`` names a group the study does not have, or ``cell_m`` makes a grid
        too large for the study's workspace (the message names the kind's file, the section or
        ``[options]``, the key, and what the study has).
    """
    manifest = kind.folder / "report.toml"
    specs = list(kind.sections)
    if compare is not None and not any(s.id == "comparison" for s in specs):
        specs.append(kind.spec("comparison"))
    for spec in specs:
        options = spec.resolved_options()
        for key in ("group_order", "cell_m"):
            if not hasattr(options, key):
                continue
            problem = _study_problem(key, getattr(options, key), spec.id, study, compare)
            if problem:
                where = ("[options]" if key in kind.defaults and key not in spec.own_keys
                         else f"[[sections]] id = {spec.id!r}")
                raise KindError(f"{manifest}: {where}: {problem}")


def _study_problem(key: str, value: Any, section: str, study: Study,
                   compare: Study | None) -> str:
    """What is wrong with option ``key`` of ``section`` for ``study`` ("" if nothing)."""
    if key == "cell_m":
        (x0, x1), (y0, y1) = study.design.workspace
        try:
            grid_shape({"x": (x0, x1), "y": (y0, y1)}, value)
        except DesignError as e:
            return str(e)
        return ""
    known = list(study.groups)
    if section == "comparison" and compare is not None:
        known += [g for g in compare.groups if g not in known]
    unknown = [g for g in value if g not in known]
    if not unknown:
        return ""
    return (f"group_order = {list(value)!r} names {'group' if len(unknown) == 1 else 'groups'} "
            f"{', '.join(repr(g) for g in unknown)}, which the study does not have (its "
            f"groups: {', '.join(known)}); list two of them, or leave group_order out to "
            "compare the study's groups with the design's first group last")
