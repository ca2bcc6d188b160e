"""How the agent's action reaches the arm: the real logs against the simulated game.

For every pair (previous action, action) of the agent's consecutive decisions, the mean change of
the logged x velocity over the decision in the real logs of both studies (steps at least 15 mm
from an x wall, so that no boundary stop interferes), its spread, and the *delay* it implies: the
command cycle (of 25) from which the new action acts, solving
``dv = 0.008 s * (a_prev * delay + a * (25 - delay))``. Beside it the same change in the
simulated game (``GameConfig``, kinematic backend), so ``agent_delay_cycles`` is read off the
real rig instead of assumed.

Usage (from the repository root)::

    PYTHONPATH=$PWD python benchmarks/plant.py

Needs ../shared/data/roboskel-hrc.
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from calibration import _continues_game, _shared

from hrcstats import load_study
from simstudy.game import AGENT_ACCELERATIONS, GameConfig, KinematicBackend, TeamGame

SIGN = np.array([0.0, 1.0, -1.0])
"""Sign of the acceleration of actions 0, 1, 2."""


def real_changes(study: str, tmp: Path) -> pd.DataFrame:
    """Per (previous sign, sign): mean and SD of the x-velocity change, count, implied delay."""
    from conftest import write_real_study_toml

    st = load_study(write_real_study_toml(tmp / study, study, _shared()))
    s = st.steps.sort_values(["participant", "phase", "game", "step"])
    lo, hi = st.design.workspace[0]
    a = SIGN[s["agent_action"].to_numpy().astype(int)]
    vx, x = s["vx"].to_numpy(), s["x"].to_numpy()
    same = _continues_game(s, ["participant", "phase", "game"])
    ok = np.flatnonzero(same[:-1] & np.r_[same[2:], False])  # rows t with t - 1 and t + 1
    inside = (x > lo + 0.015) & (x < hi - 0.015)
    ok = ok[inside[ok] & inside[ok + 1] & (np.abs(vx[ok]) < 0.15)]
    df = pd.DataFrame({"prev": a[ok - 1], "action": a[ok], "dv": vx[ok + 1] - vx[ok]})
    out = df.groupby(["prev", "action"])["dv"].agg(["mean", "std", "size"])
    unit, n_c = 0.008 * 0.2, 25
    p, c = out.index.get_level_values(0), out.index.get_level_values(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["delay"] = np.where(c != p, (unit * n_c * c - out["mean"]) / (unit * (c - p)), np.nan)
    return out


def simulated_change(cfg: GameConfig, prev: float, action: float) -> float:
    """x-velocity change over one decision of ``action`` after one of ``prev`` (from rest)."""
    game = TeamGame(1, KinematicBackend(1, cfg), cfg)
    game.backend.place(np.array([0]), np.array([[cfg.goal[0] - 0.05, cfg.goal[1]]]))
    code = {0.0: 0, 1.0: 1, -1.0: 2}
    game.step(np.array([0]), np.array([code[prev]]), np.zeros(1))
    res = game.step(np.array([0]), np.array([code[action]]), np.zeros(1))
    return float(res.next_obs[0, 2] - res.obs[0, 2])


def main() -> None:
    cfg = GameConfig()
    assert AGENT_ACCELERATIONS[1] == 0.2
    pd.set_option("display.width", 200)
    with tempfile.TemporaryDirectory() as tmp:
        tables = {s: real_changes(s, Path(tmp)) for s in ("main", "followup")}
    t = pd.concat(tables, axis=1)
    t[("sim", "mean")] = [simulated_change(cfg, p, c) for p, c in t.index]
    print(f"agent_delay_cycles = {cfg.agent_delay_cycles} (GameConfig)")
    print("x-velocity change over one decision (m/s) by previous action and action (signs),")
    print("real logs of both studies (mean, SD, count, implied delay in 8 ms cycles) and the")
    print("simulated game:")
    print(t.round(4).to_string())
    both = pd.concat([tables["main"], tables["followup"]]).dropna(subset=["delay"])
    mean = np.average(both["delay"], weights=both["size"])
    print(f"count-weighted mean implied delay over the action changes: {mean:.2f} cycles "
          f"({8 * mean:.0f} ms)")
    for delay in (int(np.floor(mean)), int(np.ceil(mean))):
        c = replace(cfg, agent_delay_cycles=delay)
        sim = np.array([simulated_change(c, p, a) for p, a in t.index])
        err = np.abs(t.xs("mean", axis=1, level=1).drop(columns="sim").to_numpy() - sim[:, None])
        print(f"  delay {delay}: mean |real - simulated| over the nine pairs and two studies "
              f"{err.mean():.5f} m/s")


if __name__ == "__main__":
    main()
