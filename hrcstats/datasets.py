"""The built-in example study: synthetic game logs in the original ROS 1 game's CSV layout.

:func:`make_example_study` writes a small, fully synthetic study folder (no real participant's
data): two groups of eight participants and an expert reference team, each playing the thesis
protocol (a 10-game random-agent baseline, then 5 x [10 training games, 10 test games]). The games
are played by a simple kinematic model of the game (the 125 Hz velocity-integration loop of the
original code, a bang-bang "human" on the y axis and an "agent" on the x axis whose skill grows
with each training session, faster in the TL group). It exists so that every command and doctest
has data to run on; the realistic simulator is :mod:`simstudy`.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcstats.instruments import Instrument, load_instrument
from hrcstats.sources.ros1_csv import GAME_LOG_COLUMNS, STEP_LOG_COLUMNS

__all__ = ["example_study_path", "make_example_study"]

_GOAL = np.array([-0.265, 0.251])
_BOX_LOW = np.array([-0.359, 0.160])
_BOX_HIGH = np.array([-0.179, 0.340])
_AGENT_EDGES = (-0.345, -0.184)
_TICK_S = 0.008  # the 125 Hz command loop
_TICKS_PER_STEP = 25  # 0.2 s agent decisions
_MAX_STEPS = 150
_ACC_AGENT = 0.2
_ACC_HUMAN = 0.1
_V_MAX = 0.2


@dataclass(frozen=True)
class _Team:
    id: str
    group: str
    folder: str
    agent_skill: tuple[float, ...]  # per block: probability of the helpful action
    human_noise: float


def _teams(per_group: int) -> list[_Team]:
    """No-TL participants first, then TL, then the expert; individual skill varies."""
    curves = {"NoTL": (0.0, 0.03, 0.05, 0.07, 0.09, 0.10),
              "TL": (0.0, 0.08, 0.14, 0.19, 0.23, 0.26)}
    teams = []
    for g, (group, curve) in enumerate(curves.items()):
        suffix = "no_TL" if group == "NoTL" else "LfD_TL"
        for k in range(per_group):
            pid = f"P{g * per_group + k + 1:02d}"
            talent = 0.7 + 0.6 * (k % 4) / 3  # 0.7 .. 1.3 times the group's learning curve
            teams.append(_Team(pid, group, f"70K_every10_uniform_200ms_{pid}_{suffix}_1",
                               tuple(talent * s for s in curve), 0.35 - 0.1 * (k % 2)))
    teams.append(_Team("expert", "expert", "70K_every10_uniform_200ms_expert_LfD_TL_1",
                       (0.0, 0.75, 0.8, 0.85, 0.88, 0.9), 0.05))
    return teams


def _play(rng: np.random.Generator, n: int, agent_skill: np.ndarray, human_noise: np.ndarray):
    """Play ``n`` games at once; returns per-game summaries and per-step rows."""
    pos = np.column_stack([rng.choice(_AGENT_EDGES, n), rng.uniform(0.17, 0.33, n)])
    vel = np.zeros((n, 2))
    human_key = np.zeros(n)  # the latched key command (+1, 0, -1)
    seen = np.column_stack([pos, vel])  # what the human saw at the previous decision
    active = np.ones(n, dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    won = np.zeros(n, dtype=bool)
    distance = np.zeros(n)
    rows: list[list[np.ndarray]] = [[] for _ in range(n)]
    for _ in range(_MAX_STEPS):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        # Agent (x axis): the helpful action with probability skill, else uniform random.
        ex = _GOAL[0] - pos[idx, 0] - 0.6 * vel[idx, 0]
        helpful = np.where(np.abs(ex) < 0.004, 0, np.where(ex > 0, 1, 2))
        random_action = rng.integers(0, 3, len(idx))
        agent = np.where(rng.random(len(idx)) < agent_skill[idx], helpful, random_action)
        # Human (y axis): a bang-bang controller with a dead band, noisy key presses, latched.
        # It reacts to the state of the previous decision (a 0.2 s reaction delay).
        ey = _GOAL[1] - seen[idx, 1] - 0.8 * seen[idx, 3]
        wanted = np.where(np.abs(ey) < 0.004, 0.0, np.sign(ey))
        noisy = rng.random(len(idx)) < human_noise[idx]
        wanted = np.where(noisy, rng.integers(-1, 2, len(idx)), wanted)
        human_key[idx] = wanted
        acc = np.column_stack([np.select([agent == 1, agent == 2], [_ACC_AGENT, -_ACC_AGENT], 0.0),
                               _ACC_HUMAN * human_key[idx]])
        seen[idx] = np.column_stack([pos[idx], vel[idx]])
        p, v = pos[idx].copy(), vel[idx].copy()
        p0, v0 = p.copy(), v.copy()
        for _ in range(_TICKS_PER_STEP):
            v = np.clip(v + _TICK_S * acc, -_V_MAX, _V_MAX)
            ahead = p + 0.01 * v
            v = np.where((ahead < _BOX_LOW) | (ahead > _BOX_HIGH), 0.0, v)  # boundary stop
            step = v * _TICK_S
            distance[idx] += np.hypot(step[:, 0], step[:, 1])
            p = p + step
        pos[idx], vel[idx] = p, v
        steps[idx] += 1
        for k, g in enumerate(idx):
            rows[g].append(np.array([
                _ACC_HUMAN * human_key[g], agent[k], *p0[k], *v0[k], *p[k], *v[k],
                _ACC_HUMAN / 5 * human_key[g], acc[k, 0],
            ]))
        at_goal = (np.hypot(*(p - _GOAL).T) <= 0.01) & (np.hypot(*v.T) <= 0.05)
        won[idx[at_goal]] = True
        active[idx[at_goal]] = False
    rewards = np.where(won, 11 - steps, -_MAX_STEPS).astype(float)
    durations = steps * 0.2 + rng.uniform(0.0, 0.02, n)
    return rewards, durations, distance, steps, rows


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
                   block_wins: dict[str, list[int]]) -> list[str]:
    """Questionnaire 1 (Google Forms CSV, Greek), JoC per block and Questionnaire 2.

    Returns the ``[[surveys]]`` entries for study.toml.
    """
    ipip, pvq, gaais = (load_instrument(i) for i in ("ipip50", "pvq21", "gaais"))
    q2, demographics = load_instrument("hrc_questionnaire2"), load_instrument("demographics")
    people = [t for t in teams if t.group != "expert"]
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
    joc_columns = ", ".join(f'"joc_{label}" = "joc:joc@{label}"' for label in labels)
    return [
        "",
        "[[surveys]]",
        'file = "surveys/questionnaire1.csv"',
        'instruments = ["demographics", "ipip50", "pvq21", "gaais"]',
        'participant_column = "Κωδικός συμμετέχοντα"',
        'occasion = "pre"',
        "",
        "[[surveys]]",
        'file = "surveys/joc.csv"',
        'instruments = ["joc"]',
        'participant_column = "participant"',
        f"columns = {{ {joc_columns} }}",
        "",
        "[[surveys]]",
        'file = "surveys/questionnaire2.csv"',
        'instruments = ["hrc_questionnaire2"]',
        'participant_column = "participant"',
        'occasion = "post"',
    ]


def _write_csv(path: Path, header: tuple[str, ...], rows: np.ndarray) -> None:
    lines = [",".join(header)]
    lines += [",".join(f"{v:.18e}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def make_example_study(out: str | os.PathLike[str], *, seed: int = 7, games_per_block: int = 10,
                       training_sessions: int = 5, participants_per_group: int = 8,
                       surveys: bool = True) -> Path:
    """Write the synthetic example study folder ``out`` (replacing an earlier one atomically).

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

    Returns
    -------
    pathlib.Path
        The study folder.
    """
    out = Path(out)
    rng = np.random.default_rng(seed)
    teams = _teams(participants_per_group)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent if out.parent.exists()
                                else None))
    try:
        logs: dict[str, dict[str, list]] = {t.id: {"test": [], "train": []} for t in teams}
        schedule = [("test", 0)] + [(phase, b) for b in range(1, training_sessions + 1)
                                    for phase in ("train", "test")]
        for phase, block in schedule:
            n = games_per_block * len(teams)
            skill = np.repeat([t.agent_skill[min(block, len(t.agent_skill) - 1)] for t in teams],
                              games_per_block)
            noise = np.repeat([t.human_noise * (1 - 0.08 * block) for t in teams], games_per_block)
            rewards, durations, distance, steps, rows = _play(rng, n, skill, noise)
            for i, team in enumerate(teams):
                for g in range(i * games_per_block, (i + 1) * games_per_block):
                    logs[team.id][phase].append(
                        (rewards[g], durations[g], distance[g], steps[g], rows[g])
                    )
        for team in teams:
            data = tmp / "games_info" / team.folder / "data"
            data.mkdir(parents=True)
            for phase, (game_file, step_file) in {"test": ("test_data.csv", "rl_test_data.csv"),
                                                  "train": ("data.csv", "rl_data.csv")}.items():
                games = logs[team.id][phase]
                summary = np.array([[r, d, dist, s] for r, d, dist, s, _ in games])
                header = GAME_LOG_COLUMNS
                if phase == "train":
                    summary = np.column_stack([np.zeros(len(summary)), summary])
                    header = ("expert", *GAME_LOG_COLUMNS)
                _write_csv(data / game_file, header, summary)
                step_rows = [row for *_, game_rows in games
                             for row in [*game_rows, np.zeros(len(STEP_LOG_COLUMNS))]]
                _write_csv(data / step_file, STEP_LOG_COLUMNS, np.array(step_rows))
        labels = ", ".join(f'"{b}"' for b in ["Baseline", *map(str, range(2, training_sessions
                                                                          + 2))])
        toml = [
            'format = "hrcstats-study/1"',
            'title = "Example study (synthetic)"',
            "",
            "[design]",
            'between = "group"',
            'groups = ["NoTL", "TL"]',
            f"test_block_labels = [{labels}]",
            f"games_per_block = {games_per_block}",
            "max_game_s = 30.0",
            "step_s = 0.2",
            "",
            "[source]",
            'kind = "ros1-csv"',
        ]
        for team in teams:
            table = "reference" if team.group == "expert" else "participants"
            toml += ["", f"[[{table}]]", f'id = "{team.id}"']
            if table == "participants":
                toml.append(f'group = "{team.group}"')
            toml.append(f'run = "games_info/{team.folder}"')
        block_wins = {
            team.id: [int(np.sum([r > -_MAX_STEPS for r, *_ in
                                  logs[team.id]["test"][b:b + games_per_block]]))
                      for b in range(0, len(logs[team.id]["test"]), games_per_block)]
            for team in teams
        }
        if surveys:
            toml += _write_surveys(tmp, rng, teams, block_wins)
        (tmp / "study.toml").write_text("\n".join(toml) + "\n", encoding="utf-8")
        if out.exists():
            shutil.rmtree(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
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
