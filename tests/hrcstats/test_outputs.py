"""hrcstats.outputs: output folders owned by their writer, the lock, atomic replacement, and
spreadsheet-safe CSV (issue 22)."""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hrcstats import HrcStatsError, __version__
from hrcstats.outputs import (
    MARKER,
    OutputError,
    check_output_folder,
    output_lock,
    read_csv,
    replace_output,
    spreadsheet_safe,
    write_csv,
)

WRITER = "hrcstats report"


def _write(out: Path, files: dict[str, str], writer: str = WRITER, **kwargs) -> None:
    with replace_output(out, writer=writer, **kwargs) as tmp:
        for name, text in files.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_text(text)


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# ---- check_output_folder: allowed ---------------------------------------------------------------

def test_absent_and_empty_folders_are_allowed(tmp_path):
    assert check_output_folder(tmp_path / "new", writer=WRITER) == tmp_path / "new"
    (tmp_path / "empty").mkdir()
    assert check_output_folder(tmp_path / "empty", writer=WRITER) == tmp_path / "empty"


def test_relative_out_is_returned_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert check_output_folder("out", writer=WRITER) == tmp_path / "out"


def test_marker_lists_writer_version_and_entries(tmp_path):
    out = tmp_path / "report"
    _write(out, {"index.html": "<p>", "tables/a.csv": "x\n"})
    marker = json.loads((out / MARKER).read_text())
    assert marker == {"writer": WRITER, "hrcstats_version": __version__,
                      "entries": ["index.html", "tables"]}
    assert check_output_folder(out, writer=WRITER) == out


def test_same_writer_replaces_its_own_folder(tmp_path):
    out = tmp_path / "report"
    _write(out, {"old.html": "1"})
    _write(out, {"index.html": "2"})
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "index.html"]
    assert (out / "index.html").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no lock, tmp or old left


def test_entries_hint_is_listed_in_the_marker(tmp_path):
    out = tmp_path / "study"
    _write(out, {"study.toml": ""}, writer="simstudy run", entries_hint=["checkpoint"])
    assert json.loads((out / MARKER).read_text())["entries"] == ["checkpoint", "study.toml"]
    (out / "checkpoint").write_text("later")
    assert check_output_folder(out, writer="simstudy run") == out


def test_output_nested_in_an_output_is_kept(tmp_path):
    study = tmp_path / "study"
    _write(study, {"study.toml": "1"}, writer="hrcstats example-study")
    _write(study / "report", {"index.html": "r"}, inputs=(study,))
    _write(study, {"study.toml": "2"}, writer="hrcstats example-study")
    assert (study / "study.toml").read_text() == "2"
    assert (study / "report" / "index.html").read_text() == "r"
    assert json.loads((study / MARKER).read_text())["entries"] == ["study.toml"]


def test_a_new_entry_may_not_replace_a_nested_output(tmp_path):
    study = tmp_path / "study"
    _write(study, {"study.toml": "1"}, writer="hrcstats example-study")
    _write(study / "report", {"index.html": "r"})
    with pytest.raises(OutputError, match=r"would replace report, written by another command"):
        _write(study, {"report": "a file"}, writer="hrcstats example-study")
    assert (study / "report" / "index.html").read_text() == "r"
    assert (study / "study.toml").read_text() == "1"


def test_output_inside_its_input_is_allowed(tmp_path):
    study = tmp_path / "study"
    study.mkdir()
    (study / "study.toml").write_text("x")
    _write(study / "report", {"index.html": "r"}, inputs=(study,))
    assert (study / "report" / "index.html").is_file()


def test_symlinked_out_writes_the_folder_it_names(tmp_path):
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    _write(link, {"index.html": "r"})
    assert link.is_symlink() and (target / "index.html").read_text() == "r"


# ---- check_output_folder: refused ---------------------------------------------------------------

def test_a_file_is_refused(tmp_path):
    (tmp_path / "out").write_text("mine")
    with pytest.raises(OutputError, match=r"out is a file, not a folder"):
        check_output_folder(tmp_path / "out", writer=WRITER)


def test_folder_without_marker_is_refused_naming_five_entries(tmp_path):
    out = tmp_path / "site"
    out.mkdir()
    for name in ("index.html", "a", "b", "c", "d", "e", "f"):
        (out / name).write_text("x")
    with pytest.raises(OutputError) as info:
        check_output_folder(out, writer=WRITER)
    message = str(info.value)
    assert "\n" not in message
    assert f"the output folder {out} holds entries hrcstats report did not write " \
           "(a, b, c, d, e and 2 more) without a marker; refusing to replace it" in message
    assert "delete this one yourself" in message
    assert isinstance(info.value, HrcStatsError) and isinstance(info.value, ValueError)


def test_old_report_without_marker_is_refused(tmp_path):
    out = tmp_path / "report"
    (out / "tables").mkdir(parents=True)
    (out / "index.html").write_text("<p>")
    with pytest.raises(OutputError, match=r"\(index.html, tables\) without a marker.*Choose a "
                       r"new or empty output folder, or delete this one yourself"):
        _write(out, {"index.html": "new"})
    assert (out / "index.html").read_text() == "<p>"


def test_foreign_entry_beside_a_marker_is_refused(tmp_path):
    out = tmp_path / "report"
    _write(out, {"index.html": "r"})
    (out / "thesis.tex").write_text("my thesis")
    with pytest.raises(OutputError, match=r"did not write \(thesis.tex\); refusing"):
        _write(out, {"index.html": "r2"})
    assert (out / "thesis.tex").read_text() == "my thesis"


def test_marker_of_another_writer_is_refused(tmp_path):
    out = tmp_path / "study"
    _write(out, {"study.toml": ""}, writer="simstudy run")
    with pytest.raises(OutputError, match=r"was written by simstudy run, not hrcstats report"):
        check_output_folder(out, writer=WRITER)


def test_unreadable_marker_is_refused_without_echoing_it(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / MARKER).write_text("root:x:0:0:root:/root:/bin/bash\n")
    (out / "index.html").write_text("")
    with pytest.raises(OutputError, match=r"with an unreadable \.hrcstats-output\.json") as info:
        check_output_folder(out, writer=WRITER)
    assert "root:x" not in str(info.value)


@pytest.mark.parametrize("where", ["equal", "parent", "symlink"])
def test_an_input_is_refused(tmp_path, where):
    study = tmp_path / "study"
    study.mkdir()
    (study / "study.toml").write_text("x")
    (study / "index.html").write_text("x")
    out = {"equal": study, "parent": tmp_path, "symlink": tmp_path / "link"}[where]
    if where == "symlink":
        out.symlink_to(study)
    what = "contains" if where == "parent" else "is"
    with pytest.raises(OutputError, match=rf"{what} the input {study}; writing it would replace"):
        check_output_folder(out, writer=WRITER, inputs=(study,))
    assert sorted(p.name for p in study.iterdir()) == ["index.html", "study.toml"]


def test_root_and_home_are_refused(tmp_path, monkeypatch):
    with pytest.raises(OutputError, match=r"is the root folder"):
        check_output_folder("/", writer=WRITER)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    with pytest.raises(OutputError, match=r"is your home folder"):
        check_output_folder(home, writer=WRITER)


def test_current_folder_with_foreign_entries_is_refused(tmp_path, monkeypatch):
    (tmp_path / "notes.txt").write_text("x")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match=r"\(the current folder\) holds entries .*notes.txt"):
        check_output_folder(".", writer=WRITER)


def test_broken_symlink_is_refused(tmp_path):
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputError, match=r"is a broken symbolic link"):
        check_output_folder(tmp_path / "link", writer=WRITER)


# ---- replace_output: failures leave out as it was -----------------------------------------------

def test_exception_in_the_block_leaves_out_untouched(tmp_path):
    out = tmp_path / "report"
    _write(out, {"index.html": "old"})
    before = _tree(out)
    with pytest.raises(RuntimeError, match="boom"), replace_output(out, writer=WRITER) as tmp:
        (tmp / "index.html").write_text("half")
        raise RuntimeError("boom")
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_killed_writer_leaves_out_untouched(tmp_path):
    out = tmp_path / "report"
    _write(out, {"index.html": "old"})
    before = _tree(out)
    script = textwrap.dedent(f"""
        import sys, time
        from hrcstats.outputs import replace_output
        with replace_output({str(out)!r}, writer={WRITER!r}) as tmp:
            (tmp / "index.html").write_text("half")
            print("writing", flush=True)
            sys.stdin.readline()
    """)
    child = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None and child.stdout.readline() == "writing\n"
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    assert _tree(out) == before
    # the killed writer's temporary folder and lock are left, under names no user file has;
    # the next writer is not blocked by them
    assert all(p.name == "report" or p.name.startswith(".report.hrcstats-")
               for p in tmp_path.iterdir())
    _write(out, {"index.html": "new"})
    assert (out / "index.html").read_text() == "new"


@pytest.mark.parametrize(("code", "words"), [(errno.EROFS, "the disk is read-only"),
                                             (errno.ENOSPC, "the disk is full"),
                                             (errno.EACCES, "permission denied")])
def test_disk_errors_in_the_block_become_output_errors(tmp_path, code, words):
    out = tmp_path / "report"
    _write(out, {"index.html": "old"})
    with pytest.raises(OutputError, match=rf"cannot write {out}: {words}"), \
            replace_output(out, writer=WRITER):
        raise OSError(code, os.strerror(code))
    assert (out / "index.html").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_read_only_folder_is_a_clean_error(tmp_path, monkeypatch):
    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(os, "mkdir", read_only)
    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(OutputError, match=r"report: the disk is read-only"):
        _write(tmp_path / "report", {"index.html": "r"})
    assert list(tmp_path.iterdir()) == []


def test_out_changed_during_the_write_is_checked_again(tmp_path):
    out = tmp_path / "report"
    with pytest.raises(OutputError, match=r"did not write \(notes.txt\)"), \
            replace_output(out, writer=WRITER) as tmp:
        (tmp / "index.html").write_text("r")
        out.mkdir()
        (out / "notes.txt").write_text("the user's")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


# ---- output_lock --------------------------------------------------------------------------------

def test_second_writer_in_another_process_gets_a_clean_error(tmp_path):
    out = tmp_path / "study"
    script = textwrap.dedent(f"""
        import sys
        from hrcstats.outputs import output_lock
        with output_lock({str(out)!r}):
            print("locked", flush=True)
            sys.stdin.readline()
    """)
    child = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline() == "locked\n"
        with pytest.raises(OutputError) as info, replace_output(out, writer="simstudy run"):
            pass
        assert str(info.value) == (f"{out} is being written by another command (pid "
                                   f"{child.pid}); wait for it to finish")
        assert not out.exists()
    finally:
        child.communicate("\n", timeout=30)
    assert child.returncode == 0
    assert list(tmp_path.iterdir()) == []  # the holder removed its lock file
    _write(out, {"a": "1"}, writer="simstudy run")
    assert (out / "a").read_text() == "1"


def test_second_lock_in_the_same_process_is_refused(tmp_path):
    out = tmp_path / "out"
    with output_lock(out), pytest.raises(OutputError, match=rf"pid {os.getpid()}"), \
            output_lock(out):
        pass


def test_lock_removes_nothing_it_did_not_create(tmp_path):
    lock = tmp_path / ".out.hrcstats-lock"
    lock.write_text("")
    with output_lock(tmp_path / "out"):
        pass
    assert lock.is_file()


# ---- spreadsheet-safe CSV -----------------------------------------------------------------------

PAYLOADS = ["=cmd|' /C calc'!A0", "+1+2", "-2+3", "@SUM(A1:A2)", "\tx", "\rx", "'=x", "''+y",
            "'plain", "TL", "-", "a=b"]


def test_formula_cells_are_prefixed_and_numbers_untouched():
    frame = pd.DataFrame({"id": PAYLOADS, "reward": [-1.5] * len(PAYLOADS),
                          "n": range(-6, 6)})
    safe = spreadsheet_safe(frame)
    assert safe["id"].tolist() == ["'=cmd|' /C calc'!A0", "'+1+2", "'-2+3", "'@SUM(A1:A2)",
                                   "'\tx", "'\rx", "''=x", "'''+y", "'plain", "TL", "'-",
                                   "a=b"]
    pd.testing.assert_series_equal(safe["reward"], frame["reward"])
    pd.testing.assert_series_equal(safe["n"], frame["n"])
    assert frame["id"].tolist() == PAYLOADS  # the input is not changed


def test_csv_round_trip_of_injection_strings(tmp_path):
    frame = pd.DataFrame({"group": pd.Categorical(["=A", "B", "=A", "+C"]),
                          "=HYPERLINK(\"x\")": ["@a", "b", None, "-1"],
                          "reward": [-1.0, 2.5, -3.0, 4.0]})
    path = tmp_path / "t.csv"
    write_csv(frame, path, index=False)
    text = path.read_text()
    assert text.splitlines()[0] == "group,\"'=HYPERLINK(\"\"x\"\")\",reward"
    assert "'=A,'@a,-1.0" in text and "'+C,'-1,4.0" in text
    back = read_csv(path)
    assert back.columns.tolist() == frame.columns.tolist()
    assert back["group"].tolist() == ["=A", "B", "=A", "+C"]
    assert back["=HYPERLINK(\"x\")"].tolist()[:2] == ["@a", "b"]
    assert pd.isna(back.iloc[2, 1]) and back.iloc[3, 1] == "-1"
    assert back["reward"].tolist() == [-1.0, 2.5, -3.0, 4.0]


def test_write_csv_to_a_stream():
    buffer = io.StringIO()
    write_csv(pd.DataFrame({"a": ["=1"]}), buffer, index=False)
    assert buffer.getvalue() == "a\n'=1\n"


@given(st.lists(st.text(alphabet="=+-@'\t\rab ,\"x", min_size=1, max_size=6).map(
    lambda s: s + "z"), min_size=1, max_size=5))
def test_any_text_reads_back_unchanged(values):
    buffer = io.StringIO()
    write_csv(pd.DataFrame({"text": values, "n": range(len(values))}), buffer, index=False)
    buffer.seek(0)
    back = read_csv(buffer, keep_default_na=False)
    assert back["text"].tolist() == values
    assert back["n"].tolist() == list(range(len(values)))


# ---- adopting a folder an earlier version wrote -------------------------------------------------

def _old_output(folder: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)


def test_identical_folder_without_marker_is_adopted(tmp_path):
    out = tmp_path / "study"
    _old_output(out, {"study.toml": "x", "logs/a.csv": "1"})
    _write(out, {"study.toml": "x", "logs/a.csv": "1"}, writer="hrcstats example-study",
           adopt_identical=True)
    assert json.loads((out / MARKER).read_text())["writer"] == "hrcstats example-study"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]


@pytest.mark.parametrize("extra", [{"logs/a.csv": "changed"}, {"notes.txt": "mine"},
                                   {"logs/b.csv": "2"}])
def test_folder_without_marker_that_differs_is_refused_after_the_work(tmp_path, extra):
    out = tmp_path / "study"
    _old_output(out, {"study.toml": "x", "logs/a.csv": "1", **extra})
    before = _tree(out)
    with pytest.raises(OutputError, match=r"without a marker; refusing to replace it"):
        _write(out, {"study.toml": "x", "logs/a.csv": "1"}, writer="hrcstats example-study",
               adopt_identical=True)
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]


def test_adoption_never_replaces_another_writers_folder(tmp_path):
    out = tmp_path / "study"
    _write(out, {"study.toml": "x"}, writer="simstudy run")
    with pytest.raises(OutputError, match=r"was written by simstudy run"):
        _write(out, {"study.toml": "x"}, writer="hrcstats example-study", adopt_identical=True)
