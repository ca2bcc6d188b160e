"""The options of a report kind: one frozen dataclass per section, checked when the kind is read.

A key of ``[options]`` in ``report.toml`` is either a report-wide option (:class:`ReportOptions`)
or a default for every section that has an option of that name; a key of a ``[[sections]]``
entry must be an option of that section. An unknown key, or a value of the wrong type, is an
error that names the kind file, the section and the key (:func:`section_options` and
:func:`report_options` raise :class:`OptionError`; :mod:`hrcstats.report.kinds` turns it into
a :class:`~hrcstats.report.kinds.KindError`).

Every field's docstring is what ``reports/README.md`` documents for it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, Union, get_args, get_origin

from hrcstats.measures import DistanceNormalization

__all__ = [
    "SECTION_OPTIONS",
    "AgentsOptions",
    "AttitudesOptions",
    "CollaborationOptions",
    "ComparisonOptions",
    "DataNotesOptions",
    "DistanceOptions",
    "HeatmapsOptions",
    "InteractionTimeOptions",
    "JudgementOfControlOptions",
    "LearningCurvesOptions",
    "MannWhitneyOptions",
    "MixedModelOptions",
    "NormalityOptions",
    "OptionError",
    "OverviewOptions",
    "ParticipantsOptions",
    "PersonalityOptions",
    "ReportOptions",
    "RobustAnovaOptions",
    "SdKind",
    "known_option_names",
    "report_options",
    "section_options",
]

SdKind = Literal["sample", "population"]
"""``"sample"`` (divisor n - 1) or ``"population"`` (divisor n, as the thesis printed it)."""


class OptionError(ValueError):
    """An option of a report kind is unknown or has a value of the wrong type."""


@dataclass(frozen=True, slots=True)
class ReportOptions:
    """Report-wide options (``[options]`` of ``report.toml``)."""

    distance_normalization: DistanceNormalization | None = None
    """How a game's travelled distance is normalised; None: the study's own
    (``[design] normalize_distance_by``)."""


@dataclass(frozen=True, slots=True)
class _Dispersion:
    sd: SdKind = "sample"
    """Which standard deviation the tables print."""

    @property
    def ddof(self) -> int:
        return 0 if self.sd == "population" else 1


@dataclass(frozen=True, slots=True)
class _RobustTest:
    tr: float = 0.2
    """Trimming proportion of the robust mixed ANOVA."""
    nboot: int = 500
    """Bootstrap resamples of the tests run when the robust ANOVA is singular."""
    seed: int = 2024
    """Seed of those bootstrap tests."""


@dataclass(frozen=True, slots=True)
class OverviewOptions:
    """``overview``: no options."""


@dataclass(frozen=True, slots=True)
class ParticipantsOptions:
    """``participants``."""

    demographics_items: tuple[str, ...] = ()
    """Item ids of the demographics table, in order (default: every answered item)."""


@dataclass(frozen=True, slots=True)
class _Questionnaire(_Dispersion):
    reliability: bool = True
    """Show the reliability of each subscale (from the scoring)."""


@dataclass(frozen=True, slots=True)
class PersonalityOptions(_Questionnaire):
    """``personality``: Big Five (IPIP-50) and PVQ-21 profiles."""

    ipip50_subscales: tuple[str, ...] = ()
    """IPIP-50 subscales to show (default: every scored one)."""
    pvq21_subscales: tuple[str, ...] = ()
    """PVQ-21 scores to show (default: every scored one)."""
    per_group_figures: bool = False
    """One profile figure per group (the layout of the thesis's Figures 6.1-6.4); false (the
    default): one per instrument with the groups side by side, every participant shown."""


@dataclass(frozen=True, slots=True)
class AttitudesOptions(_Questionnaire):
    """``attitudes``: the GAAIS subscales."""

    gaais_subscales: tuple[str, ...] = ()
    """GAAIS subscales to show (default: every scored one)."""


@dataclass(frozen=True, slots=True)
class CollaborationOptions(_Questionnaire):
    """``collaboration``: the subscales of the questionnaire after the game."""

    instrument: str = "hrc_questionnaire2"
    """The instrument id."""
    subscales: tuple[str, ...] = ()
    """Subscales to show (default: every scored one)."""


@dataclass(frozen=True, slots=True)
class InteractionTimeOptions:
    """``interaction_time``: no options (the table shows both SDs)."""


@dataclass(frozen=True, slots=True)
class LearningCurvesOptions(_Dispersion):
    """``learning_curves``."""

    individual: bool = True
    """Draw the per-participant curves too (thesis Figure 6.13)."""
    individual_dvs: tuple[str, ...] = ("mean_score", "wins")
    """Block measures of the per-participant curves."""


@dataclass(frozen=True, slots=True)
class DistanceOptions(_Dispersion):
    """``distance``."""


@dataclass(frozen=True, slots=True)
class HeatmapsOptions:
    """``heatmaps``."""

    blocks: tuple[str | int, ...] = ("first", "middle", "last")
    """Blocks to show: ``"first"`` (or ``"baseline"``), ``"middle"``, ``"last"`` or numbers."""
    participants: Mapping[str, str] = dataclasses.field(
        default_factory=lambda: types.MappingProxyType({}))
    """``{group: participant id}`` shown per group (default: the group's median scorer in the
    last block)."""
    pooled: bool = True
    """Add one pooled heatmap per group."""
    cell_m: float = 0.01
    """Cell size in metres (the grid covers the study's ``[design] workspace``; the goal ringed
    on the heatmaps is its ``[design] goal``)."""


@dataclass(frozen=True, slots=True)
class AgentsOptions(_Dispersion):
    """``agents``: what the agents did, from the step logs."""

    phase: Literal["test", "train"] = "test"
    """The games whose steps are described: ``"test"`` (the blocks of the learning curves) or
    ``"train"`` (what the agents learnt from)."""
    wall_margin_mm: float = 5.0
    """Distance from a wall of the agent's axis within which a step counts as at the wall."""


@dataclass(frozen=True, slots=True)
class NormalityOptions:
    """``normality``: no options."""


@dataclass(frozen=True, slots=True)
class MannWhitneyOptions:
    """``mann_whitney``."""

    group_order: tuple[str, ...] = ()
    """The two groups in the order of the tests: U is the first group's. Default: the study's
    groups with the design's first group last. A group the study does not have is an error."""


@dataclass(frozen=True, slots=True)
class RobustAnovaOptions(_RobustTest):
    """``robust_anova``."""


@dataclass(frozen=True, slots=True)
class MixedModelOptions:
    """``mixed_model``: no options."""


@dataclass(frozen=True, slots=True)
class JudgementOfControlOptions(_RobustTest):
    """``judgement_of_control``."""

    instrument: str = "joc"
    """The instrument id of the ratings after each block."""


@dataclass(frozen=True, slots=True)
class ComparisonOptions(_RobustTest):
    """``comparison``."""

    group_order: tuple[str, ...] = ()
    """As the option of ``mann_whitney``; it may name the groups of either study, and a study
    without both of them compares its own groups."""


@dataclass(frozen=True, slots=True)
class DataNotesOptions:
    """``data_notes``."""

    max_notes: int = 200
    """How many notes the page lists (all are in ``tables/data_notes.csv``)."""


SECTION_OPTIONS: dict[str, type] = {
    "overview": OverviewOptions,
    "participants": ParticipantsOptions,
    "personality": PersonalityOptions,
    "attitudes": AttitudesOptions,
    "interaction_time": InteractionTimeOptions,
    "learning_curves": LearningCurvesOptions,
    "distance": DistanceOptions,
    "heatmaps": HeatmapsOptions,
    "agents": AgentsOptions,
    "normality": NormalityOptions,
    "mann_whitney": MannWhitneyOptions,
    "robust_anova": RobustAnovaOptions,
    "mixed_model": MixedModelOptions,
    "judgement_of_control": JudgementOfControlOptions,
    "collaboration": CollaborationOptions,
    "comparison": ComparisonOptions,
    "data_notes": DataNotesOptions,
}
"""Section id -> its options class, in the order ``reports/README.md`` lists the sections."""


def _fields(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def known_option_names() -> frozenset[str]:
    """Every key ``[options]`` may hold: the report-wide ones and every section's."""
    names = set(_fields(ReportOptions))
    for cls in SECTION_OPTIONS.values():
        names |= set(_fields(cls))
    return frozenset(names)


def _describe(hint: Any) -> str:
    origin = get_origin(hint)
    if origin is Literal:
        return " or ".join(repr(a) for a in get_args(hint))
    if origin in (Union, types.UnionType):
        return " or ".join(_describe(a) for a in get_args(hint))
    if hint is type(None):
        return "absent"
    if origin is tuple:  # every tuple option is tuple[X, ...]
        return f"a list of {_describe(get_args(hint)[0])}"
    if origin is Mapping or hint is dict:
        return "a table of text values"
    return {bool: "true or false", int: "a whole number", float: "a number",
            str: "a text"}.get(hint, str(hint))


class _Mismatch(Exception):
    pass


_RANGES: dict[str, tuple[float, bool, float, bool, str]] = {
    # key: (lowest, lowest allowed?, highest, highest allowed?, why)
    "tr": (0.0, True, 0.5, False,
           "the proportion trimmed from each end of the data; 0.5 or more trims all of it"),
    "nboot": (1, True, 100_000, True,
              "beyond 100,000 resamples the Monte Carlo error of a p value (at most 0.0016) no "
              "longer changes its three printed decimals; each resample reruns the test"),
    "seed": (0, True, 2**63 - 1, True, "numpy's random generators take non-negative seeds"),
    "max_notes": (0, True, math.inf, True, "how many notes the page lists"),
    "cell_m": (0.0, False, 1.0, True,
               "the heatmaps' cell size in metres; the game's workspace is about 0.2 m wide"),
}
"""The accepted ranges of the numeric options."""


def _range_text(low: float, low_ok: bool, high: float, high_ok: bool) -> str:
    if math.isinf(high):
        return f"{'at least' if low_ok else 'more than'} {low:g}"
    return (f"from {low:g} ({'inclusive' if low_ok else 'exclusive'}) to {high:g} "
            f"({'inclusive' if high_ok else 'exclusive'})")


def _check_value(key: str, value: Any, where: str) -> None:
    """Raise :class:`OptionError` when a well-typed ``value`` is outside what ``key`` takes."""
    if key in _RANGES:
        low, low_ok, high, high_ok, why = _RANGES[key]
        above = value > low if not low_ok else value >= low
        below = value < high if not high_ok else value <= high
        if not (above and below):
            raise OptionError(f"{where}: {key} = {value!r} must be "
                              f"{_range_text(low, low_ok, high, high_ok)} ({why})")
    if key == "group_order" and value and (len(value) != 2 or value[0] == value[1]):
        raise OptionError(f"{where}: group_order = {list(value)!r} must name two different "
                          "groups (the two compared), or be left out")


def _convert(value: Any, hint: Any) -> Any:
    """``value`` (as TOML gives it) as a value of type ``hint``; :class:`_Mismatch` if not."""
    origin = get_origin(hint)
    if origin is Literal:
        if value in get_args(hint) and isinstance(value, str):
            return value
        raise _Mismatch
    if origin in (Union, types.UnionType):
        for arg in get_args(hint):
            if arg is type(None):
                continue
            try:
                return _convert(value, arg)
            except _Mismatch:
                pass
        raise _Mismatch
    if origin is tuple:
        if not isinstance(value, list):
            raise _Mismatch
        return tuple(_convert(v, get_args(hint)[0]) for v in value)
    if origin is Mapping:
        if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
            raise _Mismatch
        return types.MappingProxyType(dict(value))
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
            return float(value)
        raise _Mismatch
    if hint is str:
        if isinstance(value, str):
            return value
        raise _Mismatch
    raise _Mismatch  # pragma: no cover - every field type is handled above


def _build(cls: type, values: Mapping[str, Any], where: str) -> Any:
    fields = _fields(cls)
    kwargs = {}
    for key, value in values.items():
        try:
            kwargs[key] = _convert(value, fields[key])
        except _Mismatch:
            raise OptionError(f"{where}: {key} = {value!r} is not {_describe(fields[key])}"
                              ) from None
        _check_value(key, kwargs[key], where)
    return cls(**kwargs)


def report_options(raw: Mapping[str, Any]) -> ReportOptions:
    """The report-wide options of ``[options]``, checked.

    Raises
    ------
    OptionError
        A key of ``[options]`` is no option of the report or of any section, or a value has the
        wrong type or is out of its range.
    """
    known = known_option_names()
    unknown = sorted(set(raw) - known)
    if unknown:
        raise OptionError(f"[options]: unknown key {unknown[0]!r}; the known keys are "
                          f"{', '.join(sorted(known))}")
    own = set(_fields(ReportOptions))
    for key in sorted(set(raw) - own):  # a section default: checked even if no section uses it
        cls = next(c for c in SECTION_OPTIONS.values() if key in _fields(c))
        _build(cls, {key: raw[key]}, "[options]")
    return _build(ReportOptions, {k: v for k, v in raw.items() if k in own}, "[options]")


def section_options(section: str, defaults: Mapping[str, Any], own: Mapping[str, Any],
                    where: str) -> Any:
    """The options of one section: its own keys on top of the matching ``[options]`` keys.

    Parameters
    ----------
    section
        The section id (a key of :data:`SECTION_OPTIONS`).
    defaults
        ``[options]`` of the kind; only the keys the section has are taken.
    own
        The section entry's option keys (without ``id``, ``title``, ``intro``, ``template``).
    where
        How the error names the entry (``"[[sections]] entry 3 (heatmaps)"``).

    Raises
    ------
    OptionError
        An own key is no option of the section, or a value has the wrong type.
    """
    cls = SECTION_OPTIONS[section]
    fields = _fields(cls)
    unknown = sorted(set(own) - set(fields))
    if unknown:
        names = ", ".join(sorted(fields)) or "none"
        raise OptionError(f"{where}: unknown option {unknown[0]!r} (the options of {section} "
                          f"are: {names}; every section also takes title, intro and template)")
    inherited = {k: v for k, v in defaults.items() if k in fields}
    try:
        _build(cls, inherited, "[options]")
    except OptionError as e:
        raise OptionError(f"{e} (as an option of {section})") from None
    return _build(cls, {**inherited, **own}, where)
