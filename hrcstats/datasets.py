"""The built-in example study: synthetic game logs in the original ROS 1 game's CSV layout.

:func:`make_example_study` writes a small, fully synthetic study folder (no real participant's
data): two groups of participants (No TL, TL) and an expert reference team, each playing the
thesis protocol (a 10-game baseline with a random agent, then 5 x [10 training games, 10 test
games]). It exists so that every command and doctest has data to run on; the realistic
simulator is :mod:`simstudy`.

The games are drawn from a statistical model, not played by a model of the game's physics:

* **Outcome.** Team ``i`` wins a game of a block with probability
  ``logistic(-0.9 + a_i + gain_g * (1 - exp(-practice / 2)))``, where ``a_i ~ N(0, 0.5)`` is
  the team's own level, ``practice`` the offline training sessions before the block (0 in the
  baseline, where the agent is random and only half of ``a_i`` shows) and ``gain_g`` the
  group's learning gain (No TL 1.6, TL 2.8, the expert 5). Training games are played with an
  exploring agent: 0.4 lower on the same scale.
* **Steps of a won game.** ``k = 11 + lognormal(log(m), 0.35)`` with the median
  ``m = 25 + 85 exp(-0.45 practice * s_g)`` (``s_g`` = 1, 1.3 and 2.5 by group), at most 149;
  a lost game runs to the time-out of 150 steps. The reward sum follows the game's rules
  (``11 - k`` for a win, ``-150`` for a loss), so the score is ``161 - k`` or 0.
* **Steps.** A won game moves from its start (on one of the agent's start edges, 8 cm either
  side of the goal, at any height within 8 cm of it, as in the real runs) to within 6 mm of the
  goal along a smooth curve (the human's axis y first, the agent's axis x later) with small
  noise; a lost game wanders in the workspace, drawn to the goal's height but not settling.
  Step rows give the state before and after each 200 ms decision; velocities are the
  differences of positions, the agent's action the sign of its change in x velocity.
* **Duration and distance.** Duration ``k x 0.2 s`` plus up to 20 ms of wall-clock jitter; the
  travelled distance is the sum of the straight segments between the logged positions times
  ``1 + U(0.01, 0.05)`` (the arm's path between decisions is not straight).

Every game therefore obeys the rules that :mod:`hrcstats.sources.rules` checks. The goal and the
workspace are those of :class:`hrcstats.manifest.Design` (the original study's).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcstats.instruments import Instrument, load_instrument
from hrcstats.manifest import Design, Manifest, Survey, Team
from hrcstats.outputs import replace_output
from hrcstats.sources.ros1_csv import GAME_LOG_COLUMNS, STEP_LOG_COLUMNS

__all__ = ["WRITER", "example_study_path", "make_example_study"]

WRITER = "hrcstats example-study"
"""The writer named in the example study folder's marker (:mod:`hrcstats.outputs`)."""

_DESIGN = Design()
_GOAL = np.array(_DESIGN.goal)
_LOW = np.array([r[0] for r in _DESIGN.workspace])
_HIGH = np.array([r[1] for r in _DESIGN.workspace])
_START_OFFSET_M = 0.08
"""Distance of the agent's start edges from the goal, and the spread of start heights (m)."""
_STEP_S = _DESIGN.step_s
_MAX_STEPS = _DESIGN.max_steps
_MAX_V = 0.2
"""Velocity limit of each axis (m/s)."""
_AGENT_ACC = (0.0, 0.2, -0.2)
"""Commanded acceleration of the agent's actions 0, 1, 2 (m/s^2)."""

_GAIN = {"NoTL": 1.6, "TL": 2.8, "expert": 5.0}
"""Learning gain of the win probability (logit) at full practice, by group."""
_SPEED = {"NoTL": 1.0, "TL": 1.3, "expert": 2.5}
"""How fast a group's won games get shorter with practice."""


@dataclass(frozen=True)
class _Team:
    id: str
    group: str
    folder: str
    level: float
    """the team's own level (logit of the win probability)"""
    reference: bool = False


def _teams(ids: Sequence[str], reference: bool, rng: np.random.Generator) -> list[_Team]:
    """No-TL participants first (the first half of ``ids``), then TL, then the expert."""
    teams = []
    per_group = len(ids) // 2
    for g, (group, suffix) in enumerate((("NoTL", "no_TL"), ("TL", "LfD_TL"))):
        for k in range(per_group):
            pid = ids[g * per_group + k]
            teams.append(_Team(pid, group, f"70K_every10_uniform_200ms_{pid}_{suffix}_1",
                               float(rng.normal(0.0, 0.5))))
    if reference:
        teams.append(_Team("expert", "expert", "70K_every10_uniform_200ms_expert_LfD_TL_1",
                           0.5, reference=True))
    return teams


def _win_probability(team: _Team, practice: int, training: bool) -> float:
    if practice == 0 and not training:  # the baseline: a uniformly random agent
        logit = -0.9 + 0.5 * team.level
    else:
        logit = -0.9 + team.level + _GAIN[team.group] * (1 - np.exp(-practice / 2))
        logit -= 0.4 if training else 0.0
    return float(1 / (1 + np.exp(-logit)))


def _won_steps(team: _Team, practice: int, rng: np.random.Generator) -> int:
    median = 25 + 85 * np.exp(-0.45 * practice * _SPEED[team.group])
    return int(min(_MAX_STEPS - 1, 11 + round(float(np.exp(rng.normal(np.log(median), 0.35))))))


def _path(rng: np.random.Generator, steps: int, won: bool) -> np.ndarray:
    """Positions at the ``steps + 1`` decision instants of one game, shape ``(steps + 1, 2)``."""
    start = _GOAL + _START_OFFSET_M * np.array([rng.choice([-1.0, 1.0]), rng.uniform(-1, 1)])
    u = np.arange(steps + 1) / steps
    if won:
        end = _GOAL + rng.uniform(-0.004, 0.004, 2)
        # y (the human's axis) settles early, x (the agent's) follows: both smooth from 0 to 1
        progress = np.column_stack([u * u * (3 - 2 * u), 1 - (1 - u) ** 3])
        wobble = rng.normal(0, 0.003, (steps + 1, 2)).cumsum(axis=0) * np.sin(np.pi * u)[:, None]
        path = start + (end - start) * progress + wobble * 0.3
        path[-1] = end
    else:
        path = np.empty((steps + 1, 2))
        path[0] = start
        drift = rng.normal(0, 0.006, (steps, 2))
        for j in range(steps):
            pull = np.array([0.0, 0.15 * (_GOAL[1] - path[j, 1])])  # y towards the goal height
            path[j + 1] = np.clip(path[j] + pull + drift[j], _LOW + 0.002, _HIGH - 0.002)
    # no step faster than the velocity limit on either axis
    limit = 0.9 * _MAX_V * _STEP_S
    for j in range(steps):
        path[j + 1] = path[j] + np.clip(path[j + 1] - path[j], -limit, limit)
    return path


def _step_rows(rng: np.random.Generator, path: np.ndarray) -> np.ndarray:
    """The rows of ``rl_test_data.csv`` / ``rl_data.csv`` for one game (without terminator)."""
    v = np.vstack([np.zeros((1, 2)), np.diff(path, axis=0) / _STEP_S])  # velocity at instants
    prev_p, next_p, prev_v, next_v = path[:-1], path[1:], v[:-1], v[1:]
    dvx = next_v[:, 0] - prev_v[:, 0]
    agent = np.where(dvx > 0.005, 1, np.where(dvx < -0.005, 2, 0))
    key = np.sign(np.round((next_v[:, 1] - prev_v[:, 1]) / 0.01))  # the human's latched key
    return np.column_stack([0.1 * key, agent, prev_p, prev_v, next_p, next_v, 0.02 * key,
                            np.asarray(_AGENT_ACC)[agent]])


def _game(rng: np.random.Generator, team: _Team, practice: int,
          training: bool) -> tuple[tuple[float, float, float, int], np.ndarray, bool]:
    """One game: ``(reward sum, duration, distance, steps)``, its step rows, won."""
    won = bool(rng.random() < _win_probability(team, practice, training))
    steps = _won_steps(team, practice, rng) if won else _MAX_STEPS
    path = _path(rng, steps, won)
    chords = float(np.hypot(*np.diff(path, axis=0).T).sum())
    distance = chords * (1 + rng.uniform(0.01, 0.05))
    duration = steps * _STEP_S + rng.uniform(0.0, 0.02)
    reward = float(11 - steps if won else -_MAX_STEPS)
    return (reward, duration, distance, steps), _step_rows(rng, path), won


def _likert(inst: Instrument, rng: np.random.Generator, trait: dict[str, float],
            subscale_of: dict[str, str]) -> dict[str, float]:
    """Answers driven by a person's latent trait per subscale (z-scores), with noise."""
    low, high = inst.scale.min, inst.scale.max
    middle, spread = (low + high) / 2, (high - low) / 4
    answers = {}
    for item in inst.items:
        if item.attention_correct:
            answers[item.id] = float(item.attention_correct[0])
            continue
        z = trait.get(subscale_of.get(item.id, ""), 0.0)
        direction = -1.0 if item.key < 0 else 1.0
        value = middle + spread * (0.6 * direction * z + rng.normal(0, 0.9))
        answers[item.id] = float(np.clip(np.round(value), low, high))
    return answers


def _csv_text(rows: list[list[str]]) -> str:
    def cell(v: str) -> str:
        return '"' + v.replace('"', '""') + '"' if any(c in v for c in ',"\n') else v

    return "".join(",".join(cell(str(v)) for v in row) + "\r\n" for row in rows)


def _write_surveys(folder: Path, rng: np.random.Generator, teams: list[_Team],
                   block_wins: dict[str, list[int]]) -> list[Survey]:
    """Questionnaire 1 (Google Forms CSV, Greek), JoC per block and Questionnaire 2.

    Returns the ``[[surveys]]`` entries of the manifest.
    """
    ipip, pvq, gaais = (load_instrument(i) for i in ("ipip50", "pvq21", "gaais"))
    q2, demographics = load_instrument("hrc_questionnaire2"), load_instrument("demographics")
    people = [t for t in teams if not t.reference]
    surveys = folder / "surveys"
    surveys.mkdir()
    # Questionnaire 1, before the game: a Google Forms export with the Greek texts as given.
    header = ["Χρονική σήμανση", "Κωδικός συμμετέχοντα"]
    header += [item.id for item in demographics.items[:3]]
    header += [f"Προσωπικότητα [{item.texts['el']}]" for item in ipip.items]
    header += [item.id for item in pvq.items] + [item.id for item in gaais.items]
    rows = [header]
    for n, team in enumerate(people):
        trait = {sub.id: float(rng.normal()) for inst in (ipip, pvq, gaais)
                 for sub in inst.subscales}
        row = [f"2023/10/{23 + n} 3:{10 + n:02d}:00 μ.μ. EEST", team.id,
               "Γυναίκα" if n % 2 else "Άνδρας", str(20 + 3 * n), "Δεξί"]
        for inst in (ipip, pvq, gaais):
            subscale_of = {i: sub.id for sub in inst.subscales for i in sub.items}
            answers = _likert(inst, rng, trait, subscale_of)
            row += [inst.scale.anchor_label(answers[item.id], "el") for item in inst.items]
        rows.append(row)
    (surveys / "questionnaire1.csv").write_text(_csv_text(rows), encoding="utf-8")
    # Judgement of control after every test block: one column per block.
    blocks = len(next(iter(block_wins.values())))
    labels = ["Baseline", *map(str, range(2, blocks + 1))]
    rows = [["participant", *[f"joc_{label}" for label in labels]]]
    for team in people:
        ratings = [int(np.clip(round(2 + 0.6 * w + rng.normal(0, 1)), 1, 9))
                   for w in block_wins[team.id]]
        rows.append([team.id, *map(str, ratings)])
    (surveys / "joc.csv").write_text(_csv_text(rows), encoding="utf-8")
    # Questionnaire 2, at the end: answers follow how well the last blocks went.
    rows = [["participant", *[item.id for item in q2.items]]]
    subscale_of = {i: sub.id for sub in q2.subscales for i in sub.items}
    for team in people:
        z = float(np.mean(block_wins[team.id][-2:]) - 5) / 3
        answers = _likert(q2, rng, dict.fromkeys(subscale_of.values(), z), subscale_of)
        rows.append([team.id, *[f"{answers[item.id]:g}" for item in q2.items]])
    (surveys / "questionnaire2.csv").write_text(_csv_text(rows), encoding="utf-8")
    return [
        Survey("surveys/questionnaire1.csv", {
            "instruments": ["demographics", "ipip50", "pvq21", "gaais"],
            "participant_column": "Κωδικός συμμετέχοντα", "occasion": "pre"}),
        Survey("surveys/joc.csv", {
            "instruments": ["joc"], "participant_column": "participant",
            "columns": {f"joc_{label}": f"joc:joc@{label}" for label in labels}}),
        Survey("surveys/questionnaire2.csv", {
            "instruments": ["hrc_questionnaire2"], "participant_column": "participant",
            "occasion": "post"}),
    ]


def _write_csv(path: Path, header: tuple[str, ...], rows: np.ndarray) -> None:
    lines = [",".join(header)]
    lines += [",".join(f"{v:.18e}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def _participant_ids(ids: Sequence[str], per_group: int, reference: bool) -> tuple[str, ...]:
    """The participants' codes: ``ids``, checked, or ``P01``, ``P02`` ..."""
    if not ids:
        return tuple(f"P{n:02d}" for n in range(1, 2 * per_group + 1))
    ids = tuple(ids)
    if len(ids) != 2 * per_group:
        raise ValueError(f"participant_ids lists {len(ids)} codes; participants_per_group = "
                         f"{per_group} needs {2 * per_group} (No TL's, then TL's)")
    reserved = {"expert"} if reference else set()
    if len(set(ids)) != len(ids) or reserved & set(ids) or not all(ids):
        raise ValueError("participant_ids must be unique non-empty codes"
                         f"{' other than expert (the reference team)' if reserved else ''}, "
                         f"got {list(ids)}")
    return ids


def make_example_study(out: str | os.PathLike[str], *, seed: int = 7, games_per_block: int = 10,
                       training_sessions: int = 5, participants_per_group: int = 8,
                       surveys: bool = True, reference: bool = True,
                       title: str = "Example study (synthetic)",
                       participant_ids: Sequence[str] = ()) -> Path:
    """Write the synthetic example study folder ``out`` (replacing an earlier one atomically).

    ``out`` may be new, empty, or an earlier example study (a report written into it, such as
    ``out/report``, is kept; one written by a version of hrcstats without the folder's marker
    is replaced when its files are exactly those written now); any other folder is refused,
    so nothing this function did not write is ever deleted
    (:func:`hrcstats.outputs.replace_output`).

    Parameters
    ----------
    out
        The study folder to create.
    seed
        Seed of the random generator; the same seed gives byte-identical files.
    games_per_block
        Games in each test and training block (10 in the thesis).
    training_sessions
        Offline training sessions; the study has ``training_sessions + 1`` test blocks.
    participants_per_group
        Participants in each of the two groups (No TL, TL).
    surveys
        Also write the questionnaire exports (Questionnaire 1 as a Google Forms CSV, judgement
        of control after each test block, Questionnaire 2) and their ``[[surveys]]`` entries.
    reference
        Also write the expert's run as a ``[[reference]]`` team.
    title
        The study's title.
    participant_ids
        The participants' codes, the No-TL group's first, then the TL group's
        (``2 * participants_per_group`` unique codes; default ``P01``, ``P02`` ...). The codes
        do not change the games drawn.

    Returns
    -------
    pathlib.Path
        The study folder.

    Raises
    ------
    hrcstats.outputs.OutputError
        ``out`` holds files this function did not write, another command is writing it, or the
        disk refuses.

    Notes
    -----
    The statistical model of the games is described in the module docstring.
    """
    out = Path(out)
    ids = _participant_ids(participant_ids, participants_per_group, reference)
    rng = np.random.default_rng(seed)
    teams = _teams(ids, reference, rng)
    with replace_output(out, writer=WRITER, adopt_identical=True) as tmp:
        schedule = [("test", 0)] + [(phase, b) for b in range(1, training_sessions + 1)
                                    for phase in ("train", "test")]
        block_wins: dict[str, list[int]] = {t.id: [] for t in teams}
        for team in teams:
            data = tmp / "games_info" / team.folder / "data"
            data.mkdir(parents=True)
            logs: dict[str, tuple[list, list]] = {"test": ([], []), "train": ([], [])}
            for phase, block in schedule:
                # a training block is played before its session: practice = sessions before
                practice = block - 1 if phase == "train" else block
                wins = 0
                for _ in range(games_per_block):
                    summary, rows, won = _game(rng, team, practice, phase == "train")
                    logs[phase][0].append(summary)
                    logs[phase][1].extend([*rows, np.zeros(len(STEP_LOG_COLUMNS))])
                    wins += won
                if phase == "test":
                    block_wins[team.id].append(wins)
            for phase, (game_file, step_file) in {"test": ("test_data.csv", "rl_test_data.csv"),
                                                  "train": ("data.csv", "rl_data.csv")}.items():
                table = np.array(logs[phase][0], dtype=float).reshape(-1, 4)
                header = GAME_LOG_COLUMNS
                if phase == "train":
                    table = np.column_stack([np.zeros(len(table)), table])
                    header = ("expert", *GAME_LOG_COLUMNS)
                _write_csv(data / game_file, header, table)
                _write_csv(data / step_file, STEP_LOG_COLUMNS, np.array(logs[phase][1]))
        labels = ("Baseline", *map(str, range(2, training_sessions + 2)))
        manifest = Manifest(
            Design(between="group", groups=("NoTL", "TL"), test_block_labels=labels,
                   games_per_block=games_per_block),
            participants=tuple(Team(t.id, f"games_info/{t.folder}", t.group) for t in teams
                               if not t.reference),
            references=tuple(Team(t.id, f"games_info/{t.folder}") for t in teams
                             if t.reference),
            surveys=tuple(_write_surveys(tmp, rng, teams, block_wins)) if surveys else (),
            title=title,
        )
        manifest.write(tmp)
    return out


def example_study_path() -> Path:
    """The folder of the built-in example study (8 + 8 participants), written on first use.

    In a source checkout this is ``examples/example-study`` (made by
    ``examples/make_example_study.py``); otherwise a folder in the user's cache directory
    (``$XDG_CACHE_HOME/hrcstats`` or ``~/.cache/hrcstats``).
    """
    here = Path(__file__).resolve().parent
    checkout = here.parent / "examples"
    if (checkout / "make_example_study.py").is_file():
        folder = checkout / "example-study"
    else:
        cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hrcstats"
        folder = cache / "example-study"
    if not (folder / "study.toml").is_file():
        make_example_study(folder)
    return folder
