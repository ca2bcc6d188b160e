"""``score_survey``: an export through the stages of scoring.

1. read the export through its tool's dialect (:func:`hrcstats.sources.surveys.read_survey`)
   and apply the dialect's conventions (a long layout made wide, an occasion column, rows
   that are not participants);
2. match columns to items (a form's column order, an explicit mapping, item ids or texts);
3. who answered: participant codes, occasions, duplicates (:mod:`.checks`);
4. code the answers (:mod:`.coding`) into one :class:`~hrcstats.scoring.matrix.ItemMatrix`
   per instrument;
5. check each matrix (:mod:`.checks`), score it (:func:`~hrcstats.scoring.keyed.score_items`)
   and compute its reliability per occasion (:func:`~hrcstats.scoring.consistency.reliability`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from hrcstats.errors import DataError, DesignError
from hrcstats.instruments import Form, Instrument, available_forms, load_form, load_instrument
from hrcstats.scoring.checks import (
    Duplicates,
    Unit,
    check_answers,
    check_attention,
    check_duplicates,
    check_identical,
    check_missing,
    check_participant_ids,
    check_study_participants,
    screening_rule,
)
from hrcstats.scoring.coding import AnswerCoder, CodedColumn, require_coding
from hrcstats.scoring.consistency import reliability
from hrcstats.scoring.keyed import ScoreMethod, score_items
from hrcstats.scoring.matrix import USABLE, AnswerStatus, ItemMatrix
from hrcstats.scoring.problems import SurveyError, SurveyProblem, col, fmt
from hrcstats.scoring.results import SurveyScores
from hrcstats.scoring.tables import RESPONSE_COLUMNS, SCORE_COLUMNS
from hrcstats.sources.surveys import (
    ColumnMatch,
    Dialect,
    MatchedColumn,
    SurveyTable,
    detect_form,
    find_participant_column,
    get_dialect,
    match_columns,
    match_form,
    read_survey,
)

__all__ = ["score_survey"]


@dataclass
class _Log:
    """Notes and problems, in the order they are found."""

    name: str
    notes: list[str] = field(default_factory=list)
    problems: list[SurveyProblem] = field(default_factory=list)


@dataclass(frozen=True)
class _Options:
    """What to read from the table, after the form's defaults and the dialect's conventions."""

    participant_column: str | None
    occasion: str
    occasion_column: str | None
    columns: Mapping[str, str] | None
    coding: Mapping[str, str]
    optional: tuple[str, ...]


@dataclass(frozen=True)
class _Responses:
    """Who answered: per data row the participant code and whether it is scored, and the
    responses (units) chosen, with the column set each reads."""

    pid: np.ndarray
    keep: np.ndarray
    units: list[Unit]
    groups: list[list[MatchedColumn]]


# --------------------------------------------------------------------------- 1. the export


def _find_form(table: SurveyTable, form: Form | None, instruments: Sequence[object],
               log: _Log) -> Form | None:
    """The form given, else (when no instruments are given either) the shipped form whose
    item texts are the headers."""
    if instruments or form is not None:
        return form
    found, why = detect_form(table, [(f, f.loaded)
                                     for f in map(load_form, available_forms())])
    if found is None:
        raise DataError(f"{log.name}: give the instruments to score (--instrument ipip50 ...) "
                        f"or the form of the export (--form ...); {why}")
    declared = "; ".join(f"{k} = {v}" for k, v in sorted(found.coding.items()))
    log.notes.append(f"{log.name}: read as form {found.id!r}: {why}"
                     + (f"; the form declares the coding {declared}" if declared else ""))
    return found


def _instruments(refs: Sequence[str | os.PathLike[str] | Instrument], form: Form | None
                 ) -> dict[str, Instrument]:
    if not refs and form is not None:
        return dict(form.loaded)
    insts: dict[str, Instrument] = {}
    for ref in refs:
        inst = ref if isinstance(ref, Instrument) else load_instrument(ref)
        insts[inst.id] = inst
    if not insts:
        raise DesignError("give at least one instrument to score")
    return insts


def _with_form(table: SurveyTable, form: Form | None, insts: Mapping[str, Instrument],
               opts: _Options, log: _Log) -> _Options:
    """The form's defaults under the explicit options (not for a long layout, which has no
    column order)."""
    if form is None or get_dialect(table.dialect).to_wide is not None:
        return opts
    fm = match_form(table, form, form.loaded)
    log.notes.extend(fm.notes)
    return _Options(
        participant_column=(opts.participant_column or fm.participant_column
                            or form.participant_column),
        occasion=opts.occasion or form.occasion,
        occasion_column=opts.occasion_column or fm.occasion_column or (
            form.occasion_column or None),
        columns={**{h: t for h, t in fm.columns.items() if t.partition(":")[0] in insts},
                 **(opts.columns or {})},
        coding={**{k: v for k, v in form.coding.items() if k in insts}, **opts.coding},
        optional=tuple(dict.fromkeys(
            [*(o for o in form.optional if o.partition(":")[0] in insts), *opts.optional])),
    )


def _dialect_layout(table: SurveyTable, opts: _Options, log: _Log
                    ) -> tuple[SurveyTable, str | None]:
    """The dialect's layout and occasion conventions: a long table made wide, the tool's own
    occasion column (REDCap events) when none is given."""
    occasion_column = opts.occasion_column
    spec = get_dialect(table.dialect)
    if spec.to_wide is not None:
        table, long_occ = spec.to_wide(table)
        occasion_column = occasion_column or long_occ
    if occasion_column is None and spec.occasion_column and spec.occasion_column in table.data:
        occasion_column = spec.occasion_column
        log.notes.append(f"{log.name}: occasion taken from {spec.occasion_column}")
    return table, occasion_column


def _check_occasion_column(table: SurveyTable, occasion_column: str | None, log: _Log) -> None:
    if occasion_column is not None and occasion_column not in table.data.columns:
        raise DataError(f"{log.name} has no occasion column {occasion_column!r}")


def _optional_by_instrument(optional: Sequence[str], insts: Mapping[str, Instrument]
                            ) -> dict[str, list[str]]:
    by_inst: dict[str, list[str]] = {}
    for spec in optional:
        inst_id, _, sub_id = spec.partition(":")
        if not sub_id:
            owners = [i for i in insts.values() if any(s.id == spec for s in i.subscales)]
            if len(owners) != 1:
                raise DesignError(f"optional subscale {spec!r}: write it as 'instrument:subscale'")
            inst_id, sub_id = owners[0].id, spec
        if inst_id not in insts:
            raise DesignError(f"optional subscale {spec!r}: {inst_id!r} is not being scored")
        by_inst.setdefault(inst_id, []).append(sub_id)
    return by_inst


def _check_coding(coding: Mapping[str, str], insts: Mapping[str, Instrument]) -> None:
    for inst_id, c in coding.items():
        if inst_id not in insts:
            raise DesignError(f"coding given for {inst_id!r}, which is not being scored")
        if c not in insts[inst_id].scale.codings:
            raise DesignError(f"coding {c!r} of {inst_id} is not one of "
                              f"{sorted(insts[inst_id].scale.codings)}")


def _excluded_rows(table: SurveyTable, log: _Log) -> np.ndarray:
    """The rows to score: all but those the dialect says are not participants' responses."""
    keep = np.ones(len(table.data), dtype=bool)
    excluded = get_dialect(table.dialect).excluded_rows
    if excluded is None:
        return keep
    out, reason = excluded(table)
    if out.any():
        rows = [table.rows[i] for i in np.flatnonzero(out)]
        log.notes.append(f"{log.name}: left out {int(out.sum())} "
                         + reason.format(rows="rows " + ", ".join(map(str, rows))))
    return keep & ~out


# --------------------------------------------------------------------------- 2. the columns


def _match(table: SurveyTable, insts: Mapping[str, Instrument], columns: Mapping[str, str] | None,
           exclude: list[str], log: _Log) -> ColumnMatch:
    """Columns matched to items; mappings of other instruments are noted, columns that match
    several items are problems, an instrument no column matches is an error."""
    if columns:
        other = {k: v for k, v in columns.items()
                 if ":" in str(v) and str(v).split(":", 1)[0] not in insts}
        if other:
            names = ", ".join(sorted({str(v).split(":")[0] for v in other.values()}))
            log.notes.append(f"{log.name}: {len(other)} column mapping(s) name instruments not "
                             f"being scored ({names}) and are ignored")
            columns = {k: v for k, v in columns.items() if k not in other}
    match = match_columns(table, list(insts.values()), columns=columns, exclude=exclude)
    log.problems += [SurveyProblem("ambiguous_column", f"{log.name}: {text}")
                     for text in match.ambiguous]
    for inst in insts.values():
        _check_instrument_matched(inst, match, log)
    if match.unmatched:
        shown = ", ".join(col(c) for c in match.unmatched[:6])
        log.notes.append(f"{log.name}: {len(match.unmatched)} column(s) match no item of "
                         f"{', '.join(insts)} and are ignored: {shown}"
                         f"{' ...' if len(match.unmatched) > 6 else ''}")
    return match


def _check_instrument_matched(inst: Instrument, match: ColumnMatch, log: _Log) -> None:
    mine = [m for m in match.matched if m.instrument == inst.id]
    if not mine:
        hint = ("its item texts are not shipped (licence), so map the columns with columns = "
                "{ \"<header>\" = \"" + inst.id + ":<item>\" } or use item ids as headers"
                if inst.item_text == "omitted" else
                "map the columns explicitly or check that the export holds this instrument")
        if match.ambiguous:
            hint = "; ".join(match.ambiguous)
        raise DataError(f"{log.name}: no column matches any item of {inst.id}; {hint}")
    missing = [i for i in match.missing.get(inst.id, ())
               if inst.item(i).key != 0 or inst.item(i).is_attention_check]
    if missing and {m.occasion for m in mine} == {""}:
        log.problems.append(SurveyProblem(
            "unmatched_items",
            f"{log.name}: {len(missing)} item(s) of {inst.id} match no column "
            f"({', '.join(missing[:10])}{' ...' if len(missing) > 10 else ''}); "
            "they count as unanswered for everyone. Map them with columns = {...} if the "
            "export holds them under another header", instrument=inst.id))


# --------------------------------------------------------------------------- 3. who answered


def _text(values: pd.Series) -> np.ndarray:
    return values.map(lambda v: "" if v is None else str(v).strip()).to_numpy(dtype=object)


def _study_case(pid: np.ndarray, keep: np.ndarray, study: Mapping[str, str], rows: np.ndarray,
                log: _Log) -> None:
    """Codes that differ from a study participant's only in case are taken as theirs."""
    lower = {k.casefold(): k for k in study}
    for i in np.flatnonzero(keep).tolist():
        if pid[i] not in study and pid[i].casefold() in lower:
            log.notes.append(f"{log.name}: row {rows[i]}: participant code {pid[i]!r} taken as "
                             f"{lower[pid[i].casefold()]!r} (case differs from study.toml)")
            pid[i] = lower[pid[i].casefold()]


def _units(match: ColumnMatch, keep: np.ndarray, occasions: np.ndarray
           ) -> tuple[list[Unit], list[list[MatchedColumn]]]:
    """One response per row and occasion: the columns without an occasion of their own read
    the row's occasion; columns mapped ``@occasion`` add a response of that occasion."""
    plain = [m for m in match.matched if not m.occasion]
    with_occ = [m for m in match.matched if m.occasion]
    groups = ([plain] if plain else []) + [
        [m for m in with_occ if m.occasion == occ]
        for occ in dict.fromkeys(m.occasion for m in with_occ)]
    idx = np.flatnonzero(keep).tolist()
    units = []
    for g, cols in enumerate(groups):
        insts = tuple(sorted({m.instrument for m in cols}))
        units += [Unit(int(i), cols[0].occasion or str(occasions[i]), insts, g) for i in idx]
    return units, groups


def _who_answered(table: SurveyTable, match: ColumnMatch, keep: np.ndarray, pcol: str,
                  opts: _Options, occasion_column: str | None,
                  participants: Mapping[str, str] | None, duplicates: Duplicates,
                  log: _Log) -> _Responses:
    rows = np.array(table.rows)
    data = table.data
    pid = _text(data[pcol])
    occasions = (_text(data[occasion_column]) if occasion_column else
                 np.full(len(data), opts.occasion, dtype=object))
    keep, problems = check_participant_ids(pid, keep, rows, log.name, pcol)
    log.problems += problems
    if participants is not None:
        _study_case(pid, keep, {str(k): str(v) for k, v in participants.items()}, rows, log)
    units, groups = _units(match, keep, occasions)
    chosen, problems = check_duplicates(units, pid, rows, log.name, pcol, duplicates)
    log.problems += problems
    return _Responses(pid, keep, chosen, groups)


# --------------------------------------------------------------------------- 4. answer coding


def _code_columns(table: SurveyTable, match: ColumnMatch, insts: Mapping[str, Instrument],
                  coding: Mapping[str, str], keep: np.ndarray, log: _Log
                  ) -> dict[str, CodedColumn]:
    """Every matched column coded; undeclared categories, label variants and the tool's
    answer codes are noted, and bare numbers of a scale that needs a coding are an error."""
    spec = get_dialect(table.dialect)
    coded: dict[str, CodedColumn] = {}
    needs_coding: dict[str, str] = {}
    answer_codes: set[str] = set()
    variants: dict[tuple[str, str, float, str], list[int]] = {}
    for m in match.matched:
        inst = insts[m.instrument]
        item = inst.item(m.item)
        raw = table.data[m.column].to_numpy(dtype=object)
        c = CodedColumn.of(raw, AnswerCoder(inst, item, coding.get(inst.id), spec),
                           table.missing_codes)
        coded[m.column] = c
        if (c.has(AnswerStatus.NEEDS_CODING) & keep).any():
            needs_coding[inst.id] = m.column
        if (c.has(AnswerStatus.CODE) & keep).any():
            answer_codes.add(m.column)
        uncoded = sorted({str(raw[j]) for j in np.flatnonzero(
            keep & c.has(AnswerStatus.UNCODED))})
        if uncoded:
            log.notes.append(
                f"{log.name}: column {col(m.column)} ({inst.id} {item.id}): answers that are "
                f"not declared categories are kept as given: "
                f"{', '.join(repr(u) for u in uncoded[:5])}{' ...' if len(uncoded) > 5 else ''}")
        for variant, (point, variant_of) in c.variants.items():
            n_cells = int((keep & (raw == variant)).sum())
            if n_cells:
                entry = variants.setdefault((inst.id, variant, point, variant_of), [0, 0])
                entry[0] += n_cells
                entry[1] += 1
    for (inst_id, variant, point, variant_of), (n_cells, n_cols) in variants.items():
        log.notes.append(f"{log.name}: {inst_id} answer {variant!r} read as {fmt(point)}, a "
                         f"known wording variant of the label {variant_of!r} ({n_cells} "
                         f"answer(s) in {n_cols} column(s))")
    if needs_coding:
        inst_id = next(iter(needs_coding))
        raise require_coding(log.name, insts[inst_id], needs_coding[inst_id])
    if answer_codes and spec.answer_code_note:
        log.notes.append(f"{log.name}: " + spec.answer_code_note.format(n=len(answer_codes)))
    return coded


def _by_group(units: Sequence[Unit]) -> dict[int, list[Unit]]:
    out: dict[int, list[Unit]] = {}
    for u in units:
        out.setdefault(u.group, []).append(u)
    return out


def _responses_table(table: SurveyTable, who: _Responses, coded: Mapping[str, CodedColumn]
                     ) -> pd.DataFrame:
    """The tidy answers (without ``group``): the category code as the answer of a categorical
    item, the value only where it is usable."""
    rows = np.array(table.rows)
    usable = np.array(USABLE, dtype=np.uint8)
    frames = []
    for g, units in _by_group(who.units).items():
        rows_i = np.array([u.row for u in units], dtype=int)
        occ = np.array([u.occasion for u in units], dtype=object)
        for m in who.groups[g]:
            c = coded[m.column]
            raw = table.data[m.column].to_numpy(dtype=object)[rows_i]
            code = c.codes[rows_i]
            answer = np.array(["" if r is None else str(r) for r in raw], dtype=object)
            has_code = np.array([bool(x) for x in code])
            answer[has_code] = code[has_code]
            value = np.where(np.isin(c.status[rows_i], usable), c.values[rows_i], np.nan)
            frames.append(pd.DataFrame({
                "participant": who.pid[rows_i], "occasion": occ, "instrument": m.instrument,
                "item": m.item, "answer": answer, "value": value, "column": m.column,
                "row": rows[rows_i],
            }))
    if not frames:
        return pd.DataFrame(columns=[c for c in RESPONSE_COLUMNS if c != "group"])
    return pd.concat(frames, ignore_index=True)


def _matrices(table: SurveyTable, insts: Mapping[str, Instrument], who: _Responses,
              coded: Mapping[str, CodedColumn]) -> dict[str, ItemMatrix]:
    """One matrix per instrument answered: a row per (participant, occasion)."""
    rows = np.array(table.rows)
    out = {}
    groups = _by_group(who.units)
    for inst_id, inst in insts.items():
        pieces = [(units, [m for m in who.groups[g] if m.instrument == inst_id])
                  for g, units in groups.items()]
        pieces = [(units, cols) for units, cols in pieces if cols]
        if not pieces:
            continue
        index: dict[tuple[str, str], int] = {}
        for units, _ in pieces:
            for u in units:
                index.setdefault((who.pid[u.row], u.occasion), len(index))
        unit_rows = np.zeros(len(index), dtype=int)
        placed = []
        for units, cols in pieces:
            rows_i = np.array([u.row for u in units], dtype=int)
            at = np.array([index[(who.pid[u.row], u.occasion)] for u in units], dtype=int)
            unit_rows[at] = rows[rows_i]
            placed.append((at, rows_i, cols))
        keys = list(index)
        builder = ItemMatrix.empty(inst, [k[0] for k in keys], [k[1] for k in keys], unit_rows)
        for at, rows_i, cols in placed:
            for m in cols:
                c = coded[m.column]
                raw = table.data[m.column].to_numpy(dtype=object)[rows_i]
                builder.put(at, m.item, m.column, c.values[rows_i], c.status[rows_i], raw)
        out[inst_id] = builder.freeze()
    return out


# --------------------------------------------------------------------------- 5. per instrument


def _checks(m: ItemMatrix, name: str, optional: Sequence[str], exclude: bool
            ) -> tuple[list[SurveyProblem], np.ndarray]:
    """Every check of one instrument, and which responses get no scores."""
    over, n_missing = screening_rule(m)
    problems, failed = check_attention(m, name, exclude)
    problems += check_answers(m, name, over, optional)
    problems += check_missing(m, name, over, n_missing, optional)
    problems += check_identical(m, name)
    return problems, over | failed


def _scores(m: ItemMatrix, suppress: np.ndarray, method: ScoreMethod, optional: Sequence[str]
            ) -> pd.DataFrame:
    """The keyed scores of one matrix as tidy rows (without ``group``)."""
    scored = score_items(m.frame(), m.instrument, method=method, optional=optional)
    subs = [c for c in scored.columns if "__" not in c]
    sc = scored[subs].to_numpy(dtype=float, copy=True)
    sc[suppress, :] = np.nan
    n_ans = scored[[f"{s}__n_answered" for s in subs]].to_numpy()
    n_items = scored[[f"{s}__n_items" for s in subs]].to_numpy()
    ns = len(subs)
    return pd.DataFrame({
        "participant": np.repeat(list(m.participants), ns),
        "occasion": np.repeat(list(m.occasions), ns),
        "instrument": m.instrument.id,
        "subscale": np.tile(subs, m.n),
        "score": sc.reshape(-1),
        "n_items": n_items.reshape(-1).astype(int),
        "n_answered": n_ans.reshape(-1).astype(int),
    })


def _reliability(m: ItemMatrix) -> list[pd.DataFrame]:
    """The reliability of the matrix's subscales, per occasion."""
    values = m.frame()
    occs = np.array(m.occasions, dtype=object)
    return [reliability(values[occs == occ].reset_index(drop=True), m.instrument, occasion=occ)
            for occ in dict.fromkeys(m.occasions)]


def _with_groups(frame: pd.DataFrame, groups: Mapping[str, str], columns: Sequence[str]
                 ) -> pd.DataFrame:
    frame.insert(1, "group", [groups.get(str(p), "") for p in frame["participant"]])
    return frame[list(columns)]


# --------------------------------------------------------------------------- the pipeline


def score_survey(
    source: str | os.PathLike[str] | SurveyTable,
    instruments: Sequence[str | os.PathLike[str] | Instrument] = (),
    *,
    form: str | os.PathLike[str] | Form | None = None,
    dialect: str | Dialect = "auto",
    encoding: str | None = None,
    delimiter: str | None = None,
    sheet: str | None = None,
    participant_column: str | None = None,
    occasion: str = "",
    occasion_column: str | None = None,
    columns: Mapping[str, str] | None = None,
    coding: Mapping[str, str] | None = None,
    optional: Sequence[str] = (),
    method: ScoreMethod = "instrument",
    participants: Mapping[str, str] | None = None,
    duplicates: Duplicates = "last",
    exclude_failed_attention: bool = False,
    strict: bool = False,
) -> SurveyScores:
    """Read a survey export, validate it, and score its instruments.

    Parameters
    ----------
    source
        The export file (CSV, TSV, XLSX) or a :class:`~hrcstats.sources.surveys.SurveyTable`.
    instruments
        Instrument ids (``"ipip50"``), paths of instrument files, or :class:`Instrument`\\ s.
        Default: the form's instruments.
    form
        The form the export comes from: a shipped id (``"thesis-q1"``), a form file, or a
        :class:`~hrcstats.instruments.Form`. It supplies the instruments, the participant
        column, the occasion (or occasion column), the coding of bare-number scales and the
        optional subscales, and places the columns by its column order
        (:func:`~hrcstats.sources.surveys.match_form`); explicit arguments take precedence.
        When neither ``instruments`` nor ``form`` is given, the shipped form whose item texts
        are the export's headers is used (and named in ``notes``).
    dialect, encoding, delimiter, sheet
        Reader overrides (see :func:`~hrcstats.sources.surveys.read_survey`).
    participant_column
        Header (or Qualtrics label) of the participant codes; detected when omitted.
    occasion
        Occasion of every response in the file (``"pre"``, ``"post"``, a block label).
    occasion_column
        Column holding the occasion of each row (the dialect's own, such as REDCap's
        ``redcap_event_name``, is used automatically).
    columns
        Explicit ``{column: "instrument:item[@occasion]"}`` mapping (the item by id or number).
    coding
        ``{instrument: coding}`` for scales whose numeric export direction varies
        (``{"pvq21": "ess"}``: 1 = very much like me, recoded ``7 - x``).
    optional
        Optional subscales to add, as ``"instrument:subscale"`` (``"ipip50:N"``,
        ``"gaais:thesis_difference"``).
    method
        Force ``"mean"`` or ``"sum"`` (default: each instrument's own rule).
    participants
        ``{participant: group}`` of the study: participants missing from either side are
        reported, and ``group`` is filled in.
    duplicates
        A participant answering twice (same occasion): keep the ``"last"`` (default) or
        ``"first"`` response, or make it an error; always reported.
    exclude_failed_attention
        Leave the scores of an instrument empty for participants who failed its attention
        check (default: flag only).
    strict
        Raise :class:`SurveyError` when any problem is found.

    Returns
    -------
    SurveyScores

    Raises
    ------
    DataError
        The file cannot be read, a mapping names an unknown item, no column matches an
        instrument, a scale needs a coding that was not given, or neither instruments nor a
        form were given and no shipped form matches the headers.
    SurveyError
        ``strict=True`` and problems were found.
    """
    if method not in ("instrument", "mean", "sum"):
        raise DesignError(f"method must be 'instrument', 'mean' or 'sum', got {method!r}")
    if duplicates not in ("last", "first", "error"):
        raise DesignError(f"duplicates must be 'last', 'first' or 'error', got {duplicates!r}")
    form_obj = form if isinstance(form, Form) or form is None else load_form(form)
    table = source if isinstance(source, SurveyTable) else read_survey(
        source, dialect=dialect, encoding=encoding, delimiter=delimiter, sheet=sheet)
    log = _Log(table.name, list(table.notes), [
        SurveyProblem(rp.kind, rp.message, row=rp.row, column=rp.column)
        for rp in table.problems])
    # 1. the export, the instruments, the options
    form_obj = _find_form(table, form_obj, instruments, log)
    insts = _instruments(instruments, form_obj)
    opts = _with_form(table, form_obj, insts, _Options(
        participant_column, occasion, occasion_column, columns, dict(coding or {}),
        tuple(optional)), log)
    table, occ_col = _dialect_layout(table, opts, log)
    pcol = find_participant_column(table, opts.participant_column)
    _check_occasion_column(table, occ_col, log)
    by_opt = _optional_by_instrument(opts.optional, insts)
    _check_coding(opts.coding, insts)
    keep = _excluded_rows(table, log)
    # 2. the columns
    match = _match(table, insts, opts.columns, [pcol] + ([occ_col] if occ_col else []), log)
    # 3. who answered
    who = _who_answered(table, match, keep, pcol, opts, occ_col, participants, duplicates, log)
    # 4. answer coding
    coded = _code_columns(table, match, insts, opts.coding, who.keep, log)
    responses = _responses_table(table, who, coded)
    # 5. checks, keyed scores and reliability per instrument
    score_frames, rel_frames = [], []
    for inst_id, m in _matrices(table, insts, who, coded).items():
        problems, suppress = _checks(m, log.name, by_opt.get(inst_id, []),
                                     exclude_failed_attention)
        log.problems += problems
        score_frames.append(_scores(m, suppress, method, by_opt.get(inst_id, ())))
        rel_frames += _reliability(m)
    scores = (pd.concat(score_frames, ignore_index=True) if score_frames else
              pd.DataFrame({c: pd.Series(dtype=object) for c in SCORE_COLUMNS if c != "group"}))
    groups: dict[str, str] = {}
    if participants is not None:
        groups = {str(k): str(v) for k, v in participants.items()}
        log.problems += check_study_participants(who.pid, who.keep, np.array(table.rows),
                                                 groups, log.name, pcol)
    problems = sorted(log.problems, key=lambda pr: (pr.row is None, pr.row or 0))
    result = SurveyScores(
        source=table.path, dialect=table.dialect, encoding=table.encoding, instruments=insts,
        responses=_with_groups(responses, groups, RESPONSE_COLUMNS),
        scores=_with_groups(scores, groups, SCORE_COLUMNS),
        reliability=pd.concat(rel_frames, ignore_index=True) if rel_frames else pd.DataFrame(),
        problems=tuple(problems), notes=tuple(log.notes),
    )
    if strict and problems:
        raise SurveyError(log.name, problems)
    return result
