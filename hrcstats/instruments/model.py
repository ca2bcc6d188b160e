"""The instrument data model: scales and their anchors, items, subscales, published values."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from hrcstats.instruments.text import normalize_label

__all__ = [
    "Anchor",
    "Category",
    "Coding",
    "Instrument",
    "Item",
    "ItemType",
    "Published",
    "Scale",
    "ScoringMethod",
    "Subscale",
]

ItemType = Literal["likert", "numeric", "categorical", "text"]
ScoringMethod = Literal["mean", "sum"]
Coding = Literal["as_is", "reverse"]


def _fmt(x: float) -> str:
    return f"{x:g}"



@dataclass(frozen=True, slots=True)
class Anchor:
    """One labelled point of a response scale.

    Attributes
    ----------
    value
        The number the point scores as (in the scoring direction of the instrument).
    en, el
        The English and Greek labels ("" when not given).
    aliases
        Further labels that mean this point (other exports' wordings).
    """

    value: float
    en: str = ""
    el: str = ""
    aliases: tuple[str, ...] = ()

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(x for x in (self.en, self.el, *self.aliases) if x)


@dataclass(frozen=True, slots=True)
class Scale:
    """A response scale.

    Attributes
    ----------
    min, max
        The declared end points. Reversal is always ``min + max - x`` with these, never with the
        observed range.
    anchors
        Labelled points (answer labels map to numbers through them).
    codings
        For scales whose numeric export direction varies (the PVQ): coding name -> ``"as_is"``
        or ``"reverse"``.
    require_coding
        True when bare numbers cannot be scored without knowing the coding.
    """

    min: float
    max: float
    anchors: tuple[Anchor, ...] = ()
    codings: dict[str, Coding] = field(default_factory=dict)
    require_coding: bool = False

    def label_values(self) -> dict[str, float]:
        """Normalised label -> value, for every anchor label and alias.

        A label that starts with its own number (``"5 -Πολύ"``) is also registered without it.
        """
        return {norm: value for norm, (value, _) in self.label_index().items()}

    def label_index(self) -> dict[str, tuple[float, str]]:
        """Normalised label -> (value, the label it is a variant of).

        The second element is ``""`` for the anchor's own English and Greek labels, and the
        English (else Greek) label for an alias (a known wording variant such as IPIP's
        "Neither Accurate Nor Inaccurate"), so that readers can say which variants they
        accepted. Labels that start with their own number are also registered without it.
        """
        out: dict[str, tuple[float, str]] = {}
        for a in self.anchors:
            primary = a.en or a.el
            for label in a.labels:
                variant_of = "" if label in (a.en, a.el) else primary
                norm = normalize_label(label)
                out.setdefault(norm, (a.value, variant_of))
                m = re.match(r"^(-?\d+)-(.+)$", norm)
                if m and float(m.group(1)) == a.value:
                    out.setdefault(m.group(2), (a.value, variant_of))
        return out

    def anchor_label(self, value: float, language: str) -> str:
        """The label of the point ``value`` in ``language`` (``"en"`` or ``"el"``), as a survey
        tool would export the answer; the inverse of :meth:`label_values`."""
        for a in self.anchors:
            label = {"en": a.en, "el": a.el}.get(language, "")
            if a.value == value and label:
                return label
        raise KeyError(f"the scale has no {language!r} label for {_fmt(value)}")

    def describe(self) -> str:
        lo, hi = _fmt(self.min), _fmt(self.max)
        ends = [a for a in self.anchors if a.value in (self.min, self.max)]
        names = ", ".join(f"{_fmt(a.value)} = {a.en or a.el}" for a in ends)
        return f"{lo}-{hi}" + (f" ({names})" if names else "")


@dataclass(frozen=True, slots=True)
class Category:
    """One answer category of a categorical item (``code`` is what the responses table holds)."""

    code: str
    en: str = ""
    el: str = ""
    aliases: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Item:
    """One question of an instrument.

    Attributes
    ----------
    id
        Unique within the instrument (``"ipip04"``).
    number
        Position in the administered form.
    key
        ``1`` scored as answered, ``-1`` reversed (``min + max - x``), ``0`` not scored.
    type
        ``likert`` (a point of the instrument's scale), ``numeric``, ``categorical`` or ``text``.
    texts
        Language -> item text (``{"en": ..., "el": ...}``; empty when the licence forbids it).
    aliases
        Other texts or export names (ESS variable names, spelling variants) that mean this item.
    attention_correct
        For an attention check: the answers that pass it; ``None`` for other items.
    categories
        The declared categories of a categorical item.
    range
        Accepted ``(low, high)`` of a numeric item.
    note
        Remarks for the report.
    """

    id: str
    number: int
    key: int
    type: ItemType = "likert"
    texts: dict[str, str] = field(default_factory=dict)
    aliases: tuple[str, ...] = ()
    attention_correct: tuple[float, ...] | None = None
    categories: tuple[Category, ...] = ()
    range: tuple[float, float] | None = None
    note: str = ""

    @property
    def is_attention_check(self) -> bool:
        return self.attention_correct is not None

    def label(self) -> str:
        """A short human name: ``item 4 (ipip04)``."""
        return f"item {self.number} ({self.id})"


@dataclass(frozen=True, slots=True)
class Published:
    """A published reliability of a subscale.

    Attributes
    ----------
    alpha, omega
        Cronbach's alpha and McDonald's omega as published (``None`` when not reported).
    alpha_range
        ``(low, high)`` when only a range is published.
    source
        Where the value comes from.
    verified
        False when the value could not be read in a retrieved copy of the source (show it as
        "to be confirmed").
    """

    alpha: float | None = None
    omega: float | None = None
    alpha_range: tuple[float, float] | None = None
    source: str = ""
    verified: bool = False
    note: str = ""

    def describe(self) -> str:
        if self.alpha is not None:
            text = f"{self.alpha:.3f}".rstrip("0").rstrip(".")
        elif self.alpha_range is not None:
            text = f"{self.alpha_range[0]:.2f}-{self.alpha_range[1]:.2f}"
        else:
            text = "-"
        return text if self.verified else f"{text} (unverified)"


@dataclass(frozen=True, slots=True)
class Subscale:
    """A score of an instrument.

    Attributes
    ----------
    id, name, el
        Identifier (unique in the instrument), English and Greek names.
    items
        The items it is computed from (empty for a derived score).
    kind
        Free label for the report (``value``, ``higher_order``, ``centred`` ...).
    reverse_of
        For a reversed score (Neuroticism from Emotional Stability): the subscale whose items
        are scored with every key flipped.
    terms
        For a derived score: subscale id -> weight; score = sum of weight x subscale score.
    optional
        Computed only when requested by name.
    nonstandard
        Not endorsed by the instrument's authors (shown with a warning).
    transform
        ``(offset, multiplier)``: the score is ``(raw + offset) * multiplier`` (SUS).
    method, min_answered
        Overrides of the instrument's scoring rule.
    published
        Published reliabilities.
    """

    id: str
    name: str
    el: str = ""
    items: tuple[str, ...] = ()
    kind: str = ""
    reverse_of: str = ""
    terms: dict[str, float] = field(default_factory=dict)
    optional: bool = False
    nonstandard: bool = False
    transform: tuple[float, float] | None = None
    method: ScoringMethod | None = None
    min_answered: float | None = None
    published: tuple[Published, ...] = ()
    note: str = ""


@dataclass(frozen=True)
class Instrument:
    """A questionnaire instrument, as loaded from its TOML file.

    Attributes
    ----------
    id, title, citation, license
        Identity and provenance (``license`` says why item texts are or are not included).
    item_text
        ``"included"`` or ``"omitted"``.
    languages
        Languages of the texts and anchors.
    sources, notes
        Where every fact comes from; remarks for users.
    scale
        The response :class:`Scale`.
    method
        ``"mean"`` or ``"sum"`` (a subscale can override it).
    min_answered
        Items needed for a subscale score: a fraction (``0.8`` = 80 %) when below 1, else a
        count. Sums are prorated: ``n_items x mean of the answered items``.
    max_missing
        When more items than this are unanswered, no score of the instrument is computed
        (PVQ screening). ``None``: no such rule.
    max_identical
        Flag participants who give the same answer to more items than this (non-differentiation).
    items, subscales
        In file order.
    path
        The file it was loaded from.
    """

    id: str
    title: str
    citation: str
    license: str
    item_text: str
    languages: tuple[str, ...]
    sources: tuple[str, ...]
    notes: tuple[str, ...]
    scale: Scale
    method: ScoringMethod
    min_answered: float
    max_missing: int | None
    max_identical: int | None
    items: tuple[Item, ...]
    subscales: tuple[Subscale, ...]
    path: Path | None = None

    def item(self, item_id: str) -> Item:
        """The item with this id (``KeyError`` naming the valid ids otherwise)."""
        for it in self.items:
            if it.id == item_id:
                return it
        raise KeyError(f"{self.id} has no item {item_id!r}; items are {[i.id for i in self.items]}")

    def subscale(self, subscale_id: str) -> Subscale:
        """The subscale with this id."""
        for s in self.subscales:
            if s.id == subscale_id:
                return s
        raise KeyError(
            f"{self.id} has no subscale {subscale_id!r}; subscales are "
            f"{[s.id for s in self.subscales]}"
        )

    @property
    def scored_items(self) -> tuple[Item, ...]:
        """Items that belong to at least one item-based subscale."""
        used = {i for s in self.subscales for i in s.items}
        return tuple(it for it in self.items if it.id in used)

    @property
    def attention_checks(self) -> tuple[Item, ...]:
        return tuple(it for it in self.items if it.is_attention_check)

    def required_answers(self, subscale: Subscale) -> int:
        """How many of the subscale's items must be answered for a score."""
        k = len(subscale.items)
        rule = self.min_answered if subscale.min_answered is None else subscale.min_answered
        need = math.ceil(rule * k - 1e-9) if rule <= 1 else int(rule)
        return max(1, min(k, need))

    def describe(self) -> str:
        """A few lines for the command line."""
        lines = [f"{self.id}: {self.title}", f"  scale {self.scale.describe()}; {self.method}"]
        for s in self.subscales:
            what = (f"{len(s.items)} items" if s.items else
                    f"reverse of {s.reverse_of}" if s.reverse_of else
                    " ".join(f"{w:+g} {k}" for k, w in s.terms.items()))
            flags = ", optional" if s.optional else ""
            flags += ", NON-STANDARD" if s.nonstandard else ""
            lines.append(f"  {s.id}: {s.name} ({what}{flags})")
        return "\n".join(lines)

