"""Helpers for the report tests: a tiny synthetic study folder in the original game's ROS 1
CSV layout, and questionnaire exports for it. The report tests run the real statistics engine
(``hrcstats.stats``); there are no stand-ins."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

GOAL = (-0.265, 0.251)
HEADER_GAMES = ("Rewards,Episodes Duration in Seconds,Travelled Distance,"
                "Episodes Duration in Timesteps")
HEADER_STEPS = ("human_action,agent_action,ee_pos_x_prev,ee_pos_y_prev,ee_vel_x_prev,"
                "ee_vel_y_prev,ee_pos_x_next,ee_pos_y_next,ee_vel_x_next,ee_vel_y_next,"
                "cmd_acc_human,cmd_acc_agent")


def _write_phase(folder: Path, phase: str, n_games: int, skill: float,
                 rng: np.random.Generator) -> None:
    games, rows = [], []
    for g in range(n_games):
        win = rng.random() < skill + 0.05 * (g // 10)
        k = int(rng.integers(10, 60)) if win else 150
        x = np.empty(k + 1)
        y = np.empty(k + 1)
        x[0] = -0.345 if rng.random() < 0.5 else -0.184
        y[0] = rng.uniform(0.17, 0.33)
        # the human brings y to the goal's height first, then x follows
        for i in range(k):
            y[i + 1] = y[i] + 0.4 * (GOAL[1] - y[i]) + rng.normal(0, 0.002)
            x[i + 1] = x[i] + (0.08 if i > k / 2 else 0.02) * (GOAL[0] - x[i]) + rng.normal(
                0, 0.003)
        reward = (11 - k) if win else -150
        dist = float(np.hypot(np.diff(x), np.diff(y)).sum())
        games.append(f"{reward:.18e},{k * 0.2:.18e},{dist:.18e},{k:.18e}")
        for i in range(k):
            vals = [0.1, 1, x[i], y[i], 0.0, 0.0, x[i + 1], y[i + 1], 0.0, 0.0, 0.02, 0.2]
            rows.append(",".join(f"{v:.18e}" for v in vals))
        rows.append(",".join(f"{0:.18e}" for _ in range(12)))
    names = {"test": ("test_data.csv", "rl_test_data.csv"), "train": ("data.csv", "rl_data.csv")}
    (folder / names[phase][0]).write_text(HEADER_GAMES + "\n" + "\n".join(games) + "\n")
    (folder / names[phase][1]).write_text(HEADER_STEPS + "\n" + "\n".join(rows) + "\n")


def write_tiny_study(root: Path, *, per_group: int = 3, blocks: int = 3, seed: int = 7,
                     reference: bool = True, title: str = "Tiny study") -> Path:
    """A valid ros1-csv study folder: two groups, ``blocks`` test blocks of 10 games."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    labels = ", ".join(f'"{b}"' for b in ["Baseline", *map(str, range(2, blocks + 1))])
    lines = ['format = "hrcstats-study/1"', f'title = "{title}"', "", "[design]",
             'groups = ["NoTL", "TL"]', f"test_block_labels = [{labels}]", "", "[source]",
             'kind = "ros1-csv"']
    teams = [(f"N{i}", "NoTL", 0.2) for i in range(1, per_group + 1)]
    teams += [(f"T{i}", "TL", 0.5) for i in range(1, per_group + 1)]
    if reference:
        teams.append(("expert", None, 0.8))
    for pid, group, skill in teams:
        data = root / "games_info" / f"run_{pid}" / "data"
        data.mkdir(parents=True, exist_ok=True)
        _write_phase(data, "test", 10 * blocks, skill, rng)
        _write_phase(data, "train", 10 * (blocks - 1), skill, rng)
        table = "[[participants]]" if group else "[[reference]]"
        lines += ["", table, f'id = "{pid}"'] + ([f'group = "{group}"'] if group else [])
        lines.append(f'run = "games_info/run_{pid}"')
    (root / "study.toml").write_text("\n".join(lines) + "\n")
    return root


# ---- questionnaire exports for the tiny study ------------------------------------------------


def write_tiny_surveys(root: Path, *, seed: int = 5, blocks: int = 4) -> None:
    """Wide CSV exports (Questionnaire 1 and 2, judgement of control per block) for the
    participants of a tiny study, and their ``[[surveys]]`` entries in its study.toml."""
    import tomllib

    from hrcstats.instruments import load_instrument

    rng = np.random.default_rng(seed)
    manifest = root / "study.toml"
    ids = [p["id"] for p in tomllib.loads(manifest.read_text())["participants"]]
    q1_items = [it.id for name in ("ipip50", "gaais") for it in load_instrument(name).items]
    q2_items = [it.id for it in load_instrument("hrc_questionnaire2").items]
    surveys = root / "surveys"
    surveys.mkdir(exist_ok=True)
    rows1, rows2, rows3 = [], [], []
    for pid in ids:
        demo = {"Participant code": pid, "dem_gender": rng.choice(["Woman", "Man"]),
                "dem_age": int(rng.integers(18, 40)), "dem_hand": rng.choice(["Right", "Left"]),
                "game_exp": rng.choice(["None", ">5 years", "1-3 years"]),
                "game_platform": rng.choice(["Laptop", "Console", "Mobile"])}
        rows1.append({**demo, **{i: int(rng.integers(1, 6)) for i in q1_items}})
        rows2.append({"Participant code": pid, **{i: int(rng.integers(1, 6)) for i in q2_items}})
        for b in range(1, blocks + 1):
            rows3.append({"Participant code": pid, "block": "Baseline" if b == 1 else str(b),
                          "joc": int(np.clip(rng.integers(1, 6) + b, 1, 9))})
    pd.DataFrame(rows1).to_csv(surveys / "q1.csv", index=False)
    pd.DataFrame(rows2).to_csv(surveys / "q2.csv", index=False)
    pd.DataFrame(rows3).to_csv(surveys / "joc.csv", index=False)
    manifest.write_text(manifest.read_text() + "\n".join([
        "", "[[surveys]]", 'file = "surveys/q1.csv"',
        'instruments = ["demographics", "ipip50", "gaais"]',
        'participant_column = "Participant code"', 'optional = ["gaais:thesis_difference"]',
        "", "[[surveys]]", 'file = "surveys/q2.csv"', 'instruments = ["hrc_questionnaire2"]',
        'participant_column = "Participant code"', 'occasion = "post"',
        "", "[[surveys]]", 'file = "surveys/joc.csv"', 'instruments = ["joc"]',
        'participant_column = "Participant code"', 'occasion_column = "block"', ""]))
