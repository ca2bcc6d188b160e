"""Bytes to text: the encodings survey tools write, and stray bytes reported cell by cell.

UTF-8 with or without BOM, UTF-16 with BOM, and Windows-1253 (a Greek Excel re-save). A UTF-8
file with a few stray bytes of another encoding (a Latin-1 character pasted into a Greek export)
is read as UTF-8 and every cell holding such a byte is a :class:`ReadProblem` naming its row,
column and byte offset (the byte reads as U+FFFD); a file that is neither UTF-8 nor Windows-1253
is refused with the offset of the first byte that fits neither.
"""

from __future__ import annotations

import re

from hrcstats.errors import DataError
from hrcstats.sources.surveys.table import ReadProblem

__all__ = ["decode", "report_stray_bytes"]

Rows = list[list[str | None]]

_UTF8_MULTIBYTE = re.compile(rb"[\xc2-\xdf][\x80-\xbf]|[\xe0-\xef][\x80-\xbf]{2}"
                             rb"|[\xf0-\xf4][\x80-\xbf]{3}")


def _line_of(raw: bytes, offset: int) -> int:
    return raw.count(b"\n", 0, offset) + 1


def _bad_utf8_offsets(raw: bytes) -> list[int]:
    """Offsets of the bytes that are not part of valid UTF-8 (each reads as one U+DCxx)."""
    text = raw.decode("utf-8", errors="surrogateescape")
    out, pos = [], 0
    for ch in text:
        if "\udc80" <= ch <= "\udcff":
            out.append(pos)
            pos += 1
        else:
            pos += len(ch.encode("utf-8"))
    return out


def _decode_as(raw: bytes, encoding: str, name: str) -> str:
    try:
        return raw.decode(encoding)
    except LookupError:
        raise DataError(f"{name}: {encoding!r} is not a known text encoding; omit the "
                        "encoding to detect it") from None
    except UnicodeDecodeError as e:
        raise DataError(f"{name}: byte 0x{raw[e.start]:02X} at offset {e.start} (line "
                        f"{_line_of(raw, e.start)}) is not valid {encoding}; omit the "
                        "encoding to detect it, or give the right one") from None


def _decode_utf16(raw: bytes, name: str) -> str:
    try:
        return raw.decode("utf-16")
    except UnicodeDecodeError as e:
        raise DataError(f"{name}: the file starts with a UTF-16 mark but byte offset "
                        f"{e.start} is not UTF-16; re-save it as UTF-8") from None


def _decode_mixed(raw: bytes, name: str) -> tuple[str, str, list[int]]:
    """A file that is not clean UTF-8: UTF-8 with stray bytes, else Windows-1253."""
    body = raw[3:] if raw.startswith(b"\xef\xbb\xbf") else raw
    high = sum(1 for b in body if b >= 0x80)
    multibyte = sum(len(m.group()) for m in _UTF8_MULTIBYTE.finditer(body))
    if multibyte >= high / 2:
        # a UTF-8 file with a few stray bytes: keep them visible, the reader reports each cell
        bad = [o + (len(raw) - len(body)) for o in _bad_utf8_offsets(body)]
        return body.decode("utf-8", errors="surrogateescape"), "utf-8", bad
    try:
        return raw.decode("cp1253", errors="strict"), "cp1253", []
    except UnicodeDecodeError as e:
        raise DataError(f"{name}: byte 0x{raw[e.start]:02X} at offset {e.start} (line "
                        f"{_line_of(raw, e.start)}) is neither UTF-8 nor Windows-1253 (Greek); "
                        "re-save the file as UTF-8, or give its encoding (--encoding)") from None


def decode(raw: bytes, encoding: str | None, name: str) -> tuple[str, str, list[int]]:
    """The text, the encoding used, and the offsets of stray non-UTF-8 bytes (their characters
    are left as lone surrogates U+DC80-U+DCFF for :func:`report_stray_bytes`)."""
    if encoding:
        return _decode_as(raw, encoding, name), encoding, []
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        return _decode_utf16(raw, name), "utf-16", []
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return _decode_mixed(raw, name)
    return text, "utf-8-sig" if raw.startswith(b"\xef\xbb\xbf") else "utf-8", []


def _is_stray(ch: str) -> bool:
    return "\udc80" <= ch <= "\udcff"


def _clean_stray(cell: str) -> str:
    return "".join("\ufffd" if _is_stray(ch) else ch for ch in cell)


def _stray_problem(cell: str, r_no: int, c_no: int, header: list[str | None],
                   offsets: list[int], name: str) -> ReadProblem:
    byte = ord(next(ch for ch in cell if _is_stray(ch))) - 0xDC00
    column = (_clean_stray(str(header[c_no])) if r_no > 1 and c_no < len(header)
              and header[c_no] is not None else "")
    where = (f"the header of column {c_no + 1}" if r_no == 1 else
             f"row {r_no}, column {column!r}" if column else
             f"row {r_no}, field {c_no + 1}")
    offset = f" at byte offset {offsets[0]}" if offsets else ""
    return ReadProblem(
        "encoding", f"{name}: {where}: byte 0x{byte:02X}{offset} is not UTF-8 (the rest "
        f"of the file is); the cell is read as {_clean_stray(cell)!r}. Re-type that cell or "
        "re-save the file as UTF-8", row=r_no if r_no > 1 else None, column=column)


def report_stray_bytes(rows: Rows, offsets: list[int], name: str,
                       problems: list[ReadProblem]) -> Rows:
    """One problem per cell that holds bytes which are not UTF-8 (in file order, so the
    offsets can be handed out in order); those bytes become U+FFFD."""
    header = rows[0] if rows else []
    pending = list(offsets)
    out: Rows = []
    for r_no, row in enumerate(rows, start=1):
        new_row: list[str | None] = []
        for c_no, cell in enumerate(row):
            if not (isinstance(cell, str) and any(_is_stray(ch) for ch in cell)):
                new_row.append(cell)
                continue
            n_bad = sum(1 for ch in cell if _is_stray(ch))
            mine, pending = pending[:n_bad], pending[n_bad:]
            problems.append(_stray_problem(cell, r_no, c_no, header, mine, name))
            new_row.append(_clean_stray(cell))
        out.append(new_row)
    return out
