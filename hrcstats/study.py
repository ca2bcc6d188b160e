"""Open a study folder: read ``study.toml``, read every participant's game logs, build tidy tables.

The study folder format is the contract between the lab's game (or ``simstudy``) and
``hrcstats``; see ``DESIGN.md``. A minimal ``study.toml``::

    format = "hrcstats-study/1"
    title = "Pilot"

    [design]
    groups = ["NoTL", "TL"]

    [source]
    kind = "ros1-csv"

    [[participants]]
    id = "P01"
    group = "TL"
    run = "games_info/70K_every10_uniform_200ms_P01_LfD_TL_1"
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pandas as pd

from hrcstats.columns import GAME_COLUMNS, STEP_COLUMNS
from hrcstats.errors import DataError, StudyError
from hrcstats.manifest import (
    FORMATS,
    SOURCE_KINDS,
    Design,
    Manifest,
    SourceKind,
    Survey,
    Team,
    locate_problem,
)
from hrcstats.measures import normalized_distance
from hrcstats.resources import read_toml
from hrcstats.sources.mcap import read_mcap_log
from hrcstats.sources.ros1_csv import RunLog, read_run

if TYPE_CHECKING:
    from hrcstats.scoring import StudySurveys

__all__ = ["FORMATS", "Design", "Participant", "Study", "SurveyMode", "collapse_notes",
           "load_study"]

_READERS: dict[str, Callable[..., RunLog]] = {"ros1-csv": read_run, "mcap": read_mcap_log}
"""One reader per ``[source] kind``: path of a team's logs -> :class:`RunLog`."""
assert tuple(_READERS) == SOURCE_KINDS

SurveyMode = Literal["check", "lazy"]
"""When :func:`load_study` reads the questionnaires: at once, their problems being the study's
(``"check"``), or on first use of :attr:`Study.survey_results` (``"lazy"``)."""


@dataclass(frozen=True, slots=True)
class Participant:
    """One team of the study: a participant, or a reference team such as the expert.

    Attributes
    ----------
    id
        The participant code, unique in the study.
    group
        The level of the between factor (for a reference team: its id).
    source
        The run folder (``ros1-csv``) or log file (``mcap``), as an absolute path.
    is_reference
        True for ``[[reference]]`` teams, which are drawn beside the groups but never enter a
        group comparison.
    label
        Display name (default: the id).
    """

    id: str
    group: str
    source: Path
    is_reference: bool = False
    label: str = ""


@dataclass(frozen=True)
class Study:
    """A loaded study: its design, its teams and their games and steps as tidy tables.

    Attributes
    ----------
    root
        The study folder.
    title
        The study's title.
    design
        The :class:`Design`.
    participants
        The participants (not the reference teams), in ``study.toml`` order.
    references
        The reference teams (for example the expert).
    games
        One row per game of the participants; columns :data:`hrcstats.columns.GAME_COLUMNS`.
    steps
        One row per agent step of the participants; columns
        :data:`hrcstats.columns.STEP_COLUMNS` plus ``x_next, y_next`` (the position at the end
        of the step). Teams whose logs hold no step data have no rows here.
    reference_games, reference_steps
        The same tables for the reference teams (``group`` is the team's id).
    step_data
        ``{participant id: phases with step data}`` for every team, so that a caller can say
        why a step-based measure is missing instead of plotting nothing.
    notes
        Things found while reading that are not errors (jitter, placeholders, ignored files);
        with ``surveys="check"`` also the questionnaires' findings.
    surveys
        The ``[[surveys]]`` entries of ``study.toml`` as written (paths resolved).
    manifest
        The :class:`~hrcstats.manifest.Manifest` the study was read from.

    The questionnaires are read by :attr:`survey_results` (at load time with
    ``load_study(..., surveys="check")``, the default, else on first use); :attr:`responses`
    and :attr:`scores` are its tables.
    """

    root: Path
    title: str
    design: Design
    participants: tuple[Participant, ...]
    references: tuple[Participant, ...]
    games: pd.DataFrame
    steps: pd.DataFrame
    reference_games: pd.DataFrame
    reference_steps: pd.DataFrame
    step_data: dict[str, tuple[str, ...]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    surveys: tuple[dict[str, Any], ...] = ()
    manifest: Manifest | None = None

    @cached_property
    def survey_results(self) -> StudySurveys:
        """The questionnaires of ``[[surveys]]`` scored (:func:`hrcstats.scoring.
        score_study_surveys`), read once; a survey that cannot be read or matched is one of
        its ``problems``, each naming ``study.toml``'s entry or the file, so that the games of
        a study with a bad export stay usable and the problem can be shown where the
        questionnaires are."""
        written = self.manifest.surveys if self.manifest is not None else ()
        return _score_surveys(written, self.surveys, self.participants, self.root)

    @property
    def responses(self) -> pd.DataFrame:
        """Tidy questionnaire answers of all surveys (:data:`hrcstats.scoring.
        RESPONSE_COLUMNS`: participant, group, occasion, instrument, item, answer, value,
        column, row).

        Raises :class:`StudyError` listing the survey problems when a survey cannot be read.
        """
        return self._readable_surveys().responses

    @property
    def scores(self) -> pd.DataFrame:
        """Tidy questionnaire scores (:data:`hrcstats.scoring.SCORE_COLUMNS`: participant,
        group, occasion, instrument, subscale, score, n_items, n_answered).

        Raises :class:`StudyError` listing the survey problems when a survey cannot be read.
        """
        return self._readable_surveys().scores

    def _readable_surveys(self) -> StudySurveys:
        results = self.survey_results
        if results.problems:
            raise StudyError(list(results.problems))
        return results

    @property
    def groups(self) -> tuple[str, ...]:
        """The levels of the between factor, in display order."""
        return self.design.groups

    def all_games(self) -> pd.DataFrame:
        """Games of the participants and the reference teams together."""
        return pd.concat([self.games, self.reference_games], ignore_index=True)

    def __repr__(self) -> str:
        """One line: the title, the groups' sizes, the games and where the study is (the
        tables are the attributes; :meth:`summary` says more)."""
        sizes = ", ".join(f"{g} {sum(p.group == g for p in self.participants)}"
                          for g in self.groups)
        test = int((self.games["phase"] == "test").sum()) if len(self.games) else 0
        return (f"<Study {self.title or self.root.name!r}: {len(self.participants)} "
                f"participants ({sizes}), {len(self.references)} reference team(s), {test} "
                f"test games, {len(self.steps)} step rows; {self.root}>")

    def summary(self) -> str:
        """A few lines describing the study, for the command line."""
        lines = [f"{self.title or self.root.name}: {len(self.participants)} participants"]
        for g in self.groups:
            ids = [p.id for p in self.participants if p.group == g]
            lines.append(f"  {g}: {len(ids)} ({', '.join(ids)})")
        if self.references:
            lines.append(f"  reference teams: {', '.join(p.id for p in self.references)}")
        for phase in ("test", "train"):
            sub = self.games[self.games["phase"] == phase]
            if len(sub):
                lines.append(
                    f"  {phase} games: {len(sub)} in {sub['block'].max()} blocks per participant "
                    f"at most; {int(sub['outcome'].eq('win').sum())} won"
                )
        ref = f", {len(self.reference_steps):,} of the reference teams" if self.references else ""
        lines.append(f"  step rows (agent decisions): {len(self.steps):,} of the participants"
                     f"{ref}; a game's closing all-zero log row is not counted")
        return "\n".join(lines)


def _resolve(root: Path, value: str) -> Path:
    path = Path(os.path.expanduser(value))
    return path if path.is_absolute() else root / path


def _teams(entries: tuple[Team, ...], table: str, root: Path, kind: SourceKind,
           problems: list[str]) -> list[Participant]:
    """The manifest's teams whose logs exist, with absolute paths."""
    key = "run" if kind == "ros1-csv" else "log"
    teams = []
    for team in entries:
        source = _resolve(root, team.path)
        if not source.exists():
            problems.append(f"study.toml [[{table}]] {team.id!r}: {key} {team.path!r} does not "
                            f"exist ({source})")
            continue
        teams.append(Participant(team.id, team.group if table == "participants" else team.id,
                                 source, table == "reference", team.label or team.id))
    return teams


def _score_surveys(written: tuple[Survey, ...], entries: tuple[dict[str, Any], ...],
                   participants: Sequence[Participant], root: Path) -> StudySurveys:
    """Score the surveys (``entries``: the manifest's ``written`` ones with resolved paths); a
    file that does not exist is a problem of the results."""
    # scoring brings scipy.stats (0.3 s of start-up) that the games' commands do not need
    from hrcstats.scoring import score_study_surveys

    given = [s.file for s in written] if len(written) == len(entries) else [
        str(e["file"]) for e in entries]
    missing = [f"study.toml [[surveys]] entry {i}: file {name!r} does not exist ({e['file']})"
               for i, (name, e) in enumerate(zip(given, entries, strict=True), start=1)
               if not Path(e["file"]).is_file()]
    present = [e for e in entries if Path(e["file"]).is_file()]
    results = score_study_surveys(present, {p.id: p.group for p in participants}, root=root)
    manifest = root / "study.toml"
    problems = [locate_problem(p, manifest) for p in (*missing, *results.problems)]
    return dataclasses.replace(results, problems=tuple(problems))


_CATEGORIES = {"phase": ["test", "train"], "outcome": ["win", "loss"]}


def _team_tables(team: Participant, design: Design, kind: str, notes: list[str],
                 reader_notes: dict[str, list[str]]):
    run = _READERS[kind](team.source, rules=design.rules)
    for n in run.notes:
        reader_notes.setdefault(n, []).append(team.id)
    game_frames, step_frames, phases_with_steps = [], [], []
    for phase, log in run.phases.items():
        g = log.games
        if len(g) % design.games_per_block:
            notes.append(
                f"{team.id}: {len(g)} {phase} games is not a multiple of games_per_block = "
                f"{design.games_per_block}; the last block is incomplete"
            )
        block = (g["game"].to_numpy() - 1) // design.games_per_block + 1
        labels = {b: design.block_label(phase, b) for b in np.unique(block)}
        lost = g["reward_sum"].to_numpy() == -design.max_steps
        games = pd.DataFrame(
            {
                "participant": team.id,
                "group": team.group,
                "phase": phase,
                "block": block,
                "block_label": [labels[b] for b in block],
                "game": g["game"].to_numpy(),
                "outcome": np.where(lost, "loss", "win"),
                "reward_sum": g["reward_sum"].to_numpy(),
                "score": g["reward_sum"].to_numpy() + design.max_steps,
                "steps": g["steps"].to_numpy(),
                "duration_s": g["duration_s"].to_numpy(),
                "distance_m": g["distance_m"].to_numpy(),
            }
        )
        game_frames.append(games)
        if log.steps is not None:
            phases_with_steps.append(phase)
            s = log.steps
            step_frames.append(
                s.assign(
                    participant=team.id, group=team.group, phase=phase,
                    block=(s["game"].to_numpy() - 1) // design.games_per_block + 1,
                )
            )
    return game_frames, step_frames, tuple(phases_with_steps)


def _listing(ids: list[str]) -> str:
    """``'a', 'b' and 'c'``."""
    quoted = [repr(i) for i in ids]
    return ", ".join(quoted[:-1]) + " and " + quoted[-1]


def _source_key(team: Participant, kind: str) -> tuple[int, int]:
    """The identity of a team's logs on disk (a run folder and its data/ are the same run;
    symbolic and hard links are the same file)."""
    path = team.source
    if kind == "ros1-csv" and (path / "data").is_dir():
        path = path / "data"
    st = path.stat()
    return st.st_dev, st.st_ino


def _shared_sources(teams: tuple[Participant, ...], kind: str) -> list[str]:
    """One problem for every log that more than one team points at."""
    owners: dict[tuple[int, int], list[Participant]] = {}
    for team in teams:
        owners.setdefault(_source_key(team, kind), []).append(team)
    return [
        f"study.toml: {_listing([t.id for t in same])} point at the same "
        f"{'run folder' if kind == 'ros1-csv' else 'log'} ({same[0].source}); every team needs "
        "its own log"
        for same in owners.values() if len(same) > 1
    ]


def _copied_logs(game_frames: list[pd.DataFrame]) -> list[str]:
    """One problem for every set of teams whose test games are identical: a log copied under
    another id (real games differ at least in their wall-clock durations)."""
    owners: dict[bytes, list[str]] = {}
    for g in game_frames:
        test = g[g["phase"] == "test"]
        if len(test):
            key = test[["reward_sum", "steps", "duration_s", "distance_m"]].to_numpy(
                np.float64).tobytes()
            owners.setdefault(key, []).append(str(test["participant"].iloc[0]))
    return [
        f"{_listing(ids)} have identical test games: the same log was "
        "copied under different ids; give each team its own log"
        for ids in owners.values() if len(ids) > 1
    ]


def _check_block_labels(design: Design, game_frames: list[pd.DataFrame],
                        notes: list[str]) -> list[str]:
    """``test_block_labels`` against the test blocks found in the logs."""
    labels = design.test_block_labels
    if len(set(labels)) != len(labels):
        return [f"study.toml [design] test_block_labels lists a label twice: {list(labels)}"]
    blocks = max((int(g.loc[g["phase"] == "test", "block"].max()) for g in game_frames
                  if (g["phase"] == "test").any()), default=0)
    if not blocks:
        return []
    if len(labels) > blocks:
        return [f"study.toml [design] test_block_labels names {len(labels)} blocks but the "
                f"longest test log holds {blocks} blocks of games_per_block = "
                f"{design.games_per_block} games; remove the extra labels or fix "
                "games_per_block"]
    if labels and len(labels) < blocks:
        notes.append(f"test blocks {len(labels) + 1} to {blocks} have no label in "
                     "[design] test_block_labels and are labelled by their number")
    return []


def _assemble(frames: list[pd.DataFrame], columns: list[str]) -> pd.DataFrame:
    if frames:
        table = pd.concat(frames, ignore_index=True)
    else:
        table = pd.DataFrame({c: pd.Series(dtype="object") for c in columns})
    table = table[columns]
    for column in ("participant", "group"):
        table[column] = table[column].astype(str)
    table["phase"] = pd.Categorical(table["phase"], categories=_CATEGORIES["phase"])
    if "outcome" in table:
        table["outcome"] = pd.Categorical(table["outcome"], categories=_CATEGORIES["outcome"])
    return table


def _finish_games(games: pd.DataFrame, design: Design) -> pd.DataFrame:
    games["normalized_distance"] = normalized_distance(
        games, by=design.normalize_distance_by, max_game_s=design.max_game_s
    ) if len(games) else pd.Series(dtype=float)
    return games[list(GAME_COLUMNS)]


_NUMBER = re.compile(r"\d+(?:\.\d+)?")


def collapse_notes(notes: Sequence[str], ids: Sequence[str] = (), *,
                   min_repeats: int = 3) -> list[str]:
    """Notes for reading: the notes that say the same of several participants or files (the
    same text but for the leading participant id and the numbers) become one line with their
    count and the participants, so that one timing-jitter line per log file does not bury the
    notes that matter. Order: as first seen.

    >>> collapse_notes(["A: data.csv: 2 of 70 games jitter", "B: data.csv: 5 of 70 games jitter",
    ...                 "C: data.csv: 1 of 70 games jitter", "survey: row 3 is empty"],
    ...                ["A", "B", "C"])
    ['3 notes of this kind (participants A, B, C), e.g. A: data.csv: 2 of 70 games jitter', \
'survey: row 3 is empty']
    """
    known = set(ids)
    kinds: dict[str, list[tuple[str, str]]] = {}
    for note in notes:
        head, sep, rest = note.partition(": ")
        who, body = (head, rest) if sep and head in known else ("", note)
        kinds.setdefault(_NUMBER.sub("#", body), []).append((who, note))
    out: list[str] = []
    for members in kinds.values():
        if len(members) < min_repeats:
            out += [note for _, note in members]
            continue
        names = list(dict.fromkeys(w for w, _ in members if w))
        named = f" (participants {', '.join(names)})" if names else ""
        out.append(f"{len(members)} notes of this kind{named}, e.g. {members[0][1]}")
    return out


def load_study(path: str | os.PathLike[str], *, surveys: SurveyMode = "check") -> Study:
    """Read a study folder and every team's game logs.

    Parameters
    ----------
    path
        The study folder (containing ``study.toml``) or the ``study.toml`` file itself.
    surveys
        ``"check"`` (default): read and score the questionnaires now; a survey that cannot be
        read is a problem of the study (as for ``hrcstats validate``). ``"lazy"``: read them on
        first use of :attr:`Study.survey_results`, whose ``problems`` then hold what is wrong
        with them, so that a bad survey export does not stop what needs only the games
        (``hrcstats games``, ``blocks``, the report's game sections).

    Returns
    -------
    Study
        The design, the teams, and the tidy ``games`` and ``steps`` tables.

    Raises
    ------
    StudyError
        ``study.toml`` is missing or invalid (a value outside its range, test block labels for
        blocks the logs do not hold, one log under two ids), or a team's logs cannot be read or
        break the game's rules for the design's ``max_game_s`` and ``step_s`` (see
        :mod:`hrcstats.sources.rules`), or hold no test games, or (with ``surveys="check"``) a
        survey cannot be read. The error lists every problem found (``StudyError.problems``),
        each naming the file and what to fix.

    Notes
    -----
    A UTF-8 byte order mark at the start of ``study.toml`` or of a log is accepted.

    Examples
    --------
    >>> from hrcstats import load_study
    >>> from hrcstats.datasets import example_study_path
    >>> study = load_study(example_study_path())
    >>> study.design.groups
    ('NoTL', 'TL')
    >>> study.design.goal
    (-0.265, 0.251)
    >>> study.games.groupby("phase", observed=True).size().to_dict()
    {'test': 960, 'train': 800}
    """
    if surveys not in ("check", "lazy"):
        raise ValueError(f"surveys must be 'check' or 'lazy', got {surveys!r}")
    path = Path(path)
    file = path if path.is_file() else path / "study.toml"
    root = file.parent.resolve()
    if not file.is_file():
        if not path.exists():
            raise StudyError(f"{path} does not exist")
        raise StudyError(
            f"{path} is not a study folder: it has no study.toml. Create one (see the README's "
            "'Study folders' section) describing the design and the participants' logs"
        )
    try:
        manifest, problems = Manifest.from_table(read_toml(file, StudyError))
    except StudyError as e:
        raise StudyError([locate_problem(p, file) for p in e.problems]) from None
    notes = list(manifest.notes)
    design, kind = manifest.design, manifest.source
    participants = _teams(manifest.participants, "participants", root, kind, problems)
    references = _teams(manifest.references, "reference", root, kind, problems)
    problems.extend(_shared_sources((*participants, *references), kind))
    entries = tuple({**s.options, "file": _resolve(root, s.file)} for s in manifest.surveys)

    tables: dict[bool, tuple[list, list]] = {False: ([], []), True: ([], [])}
    step_data: dict[str, tuple[str, ...]] = {}
    reader_notes: dict[str, list[str]] = {}  # note -> the teams it is about
    first_team_note = len(notes)
    for team in (*participants, *references):
        try:
            g, s, phases = _team_tables(team, design, kind, notes, reader_notes)
        except DataError as e:
            problems.append(f"{team.id}: {e}")
            continue
        tables[team.is_reference][0].extend(g)
        tables[team.is_reference][1].extend(s)
        step_data[team.id] = phases
    problems.extend(_copied_logs(tables[False][0] + tables[True][0]))
    problems.extend(_check_block_labels(design, tables[False][0] + tables[True][0], notes))
    # the same remark about many runs (e.g. familiarisation games in every log) is said once
    notes[first_team_note:first_team_note] = [f"{', '.join(ids)}: {n}"
                                              for n, ids in reader_notes.items()]
    survey_results = None
    if surveys == "check" and entries:
        survey_results = _score_surveys(manifest.surveys, entries, participants, root)
        problems.extend(survey_results.problems)
        notes.extend(survey_results.notes)
    if problems:
        raise StudyError([locate_problem(p, file) for p in problems])
    step_columns = [*STEP_COLUMNS, "x_next", "y_next"]
    study = Study(
        root=root,
        title=manifest.title,
        design=design,
        participants=tuple(participants),
        references=tuple(references),
        games=_finish_games(_assemble(tables[False][0], list(GAME_COLUMNS[:-1])), design),
        steps=_assemble(tables[False][1], step_columns),
        reference_games=_finish_games(_assemble(tables[True][0], list(GAME_COLUMNS[:-1])),
                                      design),
        reference_steps=_assemble(tables[True][1], step_columns),
        step_data=step_data,
        notes=tuple(notes),
        surveys=entries,
        manifest=manifest,
    )
    if survey_results is not None:
        study.__dict__["survey_results"] = survey_results  # read once (cached_property's slot)
    return study
