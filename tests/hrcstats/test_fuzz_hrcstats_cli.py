"""A seeded fuzz run over hrcstats's commands (issue 22): ``report``, ``validate``, ``games``,
``blocks`` and ``score`` with mutated options, ``study.toml``, ``report.toml`` and files.

Every case runs the CLI in-process (typer's CliRunner) on a fresh copy of a tiny study and
asserts: exit code 0, 1 or 2 and no traceback; a case whose input is known to be invalid is an
error, never silently accepted; nothing that existed before is deleted or changed, except the
command's own output where it may replace it; no case hangs (SIGALRM). The same seed gives the
same cases on every run.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hrcstats.cli import app
from hrcstats.outputs import MARKER

SEED = 22
CASES = 64
TIMEOUT_S = 60
"""A case that runs longer is a hang (the slowest case, a report, takes a few seconds)."""

runner = CliRunner()

KIND = ('title = "Fuzz"\n[options]\nsd = "sample"\n'
        '[[sections]]\nid = "overview"\n[[sections]]\nid = "mann_whitney"\n'
        '[[sections]]\nid = "data_notes"\n')
JOC = ["-i", "joc", "--participant-column", "participant", "--map", "joc_Baseline=joc:joc@Baseline",
       "--map", "joc_2=joc:joc@2"]


@dataclass
class Case:
    """One command to run: its arguments, what it may write, whether it must fail."""

    name: str
    args: list[str]
    outputs: list[str] = field(default_factory=list)
    """Paths (relative to the case folder) the command may write or replace on success."""
    invalid: bool = False
    """The input is known to be wrong: the command must exit 1 or 2."""


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """The case folder every case starts from: a tiny study with questionnaires, a small
    report kind of one's own, a lab's web site and a file of the user's."""
    from hrcstats.datasets import make_example_study

    root = tmp_path_factory.mktemp("fuzz-base")
    make_example_study(root / "study", seed=3, games_per_block=2, training_sessions=1,
                       participants_per_group=2, surveys=True)
    (root / "kind").mkdir()
    (root / "kind" / "report.toml").write_text(KIND)
    (root / "kind" / "index.html.j2").write_text('{% extends "_shared/base.html.j2" %}')
    (root / "site" / "css").mkdir(parents=True)
    (root / "site" / "index.html").write_text("<p>our lab</p>")
    (root / "site" / "css" / "lab.css").write_text("body {}")
    (root / "notes.txt").write_text("mine")
    return root


def _snapshot(root: Path) -> dict[str, bytes | str]:
    """Every file (its bytes), folder and symbolic link (its target) under ``root``."""
    tree: dict[str, bytes | str] = {}
    for folder, dirs, files in os.walk(root, followlinks=False):
        here = Path(folder)
        for name in dirs + files:
            path = here / name
            key = str(path.relative_to(root))
            if path.is_symlink():
                tree[key] = "link -> " + os.readlink(path)
            elif path.is_dir():
                tree[key] = "folder"
            else:
                tree[key] = path.read_bytes()
    return tree


@contextmanager
def _deadline(seconds: int, name: str) -> Iterator[None]:
    def hang(signum, frame):
        raise TimeoutError(f"case {name} ran longer than {seconds} s")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# ---- mutations ----------------------------------------------------------------------------------

def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text(encoding="utf-8")
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


STUDY_EDITS: list[tuple[str, str, bool]] = [
    # (old, new, invalid)
    ('title = "Example study (synthetic)"', "title = 5", False),
    ('title = "Example study (synthetic)"', 'title = "$x^$ =cmd|\' /C calc\'!A0"', False),
    ('groups = ["NoTL", "TL"]', "groups = []", True),
    ('groups = ["NoTL", "TL"]', 'groups = ["NoTL", "NoTL"]', True),
    ('between = "group"', 'between = "participant"', True),
    ('between = "group"', 'between = "a b"', True),
    ("games_per_block = 2", "games_per_block = -1", True),
    ("games_per_block = 2", "games_per_block = 1000000000", True),
    ("max_game_s = 30.0", 'max_game_s = "x"', True),
    ("goal = [-0.265, 0.251]", "goal = [1e9, 0]", True),
    ('id = "P01"', 'id = "../../pol/nan"', True),
    ('id = "P01"', 'id = "$x$"', True),
    ('id = "P02"', 'id = "P01"', True),
    ('format = "hrcstats-study/1"', 'format = "x"', True),
    ('kind = "ros1-csv"', 'kind = "mcap"', True),
    ('run = "games_info/', 'run = "/etc/', True),
    ('file = "surveys/joc.csv"', 'file = "/etc/passwd"', True),
    ('participant_column = "participant"', 'participant_column = "nope"', True),
    ('occasion = "pre"', "occasion = 5", False),  # an occasion named 5 (a block)
    ("[design]", "[design\n", True),
]

KIND_EDITS: list[tuple[str, bool]] = [
    # (report.toml text, invalid)
    ("title = 5\n" + KIND, True),
    (KIND.replace('sd = "sample"', "tr = 0.9"), True),
    (KIND.replace('sd = "sample"', "nboot = -5"), True),
    (KIND.replace('sd = "sample"', 'group_order = ["X", "Y"]'), True),
    (KIND + "max_notes = -1\n", True),
    (KIND + '[[sections]]\nid = "heatmaps"\ncell_m = 1e-7\n', True),
    (KIND + '[[sections]]\nid = "anova"\n', True),
    (KIND.replace('sd = "sample"', "no_such_key = 1"), True),
    ('template = "../../../../etc/passwd"\n' + KIND, True),
    (KIND.replace('sd = "sample"', 'sd = "sample"\ngroup_order = ["TL", "NoTL"]'), False),
    ("\x00\xff not toml", True),
]

TEMPLATES: list[tuple[str, bool]] = [
    ('{{ cycler.__init__.__globals__.os.popen("id > PWNED").read() }}', True),
    ("{{ range(10**12) | list }}", True),
    ("{{ 'x' * 10**9 }}", True),
    ("{% macro f() %}{{ f() }}{% endmacro %}{{ f() }}", True),
    ("{{ report.no_such_field }}", True),
    ("{% extends 'thesis/index.html.j2' %}", True),
    ("{{ 1 + 'a' }}", True),
    ('{% extends "_shared/base.html.j2" %}{% block preface %}ok{% endblock %}', False),
]


def _file_mutation(rng: random.Random, root: Path) -> tuple[str, bool]:
    """Damage one of the study's files; returns (what, invalid)."""
    data = sorted((root / "study" / "games_info").rglob("*.csv"))
    target = rng.choice(data)
    what = rng.choice(["truncate", "flip", "delete", "binary", "folder", "empty"])
    if what == "truncate":
        raw = target.read_bytes()
        target.write_bytes(raw[: rng.randrange(1, max(2, len(raw) // 2))])
    elif what == "flip":
        raw = bytearray(target.read_bytes())
        i = rng.randrange(len(raw))
        raw[i] = rng.choice(b"x-,\n9.e\x00")
        target.write_bytes(bytes(raw))
    elif what == "delete":
        target.unlink()
    elif what == "binary":
        target.write_bytes(bytes(rng.randrange(256) for _ in range(200)))
    elif what == "folder":
        target.unlink()
        target.mkdir()
    else:
        target.write_bytes(b"")
    # a flipped character may still be a valid number, a training or step log may be empty;
    # a team's test games that are gone or unreadable always break the study
    broken = target.name == "test_data.csv" and what in ("delete", "binary", "folder", "empty")
    return f"{what} {target.relative_to(root)}", broken


def _survey_mutation(rng: random.Random, root: Path) -> tuple[str, str]:
    """Change one survey export; returns (what was done, the file's name)."""
    target = root / "study" / "surveys" / rng.choice(["joc.csv", "questionnaire1.csv"])
    what = rng.choice(["binary", "empty", "two-ids", "formula-ids", "utf16"])
    if what == "binary":
        target.write_bytes(bytes(rng.randrange(256) for _ in range(300)))
    elif what == "empty":
        target.write_bytes(b"")
    elif what == "two-ids":
        text = target.read_text(encoding="utf-8")
        header, rest = text.split("\n", 1)
        target.write_text("Participant code," + header + "\n" + "\n".join(
            f"X{i}," + line for i, line in enumerate(rest.splitlines())) + "\n", encoding="utf-8")
    elif what == "formula-ids":
        _edit(target, "P01", "=cmd|' /C calc'!A0")
    else:
        target.write_bytes(target.read_text(encoding="utf-8").encode("utf-16"))
    return what, target.name


SURVEY_BREAKING = ("binary", "empty")
"""Survey mutations no reader can accept (the others are valid exports: a second id column
beside the named participant_column, formula-like codes, UTF-16 with its BOM)."""


def _report_case(rng: random.Random, root: Path, i: int) -> Case:
    args, invalid = ["report", "study"], False
    kind = rng.choice(["./kind", "kind", "summary", "nonexistent", "./kind-edit", "./kind-tpl"])
    if kind == "kind":  # a bare name is a built-in kind only
        invalid = True
    if kind == "nonexistent":
        invalid = True
    if kind == "./kind-edit":
        shutil.copytree(root / "kind", root / "kind-edit")
        text, invalid = rng.choice(KIND_EDITS)
        (root / "kind-edit" / "report.toml").write_text(text, encoding="utf-8",
                                                        errors="surrogateescape")
    if kind == "./kind-tpl":
        shutil.copytree(root / "kind", root / "kind-tpl")
        text, invalid = rng.choice(TEMPLATES)
        (root / "kind-tpl" / "index.html.j2").write_text(text)
        if rng.random() < 0.3:
            (root / "kind-tpl" / "sections").mkdir()
            (root / "kind-tpl" / "sections" / "overview.html.j2").symlink_to("/etc/passwd")
            invalid = True
    args += ["--kind", kind]
    out = rng.choice([None, ".", "study", "site", "notes.txt", "new/report", "r", "", "study/x",
                      "link"])
    outputs = ["study/report"] if out is None else []
    if out == "link":
        (root / "link").symlink_to(root / "study")
    if out is not None:
        args += ["--out", out]
        invalid |= out in (".", "study", "site", "notes.txt", "", "link")
        outputs = [out] if out in ("new/report", "r", "study/x") else []
    if rng.random() < 0.2:
        compare = rng.choice(["study", "missing"])
        args += ["--compare", compare]
        invalid |= compare == "missing"
    if rng.random() < 0.3:
        old, new, bad = rng.choice(STUDY_EDITS)
        _edit(root / "study" / "study.toml", old, new)
        invalid |= bad and "surveys" not in old and "participant_column" not in new \
            and "occasion" not in old
    return Case(f"{i}-report", args, outputs, invalid)


def _study_command_case(rng: random.Random, root: Path, i: int, command: str) -> Case:
    args, invalid, outputs = [command, "study"], False, []
    if command == "validate":
        games_only = rng.random() < 0.5
        if games_only:
            args.append("--games")
    else:
        if rng.random() < 0.4:
            phase = rng.choice(["test", "train", "all", "bogus", ""])
            args += ["--phase", phase]
            invalid |= phase in ("bogus", "")
        if rng.random() < 0.3:
            normalize = rng.choice(["study", "block_max", "run_max", "max_game", "bogus"])
            args += ["--normalize", normalize]
            invalid |= normalize == "bogus"
        out = rng.choice([None, None, "t.csv", "new/dir/t.csv", "study", "study/study.toml",
                          "notes.txt", ".", "study/surveys/joc.csv"])
        if out is not None:
            args += ["--out", out]
            invalid |= out in ("study", "study/study.toml", ".", "study/surveys/joc.csv")
            outputs = [out] if out in ("t.csv", "new/dir/t.csv", "notes.txt") else []
    roll = rng.random()
    if roll < 0.45:
        old, new, bad = rng.choice(STUDY_EDITS)
        _edit(root / "study" / "study.toml", old, new)
        survey_only = "surveys" in old or "participant_column" in new or "occasion" in old
        invalid |= bad and not (survey_only and (command != "validate" or "--games" in args))
        args.append(f"--edit={new!r}")  # a label for the failure message, removed below
    elif roll < 0.75:
        what, broken = _file_mutation(rng, root)
        invalid |= broken
        args.append(f"--edit={what}")
    elif roll < 0.9 and command == "validate" and "--games" not in args:
        what, name = _survey_mutation(rng, root)
        invalid |= what in SURVEY_BREAKING
        args.append(f"--edit={what} {name}")
    return Case(f"{i}-{command}", args, outputs, invalid)


SCORE_OPTIONS: list[tuple[list[str], bool]] = [
    (["--delimiter", "ab"], True), (["--delimiter", ""], True), (["--delimiter", ":"], True),
    (["--delimiter", ","], False), (["--delimiter", "\\t"], True),
    (["--out", "study"], True), (["--out", "study/surveys/joc.csv"], True),
    (["--out", "s.csv"], False), (["--out", "new/s.csv"], False),
    (["--reliability", "missing/dir/x.csv"], False), (["--reliability", "study"], True),
    (["--out", "a.csv", "--reliability", "a.csv"], True),
    (["--dialect", "bogus"], True), (["--dialect", "qualtrics"], True),
    (["--encoding", "bogus-enc"], True), (["--encoding", "utf-16"], True),
    (["--method", "bogus"], True), (["--method", "mean"], False),
    (["--duplicates", "bogus"], True), (["--duplicates", "error"], False),
    (["--coding", "bogus"], True), (["--coding", "="], True), (["--map", "x"], True),
    (["--optional", "bogus"], True), (["--participant-column", "nope"], True),
    (["--instrument", "bogus"], True), (["--instrument", "/etc/passwd"], True),
    (["--form", "bogus"], True), (["--occasion", "=1+2"], False),
    (["--occasion-column", "nope"], True), (["--sheet", "x"], False), (["--strict"], False),
]


def _score_case(rng: random.Random, root: Path, i: int) -> Case:
    export = "study/surveys/joc.csv"
    args, invalid, outputs = ["score", export, *JOC], False, []
    chosen: dict[str, tuple[list[str], bool]] = {}
    for option, bad in rng.sample(SCORE_OPTIONS, rng.choice([1, 1, 2])):
        chosen.setdefault(option[0], (option, bad))  # an option given twice: typer takes one
    for option, bad in chosen.values():
        args += option
        invalid |= bad
        for flag in ("--out", "--reliability"):
            if flag in option and not bad:
                outputs.append(option[option.index(flag) + 1])
    if rng.random() < 0.3:
        what, name = _survey_mutation(rng, root)
        invalid |= what in SURVEY_BREAKING and name == Path(export).name
        args.append(f"--edit={what} {name}")
    if rng.random() < 0.15:
        args[1] = rng.choice(["/etc/passwd", "missing.csv", "study", "/dev/null"])
        invalid = True
    return Case(f"{i}-score", args, outputs, invalid)


BUILDERS: list[tuple[str, float, Callable[..., Case]]] = [
    ("report", 0.16, _report_case),
    ("validate", 0.2, lambda rng, root, i: _study_command_case(rng, root, i, "validate")),
    ("games", 0.18, lambda rng, root, i: _study_command_case(rng, root, i, "games")),
    ("blocks", 0.14, lambda rng, root, i: _study_command_case(rng, root, i, "blocks")),
    ("score", 0.32, _score_case),
]


def _cases(base: Path, tmp_path: Path) -> Iterator[tuple[Case, Path]]:
    rng = random.Random(SEED)
    names, weights = [b[0] for b in BUILDERS], [b[1] for b in BUILDERS]
    for i in range(CASES):
        root = tmp_path / f"case{i:02d}"
        shutil.copytree(base, root, symlinks=True)
        name = rng.choices(names, weights)[0]
        builder = next(b[2] for b in BUILDERS if b[0] == name)
        yield builder(rng, root, i), root


def _may_change(key: str, case: Case, succeeded: bool) -> bool:
    return succeeded and any(key == out or key.startswith(out.rstrip("/") + "/")
                             for out in case.outputs)


def test_fuzz_cli(base, tmp_path, monkeypatch):
    """0 tracebacks, 0 invalid inputs accepted, nothing lost, no hang, over seeded cases."""
    failures: list[str] = []
    seen: dict[str, int] = {}
    for case, root in _cases(base, tmp_path):
        seen[case.args[0]] = seen.get(case.args[0], 0) + 1
        args = [a for a in case.args if not a.startswith("--edit=")]
        label = f"{case.name} {case.args}"
        before = _snapshot(root)
        monkeypatch.chdir(root)
        with _deadline(TIMEOUT_S, case.name):
            result = runner.invoke(app, args)
        output = result.output
        if result.exit_code not in (0, 1, 2):
            failures.append(f"{label}: exit code {result.exit_code}")
        if "Traceback" in output or (result.exception is not None
                                     and not isinstance(result.exception, SystemExit)):
            failures.append(f"{label}: traceback {result.exception!r}")
        if case.invalid and result.exit_code == 0:
            failures.append(f"{label}: invalid input accepted")
        if (root / "PWNED").exists():
            failures.append(f"{label}: a template ran a command")
        after = _snapshot(root)
        succeeded = result.exit_code == 0
        for key, value in before.items():
            if after.get(key) != value and not _may_change(key, case, succeeded):
                failures.append(f"{label}: {key} was {'changed' if key in after else 'deleted'}")
                break
        leftovers = [k for k in after if k not in before and ".hrcstats-tmp-" in k]
        if leftovers:
            failures.append(f"{label}: temporary files left: {leftovers}")
        for out in case.outputs if succeeded and args[0] == "report" else ():
            marker = json.loads((root / out / MARKER).read_text())
            if marker["writer"] != "hrcstats report":
                failures.append(f"{label}: {out} has the marker {marker}")
        shutil.rmtree(root)
    assert not failures, "\n".join(failures)
    assert set(seen) == {"report", "validate", "games", "blocks", "score"}, seen
