"""Write a study's ``study.toml`` from a folder of game runs (``hrcstats init``).

A lab's runs sit in one folder, one per participant, named by the game
(``70K_every10_uniform_200ms_GXL_LfD_TL_1``: updates, schedule, decision period, participant
code, condition, repetition) or as MCAP logs (``GXL.mcap``). :func:`init_study` finds them,
takes each participant's id from its name, assigns groups by name patterns or a CSV, marks the
reference runs, counts the test blocks, and returns the manifest with every decision and its
reason, so that nothing is guessed silently:

* **runs**: every folder holding ``data/test_data.csv`` (or ``test_data.csv``) and every
  ``.mcap`` file below the folder, narrowed by ``include`` and ``exclude`` name patterns
  (shell globs on the run's name); both kinds at once are an error (one study, one source).
* **ids**: the named group ``id`` of ``id_pattern`` matched against the run's name (default
  :data:`LAB_ID_PATTERN`: the participant code of the lab's folder names, e.g. ``GXL``; the
  follow-up's ``phase2`` prefix dropped); the whole name (without ``.mcap``) when it does not
  match. Two runs with one id are an error naming both.
* **groups**: a CSV (columns ``run`` and ``group``, optionally ``id``) decides first; then the
  ``(pattern, group)`` rules in the order given, the first that matches a run's name winning, so
  an override goes first (``*TXK*=TL`` before ``*_no_TL*=NoTL``). A run matched by no rule is
  an error (exclude it, or add a rule); a run that later rules would have put in another group
  is reported.
* **references**: runs matching a ``references`` pattern become ``[[reference]]`` teams (also
  when ``include`` or ``exclude`` would leave them out).
* **test blocks**: the number of test games of each run over ``games_per_block`` gives the
  labels ``Baseline, 2, ..., k`` (the largest k of the participants); runs with fewer games, or
  a count that is not a multiple, are reported.

Example::

    manifest, decisions, notes = init_study("games_info", "main_study",
        include=["70K_*"], exclude=["*expert*"],
        groups=[("*_no_TL_*", "NoTL"), ("*_LfD_TL_*", "TL")],
        references=["*expert0.98we*"])
"""

from __future__ import annotations

import csv
import fnmatch
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from hrcstats.errors import HrcStatsError
from hrcstats.manifest import _ID, Design, Manifest, SourceKind, Team

__all__ = ["LAB_ID_PATTERN", "InitError", "RunDecision", "init_study", "write_init"]

LAB_ID_PATTERN = (r"^\d+K_every\d+_[A-Za-z]+_\d+ms_(?:[Pp]hase\d+_?)?(?P<id>.+?)"
                  r"(?:_(?:no_TL|LfD_TL|TL))(?:_\d+)?$")
"""The participant code in the original game's folder names
(``<updates>K_every<n>_<schedule>_<ms>ms_[phase2]<code>_<condition>_<n>``)."""


class InitError(HrcStatsError, ValueError):
    """The runs cannot be made into a study as asked; the message says which run and why."""


@dataclass(frozen=True, slots=True)
class RunDecision:
    """What :func:`init_study` decided for one run."""

    run: str
    """the run's name (folder or file name)"""
    path: str
    """its path as written in study.toml (relative to the study folder where possible)"""
    id: str
    """the participant id"""
    role: str
    """``"participant"`` or ``"reference"``"""
    group: str
    """its group (empty for a reference)"""
    rule: str
    """why: the pattern or CSV row that gave the group, or the reference pattern"""
    test_games: int
    """test games in its log"""


def _find_runs(folder: Path) -> tuple[list[Path], SourceKind]:
    runs = sorted({p.parent.parent if p.parent.name == "data" else p.parent
                   for p in folder.rglob("test_data.csv")})
    logs = sorted(folder.rglob("*.mcap"))
    if runs and logs:
        raise InitError(f"{folder} holds both run folders ({runs[0].name} ...) and MCAP logs "
                        f"({logs[0].name} ...); one study reads one kind: narrow the folder or "
                        "use --include/--exclude")
    if logs:
        return logs, "mcap"
    return runs, "ros1-csv"


def _name(run: Path, kind: SourceKind) -> str:
    return run.name[: -len(".mcap")] if kind == "mcap" and run.name.endswith(".mcap") else run.name


def _test_games(run: Path, kind: SourceKind) -> int:
    if kind == "mcap":
        from hrcstats.sources.mcap import read_mcap_log

        log = read_mcap_log(run)
        phase = log.phases.get("test")
        return 0 if phase is None else len(phase.games)
    data = run / "data" if (run / "data").is_dir() else run
    with (data / "test_data.csv").open(newline="", encoding="utf-8") as f:
        return max(0, sum(1 for row in csv.reader(f) if row) - 1)


def _read_groups_csv(path: Path) -> dict[str, tuple[str, str, int]]:
    """``run name -> (group, id, row number)`` from a CSV with columns run, group[, id]."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise InitError(f"{path}: cannot be read as a CSV ({e})") from None
    if not rows or not {"run", "group"} <= set(rows[0]):
        raise InitError(f"{path}: needs the columns 'run' and 'group' (and optionally 'id'); "
                        f"found {list(rows[0]) if rows else 'no rows'}")
    out: dict[str, tuple[str, str, int]] = {}
    for k, row in enumerate(rows, start=2):
        name = Path((row.get("run") or "").strip()).name
        group = (row.get("group") or "").strip()
        if not name or not group:
            raise InitError(f"{path}, row {k}: 'run' and 'group' must not be empty")
        if name in out:
            raise InitError(f"{path}, row {k}: run {name!r} is listed twice (rows "
                            f"{out[name][2]} and {k})")
        out[name] = (group, (row.get("id") or "").strip(), k)
    return out


def _one_line(text: str) -> str:
    """``text`` with control characters (a newline in a folder name) shown as ``?``."""
    return re.sub(r"[\x00-\x1f\x7f]", "?", text)


def _relative(path: Path, study: Path) -> str:
    try:
        return Path(os.path.relpath(path.resolve(), study.resolve())).as_posix()
    except ValueError:  # another drive
        return str(path.resolve())


def init_study(runs: str | os.PathLike[str], study: str | os.PathLike[str], *,
               groups: Sequence[tuple[str, str]] = (), groups_csv: str | os.PathLike[str] |
               None = None, references: Sequence[str] = (), include: Sequence[str] = (),
               exclude: Sequence[str] = (), id_pattern: str = LAB_ID_PATTERN,
               games_per_block: int = 10, title: str = "", order: Sequence[str] = ()
               ) -> tuple[Manifest, tuple[RunDecision, ...], tuple[str, ...]]:
    """Build the manifest of the runs in ``runs`` for a study folder ``study``.

    Parameters
    ----------
    runs
        The folder holding the runs (searched recursively).
    study
        The study folder the manifest is for: run paths are written relative to it.
    groups
        ``(pattern, group)`` rules on the run names (shell globs), first match wins.
    groups_csv
        A CSV with columns ``run`` (a run's name or path) and ``group`` (and ``id``), which
        decides before the rules.
    references
        Patterns of the reference runs (e.g. the expert's).
    include, exclude
        Patterns of the run names to take (default: all) and to leave out (references are
        taken whatever these say).
    id_pattern
        A regular expression with a named group ``id``, matched against the run's name.
    games_per_block
        Test games per block.
    title
        The study's title (default: the study folder's name).
    order
        The design's group order, the reference (control) group first (default: the order in
        which the groups first appear in ``groups``, then the CSV's in name order).

    Returns
    -------
    tuple
        The manifest, one :class:`RunDecision` per run taken, and notes (runs left out, runs
        that later rules would have grouped otherwise, uneven blocks).

    Raises
    ------
    InitError
        No runs; both kinds of log; a run without a group; two runs with one id; a bad pattern
        or CSV; a group rule that matches no run.
    """
    root, study = Path(runs), Path(study)
    if not root.is_dir():
        raise InitError(f"{root} is not a folder of runs")
    if games_per_block < 1:
        raise InitError(f"games per block must be at least 1, not {games_per_block}")
    try:
        id_re = re.compile(id_pattern)
    except re.error as e:
        raise InitError(f"the id pattern {id_pattern!r} is not a regular expression ({e})"
                        ) from None
    if "id" not in id_re.groupindex:
        raise InitError(f"the id pattern {id_pattern!r} needs a named group (?P<id>...)")
    found, kind = _find_runs(root)
    notes: list[str] = []
    taken = []
    for run in found:
        name = _name(run, kind)
        if any(fnmatch.fnmatchcase(name, p) for p in references):
            taken.append(run)  # a reference whatever --include and --exclude say
            continue
        if include and not any(fnmatch.fnmatchcase(name, p) for p in include):
            continue
        if any(fnmatch.fnmatchcase(name, p) for p in exclude):
            notes.append(f"{name}: left out (--exclude)")
            continue
        taken.append(run)
    if not taken:
        raise InitError(f"no runs found in {root}" + (" that match --include" if include else "")
                        + ": a run is a folder holding data/test_data.csv, or an .mcap log")
    table = _read_groups_csv(Path(groups_csv)) if groups_csv is not None else {}
    used_rules: set[int] = set()
    decisions: list[RunDecision] = []
    problems: list[str] = []
    for run in taken:
        name = _name(run, kind)
        match = id_re.match(name)
        pid = match.group("id") if match else name
        if any(fnmatch.fnmatchcase(name, p) for p in references):
            decisions.append(RunDecision(name, _relative(run, study), pid, "reference", "",
                                         "reference pattern", _test_games(run, kind)))
            continue
        hits = [(k, g) for k, (p, g) in enumerate(groups) if fnmatch.fnmatchcase(name, p)]
        if run.name in table or name in table:
            group, csv_id, row = table.get(run.name) or table[name]
            pid = csv_id or pid
            rule = f"{Path(str(groups_csv)).name} row {row}"
        elif hits:
            k, group = hits[0]
            used_rules.add(k)
            rule = f"pattern {groups[k][0]!r}"
            others = sorted({g for _, g in hits[1:] if g != group})
            if others:
                notes.append(f"{name}: put in {group} by {groups[k][0]!r}; later rules would "
                             f"have made it {', '.join(others)}")
        else:
            problems.append(f"{name}: no group (no --group pattern matches it"
                            + (" and the CSV does not list it" if table else "")
                            + "); add a rule or --exclude it")
            continue
        decisions.append(RunDecision(name, _relative(run, study), pid, "participant", group,
                                     rule, _test_games(run, kind)))
    for d in decisions:
        if not _ID.fullmatch(d.id):
            problems.append(f"{_one_line(d.run)}: its id {_one_line(d.id)!r} is not a safe file "
                            "name (letters, digits, '_', '-', '.'; at most 64 characters); give "
                            "ids in the CSV or another --id-pattern")
    for k, (pattern, group) in enumerate(groups):
        if k not in used_rules:
            notes.append(f"the rule {pattern}={group} matched no run it decided")
    seen: dict[str, str] = {}
    for d in decisions:
        if d.id in seen:
            problems.append(f"runs {seen[d.id]} and {d.run} both have the id {d.id!r}; "
                            "--exclude one, or give ids in the CSV")
        seen.setdefault(d.id, d.run)
    if problems:
        raise InitError(f"{len(problems)} problem(s) in {root}:\n  - " + "\n  - ".join(problems))
    participants = [d for d in decisions if d.role == "participant"]
    if not participants:
        raise InitError(f"every run in {root} is a reference; a study needs participants")
    present = {d.group for d in participants}
    if order:
        wrong = sorted(present.symmetric_difference(order))
        if wrong or len(set(order)) != len(order):
            raise InitError(f"the group order {list(order)} must name each group of the runs "
                            f"once: {sorted(present)}")
        ordered = list(order)
    else:
        ordered = []
        for _, g in groups:
            if g not in ordered and g in present:
                ordered.append(g)
        ordered += sorted(present - set(ordered))
    counts = [d.test_games for d in participants]
    k = max(counts) // games_per_block
    if k < 1:
        raise InitError(f"no participant has a whole block of {games_per_block} test games")
    for d in decisions:
        if d.test_games % games_per_block or d.test_games // games_per_block < k:
            notes.append(f"{d.run}: {d.test_games} test games, not {k} blocks of "
                         f"{games_per_block}")
    design = Design(groups=tuple(ordered), games_per_block=games_per_block,
                    test_block_labels=("Baseline", *(str(b) for b in range(2, k + 1))))
    manifest = Manifest(
        design,
        tuple(Team(d.id, d.path, d.group) for d in participants),
        tuple(Team(d.id, d.path) for d in decisions if d.role == "reference"),
        title=title or study.resolve().name, source=kind)
    return manifest, tuple(decisions), tuple(notes)


def write_init(manifest: Manifest, study: str | os.PathLike[str],
               decisions: Sequence[RunDecision]) -> Path:
    """Write ``study/study.toml`` (the folder is created); an existing study.toml is never
    replaced.

    Raises
    ------
    InitError
        ``study/study.toml`` exists, or the folder cannot be written.
    """
    folder = Path(study)
    path = folder / "study.toml"
    if path.exists():
        raise InitError(f"{path} exists; hrcstats init never replaces a study.toml: remove it "
                        "or give another --out")
    header = ["Written by hrcstats init; every group below was decided by the rule named.",
              *(_one_line(f"{d.id}: {d.role}{' ' + d.group if d.group else ''} ({d.rule})")
                for d in decisions)]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with path.open("x", encoding="utf-8", newline="\n") as f:
            f.write(manifest.to_toml(header=header))
    except FileExistsError:
        raise InitError(f"{path} exists; hrcstats init never replaces a study.toml") from None
    except OSError as e:
        raise InitError(f"cannot write {path}: {e.strerror or e}") from None
    return path
