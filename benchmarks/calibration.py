"""Compare simulated studies with the real studies they stand for, block by block.

For each simulated study (one per seed), per test block: the real participants' block mean
scores of each group (min, median, max) beside the simulated group's median and whether it falls
inside the real range; the simulated expert's block means beside the real expert runs'; whether
the transfer group is ahead in the last block; then the human-side calibration targets of each
group beside its real counterpart (command-switch rate, mean |vy|, median steps to win, median
step at which a won game first comes within 1 cm of the goal line on the human's axis), and the
agent side (share of steps at an x wall, P(repeat previous action), in test and training games).

Usage (from the repository root)::

    PYTHONPATH=$PWD python benchmarks/calibration.py --preset thesis-followup --seeds 1 2 3
        [--backend kinematic|mujoco] [--participants N] [--updates 14000] [--study SIM ...]
    PYTHONPATH=$PWD python benchmarks/calibration.py --expert   # the expert profile alone

Simulated groups are matched to the real ones by role: NoTL with the real No TL group, LfD with
the real TL group (thesis-main -> the main study, thesis-followup -> the follow-up). PPR has no
real participant logs here (Tsitos's are not public), so tsitos-ppr prints the simulated groups
with Tsitos's expert (his published expert log) as the only real reference (it is also shown for
thesis-followup, which ran Tsitos's settings and protocol); entropy-tuning
compares each setting with the real runs of that name. ``--study`` reads finished simulated
study folders instead of simulating; with several studies the block medians over all their
simulated participants together (each seed's group a draw of the same population) follow.
Needs ../shared/data/roboskel-hrc.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from hrcstats.study import Study

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

REAL_STUDY = {"thesis-main": "main", "thesis-followup": "followup"}
"""The real study of each preset with real participant logs."""
ROLE = {"NoTL": "NoTL", "LfD": "TL", "PPR": "TL"}
"""The real group a simulated group is compared with."""
REAL_EXPERT_RUNS = {
    "thesis-main": ["70K_every10_uniform_200ms_expert0.98we_LfD_TL_1"],
    "thesis-followup": [f"98K_every10_uniform_200ms_expert0.4last_LfD_TL_{k}" for k in (2, 4, 5)],
    "entropy-tuning": [],
}
TSITOS_EXPERT = [48.2, 135.6, 129.2, 146.7, 146.1, 143.6, 145.0, 146.1]
"""Tsitos's published expert session, test-block mean scores (original-study.md section 2)."""
TUNING_RUNS = {
    "C0.98": [f"98K_every10_uniform_200ms_expert0.98last_LfD_TL_{k}" for k in (1, 2)],
    "C0.75": [f"98K_every10_uniform_200ms_expert0.75last_LfD_TL_{k}" for k in (2, 3, 4)],
    "C0.36": [f"98K_every10_uniform_200ms_expert0.4last_LfD_TL_{k}" for k in (2, 4, 5)],
}


def _shared() -> Path:
    from conftest import SHARED_DATA

    if not (SHARED_DATA / "studies.csv").is_file():
        raise SystemExit(f"real logs not found at {SHARED_DATA}")
    return SHARED_DATA


def _run_blocks(runs: list[str]) -> pd.DataFrame:
    """Test-block mean scores of real run folders: rows = runs, columns = blocks 1..k."""
    rows = {}
    for run in runs:
        t = pd.read_csv(_shared() / "games_info" / run / "data" / "test_data.csv")
        s = (t["Rewards"] + 150).to_numpy()
        k = len(s) // 10
        rows[run] = pd.Series(s[: 10 * k].reshape(k, 10).mean(axis=1), index=range(1, k + 1))
    return pd.DataFrame(rows).T


def _blocks(games: pd.DataFrame) -> pd.DataFrame:
    """Per participant and test block: mean score (rows participants, columns blocks)."""
    g = games[games["phase"] == "test"]
    return g.groupby(["participant", "block"], observed=True)["score"].mean().unstack()


def _continues_game(s: pd.DataFrame, keys: list[str]) -> np.ndarray:
    """Per row of ``s`` (sorted by ``keys`` and step): whether it continues the previous row's
    game (the same values of every column of ``keys``)."""
    same = np.ones(len(s) - 1, bool) if len(s) else np.zeros(0, bool)
    for k in keys:
        v = s[k].to_numpy()
        same &= v[1:] == v[:-1]
    return np.r_[False, same]


def human_metrics(steps: pd.DataFrame, games: pd.DataFrame, goal_y: float) -> pd.DataFrame:
    """Per block: switch rate of the human's command, share of non-zero commands, mean |vy|,
    median steps of won games, and the median step of a won game at which the EE first comes
    within 1 cm of the goal on the human's axis (test games only)."""
    s = steps[steps["phase"] == "test"].sort_values(["participant", "game", "step"])
    cmd = np.sign(s["human_action"].to_numpy())
    same_game = _continues_game(s, ["participant", "game"])
    switch = np.r_[False, cmd[1:] != cmd[:-1]] & same_game
    s = s.assign(switch=switch, nonzero=cmd != 0, speed=s["vy"].abs(),
                 first=~same_game, near=(s["y"] - goal_y).abs() < 0.01)
    reach = (s[s["near"]].groupby(["participant", "game"], observed=True)["step"].min()
             .rename("reach_step").reset_index())
    s = s[~s["first"]]
    out = s.groupby("block", observed=True).agg(
        switch_rate=("switch", "mean"), nonzero=("nonzero", "mean"),
        mean_abs_vy=("speed", "mean"))
    g = games[(games["phase"] == "test") & (games["outcome"] == "win")]
    out["median_steps_win"] = g.groupby("block", observed=True)["steps"].median()
    won = g[["participant", "game", "block"]].merge(reach, on=["participant", "game"])
    out["median_step_goal_line"] = won.groupby("block", observed=True)["reach_step"].median()
    return out


def at_x_wall(x: np.ndarray, x_range: tuple[float, float]) -> np.ndarray:
    """Whether the EE is within 5 mm of an x wall of the workspace (the agent's axis)."""
    return (x < x_range[0] + 0.005) | (x > x_range[1] - 0.005)


def agent_metrics(steps: pd.DataFrame, x_range: tuple[float, float]) -> pd.DataFrame:
    """Per phase and block: the share of steps with the EE within 5 mm of an x wall of the
    workspace (the agent's axis) and the probability that the agent repeats its previous action
    within a game (1/3 for a uniformly random agent)."""
    s = steps.sort_values(["participant", "phase", "game", "step"])
    wall = at_x_wall(s["x"].to_numpy(), x_range)
    a = s["agent_action"].to_numpy()
    repeat = np.r_[False, a[1:] == a[:-1]]
    same = _continues_game(s, ["participant", "phase", "game"])
    s = s.assign(at_wall=wall, repeat=np.where(same, repeat, np.nan))
    return (s.groupby(["phase", "block"], observed=True)
            .agg(at_x_wall=("at_wall", "mean"), repeat_action=("repeat", "mean"))
            .unstack("phase"))


def group_blocks(study: Study) -> dict[str, pd.DataFrame]:
    """Per group of ``study``: the participants' test-block mean scores (:func:`_blocks`)."""
    return {g: _blocks(study.games[study.games["group"] == g]) for g in study.groups}


def compare_groups(sim_blocks: dict[str, pd.DataFrame],
                   real_blocks: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per block: real range and median of each role, the simulated group medians
    (``sim_blocks`` of one study, or of several studies' participants together)."""
    rows = []
    n_blocks = max(b.shape[1] for b in sim_blocks.values())
    for b in range(1, n_blocks + 1):
        row: dict[str, object] = {"block": b}
        for group, sb in sim_blocks.items():
            median = row[f"sim_{group}"] = float(sb[b].median())
            rb = real_blocks.get(ROLE.get(group, ""))
            if rb is not None and b in rb:
                lo, hi = float(rb[b].min()), float(rb[b].max())
                row[f"real_{ROLE[group]}_min"] = lo
                row[f"real_{ROLE[group]}_median"] = float(rb[b].median())
                row[f"real_{ROLE[group]}_max"] = hi
                row[f"{group}_inside"] = lo <= median <= hi
        rows.append(row)
    return pd.DataFrame(rows).set_index("block")


def print_groups(table: pd.DataFrame) -> None:
    """Print a :func:`compare_groups` table, the blocks inside the real range and who is ahead
    in the last block."""
    print(table.round(1).to_string())
    for col in [c for c in table.columns if c.endswith("_inside")]:
        print(f"{col[:-7]}: simulated median inside the real range in "
              f"{int(table[col].sum())} of {len(table)} blocks")
    sims = [c for c in table.columns if c.startswith("sim_")]
    if len(sims) == 2:
        last = table.iloc[-1]
        ahead = "ahead" if last[sims[1]] > last[sims[0]] else "not ahead"
        print(f"last block: {sims[1][4:]} {last[sims[1]]:.1f} vs {sims[0][4:]} "
              f"{last[sims[0]]:.1f} ({ahead})")


def compare_expert(sim: Study, preset_name: str) -> pd.DataFrame | None:
    if sim.reference_games.empty:
        return None
    ref = _blocks(sim.reference_games).iloc[0].rename("sim_expert")
    out = ref.to_frame()
    runs = REAL_EXPERT_RUNS.get(preset_name, [])
    if runs:
        real = _run_blocks(runs)
        out["real_expert_min"] = real.min()
        out["real_expert_median"] = real.median()
        out["real_expert_max"] = real.max()
    if preset_name in ("tsitos-ppr", "thesis-followup"):  # the same settings and protocol
        out["tsitos_expert"] = pd.Series(TSITOS_EXPERT, index=range(1, 9))
    return out


def compare_tuning(sim: Study) -> pd.DataFrame:
    rows = []
    for group, runs in TUNING_RUNS.items():
        sb = _blocks(sim.games[sim.games["group"] == group])
        real = _run_blocks(runs)
        for b in sb.columns:  # the real runs hold 7 test blocks (70 test games), 8 simulated
            have = b in real.columns
            rows.append({"setting": group, "block": b, "sim_median": float(sb[b].median()),
                         "real_min": float(real[b].min()) if have else np.nan,
                         "real_median": float(real[b].median()) if have else np.nan,
                         "real_max": float(real[b].max()) if have else np.nan})
    return pd.DataFrame(rows).set_index(["setting", "block"])


def expert_profile() -> None:
    """The expert profile alone: with a uniformly random agent and with untrained agents."""
    from simstudy.config import preset
    from simstudy.game import TeamGame
    from simstudy.humans import EXPERT
    from simstudy.session import Session, make_backend
    from simstudy.transfer import _team_config

    cfg = _team_config(preset("thesis-followup", backend="kinematic"), 40, "expert")
    for label, random_agent, seed in (("uniformly random agent", True, 1),
                                      ("40 untrained agents", False, 2)):
        s = Session(cfg, np.random.SeedSequence(seed), profiles=[EXPERT] * 40)
        s.play(TeamGame(40, make_backend(cfg, 40), cfg.game), "test", 10, 2, random_agent, 1)
        means = np.array([np.mean([g["reward_sum"] + 150 for g in gs]) for gs in s.records.games])
        print(f"simulated expert, {label}: block means median {np.median(means):.1f}, IQR "
              f"{np.percentile(means, 25):.1f}-{np.percentile(means, 75):.1f}, range "
              f"{means.min():.1f}-{means.max():.1f}")
    base = _run_blocks([*REAL_EXPERT_RUNS["thesis-main"], *REAL_EXPERT_RUNS["thesis-followup"],
                        *[r for rs in TUNING_RUNS.values() for r in rs]])[1]
    init = _run_blocks([f"0K_every10_uniform_200ms_INITIALIZATIONN_no_TL_{k}"
                        for k in range(1, 16)])[1]
    print(f"real expert baselines (random agent, {len(base)} runs): median {base.median():.1f}, "
          f"range {base.min():.1f}-{base.max():.1f}")
    print(f"real initialised agents with the expert (15 runs): median {init.median():.1f}, "
          f"range {init.min():.1f}-{init.max():.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="thesis-followup")
    ap.add_argument("--study", type=Path, nargs="*", help="finished simulated study folders")
    ap.add_argument("--seeds", type=int, nargs="*", default=[0])
    ap.add_argument("--updates", type=int, default=None)
    ap.add_argument("--backend", default="kinematic", choices=["kinematic", "mujoco"])
    ap.add_argument("--participants", type=int, default=None)
    ap.add_argument("--expert", action="store_true", help="calibrate the expert profile only")
    args = ap.parse_args()
    if args.expert:
        expert_profile()
        return
    pd.set_option("display.width", 200)
    pd.set_option("display.max_columns", 30)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        paths = list(args.study or [])
        if not paths:
            from simstudy.config import preset
            from simstudy.protocol import run_study

            cfg = preset(args.preset, participants=args.participants, backend=args.backend)
            if args.updates is not None:
                cfg = replace(cfg, protocol=replace(cfg.protocol,
                                                    updates_per_session=args.updates))
            for seed in args.seeds:
                t0 = time.perf_counter()
                paths.append(run_study(cfg, tmp / f"sim{seed}", seed=seed))
                print(f"simulated {cfg.name}, seed {seed}, {cfg.participants} participants "
                      f"({cfg.backend}) in {time.perf_counter() - t0:.1f} s")
        from conftest import write_real_study_toml

        from hrcstats import load_study

        real = None
        if args.preset in REAL_STUDY:
            real = load_study(write_real_study_toml(tmp / "real", REAL_STUDY[args.preset],
                                                    _shared()))
        real_blocks = group_blocks(real) if real is not None else {}
        all_blocks: list[dict[str, pd.DataFrame]] = []
        for path in paths:
            print(f"\n=== {path}")
            sim = load_study(path)
            if args.preset == "entropy-tuning":
                print(compare_tuning(sim).round(1).to_string())
                continue
            all_blocks.append(group_blocks(sim))
            print("Block medians of the participants' block mean scores (test blocks)")
            print_groups(compare_groups(all_blocks[-1], real_blocks))
            expert = compare_expert(sim, args.preset)
            if expert is not None:
                print("\nThe expert's test-block mean scores")
                print(expert.round(1).to_string())
            if real is not None:
                print_sides(sim, real)
        if len(all_blocks) > 1 and real is not None:
            pooled = {g: pd.concat([b[g] for b in all_blocks], ignore_index=True)
                      for g in all_blocks[0]}
            n = ", ".join(f"{len(b)} {g}" for g, b in pooled.items())
            print(f"\n=== the {len(all_blocks)} studies together ({n} simulated participants): "
                  "block medians")
            print_groups(compare_groups(pooled, real_blocks))


def print_sides(sim: Study, real: Study) -> None:
    """Print the human-side and agent-side tables of every simulated group beside its real
    counterpart."""
    for group in sim.groups:
        role = ROLE.get(group)
        if role not in real.groups:
            continue
        rs, ss = real.steps[real.steps["group"] == role], sim.steps[sim.steps["group"] == group]
        rh = human_metrics(rs, real.games[real.games["group"] == role], real.design.goal[1])
        sh = human_metrics(ss, sim.games[sim.games["group"] == group], sim.design.goal[1])
        print(f"\nHuman-side targets per test block (real {role} vs simulated {group})")
        print(rh.add_prefix("real_").join(sh.add_prefix("sim_")).round(3).to_string())
        ra = agent_metrics(rs, real.design.workspace[0])
        sa = agent_metrics(ss, sim.design.workspace[0])
        print(f"\nAgent side per block (real {role} vs simulated {group}): share of steps at "
              "an x wall, P(repeat previous action)")
        table = pd.concat({"real": ra, "sim": sa}, axis=1)
        table.columns = ["_".join(c) for c in table.columns]
        print(table.round(3).to_string())


if __name__ == "__main__":
    main()
