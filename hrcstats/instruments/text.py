"""Text normalisation for matching question texts, column headers and answer labels."""

from __future__ import annotations

import re
import unicodedata

__all__ = ["normalize_label", "normalize_text"]

_QUOTES = str.maketrans({"\u2019": "'", "\u2018": "'", "\u02bc": "'", "\u201c": '"',
                         "\u201d": '"', "\u00ab": '"', "\u00bb": '"', "\u00a0": " ",
                         "\u201e": '"', "\u2032": "'", "\u00b4": "'", "`": "'"})
_ACCENTS = re.compile("[\u0301\u0300\u0308\u0344\u0342\u0313\u0314\u0345]")
_SPACE = re.compile(r"\s+")
_TRAIL = re.compile(r"[\s.;:?!\u037e\u0387]+$")
_SPACE_BEFORE_PUNCT = re.compile(r"\s+([.,;:?!)])")
_DASH = re.compile(r"\s*[-\u2013\u2014]\s*")


def normalize_text(text: str) -> str:
    """Normalise a question text or column header for matching.

    Unicode NFC (which also turns the Greek question mark into ``;``), typographic quotes to
    ASCII, Greek accents and diaereses dropped (``"Ποιά"`` = ``"Ποια"``; exports in capitals
    lose them), case folded, whitespace (also line breaks) collapsed, spaces before
    punctuation and trailing punctuation removed. ``"Δίνω προσοχή στις λεπτομέρειες ."`` and
    ``"δίνω προσοχή στις λεπτομέρειες"`` normalise to the same string.
    """
    text = unicodedata.normalize("NFD", str(text).translate(_QUOTES))
    text = unicodedata.normalize("NFC", _ACCENTS.sub("", text))
    text = _SPACE.sub(" ", text).strip()
    text = _SPACE_BEFORE_PUNCT.sub(r"\1", text)
    return _TRAIL.sub("", text).casefold()


def normalize_label(label: str) -> str:
    """Normalise an answer label: like :func:`normalize_text`, and spaces around dashes removed
    (``"5 -Πολύ"`` and ``"5 - Πολύ"`` both become ``"5-πολύ"``)."""
    return _DASH.sub("-", normalize_text(label))

