"""An instrument file's table to an :class:`Instrument`, checking every part on the way.

Each part of the file has its own function (identity, scale, scoring rule, each item, each
subscale, published values); each adds one sentence per problem to ``problems`` and returns
what it could build, so that one pass reports every problem of a file.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeGuard

from hrcstats.instruments.model import (
    Anchor,
    Category,
    Instrument,
    Item,
    ItemType,
    Published,
    Scale,
    ScoringMethod,
    Subscale,
)
from hrcstats.instruments.text import normalize_label, normalize_text
from hrcstats.resources import questionnaires_dir

__all__ = ["FORMATS", "build_instrument"]

FORMATS: tuple[str, ...] = ("hrcstats-instrument/1",)
"""The ``format`` values of instrument files that this version understands."""

_ITEM_TYPES = ("likert", "numeric", "categorical", "text")
_TOP_KEYS = {
    "format", "id", "title", "citation", "license", "item_text", "languages", "sources", "notes",
    "scale", "scoring", "subscales", "items", "published", "extends",
}
_SCALE_KEYS = {"min", "max", "anchors", "codings", "require_coding"}
_SCORING_KEYS = {"method", "min_answered", "max_missing", "max_identical"}
_SUBSCALE_KEYS = {
    "id", "name", "el", "items", "kind", "reverse_of", "terms", "optional", "nonstandard",
    "transform", "method", "min_answered", "published", "note",
}
_ITEM_KEYS = {
    "id", "number", "key", "type", "en", "el", "aliases", "attention_check", "categories",
    "range", "note",
}
_PUBLISHED_KEYS = {"alpha", "alpha_range", "omega", "source", "verified", "note", "subscales"}

Problems = list[str]


def num(value: Any) -> TypeGuard[int | float]:
    """A number that is not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def str_list(value: Any) -> bool:
    """A list of strings."""
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def _unknown_keys(table: Mapping[str, Any], known: set[str], message: str,
                  problems: Problems) -> None:
    """One problem per key of ``table`` not in ``known``; ``message`` has ``{key}``."""
    for k in sorted(set(table) - known):
        problems.append(message.format(key=repr(k)))


# --------------------------------------------------------------------------- identity


def _identity(raw: Mapping[str, Any], path: Path, problems: Problems) -> str:
    """Check the format, top-level keys, id and provenance; the id (else the file's stem)."""
    if raw.get("format") not in FORMATS:
        problems.append(f"format = {raw.get('format')!r} is not understood; use "
                        f"{FORMATS[0]!r}")
    _unknown_keys(raw, _TOP_KEYS, "unknown top-level key {key}", problems)
    iid = raw.get("id")
    if not isinstance(iid, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", iid):
        problems.append(f"id must be a lower-case identifier, got {iid!r}")
        iid = path.stem
    elif path.parent.resolve() == questionnaires_dir().resolve() and iid != path.stem:
        problems.append(f"id {iid!r} differs from the file name {path.name!r}")
    for k in ("title", "citation", "license"):
        if not isinstance(raw.get(k), str) or not raw.get(k):
            problems.append(f"{k} is missing; every instrument states its {k}")
    if raw.get("item_text") not in ("included", "omitted"):
        problems.append("item_text must be 'included' or 'omitted'")
    if not str_list(raw.get("sources", [])) or not raw.get("sources"):
        problems.append("sources must be a non-empty list of strings (cite every fact)")
    for k in ("languages", "notes"):
        if not str_list(raw.get(k, [])):
            problems.append(f"{k} must be a list of strings")
    return iid


def _tables(raw: Mapping[str, Any], key: str, what: str, problems: Problems) -> list[Any]:
    """``raw[key]`` as a list (``[]`` when absent); anything else is a problem."""
    value = raw.get(key)
    if value is None:
        return []
    if not isinstance(value, list):
        problems.append(f"{what} must be a list of tables, got {value!r}")
        return []
    return value


# --------------------------------------------------------------------------- scale


def _anchors(raw: list[Any], lo: float, hi: float, problems: Problems) -> list[Anchor]:
    anchors = []
    seen_labels: dict[str, float] = {}
    for a in raw:
        v = a.get("value") if isinstance(a, dict) else None
        if not num(v) or not lo <= v <= hi:
            problems.append(f"[scale] anchor value {v!r} is not a number within {lo}-{hi}")
            continue
        aliases = a.get("aliases", [])
        if not str_list(aliases):
            problems.append(f"[scale] anchor {v}: aliases must be a list of strings")
            aliases = []
        anchor = Anchor(float(v), str(a.get("en", "")), str(a.get("el", "")), tuple(aliases))
        for label in anchor.labels:
            norm = normalize_label(label)
            if norm in seen_labels and seen_labels[norm] != v:
                problems.append(f"[scale] label {label!r} is used for two points")
            seen_labels[norm] = float(v)
        anchors.append(anchor)
    if len({a.value for a in anchors}) != len(anchors):
        problems.append("[scale] two anchors have the same value")
    return anchors


def _scale(raw: Mapping[str, Any], problems: Problems) -> Scale:
    """The ``[scale]`` table (not needed when no item is a scale item: demographics)."""
    sraw = raw.get("scale")
    if sraw is None and all(it.get("type", "likert") != "likert"
                            for it in raw.get("items", []) if isinstance(it, dict)):
        return Scale(1, 5)
    if not isinstance(sraw, dict):
        problems.append("[scale] is missing")
        return Scale(1, 5)
    _unknown_keys(sraw, _SCALE_KEYS, "unknown key {key} in [scale]", problems)
    lo_raw, hi_raw = sraw.get("min"), sraw.get("max")
    lo, hi = 1.0, 5.0
    if num(lo_raw) and num(hi_raw) and lo_raw < hi_raw:
        lo, hi = float(lo_raw), float(hi_raw)
    else:
        problems.append(f"[scale] needs numbers min < max, got min={lo_raw!r}, max={hi_raw!r}")
    anchors = _anchors(_tables(sraw, "anchors", "[scale] anchors", problems), lo, hi, problems)
    codings = sraw.get("codings", {})
    if not isinstance(codings, dict) or any(v not in ("as_is", "reverse")
                                            for v in codings.values()):
        problems.append("[scale.codings] values must be 'as_is' or 'reverse'")
        codings = {}
    require = bool(sraw.get("require_coding", False))
    if require and not codings:
        problems.append("[scale] require_coding = true needs [scale.codings]")
    return Scale(float(lo), float(hi), tuple(anchors), dict(codings), require)


# --------------------------------------------------------------------------- scoring rule


@dataclass(frozen=True)
class _Rule:
    method: ScoringMethod = "mean"
    min_answered: float = 1.0
    max_missing: int | None = None
    max_identical: int | None = None


def _scoring(raw: Mapping[str, Any], problems: Problems) -> _Rule:
    """The ``[scoring]`` table: method, minimum answered, screening limits."""
    scoring = raw.get("scoring", {})
    if not isinstance(scoring, dict):
        problems.append("[scoring] must be a table")
        scoring = {}
    _unknown_keys(scoring, _SCORING_KEYS, "unknown key {key} in [scoring]", problems)
    method = scoring.get("method", "mean")
    if method not in ("mean", "sum"):
        problems.append(f"[scoring] method must be 'mean' or 'sum', got {method!r}")
        method = "mean"
    min_answered = scoring.get("min_answered", 1.0)
    if not num(min_answered) or min_answered <= 0:
        problems.append(f"[scoring] min_answered must be a positive fraction (<= 1) or count, "
                        f"got {min_answered!r}")
        min_answered = 1.0
    limits: dict[str, int | None] = {}
    for k in ("max_missing", "max_identical"):
        v = scoring.get(k)
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
            problems.append(f"[scoring] {k} must be a whole number >= 0, got {v!r}")
            v = None
        limits[k] = v
    return _Rule(method, float(min_answered), limits["max_missing"], limits["max_identical"])


# --------------------------------------------------------------------------- items


@dataclass
class _Seen:
    """What the items before this one used (ids, numbers, texts must be unique)."""

    ids: set[str] = field(default_factory=set)
    numbers: set[int] = field(default_factory=set)
    texts: dict[str, str] = field(default_factory=dict)


def _texts(it: Mapping[str, Any], item_id: str, where: str, seen: _Seen, problems: Problems
           ) -> tuple[dict[str, str], list[str]]:
    """The item's texts and aliases, none of them another item's."""
    texts = {lang: str(it[lang]) for lang in ("en", "el") if it.get(lang)}
    aliases = it.get("aliases", [])
    if not str_list(aliases):
        problems.append(f"{where}: aliases must be a list of strings")
        aliases = []
    for t in (*texts.values(), *aliases):
        norm = normalize_text(t)
        if norm in seen.texts and seen.texts[norm] != item_id:
            problems.append(f"{where}: text {t!r} is also the text of item "
                            f"{seen.texts[norm]!r}; columns could not be told apart")
        seen.texts[norm] = item_id
    return texts, aliases


def _attention(it: Mapping[str, Any], key: int, where: str, problems: Problems
               ) -> tuple[float, ...] | None:
    if "attention_check" not in it:
        return None
    ac = it["attention_check"]
    correct = ac.get("correct") if isinstance(ac, dict) else None
    if not (isinstance(correct, list) and correct and all(num(c) for c in correct)):
        problems.append(f"{where}: attention_check needs correct = [answers]")
        return None
    if key != 0:
        problems.append(f"{where}: an attention check must have key = 0")
    return tuple(float(c) for c in correct)


def _categories(it: Mapping[str, Any], typ: str, where: str, problems: Problems
                ) -> tuple[Category, ...]:
    cats = []
    for c in _tables(it, "categories", f"{where}: categories", problems):
        if not isinstance(c, dict) or not isinstance(c.get("code"), str):
            problems.append(f"{where}: every category needs a code")
            continue
        cats.append(Category(c["code"], str(c.get("en", "")), str(c.get("el", "")),
                             tuple(c.get("aliases", []))))
    if cats and typ != "categorical":
        problems.append(f"{where}: categories are only for type = 'categorical'")
    return tuple(cats)


def _range(it: Mapping[str, Any], where: str, problems: Problems) -> tuple[float, float] | None:
    rng = it.get("range")
    if rng is None:
        return None
    if not (isinstance(rng, list) and len(rng) == 2 and all(num(v) for v in rng)
            and rng[0] < rng[1]):
        problems.append(f"{where}: range must be [low, high]")
        return None
    return float(rng[0]), float(rng[1])


def _item(it: Any, n: int, seen: _Seen, problems: Problems) -> Item | None:
    """Entry ``n`` (1-based) of ``[[items]]``."""
    if not isinstance(it, dict):
        problems.append(f"items entry {n} is not a table")
        return None
    item_id = it.get("id")
    where = f"item {item_id!r}"
    if not isinstance(item_id, str) or not item_id:
        problems.append(f"items entry {n} has no id")
        return None
    _unknown_keys(it, _ITEM_KEYS, where + ": unknown key {key}", problems)
    if item_id in seen.ids:
        problems.append(f"{where} is defined twice")
    seen.ids.add(item_id)
    number = it.get("number", n)
    if not isinstance(number, int) or number in seen.numbers:
        problems.append(f"{where}: number {number!r} is not a unique whole number")
    seen.numbers.add(number if isinstance(number, int) else -n)
    key = it.get("key")
    if key not in (-1, 0, 1) or isinstance(key, bool):
        problems.append(f"{where}: key must be 1, -1 or 0, got {key!r}")
        key = 0
    typ: ItemType = it.get("type", "likert")
    if typ not in _ITEM_TYPES:
        problems.append(f"{where}: type must be one of {list(_ITEM_TYPES)}, got {typ!r}")
        typ = "likert"
    texts, aliases = _texts(it, item_id, where, seen, problems)
    return Item(
        id=item_id, number=number if isinstance(number, int) else n, key=int(key), type=typ,
        texts=texts, aliases=tuple(aliases), attention_correct=_attention(it, key, where,
                                                                          problems),
        categories=_categories(it, typ, where, problems), range=_range(it, where, problems),
        note=str(it.get("note", "")),
    )


def _items(raw: Mapping[str, Any], problems: Problems) -> list[Item]:
    seen = _Seen()
    items = [_item(it, n, seen, problems)
             for n, it in enumerate(_tables(raw, "items", "items", problems), start=1)]
    out = [it for it in items if it is not None]
    if not out:
        problems.append("the instrument has no [[items]]")
    return out


# --------------------------------------------------------------------------- published values


def published(raw: Any, where: str, problems: Problems) -> tuple[Published, ...]:
    """A ``published`` list of tables (alpha, omega, alpha_range, source, verified)."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        problems.append(f"{where}: published must be a list of tables")
        return ()
    out = []
    for entry in raw:
        if not isinstance(entry, dict):
            problems.append(f"{where}: published entries must be tables")
            continue
        _unknown_keys(entry, _PUBLISHED_KEYS, where + ": unknown key {key} in published",
                      problems)
        out.append(_published_entry(entry, where, problems))
    return tuple(out)


def _published_entry(entry: Mapping[str, Any], where: str, problems: Problems) -> Published:
    alpha, omega, rng = entry.get("alpha"), entry.get("omega"), entry.get("alpha_range")
    for name, v in (("alpha", alpha), ("omega", omega)):
        if v is not None and not (num(v) and 0 <= v <= 1):
            problems.append(f"{where}: published {name} must be between 0 and 1, got {v!r}")
    if rng is not None and not (isinstance(rng, list) and len(rng) == 2
                                and all(num(v) and 0 <= float(v) <= 1 for v in rng)):
        problems.append(f"{where}: alpha_range must be [low, high], got {rng!r}")
        rng = None
    if not isinstance(entry.get("source", ""), str) or not entry.get("source"):
        problems.append(f"{where}: every published value needs a source")
    return Published(
        alpha=float(alpha) if num(alpha) else None,
        omega=float(omega) if num(omega) else None,
        alpha_range=(float(rng[0]), float(rng[1])) if rng else None,
        source=str(entry.get("source", "")), verified=bool(entry.get("verified", False)),
        note=str(entry.get("note", "")),
    )


# --------------------------------------------------------------------------- subscales


def _members(s: Mapping[str, Any], where: str, by_id: Mapping[str, Item], problems: Problems
             ) -> list[str]:
    """The subscale's items: defined, scored, scale items, each once."""
    members = s.get("items", [])
    if not str_list(members):
        problems.append(f"{where}: items must be a list of item ids")
        return []
    for m in members:
        if m not in by_id:
            problems.append(f"{where} lists item {m!r}, which is not defined")
        elif by_id[m].key == 0:
            problems.append(f"{where} lists item {m!r}, whose key is 0 (not scored)")
        elif by_id[m].type != "likert":
            problems.append(f"{where} lists item {m!r}, which is not a scale item")
    if len(set(members)) != len(members):
        problems.append(f"{where} lists an item twice")
    return members


def _transform(s: Mapping[str, Any], where: str, problems: Problems
               ) -> tuple[float, float] | None:
    tr = s.get("transform")
    if tr is None:
        return None
    if isinstance(tr, dict) and set(tr) <= {"offset", "multiplier"} and all(
            num(v) for v in tr.values()):
        return float(tr.get("offset", 0.0)), float(tr.get("multiplier", 1.0))
    problems.append(f"{where}: transform must be {{ offset = x, multiplier = y }}")
    return None


def _rule_overrides(s: Mapping[str, Any], where: str, problems: Problems
                    ) -> tuple[ScoringMethod | None, float | None]:
    method = s.get("method")
    if method is not None and method not in ("mean", "sum"):
        problems.append(f"{where}: method must be 'mean' or 'sum'")
        method = None
    ma = s.get("min_answered")
    if ma is not None and (not num(ma) or ma <= 0):
        problems.append(f"{where}: min_answered must be positive")
        ma = None
    return method, float(ma) if ma is not None else None


def _subscale(s: Any, n: int, sub_ids: set[str], by_id: Mapping[str, Item],
              problems: Problems) -> Subscale | None:
    """Entry ``n`` (1-based) of ``[[subscales]]``."""
    if not isinstance(s, dict) or not isinstance(s.get("id"), str):
        problems.append(f"subscales entry {n} has no id")
        return None
    sid = s["id"]
    where = f"subscale {sid!r}"
    _unknown_keys(s, _SUBSCALE_KEYS, where + ": unknown key {key}", problems)
    if sid in sub_ids:
        problems.append(f"{where} is defined twice")
    sub_ids.add(sid)
    terms = s.get("terms", {})
    reverse_of = s.get("reverse_of", "")
    if sum(bool(x) for x in (s.get("items", []), terms, reverse_of)) != 1:
        problems.append(f"{where}: give exactly one of items, terms or reverse_of")
    members = _members(s, where, by_id, problems)
    if not isinstance(terms, dict) or not all(num(w) for w in terms.values()):
        problems.append(f"{where}: terms must map subscale ids to numbers")
        terms = {}
    method, min_answered = _rule_overrides(s, where, problems)
    return Subscale(
        id=sid, name=str(s.get("name", sid)), el=str(s.get("el", "")), items=tuple(members),
        kind=str(s.get("kind", "")), reverse_of=str(reverse_of),
        terms={k: float(v) for k, v in terms.items()}, optional=bool(s.get("optional", False)),
        nonstandard=bool(s.get("nonstandard", False)), transform=_transform(s, where, problems),
        method=method, min_answered=min_answered,
        published=published(s.get("published"), where, problems), note=str(s.get("note", "")),
    )


def _derived_sources(subscales: list[Subscale], problems: Problems) -> None:
    """Terms and ``reverse_of`` must name item-based subscales."""
    item_based = {s.id for s in subscales if s.items}
    for s in subscales:
        for t in s.terms:
            if t not in item_based:
                problems.append(f"subscale {s.id!r}: term {t!r} is not an item-based subscale")
        if s.reverse_of and s.reverse_of not in item_based:
            problems.append(f"subscale {s.id!r}: reverse_of {s.reverse_of!r} is not an "
                            "item-based subscale")


def _instrument_published(raw: Mapping[str, Any], subscales: list[Subscale], sub_ids: set[str],
                          problems: Problems) -> list[Subscale]:
    """``[[published]]`` entries naming several subscales, added to each of them."""
    for entry in _tables(raw, "published", "[[published]]", problems):
        targets = entry.get("subscales", []) if isinstance(entry, dict) else []
        pubs = published([entry], "[[published]]", problems)
        for t in targets:
            if t not in sub_ids:
                problems.append(f"[[published]] names subscale {t!r}, which is not defined")
        subscales = [replace(s, published=s.published + pubs) if s.id in targets else s
                     for s in subscales]
    return subscales


def _subscales(raw: Mapping[str, Any], items: list[Item], problems: Problems
               ) -> list[Subscale]:
    by_id = {it.id: it for it in items}
    sub_ids: set[str] = set()
    subs = [_subscale(s, n, sub_ids, by_id, problems)
            for n, s in enumerate(_tables(raw, "subscales", "subscales", problems), start=1)]
    subscales = [s for s in subs if s is not None]
    _derived_sources(subscales, problems)
    return _instrument_published(raw, subscales, sub_ids, problems)


def _attention_answers(items: list[Item], scale: Scale, problems: Problems) -> None:
    for it in items:
        for c in it.attention_correct or ():
            if not scale.min <= c <= scale.max:
                problems.append(f"item {it.id!r}: attention answer {c:g} is outside the scale")


# --------------------------------------------------------------------------- the instrument


def build_instrument(raw: dict[str, Any], path: Path, problems: Problems) -> Instrument | None:
    """The instrument of a file's table, or ``None`` with every problem in ``problems``."""
    iid = _identity(raw, path, problems)
    scale = _scale(raw, problems)
    rule = _scoring(raw, problems)
    items = _items(raw, problems)
    subscales = _subscales(raw, items, problems)
    _attention_answers(items, scale, problems)
    if problems:
        return None
    return Instrument(
        id=iid, title=str(raw.get("title", "")), citation=str(raw.get("citation", "")),
        license=str(raw.get("license", "")), item_text=str(raw.get("item_text", "")),
        languages=tuple(raw.get("languages", ())), sources=tuple(raw.get("sources", ())),
        notes=tuple(raw.get("notes", ())), scale=scale, method=rule.method,
        min_answered=rule.min_answered, max_missing=rule.max_missing,
        max_identical=rule.max_identical, items=tuple(items), subscales=tuple(subscales),
        path=path,
    )
