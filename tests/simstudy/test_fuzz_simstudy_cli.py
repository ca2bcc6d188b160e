"""A seeded fuzz run over simstudy's commands (issue 22): run, sweep, power and evaluate, their
options and the files they read (simulation.json, policies, checkpoints, grid files).

Every case is invalid by construction: a bad option value, or a file mutated so that it no
longer describes what it must (a string where a number belongs, NaN weights, a stage the
protocol does not have, a truncated file ...). Each must end in a clean error: exit code 1 with
one ``error:`` line (or click's usage error, exit 2), no traceback, within its time limit, the
planted secret of a file never echoed, and the workspace exactly as it was (nothing deleted,
changed or left behind). The cases are drawn from a fixed seed, so a failure reproduces.
"""

from __future__ import annotations

import copy
import io
import json
import shutil
import signal
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("torch")

from simstudy.cli import app
from simstudy.policy import save_npz
from simstudy.protocol import checkpoint_folder, preset, run_study

SEED = 22
CASES_PER_KIND = 20
TIME_LIMIT_S = 60
"""Seconds a case may take (a hang is one that does not end by then; the heavy cases load a
checkpoint, a few seconds on an idle machine)."""
SECRET = "SECRET-c0ffee"
"""Planted in the mutated files: an error must never quote it."""

SMOKE = ["--preset", "smoke", "--backend", "kinematic"]


# ------------------------------------------------------------------------------ the inputs
@pytest.fixture(scope="module")
def base(tmp_path_factory) -> dict[str, Path]:
    """The unmutated inputs: a finished smoke study, a policy file, a run's first checkpoint,
    a grid file."""
    root = tmp_path_factory.mktemp("fuzz-base")
    cfg = preset("smoke", backend="kinematic")
    study = run_study(cfg, root / "study", seed=2)
    partial = run_study(cfg, root / "resumed", seed=2, stop_after=1)
    (root / "grid.toml").write_text('presets = ["smoke"]\nseeds = [0, 1]\n')
    return {"study": study, "policy": study / "policies" / "S01.npz",
            "checkpoint": partial / "checkpoint.npz", "grid": root / "grid.toml"}


def _tree(root: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): None if p.is_dir() or p.is_symlink() else p.read_bytes()
            for p in sorted(root.rglob("*"))}


# -------------------------------------------------------------------------- mutated files
_NUMBER_FIELDS = ("goal_distance", "goal_velocity", "max_velocity", "human_acceleration",
                  "start_offset", "cycle_s")
_BAD_NUMBERS = (f"{SECRET} 0.2", None, [], {"x": 1}, -1.0, 0.0, True)


def _mutated_simulation(rng: np.random.Generator, study: Path, work: Path) -> Path:
    folder = work / "study"
    shutil.copytree(study, folder)
    sim = json.loads((folder / "simulation.json").read_text())
    game = sim["config"]["game"]
    kind = int(rng.integers(6))
    if kind == 0:
        game[str(rng.choice(_NUMBER_FIELDS))] = copy.deepcopy(
            _BAD_NUMBERS[int(rng.integers(len(_BAD_NUMBERS)))])
    elif kind == 1:
        name = str(rng.choice(["x_range", "y_range", "goal"]))
        game[name] = [[game[name][1], game[name][0]], [SECRET], game[name][:1],
                      [0.9, 0.9]][int(rng.integers(4))]
        if name == "goal" and game[name] == [game["goal"][1], game["goal"][0]]:
            game[name] = [0.9, 0.9]  # the swapped goal could lie inside the box
    elif kind == 2:
        game[str(rng.choice(["max_steps", "cycles_per_step"]))] = [1.5, "150", 0, -3][
            int(rng.integers(4))]
    elif kind == 3:
        game["start_mode"] = [SECRET, 3, None][int(rng.integers(3))]
    elif kind == 4:
        game[SECRET] = 1.0  # an unknown setting
    else:
        del sim["config"][str(rng.choice(["game"]))]
    text = json.dumps(sim)
    if rng.random() < 0.15:
        text = text[: int(rng.integers(1, len(text) - 1))] + SECRET  # not JSON any more
    (folder / "simulation.json").write_text(text)
    return folder


def _policy_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: np.array(z[k]) for k in z.files}


def _mutated_policy(rng: np.random.Generator, policy: Path, work: Path) -> Path:
    arrays = _policy_arrays(policy)
    header = json.loads(str(arrays["meta"][()]))
    kind = int(rng.integers(7))
    name = f"w{int(rng.integers(3))}"
    if kind == 0:
        arrays[name].flat[int(rng.integers(arrays[name].size))] = [np.nan, np.inf, -np.inf][
            int(rng.integers(3))]
    elif kind == 1:
        arrays["meta"] = np.array(json.dumps([5, SECRET, None][int(rng.integers(3))]))
    elif kind == 2:
        header["format"] = SECRET
        arrays["meta"] = np.array(json.dumps(header))
    elif kind == 3:
        arrays[name] = arrays[name][:, :-1]  # layers no longer fit together
    elif kind == 4:
        arrays[name] = np.array([SECRET] * 3)
    elif kind == 5:
        del arrays[str(rng.choice(["meta", "b1", "w2"]))]
    else:
        header["activation"] = SECRET
        arrays["meta"] = np.array(json.dumps(header))
    path = work / "agent.npz"
    save_npz(path, arrays)
    if rng.random() < 0.2:
        data = path.read_bytes()
        path.write_bytes(data[: int(rng.integers(1, len(data) - 1))])
    return path


def _mutated_checkpoint(rng: np.random.Generator, checkpoint: Path, work: Path) -> Path:
    """The study folder to resume, with its checkpoint mutated (every CRC valid)."""
    out = work / "resumed"
    target = checkpoint_folder(out) / "checkpoint.npz"
    target.parent.mkdir(parents=True)
    with zipfile.ZipFile(checkpoint) as z:
        doc = json.loads(z.read("state.json"))
        members = {n: z.read(n) for n in z.namelist() if n != "state.json"}
    kind = int(rng.integers(5))
    if kind == 0:
        doc["meta"]["stage"] = doc["state"]["stage"] = [0, 999, -1, "2", None][
            int(rng.integers(5))]
    elif kind == 1:
        key = str(rng.choice(["clock", "train_games"]))
        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.zeros(int(rng.integers(5, 9))))
        members[f"arrays/{doc['state'][key]['__array__']}.npy"] = buf.getvalue()
    elif kind == 2:
        del doc["state"][str(rng.choice(["records", "rngs", "agent"]))]
    elif kind == 3:
        doc["state"]["test_count"] = int(rng.integers(3, 50))
    else:
        doc["meta"]["fingerprint"] = SECRET
    with zipfile.ZipFile(target, "w") as z:
        z.writestr("state.json", json.dumps(doc))
        for n, data in members.items():
            z.writestr(n, data)
    if rng.random() < 0.2:
        data = target.read_bytes()
        target.write_bytes(data[: int(rng.integers(1, len(data) - 1))])
    return out


def _mutated_grid(rng: np.random.Generator, work: Path) -> Path:
    lines = [
        "presets = 5", f'presets = ["{SECRET}"]', 'presets = ["smoke"]\nseeds = "x"',
        'presets = ["smoke"]\nseeds = [1.5]', 'presets = ["smoke"]\nbackends = ["bullet"]',
        f'presets = ["smoke"]\n{SECRET} = 1', f'presets = ["smoke"\n{SECRET}',
        'presets = ["smoke"]\nstudies_per_task = 0', 'presets = ["smoke"]\nper_group = [0]',
        'presets = ["smoke"]\nseeds = "0-99999999"', "seeds = [1]",
        'presets = ["smoke"]\nseeds = [-1]',
    ]
    path = work / "grid.toml"
    path.write_text(lines[int(rng.integers(len(lines)))] + "\n")
    return path


def _bad_out(rng: np.random.Generator, work: Path) -> Path:
    """An output folder no command may write: a file, a folder of a user's, a broken link."""
    kind = int(rng.integers(3))
    if kind == 0:
        (work / "out").write_text("a user's file")
    elif kind == 1:
        (work / "out").mkdir()
        (work / "out" / "thesis.tex").write_text("a user's file")
    else:
        (work / "out").symlink_to(work / "nowhere")
    return work / "out"


# --------------------------------------------------------------------------------- the cases
Case = Callable[[np.random.Generator, dict[str, Path], Path], list[str]]


def _pick(rng: np.random.Generator, values: list) -> str:
    return str(values[int(rng.integers(len(values)))])


def _run_case(rng, base, work):
    out = work / "new"
    kind = int(rng.integers(4))
    if kind == 0:
        option, value = [("--participants", _pick(rng, [0, -3, 10**8, "x"])),
                         ("--seed", _pick(rng, [-1, 2**64, "abc"])),
                         ("--backend", _pick(rng, ["bullet", "", "both"])),
                         ("--device", "tpu"),
                         ("--train-processes", _pick(rng, ["0", "-1", "two"])),
                         ("--preset", _pick(rng, ["nope", ""]))][int(rng.integers(6))]
        return ["run", *SMOKE, option, value, "--out", str(out)]
    if kind == 1:
        return ["run", *SMOKE, "--out", str(_bad_out(rng, work))]
    if kind == 2:
        out = _mutated_checkpoint(rng, base["checkpoint"], work)
        return ["run", *SMOKE, "--seed", "2", "--out", str(out)]
    study = work / "done"
    shutil.copytree(base["study"], study)  # a finished study of another seed
    return ["run", *SMOKE, "--seed", "3", "--out", str(study)]


def _sweep_case(rng, base, work):
    out = work / "sweep"
    kind = int(rng.integers(4))
    if kind == 0:
        option, value = [("--seeds", _pick(rng, ["3-1", "a", "0-99999999", "1,1", "-2"])),
                         ("--per-group", _pick(rng, ["0", "x", "100000000"])),
                         ("--backend", _pick(rng, ["bullet", "both,mujoco", ""])),
                         ("--workers", _pick(rng, [0, -1, 10**6])),
                         ("--scheduler", _pick(rng, ["nope", "tcp://127.0.0.1:1",
                                                     "http://x:80/y"])),
                         ("--retries", "-1"),
                         ("--studies-per-task", "0")][int(rng.integers(7))]
        return ["sweep", "--preset", "smoke", option, value, "--out", str(out)]
    if kind == 1:
        return ["sweep", "--grid", str(_mutated_grid(rng, work)), "--out", str(out)]
    if kind == 2:
        return ["sweep", "--preset", "smoke", "--out", str(_bad_out(rng, work))]
    return ["sweep", "--out", str(out)]  # neither presets nor a grid


def _power_case(rng, base, work):
    out = work / "power"
    pool = ["--pool-from", str(base["study"]), "--groups", "NoTL,LfD"]
    kind = int(rng.integers(4))
    if kind == 0:
        option, value = [("--n", _pick(rng, ["1", "x", "100000", "4,4", ""])),
                         ("--draws", _pick(rng, [0, -5, 10**9])),
                         ("--alpha", _pick(rng, ["0", "1.5", "a", "nan", ""])),
                         ("--seed", "-1"),
                         ("--groups", _pick(rng, ["NoTL", "NoTL,XYZ", ","]))][
            int(rng.integers(5))]
        return ["power", *pool, "--n", "2", option, value, "--out", str(out)]
    if kind == 1:
        where = [work / "nowhere", base["policy"], base["study"] / "logs"][int(rng.integers(3))]
        return ["power", "--pool-from", str(where), "--n", "2", "--out", str(out)]
    if kind == 2:
        target = [_bad_out(rng, work), base["study"], base["study"].parent][
            int(rng.integers(3))]
        return ["power", *pool, "--n", "2", "--out", str(target)]
    return ["power", "--preset", "smoke", "--pool-from", str(base["study"]), "--n", "2",
            "--out", str(out)]


def _evaluate_case(rng, base, work):
    out = work / "eval"
    fast = ["--episodes", "2", "--noise-cm", "1"]
    kind = int(rng.integers(5))
    if kind == 0:
        return ["evaluate", str(_mutated_simulation(rng, base["study"], work)), *fast,
                "--out", str(out)]
    if kind == 1:
        return ["evaluate", str(_mutated_policy(rng, base["policy"], work)), *fast,
                "--out", str(out)]
    if kind == 2:
        option, value = [("--episodes", _pick(rng, [0, -1, 10**8])),
                         ("--noise-cm", _pick(rng, ["", "a", "-1", "1000", "nan", "inf",
                                                    "1,1"])),
                         ("--partner", "robot"), ("--backend", "bullet"),
                         ("--seed", "-1")][int(rng.integers(5))]
        args = {"--episodes": "2", "--noise-cm": "1", option: value}
        return ["evaluate", str(base["policy"]), *[x for kv in args.items() for x in kv],
                "--out", str(out)]
    if kind == 3:
        target = [_bad_out(rng, work), base["study"], base["study"].parent][
            int(rng.integers(3))]
        return ["evaluate", str(base["study"]), *fast, "--out", str(target)]
    return ["evaluate", str(work / "missing.npz"), *fast, "--out", str(out)]


KINDS: dict[str, Case] = {"run": _run_case, "sweep": _sweep_case, "power": _power_case,
                          "evaluate": _evaluate_case}


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang


def _check(result, args: list[str], problems: list[str]) -> None:
    shown = " ".join(args)
    if isinstance(result.exception, _Hang):
        problems.append(f"hang (> {TIME_LIMIT_S} s): {shown}")
        return
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        problems.append(f"traceback {type(result.exception).__name__}: {shown}")
        return
    if result.exit_code == 0:
        problems.append(f"silently accepted: {shown}")
        return
    if SECRET in result.output:
        problems.append(f"an error quotes a file's content: {shown}: {result.output}")
    if result.exit_code == 1:
        lines = [line for line in result.output.strip().splitlines() if "━" not in line]
        if len(lines) != 1 or not lines[0].startswith("error: "):
            problems.append(f"not one error line: {shown}: {result.output!r}")
    elif result.exit_code != 2:  # click's usage errors (a word where a number belongs)
        problems.append(f"exit code {result.exit_code}: {shown}")


def test_fuzz_every_command_fails_cleanly_and_leaves_the_files_alone(base, tmp_path):
    rng = np.random.default_rng(SEED)
    problems: list[str] = []
    old = signal.signal(signal.SIGALRM, _alarm)
    cases = 0
    try:
        for kind, make in KINDS.items():
            for k in range(CASES_PER_KIND):
                work = tmp_path / f"{kind}-{k}"
                work.mkdir()
                args = make(rng, base, work)
                before, inputs = _tree(work), _tree(base["study"].parent)
                signal.alarm(TIME_LIMIT_S)
                try:
                    result = CliRunner().invoke(app, args)
                finally:
                    signal.alarm(0)
                cases += 1
                _check(result, args, problems)
                for root, was in ((work, before), (base["study"].parent, inputs)):
                    now = _tree(root)
                    if now != was:
                        lost = sorted(set(was) - set(now))
                        changed = sorted(p for p in set(was) & set(now) if was[p] != now[p])
                        added = sorted(set(now) - set(was))
                        problems.append(f"files changed by {' '.join(args)}: lost {lost[:3]}, "
                                        f"changed {changed[:3]}, left {added[:3]}")
    finally:
        signal.signal(signal.SIGALRM, old)
    assert cases == len(KINDS) * CASES_PER_KIND
    assert problems == []
