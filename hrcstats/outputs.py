"""Output folders owned by the command that wrote them, and CSV files safe to open in a spreadsheet.

A command that writes a folder (``hrcstats report``, the example study, ``simstudy run`` ...)
must never delete or overwrite what it did not write. Every such folder therefore holds a marker,
:data:`MARKER`, naming its writer and the top-level entries it wrote. :func:`check_output_folder`
allows a folder to be (re)written only when it is absent, empty, or marked by the same writer
with nothing else in it; :func:`replace_output` writes the new content into a temporary folder
beside the output and swaps it in only when it is complete, under a lock
(:func:`output_lock`) so that two commands cannot write the same folder at once::

    with replace_output(out, writer="hrcstats report", inputs=(study_folder,)) as tmp:
        (tmp / "index.html").write_text(html, encoding="utf-8")
    # out now holds index.html and the marker; an earlier report there is gone

An output folder may hold other output folders (``STUDY/report`` inside a simulated study):
a top-level folder that holds a marker of its own is kept, moved into the new folder unchanged.

CSV tables are opened in Excel, LibreOffice or Google Sheets, which run a cell starting with
``=``, ``+``, ``-``, ``@``, a tab or a carriage return as a formula (OWASP, "CSV Injection").
:func:`write_csv` prefixes such text cells with a single quote; :func:`read_csv` removes exactly
that prefix, so a table reads back unchanged.

The names used beside an output folder ``NAME`` cannot collide with a user's files:
``.NAME.hrcstats-lock`` (the lock), ``.NAME.hrcstats-tmp-<hex>`` (the folder being written) and
``.NAME.hrcstats-old-<hex>`` (the previous content, for the instant of the swap).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import filecmp
import json
import os
import re
import shutil
import sys
import uuid
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pandas as pd

from hrcstats._version import __version__
from hrcstats.errors import OutputError

__all__ = [
    "MARKER",
    "OutputError",
    "check_output_file",
    "check_output_folder",
    "disk_error_text",
    "output_lock",
    "read_csv",
    "replace_output",
    "spreadsheet_safe",
    "write_csv",
]

MARKER = ".hrcstats-output.json"
"""The file every output folder holds: its writer, the hrcstats version and its entries."""

_LISTED = 5
"""How many offending entries an error names."""

_FORMULA_START = re.compile(r"'*[=+\-@\t\r]")
"""Text a spreadsheet would run as a formula, also behind quotes already there (see
:func:`spreadsheet_safe`)."""

_PREFIXED = re.compile(r"'+[=+\-@\t\r]")

StrPath = str | os.PathLike[str]


# ---- the marker ---------------------------------------------------------------------------------

def _absolute(out: StrPath) -> Path:
    """``out`` as an absolute path; a symbolic link is replaced by what it points to, so that the
    folder written is the one the link names (and the link itself stays); a broken link is
    kept as it is (and refused)."""
    path = Path(os.path.abspath(Path(out).expanduser()))
    return path.resolve() if path.is_symlink() and path.exists() else path


def _read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of ``folder``; None when it has none or it is not a marker we wrote (its
    content is never shown: it may be any file)."""
    try:
        data = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if (not isinstance(data, dict) or not isinstance(data.get("writer"), str)
            or not isinstance(data.get("entries"), list)
            or not all(isinstance(e, str) for e in data["entries"])):
        return None
    return data


def _is_nested_output(path: Path) -> bool:
    """Whether ``path`` is an output folder of its own (a folder holding a valid marker)."""
    return path.is_dir() and not path.is_symlink() and _read_marker(path) is not None


def _listing(names: Sequence[str]) -> str:
    shown = ", ".join(names[:_LISTED])
    return shown + (f" and {len(names) - _LISTED} more" if len(names) > _LISTED else "")


def disk_error_text(path: str | os.PathLike[str], error: OSError) -> str:
    """An :class:`OSError` met while writing ``path`` as one line naming it and saying what to
    do (a read-only or full disk, an exhausted quota, a permission)."""
    hint = {
        errno.EROFS: "the disk is read-only; choose a folder on a writable disk",
        errno.ENOSPC: "the disk is full; free some space or choose another disk",
        errno.EDQUOT: "the disk quota is exhausted; free some space or choose another disk",
        errno.EACCES: "permission denied; choose a folder you may write",
        errno.EPERM: "permission denied; choose a folder you may write",
    }.get(error.errno or 0, error.strerror or type(error).__name__)
    return f"cannot write {path}: {hint}"


def _os_error(path: Path, error: OSError) -> OutputError:
    return OutputError(disk_error_text(path, error))


def _is_home(path: Path) -> bool:
    try:
        return path.resolve() == Path.home().resolve()
    except (RuntimeError, OSError):  # no home folder known
        return False


def check_output_folder(out: StrPath, *, writer: str, inputs: Sequence[StrPath] = ()) -> Path:
    """Check that ``writer`` may (re)write the folder ``out``.

    Parameters
    ----------
    out
        The output folder.
    writer
        The command writing it, as recorded in its marker (``"hrcstats report"``,
        ``"simstudy run"`` ...).
    inputs
        Files and folders the command reads; ``out`` may lie inside one of them (a report inside
        its study folder) but may neither be one nor contain one.

    Returns
    -------
    pathlib.Path
        The absolute path of ``out`` (a symbolic link replaced by its target).

    Raises
    ------
    OutputError
        ``out`` is a file; the root or home folder; an input or a folder containing one; a
        folder with entries that ``writer`` did not write (no marker, a marker of another
        writer, or entries the marker does not list). The message names the folder, up to five
        of the offending entries, and how to go on.

    Notes
    -----
    Allowed are: no ``out`` yet; an empty folder; a folder whose :data:`MARKER` names ``writer``
    and which holds nothing but the entries the marker lists, the marker, and output folders of
    their own (folders with a marker, such as a report inside a study; they are kept).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "report"
    >>> check_output_folder(out, writer="hrcstats report") == out
    True
    """
    path, _, refusal = _inspect(out, writer, inputs)
    if refusal:
        raise OutputError(refusal)
    return path


def _inspect(out: StrPath, writer: str, inputs: Sequence[StrPath]
             ) -> tuple[Path, list[str], str]:
    """The absolute path of ``out``, the entries ``writer`` did not write (beside the marker
    and nested outputs) and the refusal they make ("" when there are none); every other
    reason to refuse raises :class:`OutputError` at once."""
    path = _absolute(out)
    resolved = path.resolve()
    for item in inputs:
        source = Path(item).expanduser().resolve()
        if source == resolved or resolved in source.parents:
            what = "is" if source == resolved else "contains"
            raise OutputError(
                f"the output folder {path} {what} the input {source}; writing it would replace "
                "the input. Choose another output folder"
            )
    if resolved == Path(resolved.anchor):
        raise OutputError(f"the output folder {path} is the root folder; choose a new folder")
    if _is_home(resolved):
        raise OutputError(f"the output folder {path} is your home folder; choose a new folder "
                          "inside it")
    if not path.exists():
        if path.is_symlink():
            raise OutputError(f"the output folder {path} is a broken symbolic link; remove it or "
                              "choose another output folder")
        return path, [], ""
    if not path.is_dir():
        raise OutputError(f"the output folder {path} is a file, not a folder; choose another "
                          "output folder")
    try:
        entries = sorted(os.listdir(path))
    except OSError as e:
        raise _os_error(path, e) from None
    if not entries:
        return path, [], ""
    here = " (the current folder)" if resolved == Path.cwd().resolve() else ""
    advice = ("Choose a new or empty output folder, or delete this one yourself if it is an old "
              "output you no longer need")
    marker = _read_marker(path) if MARKER in entries else None
    if marker is not None and marker["writer"] != writer:
        raise OutputError(
            f"the output folder {path}{here} was written by {marker['writer']}, not {writer}; "
            f"refusing to replace it. {advice}"
        )
    own = set(marker["entries"]) | {MARKER} if marker is not None else {MARKER}
    foreign = [e for e in entries if e not in own and not _is_nested_output(path / e)]
    if marker is not None and not foreign:
        return path, [], ""
    found = "without a marker" if MARKER not in entries else (
        f"with an unreadable {MARKER}" if marker is None else "")
    names = foreign if marker is not None else [e for e in entries if e != MARKER]
    return path, foreign, (
        f"the output folder {path}{here} holds entries {writer} did not write "
        f"({_listing(names)}){' ' + found if found else ''}; refusing to replace it. {advice}"
    )


def check_output_file(path: StrPath, *, inputs: Sequence[StrPath] = ()) -> Path:
    """Check that the file ``path`` may be written (a new file, or one to replace).

    Parameters
    ----------
    path
        The output file.
    inputs
        Files and folders the command reads; ``path`` may be neither one of them nor inside
        one of the folders.

    Returns
    -------
    pathlib.Path
        The absolute path (a symbolic link replaced by its target).

    Raises
    ------
    OutputError
        ``path`` is a folder, a broken symbolic link, one of ``inputs`` or inside one.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> check_output_file(folder)
    Traceback (most recent call last):
    ...
    hrcstats.errors.OutputError: ... is a folder, not a file; give a file name such as ...
    """
    file = _absolute(path)
    if file.is_dir():
        raise OutputError(f"the output file {file} is a folder, not a file; give a file name "
                          f"such as {file / 'table.csv'}")
    if file.is_symlink() and not file.exists():
        raise OutputError(f"the output file {file} is a broken symbolic link; remove it or "
                          "choose another file")
    resolved = file.resolve()
    for item in inputs:
        source = Path(item).expanduser().resolve()
        if source == resolved or source in resolved.parents:
            what = "an input" if source == resolved else f"inside the input {source}"
            raise OutputError(f"the output file {file} is {what} of the command; writing it "
                              "would replace the input. Choose another file")
    return file


# ---- the lock -----------------------------------------------------------------------------------

def _lock_path(path: Path) -> Path:
    return path.parent / f".{path.name}.hrcstats-lock"


def _holder(lock: Path) -> str:
    """``pid N`` of the process holding ``lock`` (a number read from our own lock file)."""
    try:
        text = lock.read_bytes()[:32].decode("ascii", errors="replace").strip()
    except OSError:
        text = ""
    return f"pid {int(text)}" if text.isdigit() else "pid unknown"


def _busy(path: Path, lock: Path) -> OutputError:
    return OutputError(f"{path} is being written by another command ({_holder(lock)}); wait for "
                       "it to finish")


if sys.platform == "win32":
    def _acquire(path: Path, lock: Path) -> tuple[int, bool]:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            raise OutputError(
                f"{path} is being written by another command ({_holder(lock)}); wait for it to "
                f"finish (if no such command runs any more, delete {lock})"
            ) from None
        return fd, True

    def _release(fd: int) -> None:
        os.close(fd)
else:
    import fcntl

    def _acquire(path: Path, lock: Path) -> tuple[int, bool]:
        """Open and lock ``lock``; whether this call created the file."""
        while True:
            created = True
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                created = False
                try:
                    fd = os.open(lock, os.O_RDWR)
                except FileNotFoundError:  # its holder just removed it: try again
                    continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise _busy(path, lock) from None
            try:
                same = os.stat(lock).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return fd, created
            os.close(fd)  # locked a file its holder removed meanwhile: lock the new one

    def _release(fd: int) -> None:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


@contextmanager
def output_lock(out: StrPath) -> Iterator[None]:
    """Hold the exclusive right to write ``out`` for the duration of the ``with`` block.

    The lock is the file ``.NAME.hrcstats-lock`` beside ``out`` (locked with ``fcntl.flock``;
    where there is no ``fcntl``, created exclusively). It holds the process id of its holder and
    is removed at the end if this call created it (nothing else is removed).

    Raises
    ------
    OutputError
        Another command holds the lock (``<out> is being written by another command (pid N);
        wait for it to finish``), or the lock cannot be created (read-only disk, no
        permission).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "results"
    >>> with output_lock(out):
    ...     out.mkdir()
    >>> sorted(p.name for p in out.parent.iterdir())
    ['results']
    """
    path = _absolute(out)
    lock = _lock_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, created = _acquire(path, lock)
    except OSError as e:
        raise _os_error(path, e) from None
    try:
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        except OSError as e:
            raise _os_error(path, e) from None
        yield
    finally:
        if created:
            try:
                lock.unlink()
            except OSError:
                pass
        _release(fd)


# ---- replacing a folder -------------------------------------------------------------------------

def _remove(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)


def _write_marker(tmp: Path, writer: str, entries: Iterable[str]) -> None:
    marker = {"writer": writer, "hrcstats_version": __version__,
              "entries": sorted(set(entries) - {MARKER})}
    (tmp / MARKER).write_text(json.dumps(marker, indent=2, sort_keys=True) + "\n",
                              encoding="utf-8", newline="")


def _swap(tmp: Path, path: Path) -> None:
    """Put ``tmp`` in the place of ``path``, carrying over the output folders nested in it."""
    if not path.exists():
        tmp.rename(path)
        return
    marker = _read_marker(path)
    own = set(marker["entries"]) if marker is not None else set()
    nested = [e for e in sorted(os.listdir(path))
              if e not in own and e != MARKER and _is_nested_output(path / e)]
    clash = [e for e in nested if (tmp / e).exists() or (tmp / e).is_symlink()]
    if clash:
        raise OutputError(
            f"{path}: the new output would replace {_listing(clash)}, written by another "
            "command; move it out of the folder first"
        )
    old = path.parent / f".{path.name}.hrcstats-old-{uuid.uuid4().hex}"
    path.rename(old)
    moved: list[str] = []
    try:
        for entry in nested:
            (old / entry).rename(tmp / entry)
            moved.append(entry)
        tmp.rename(path)
    except BaseException:
        for entry in moved:
            (tmp / entry).rename(old / entry)
        old.rename(path)
        raise
    _remove(old)


def _same_tree(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` are the same file or folder, byte for byte (no links)."""
    if a.is_symlink() or b.is_symlink():
        return False
    if a.is_file() and b.is_file():
        return filecmp.cmp(a, b, shallow=False)
    if a.is_dir() and b.is_dir():
        names = sorted(os.listdir(a))
        return names == sorted(os.listdir(b)) and all(_same_tree(a / n, b / n) for n in names)
    return False


@contextmanager
def replace_output(out: StrPath, *, writer: str, inputs: Sequence[StrPath] = (),
                   entries_hint: Iterable[str] | None = None,
                   adopt_identical: bool = False) -> Iterator[Path]:
    """Write the folder ``out`` completely or not at all.

    Yields a fresh temporary folder beside ``out`` (``.NAME.hrcstats-tmp-<hex>``) to write the
    new content into. When the ``with`` block ends normally, the marker is written into it and
    it replaces ``out`` (the old content is renamed aside, the new folder renamed into place, the
    old one deleted); output folders nested in the old ``out`` are moved into the new one. When
    the block raises, only the temporary folder is removed and ``out`` is left as it was.

    Parameters
    ----------
    out
        The output folder; checked with :func:`check_output_folder` before the block runs and
        again, under the lock, before it is replaced.
    writer
        The command writing it (recorded in the marker).
    inputs
        What the command reads (see :func:`check_output_folder`).
    entries_hint
        Top-level names the writer may add to ``out`` later (a resumable writer's files),
        listed in the marker beside those the temporary folder holds.
    adopt_identical
        Also replace a folder without this writer's marker (one an earlier version wrote) when
        every entry it holds is, byte for byte, one the new content holds: nothing is lost.
        Whether that is so is only known at the end, so such a folder is refused after the
        work, not before.

    Raises
    ------
    OutputError
        ``out`` may not be written (see :func:`check_output_folder`), another command is writing
        it (:func:`output_lock`), or the disk refuses: an :class:`OSError` (read-only disk, full
        disk, no permission) in the block or while replacing becomes an ``OutputError`` naming
        ``out``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "tables"
    >>> with replace_output(out, writer="my script") as tmp:
    ...     _ = (tmp / "a.csv").write_text("x\\n1\\n")
    >>> sorted(p.name for p in out.iterdir())
    ['.hrcstats-output.json', 'a.csv']
    >>> with replace_output(out, writer="my script") as tmp:   # the same writer may replace it
    ...     _ = (tmp / "b.csv").write_text("x\\n2\\n")
    >>> sorted(p.name for p in out.iterdir())
    ['.hrcstats-output.json', 'b.csv']
    """
    path, _, refusal = _inspect(out, writer, inputs)
    if refusal and not adopt_identical:
        raise OutputError(refusal)
    with output_lock(path):
        tmp = path.parent / f".{path.name}.hrcstats-tmp-{uuid.uuid4().hex}"
        try:
            tmp.mkdir()
        except OSError as e:
            raise _os_error(path, e) from None
        try:
            yield tmp
            _write_marker(tmp, writer, [*os.listdir(tmp), *(entries_hint or ())])
            _, foreign, refusal = _inspect(path, writer, inputs)  # again, under the lock
            if refusal and not (adopt_identical
                                and all(_same_tree(path / e, tmp / e) for e in foreign)):
                raise OutputError(refusal)
            _swap(tmp, path)
        except OSError as e:
            _remove(tmp)
            raise _os_error(path, e) from None
        except BaseException:
            _remove(tmp)
            raise


# ---- spreadsheet-safe CSV -----------------------------------------------------------------------

def _safe_text(value: Any) -> Any:
    return "'" + value if isinstance(value, str) and _FORMULA_START.match(value) else value


def _unsafe_text(value: Any) -> Any:
    return value[1:] if isinstance(value, str) and _PREFIXED.match(value) else value


def _map_labels(index: pd.Index, func: Any) -> pd.Index:
    if pd.api.types.is_numeric_dtype(index.dtype):
        return index
    if isinstance(index, pd.MultiIndex):
        return index.set_levels([_map_labels(level, func) for level in index.levels])
    return index.map(func)


def _map_text(frame: pd.DataFrame, func: Any) -> pd.DataFrame:
    out = frame.copy()
    for i in range(out.shape[1]):
        column = out.iloc[:, i]
        if pd.api.types.is_numeric_dtype(column.dtype):
            continue
        if isinstance(column.dtype, pd.CategoricalDtype):
            mapped = column.cat.rename_categories(
                _map_labels(column.cat.categories, func).tolist())
        else:
            mapped = column.map(func, na_action="ignore")
        out.isetitem(i, mapped)
    out.columns = _map_labels(out.columns, func)
    out.index = _map_labels(out.index, func)
    return out


def _holds_carriage_return(frame: pd.DataFrame) -> bool:
    def has(values: Iterable[Any]) -> bool:
        return any(isinstance(v, str) and "\r" in v for v in values)

    return (has(frame.columns) or has(frame.index)
            or any(has(frame.iloc[:, i]) for i in range(frame.shape[1])
                   if not pd.api.types.is_numeric_dtype(frame.iloc[:, i].dtype)))


def spreadsheet_safe(frame: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``frame`` whose text cannot run as a spreadsheet formula (OWASP rule).

    In every column that is not numeric, a text cell starting with ``=``, ``+``, ``-``, ``@``,
    a tab or a carriage return gets a leading single quote, which spreadsheets show as text.
    Numeric columns (negative numbers included) are unchanged; so are labels of the columns
    and of the index, treated the same way.

    Notes
    -----
    Text that already starts with quotes followed by such a character gets one quote more, so
    that :func:`read_csv` can undo the prefix exactly: ``'=x`` is written ``''=x``.

    Examples
    --------
    >>> frame = pd.DataFrame({"group": ["=1+2", "-x", "TL"], "score": [-1.5, 2.0, 3.0]})
    >>> spreadsheet_safe(frame)
       group  score
    0  '=1+2   -1.5
    1    '-x    2.0
    2     TL    3.0
    """
    return _map_text(frame, _safe_text)


def write_csv(frame: pd.DataFrame, path: StrPath | Any, **to_csv_kwargs: Any) -> None:
    """Write ``frame`` as CSV with :func:`spreadsheet_safe` text.

    Parameters
    ----------
    frame
        The table.
    path
        The file (or an open text stream) to write. A file is written completely or not at
        all (through a temporary file beside it); missing folders are created.
    **to_csv_kwargs
        Passed to :meth:`pandas.DataFrame.to_csv`; by default UTF-8 and ``"\\n"`` line ends.

    Raises
    ------
    OutputError
        ``path`` is a folder (:func:`check_output_file`), or the disk refuses (read-only, full,
        no permission).

    Notes
    -----
    Python's CSV writer does not quote a carriage return inside a cell when lines end in
    ``"\\n"``, and every reader then breaks the row there; a table holding one is written with
    every text cell quoted (``csv.QUOTE_NONNUMERIC``) unless ``quoting`` is given.

    Examples
    --------
    >>> import io
    >>> buffer = io.StringIO()
    >>> write_csv(pd.DataFrame({"id": ["@SUM(A1)"], "n": [-2]}), buffer, index=False)
    >>> print(buffer.getvalue(), end="")
    id,n
    '@SUM(A1),-2
    """
    kwargs = {"lineterminator": "\n", **to_csv_kwargs}
    safe = spreadsheet_safe(frame)
    if "quoting" not in kwargs and _holds_carriage_return(safe):
        kwargs["quoting"] = csv.QUOTE_NONNUMERIC
    if not isinstance(path, str | os.PathLike):
        safe.to_csv(path, **kwargs)
        return
    encoding = kwargs.pop("encoding", "utf-8")
    file = check_output_file(path)
    tmp = file.parent / f".{file.name}.hrcstats-tmp-{uuid.uuid4().hex}"
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        with tmp.open("w", encoding=encoding, newline="") as f:
            safe.to_csv(f, **kwargs)
        os.replace(tmp, file)
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise _os_error(file, e) from None


def read_csv(path: StrPath | Any, **kw: Any) -> pd.DataFrame:
    """Read a CSV written by :func:`write_csv`, undoing its prefix: text cells and labels read
    back as they were written.

    Parameters
    ----------
    path
        The file (or an open text stream).
    **kw
        Passed to :func:`pandas.read_csv`.

    Examples
    --------
    >>> import io
    >>> buffer = io.StringIO()
    >>> write_csv(pd.DataFrame({"id": ["=cmd|' /C calc'!A0"], "n": [-2]}), buffer, index=False)
    >>> _ = buffer.seek(0)
    >>> read_csv(buffer).loc[0, "id"]
    "=cmd|' /C calc'!A0"
    """
    return _map_text(pd.read_csv(path, **kw), _unsafe_text)
