"""``study.toml``, the manifest of a study folder: one object that parses it and writes it.

:class:`Manifest` is what every reader and every writer of study folders goes through: the
loader (:func:`hrcstats.load_study`), the built-in example study (:mod:`hrcstats.datasets`),
``simstudy``'s writer and the tests. It holds the manifest as written (paths relative to the
study folder, exactly as in the file); :func:`hrcstats.load_study` resolves the paths and reads
the logs. ``Manifest.parse(m.to_toml()) == m`` for every valid manifest ``m``.

A manifest::

    format = "hrcstats-study/1"
    title = "LfD main study"

    [design]
    between = "group"
    groups = ["NoTL", "TL"]
    test_block_labels = ["Baseline", "2", "3", "4", "5", "6"]
    games_per_block = 10
    max_game_s = 30.0
    step_s = 0.2
    goal = [-0.265, 0.251]                           # optional, metres (default: the thesis')
    workspace = [[-0.356, -0.174], [0.162, 0.343]]   # optional, [[x min, x max], [y min, y max]]

    [source]
    kind = "ros1-csv"

    [[participants]]
    id = "P01"
    group = "TL"
    run = "games_info/70K_every10_uniform_200ms_P01_LfD_TL_1"

Writing follows one quoting rule, TOML's basic strings (``"..."`` with ``\\"``, ``\\\\`` and
``\\uXXXX`` escapes; other characters, Greek included, as UTF-8), for every string: titles, ids,
paths, survey options.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, cast

from hrcstats.columns import BLOCK_COLUMNS, GAME_COLUMNS, STEP_COLUMNS
from hrcstats.errors import StudyError
from hrcstats.measures import DistanceNormalization
from hrcstats.resources import read_toml
from hrcstats.sources.rules import GameRules

__all__ = [
    "DEFAULT_GOAL",
    "DEFAULT_WORKSPACE",
    "FORMAT",
    "FORMATS",
    "SOURCE_KINDS",
    "Design",
    "Manifest",
    "SourceKind",
    "Survey",
    "Team",
    "locate_problem",
]

FORMAT = "hrcstats-study/1"
"""The ``format`` value that :meth:`Manifest.to_toml` writes."""
FORMATS: tuple[str, ...] = (FORMAT,)
"""The ``format`` values of ``study.toml`` that this version understands."""

SourceKind = Literal["ros1-csv", "mcap"]
SOURCE_KINDS: tuple[SourceKind, ...] = ("ros1-csv", "mcap")
"""``[source] kind``: the original ROS 1 game's CSV run folders, or one MCAP log per team."""

DEFAULT_GOAL: tuple[float, float] = (-0.265, 0.251)
"""The goal of the original study's game (m, robot base frame): ``robot_control_params.yaml``
of the thesis branch (``shared/reference/original-study.md`` section 1.1)."""
DEFAULT_WORKSPACE: tuple[tuple[float, float], tuple[float, float]] = (
    (-0.356, -0.174), (0.162, 0.343))
"""The box the end effector moves in (m): x (the agent's axis), then y (the human's)."""

_TOP_KEYS = {"format", "title", "design", "source", "participants", "reference", "surveys"}
_TEAM_KEYS = {"id", "group", "run", "log", "label"}
_NORMALIZATIONS = ("max_game", "block_max", "run_max")
_LIMITS: dict[str, tuple[float, float, str]] = {
    # key: (lowest, highest, unit); the highest values are far beyond any study of this game
    "games_per_block": (1, 10_000, "games"),
    "max_game_s": (0, 86_400.0, "s"),
    "step_s": (0, 3_600.0, "s"),
    "position_tolerance_m": (0, 1.0, "m"),
    "duration_tolerance_s": (0, 3_600.0, "s"),
}
"""Accepted ranges of the numeric ``[design]`` keys (the lower bound of a float is exclusive)."""
_MAX_STEPS_LIMIT = 100_000
_ID = re.compile(r"(?!\.)[\w.-]{1,64}")
"""A participant or reference id: a safe file name (letters of any script, digits, ``_``,
``-`` and ``.``, not first; at most 64 characters), since ids name files and folders."""
_FIXED_COLUMNS = frozenset(GAME_COLUMNS) | frozenset(STEP_COLUMNS) | frozenset(BLOCK_COLUMNS)
"""Column names of the tidy tables; ``between`` may not be one of them (but ``group``)."""
_MAX_COORDINATE_M = 10.0
"""Largest accepted absolute coordinate of the goal and the workspace (m): a robot's reach is a
metre or two; a larger value is a unit mistake (millimetres)."""


@dataclass(frozen=True, slots=True)
class Design:
    """The design of a study, from ``[design]`` of ``study.toml``.

    Attributes
    ----------
    between
        Name of the between-subjects factor (``"group"``).
    groups
        Its levels in display order; the first is the reference level.
    test_block_labels
        Labels of the test blocks in order (block 1 is the baseline). Blocks beyond the list
        are labelled by their number.
    games_per_block
        Games in one block (10).
    max_game_s
        Timeout of a game in seconds (30).
    step_s
        Agent decision period in seconds (0.2).
    normalize_distance_by
        How ``normalized_distance`` in the games table is computed; see
        :data:`hrcstats.measures.DistanceNormalization`.
    position_tolerance_m
        Accepted jitter between consecutive logged steps (5 mm).
    duration_tolerance_s
        Accepted difference between a game's logged duration and its steps x ``step_s``
        (1 s; the real logs deviate by up to 0.75 s).
    goal
        ``(x, y)`` of the goal in metres (default :data:`DEFAULT_GOAL`, the original study's).
    workspace
        ``((x min, x max), (y min, y max))`` of the box the end effector moves in, in metres
        (default :data:`DEFAULT_WORKSPACE`); the goal lies inside it.
    """

    between: str = "group"
    groups: tuple[str, ...] = ()
    test_block_labels: tuple[str, ...] = ()
    games_per_block: int = 10
    max_game_s: float = 30.0
    step_s: float = 0.2
    normalize_distance_by: DistanceNormalization = "max_game"
    position_tolerance_m: float = 0.005
    duration_tolerance_s: float = 1.0
    goal: tuple[float, float] = DEFAULT_GOAL
    workspace: tuple[tuple[float, float], tuple[float, float]] = DEFAULT_WORKSPACE

    @property
    def max_steps(self) -> int:
        """Steps of a game that times out (150)."""
        return round(self.max_game_s / self.step_s)

    @property
    def rules(self) -> GameRules:
        """The game's rules that every game of the study is checked against."""
        return GameRules(max_steps=self.max_steps, step_s=self.step_s,
                         duration_tolerance_s=self.duration_tolerance_s,
                         position_tolerance_m=self.position_tolerance_m)

    def block_label(self, phase: str, block: int) -> str:
        """The label of a block: the design's test labels, else the block number."""
        if phase == "test" and block <= len(self.test_block_labels):
            return self.test_block_labels[block - 1]
        if phase == "test" and block == 1:
            return "Baseline"
        return str(block)


@dataclass(frozen=True, slots=True)
class Team:
    """One ``[[participants]]`` or ``[[reference]]`` entry, as written.

    Attributes
    ----------
    id
        The participant code, unique in the study: a safe file name (letters of any script,
        digits, ``_``, ``-`` and ``.``, not first; at most 64 characters).
    path
        The team's run folder (source kind ``ros1-csv``, key ``run``) or log file (``mcap``,
        key ``log``), relative to the study folder or absolute.
    group
        The level of the between factor (empty for a reference team).
    label
        Display name (empty: the id).
    """

    id: str
    path: str
    group: str = ""
    label: str = ""


@dataclass(frozen=True, slots=True)
class Survey:
    """One ``[[surveys]]`` entry, as written.

    Attributes
    ----------
    file
        The export, relative to the study folder or absolute.
    options
        Every other key of the entry (``instruments``, ``form``, ``participant_column``,
        ``columns``, ``occasion`` ...), as TOML values; :mod:`hrcstats.scoring` interprets
        them.
    """

    file: str
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))


@dataclass(frozen=True, slots=True)
class Manifest:
    """The contents of ``study.toml``.

    Attributes
    ----------
    design
        The :class:`Design` (``[design]``).
    participants
        The ``[[participants]]``, in file order.
    references
        The ``[[reference]]`` teams (e.g. the expert), drawn beside the groups.
    surveys
        The ``[[surveys]]`` entries.
    title
        The study's title.
    source
        ``[source] kind``.
    notes
        What was ignored when the manifest was parsed (unknown keys); not part of equality.

    Examples
    --------
    >>> m = Manifest(Design(groups=("NoTL", "TL")), (Team("P01", "games_info/run_P01", "TL"),),
    ...              title='A "quoted" title')
    >>> Manifest.parse(m.to_toml()) == m
    True
    >>> print(m.to_toml().splitlines()[1])
    title = "A \\"quoted\\" title"
    """

    design: Design
    participants: tuple[Team, ...]
    references: tuple[Team, ...] = ()
    surveys: tuple[Survey, ...] = ()
    title: str = ""
    source: SourceKind = "ros1-csv"
    notes: tuple[str, ...] = field(default=(), compare=False)

    # ------------------------------------------------------------------ reading
    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> Manifest:
        """Parse ``path`` (a study folder or its ``study.toml``); raises :class:`StudyError`
        listing every problem."""
        path = Path(path)
        file = path / "study.toml" if path.is_dir() else path
        try:
            manifest, problems = cls.from_table(read_toml(file, StudyError))
        except StudyError as e:
            problems = e.problems
        if problems:
            raise StudyError([locate_problem(p, file) for p in problems])
        return manifest

    @classmethod
    def parse(cls, text: str) -> Manifest:
        """Parse the text of a ``study.toml``; raises :class:`StudyError` listing every
        problem."""
        try:
            raw = tomllib.loads(text.removeprefix("\ufeff"))
        except tomllib.TOMLDecodeError as e:
            raise StudyError(f"study.toml: not valid TOML ({e})") from None
        manifest, problems = cls.from_table(raw)
        if problems:
            raise StudyError(problems)
        return manifest

    @classmethod
    def from_table(cls, raw: Mapping[str, Any]) -> tuple[Manifest, list[str]]:
        """The manifest of a parsed TOML table and the problems found in it.

        Invalid entries are left out of the manifest and each is one problem, so that a caller
        can report them together with what it finds in the data (as
        :func:`hrcstats.load_study` does). An unknown ``format`` raises :class:`StudyError`
        at once (nothing else can be trusted then).
        """
        fmt = raw.get("format")
        if fmt not in FORMATS:
            raise StudyError(
                f"study.toml: format = {fmt!r} is not understood; this version of hrcstats "
                f"reads {', '.join(repr(f) for f in FORMATS)}"
                + ("" if fmt is not None else " (add the line format = \"hrcstats-study/1\")")
            )
        problems = [unknown_key("study.toml", key, _TOP_KEYS, "top-level key")
                    for key in sorted(set(raw) - _TOP_KEYS)]
        notes: list[str] = []
        title = raw.get("title", "")
        if _is_number(title):
            title = str(title)
        elif not isinstance(title, str):
            problems.append(f"study.toml: title must be a string, got {title!r}")
            title = ""
        design = _parse_design(raw.get("design"), problems, notes)
        source = raw.get("source", {})
        kind = source.get("kind", "ros1-csv") if isinstance(source, dict) else None
        if kind not in SOURCE_KINDS:
            problems.append(f"[source] kind = {kind!r} is not supported; supported kinds: "
                            f"{', '.join(SOURCE_KINDS)}")
            kind = "ros1-csv"
        kind = cast(SourceKind, kind)
        participants = _parse_teams(raw.get("participants"), "participants", design, kind,
                                    problems, notes)
        references = _parse_teams(raw.get("reference"), "reference", design, kind, problems,
                                  notes)
        if not raw.get("participants"):
            problems.append("study.toml lists no [[participants]]")
        seen: set[str] = set()
        for team in (*participants, *references):
            if team.id in seen:
                problems.append(
                    f"participant id {team.id!r} appears more than once in study.toml; ids must "
                    "be unique across groups and reference teams (reusing ids across groups "
                    "makes mixed-design tests pair the wrong rows)"
                )
            seen.add(team.id)
        for g in design.groups:
            if participants and not any(p.group == g for p in participants):
                notes.append(f"group {g!r} has no participants")
        surveys = _parse_surveys(raw.get("surveys"), problems)
        return cls(design, tuple(participants), tuple(references), surveys, title, kind,
                   tuple(notes)), problems

    # ------------------------------------------------------------------ writing
    def to_toml(self, *, header: Sequence[str] = ()) -> str:
        """The manifest as TOML text; ``header`` lines are written first as ``#`` comments.

        The game's definition (``between`` ... ``step_s``, ``goal``, ``workspace``) is always
        written; the analysis options (``normalize_distance_by`` and the tolerances) only where
        they differ from their defaults.
        """
        lines = [f"# {line}" for line in header]
        lines += [f"format = {_toml(FORMAT)}", f"title = {_toml(self.title)}", "", "[design]"]
        d = self.design
        defaults = Design()
        for f in fields(Design):
            value = getattr(d, f.name)
            optional = f.name in ("normalize_distance_by", "position_tolerance_m",
                                  "duration_tolerance_s")
            if optional and value == getattr(defaults, f.name):
                continue
            lines.append(f"{f.name} = {_toml(value)}")
        lines += ["", "[source]", f"kind = {_toml(self.source)}"]
        key = "run" if self.source == "ros1-csv" else "log"
        for table, teams in (("participants", self.participants),
                             ("reference", self.references)):
            for team in teams:
                lines += ["", f"[[{table}]]", f"id = {_toml(team.id)}"]
                if team.label:
                    lines.append(f"label = {_toml(team.label)}")
                if table == "participants":
                    lines.append(f"group = {_toml(team.group)}")
                lines.append(f"{key} = {_toml(team.path)}")
        for survey in self.surveys:
            lines += ["", "[[surveys]]", f"file = {_toml(survey.file)}"]
            lines += [f"{_key(k)} = {_toml(v)}" for k, v in survey.options.items()]
        return "\n".join(lines) + "\n"

    def write(self, folder: str | os.PathLike[str], *, header: Sequence[str] = ()) -> Path:
        """Write ``folder/study.toml`` (UTF-8, ``\\n`` line ends); returns its path."""
        path = Path(folder) / "study.toml"
        path.write_bytes(self.to_toml(header=header).encode("utf-8"))
        return path


# ---------------------------------------------------------------------- parsing helpers
def unknown_key(where: str, key: str, known: Iterable[str], what: str = "key") -> str:
    """The problem of an unknown key: a misspelt key is an error, not a silent default, and
    the message offers the closest known key (``games_per_blok`` -> ``games_per_block``)."""
    choices = sorted(known)
    close = difflib.get_close_matches(str(key), choices, n=1, cutoff=0.6)
    hint = (f"did you mean {close[0]!r}?" if close
            else f"the known keys are {', '.join(choices)}")
    return f"{where}: unknown {what} {key!r}; {hint}"


def locate_problem(problem: str, file: Path) -> str:
    """``problem`` naming the manifest ``file`` where it names ``study.toml`` or a table."""
    if problem.startswith("study.toml"):
        return str(file) + problem.removeprefix("study.toml")
    return f"{file}: {problem}" if problem.startswith("[") else problem


def _as_str_tuple(value: Any, where: str, problems: list[str]) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, (str, int)) for v in value):
        problems.append(f"{where} must be a list of strings, got {value!r}")
        return ()
    return tuple(str(v) for v in value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _coordinates(value: Any) -> tuple[float, float] | None:
    """``[a, b]`` of two finite numbers within the coordinate limit, else None."""
    if (isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)
            and all(math.isfinite(v) and abs(v) <= _MAX_COORDINATE_M for v in value)):
        return float(value[0]), float(value[1])
    return None


def _parse_geometry(raw: Mapping[str, Any], kwargs: dict[str, Any],
                    problems: list[str]) -> None:
    """``goal`` and ``workspace``: numbers within +-10 m, the goal inside the workspace."""
    limit = f"finite numbers of metres within +-{_MAX_COORDINATE_M:g}"
    if "goal" in raw:
        goal = _coordinates(raw["goal"])
        if goal is None:
            problems.append(f"[design] goal must be [x, y], two {limit}, got {raw['goal']!r}")
        else:
            kwargs["goal"] = goal
    if "workspace" in raw:
        value = raw["workspace"]
        axes = [_coordinates(v) for v in value] if isinstance(value, list) else []
        if len(axes) != 2 or None in axes:
            problems.append("[design] workspace must be [[x min, x max], [y min, y max]], "
                            f"{limit}, got {value!r}")
        else:
            x, y = cast(list[tuple[float, float]], axes)
            empty = [name for name, (low, high) in (("x", x), ("y", y)) if not low < high]
            if empty:
                problems.append(f"[design] workspace: the {' and '.join(empty)} range must go "
                                f"from the smaller to the larger value, got {value!r}")
            else:
                kwargs["workspace"] = (x, y)
    goal = kwargs.get("goal", DEFAULT_GOAL)
    (x0, x1), (y0, y1) = kwargs.get("workspace", DEFAULT_WORKSPACE)
    if ("goal" in kwargs or "workspace" in kwargs) and not (x0 <= goal[0] <= x1
                                                            and y0 <= goal[1] <= y1):
        problems.append(f"[design] goal {list(goal)} lies outside the workspace "
                        f"{[[x0, x1], [y0, y1]]}; set both goal and workspace in [design]")


def _parse_design(raw: Any, problems: list[str], notes: list[str]) -> Design:
    if not isinstance(raw, dict):
        problems.append("study.toml has no [design] table; add one with at least groups = [...]")
        return Design()
    known = {f.name for f in fields(Design)}
    for key in sorted(set(raw) - known):
        problems.append(unknown_key("study.toml [design]", key, known))
    kwargs: dict[str, Any] = {}
    if "groups" not in raw:
        problems.append("study.toml [design] has no 'groups'; list the groups, e.g. "
                        'groups = ["NoTL", "TL"]')
    else:
        kwargs["groups"] = _as_str_tuple(raw["groups"], "[design] groups", problems)
        if isinstance(raw["groups"], list) and not raw["groups"]:
            problems.append('study.toml [design] groups = [] lists no group; list the groups, '
                            'e.g. groups = ["NoTL", "TL"]')
        if len(set(kwargs["groups"])) != len(kwargs["groups"]):
            problems.append(f"[design] groups lists a group twice: {list(kwargs['groups'])}")
    if "test_block_labels" in raw:
        kwargs["test_block_labels"] = _as_str_tuple(
            raw["test_block_labels"], "[design] test_block_labels", problems
        )
    if "between" in raw:
        between = raw["between"]
        if not (isinstance(between, str) and between.isidentifier()):
            problems.append(f"[design] between must be a column name, got {between!r}")
        elif between != "group" and between in _FIXED_COLUMNS:
            problems.append(
                f"[design] between = {between!r} is a column hrcstats's tables already have "
                "(participant, phase, block, game, score ...); name the factor of the groups "
                "otherwise, e.g. between = \"group\" or \"condition\""
            )
        else:
            kwargs["between"] = between
    if "games_per_block" in raw:
        value = raw["games_per_block"]
        low, high, unit = _LIMITS["games_per_block"]
        if isinstance(value, int) and not isinstance(value, bool) and low <= value <= high:
            kwargs["games_per_block"] = value
        else:
            problems.append(f"[design] games_per_block must be a whole number from {low:g} to "
                            f"{high:g}, got {value!r}")
    for key in ("max_game_s", "step_s", "position_tolerance_m", "duration_tolerance_s"):
        if key in raw:
            value = raw[key]
            low, high, unit = _LIMITS[key]
            if _is_number(value) and low < value <= high:
                kwargs[key] = float(value)
            else:
                problems.append(f"[design] {key} must be a positive number of {unit} up to "
                                f"{high:g}, got {value!r}")
    if "normalize_distance_by" in raw:
        if raw["normalize_distance_by"] in _NORMALIZATIONS:
            kwargs["normalize_distance_by"] = raw["normalize_distance_by"]
        else:
            problems.append(
                f"[design] normalize_distance_by must be one of {list(_NORMALIZATIONS)}, got "
                f"{raw['normalize_distance_by']!r}"
            )
    _parse_geometry(raw, kwargs, problems)
    design = Design(**kwargs)
    ratio = design.max_game_s / design.step_s
    if not math.isclose(ratio, round(ratio), abs_tol=1e-9) or ratio < 1:
        problems.append(
            f"[design] max_game_s / step_s = {ratio:g} is not a whole number of steps"
        )
    elif ratio > _MAX_STEPS_LIMIT:
        problems.append(f"[design] max_game_s / step_s = {ratio:g} steps per game is more than "
                        f"{_MAX_STEPS_LIMIT}; check both values")
    return design


def _parse_teams(raw: Any, table: str, design: Design, kind: SourceKind, problems: list[str],
                 notes: list[str]) -> list[Team]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        problems.append(f"study.toml: [[{table}]] must be an array of tables")
        return []
    key = "run" if kind == "ros1-csv" else "log"
    teams = []
    for i, entry in enumerate(raw, start=1):
        where = f"study.toml [[{table}]] entry {i}"
        if not isinstance(entry, dict):
            problems.append(f"{where} is not a table")
            continue
        for k in sorted(set(entry) - _TEAM_KEYS):
            problems.append(unknown_key(where, k, _TEAM_KEYS))
        pid = entry.get("id")
        if not isinstance(pid, (str, int)) or isinstance(pid, bool) or str(pid).strip() == "":
            problems.append(f"{where} has no 'id'; give every team a unique code")
            continue
        pid = str(pid)
        if not _ID.fullmatch(pid):
            problems.append(
                f"study.toml [[{table}]] entry {i}: id {pid!r} is not a safe file name; an id "
                "may hold letters, digits, '_', '-' and '.' (not first), at most 64 "
                "characters, no '/', '\\', '$' or spaces"
            )
            continue
        where = f"study.toml [[{table}]] {pid!r}"
        group = ""
        if table == "participants":
            if entry.get("group") is None:
                problems.append(f"{where} has no 'group'; use one of {list(design.groups)}")
                continue
            group = str(entry["group"])
            if design.groups and group not in design.groups:
                problems.append(
                    f"{where} is in group {group!r}, which [design] groups does not declare "
                    f"({list(design.groups)}); fix the group or add it to the list"
                )
                continue
        if key not in entry:
            problems.append(f"{where} has no {key!r}; source kind {kind!r} needs the path of its "
                            f"{'run folder' if key == 'run' else 'log file'}")
            continue
        if not isinstance(entry[key], str) or not entry[key]:
            problems.append(f"{where}: {key} must be a path (a string), got {entry[key]!r}")
            continue
        teams.append(Team(pid, entry[key], group, str(entry.get("label", ""))))
    return teams


def _parse_surveys(raw: Any, problems: list[str]) -> tuple[Survey, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        problems.append("study.toml: [[surveys]] must be an array of tables")
        return ()
    surveys = []
    for i, entry in enumerate(raw, start=1):
        if not isinstance(entry, dict) or "file" not in entry:
            problems.append(f"study.toml [[surveys]] entry {i} has no 'file'")
            continue
        if not isinstance(entry["file"], str) or not entry["file"]:
            problems.append(f"study.toml [[surveys]] entry {i}: file must be a path (a string), "
                            f"got {entry['file']!r}")
            continue
        surveys.append(Survey(entry["file"], {k: v for k, v in entry.items() if k != "file"}))
    return tuple(surveys)


# ---------------------------------------------------------------------- TOML writing
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}


def _string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _string(key)


def _toml(value: Any) -> str:
    """One TOML value: string, integer, float, boolean, array or inline table."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, Mapping):
        if not value:
            return "{}"
        return "{ " + ", ".join(f"{_key(str(k))} = {_toml(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"study.toml cannot hold {type(value).__name__} values ({value!r})")
