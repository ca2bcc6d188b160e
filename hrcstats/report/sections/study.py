"""Sections about the study itself: ``overview``, ``participants`` and ``data_notes``."""

from __future__ import annotations

from typing import Any

import pandas as pd
from markupsafe import Markup

from hrcstats.report.formatting import fmt_num, fmt_range
from hrcstats.report.inputs import ReportRun, StudyInputs
from hrcstats.report.options import DataNotesOptions, OverviewOptions, ParticipantsOptions
from hrcstats.report.views import Section, TableView, html, integer, text
from hrcstats.study import collapse_notes

__all__ = ["data_notes", "overview", "participants"]


def overview(run: ReportRun, opts: OverviewOptions, title: str) -> Section:
    """The study: teams, reference runs, blocks, the game's conventions."""
    inp = run.inputs
    study, design = inp.study, inp.design
    counts = ", ".join(f"{g}: {sum(p.group == g for p in study.participants)}" for g in inp.groups)
    labels = ", ".join(inp.label(b) for b in sorted(inp.block_labels))
    refs = []
    for team in study.references:
        try:
            where = str(team.source.relative_to(study.root))
        except ValueError:
            where = team.source.name
        refs.append(Markup("{} (run <code>{}</code>)").format(team.label or team.id, str(where)))
    rows = [
        (text("Participants"), text(f"{len(study.participants)} ({counts})")),
        (text("Reference teams"), html(Markup("; ").join(refs)) if refs else text("none")),
        (text("Test blocks"), text(f"{len(inp.block_labels)} ({labels}), "
                                   f"{design.games_per_block} games each")),
        (text("Game"), text(f"at most {fmt_num(design.max_game_s, 0)} s "
                            f"({design.max_steps} agent steps of {fmt_num(design.step_s, 1)} s); "
                            f"score = reward sum + {design.max_steps}, 0 for a lost game")),
        (text("Normalised distance"), text(inp.normalization_text)),
        (text("Step rows (agent decisions)"),
         text(f"{len(study.steps):,} of the participants"
              + (f", {len(study.reference_steps):,} of the reference teams"
                 if study.references else "")
              + "; a game's closing all-zero log row is not counted")),
        (text("Data notes"), text(f"{len(study.notes)} (listed at the end)" if study.notes
                                  else "none")),
    ]
    table = TableView("table-overview", "The study", ("Item", "Value"), tuple(rows))
    return Section("overview", title or "Study", tables=(table,))


def participants(run: ReportRun, opts: ParticipantsOptions, title: str) -> Section:
    """Teams and the games they played; the demographics table (thesis Table 6.1)."""
    inp = run.inputs
    study = inp.study
    games = study.all_games()
    rows, raw = [], []
    teams = [(g, [p for p in study.participants if p.group == g]) for g in inp.groups]
    teams += [(f"{t.id} (reference)", [t]) for t in study.references]
    for label, members in teams:
        ids = [p.id for p in members]
        g = games[games["participant"].isin(ids)]
        n_test = int((g["phase"] == "test").sum())
        n_train = int((g["phase"] == "train").sum())
        with_steps = sum(bool(study.step_data.get(i)) for i in ids)
        rows.append((text(label), integer(len(ids)), text(", ".join(ids)), integer(n_test),
                     integer(n_train), text(f"{with_steps} of {len(ids)}")))
        raw.append({"team": label, "n": len(ids), "participants": " ".join(ids),
                    "test_games": n_test, "train_games": n_train, "with_step_data": with_steps})
    table = TableView(
        "table-participants-teams", "Teams and the games they played",
        ("Group", Markup("<i>n</i>"), "Participants", "Test games", "Training games",
         "With step data"),
        tuple(rows), csv="tables/participants.csv",
    )
    tables = [table]
    csv = {"participants": pd.DataFrame(raw)}
    remarks: list[Any] = []
    demo = _demographics(inp, opts.demographics_items)
    if demo is None:
        remarks.append("Demographics (gender, age, handedness, gaming experience, devices): "
                       "no demographics questionnaire in this study.")
    else:
        view, frame = demo
        tables.append(view)
        csv["demographics"] = frame
    return Section("participants", title or "Participants", tables=tuple(tables),
                   remarks=tuple(remarks), csv_tables=csv)


def _pretty(name: str) -> str:
    return str(name).replace("_", " ").strip().capitalize()


def _demographics(inp: StudyInputs, items: tuple[str, ...]
                  ) -> tuple[TableView, pd.DataFrame] | None:
    r = inp.study.responses
    r = r[(r["instrument"] == "demographics") & r["participant"].isin(inp.participant_ids)]
    if r.empty:
        return None
    inst = inp.instruments.get("demographics")
    defs = {it.id: it for it in inst.items} if inst is not None else {}
    order = list(items) or list(dict.fromkeys(r["item"]))
    rows, raw = [], []
    for item in order:
        part = r[r["item"] == item]
        if part.empty:
            continue
        values = part["answer"].dropna().astype(str)
        values = values[values.str.strip() != ""]
        definition = defs.get(item)
        label = definition.texts.get("en") if definition else None
        categories = {c.code: c.en for c in definition.categories} if definition else {}
        numeric = pd.to_numeric(values, errors="coerce")
        if len(values) and numeric.notna().all() and not categories:
            unit = " years" if item == "dem_age" else ""
            sd = f" \u00b1 {fmt_num(numeric.std(ddof=1), 1)}" if len(numeric) > 1 else ""
            summary = (f"M = {fmt_num(numeric.mean(), 1)}{sd}{unit} "
                       f"(range {fmt_range(numeric.min(), numeric.max())})")
        else:
            counts = values.replace(categories).value_counts()
            counts = counts.sort_index().sort_values(ascending=False, kind="stable")
            summary = ", ".join(f"{n} {k}" for k, n in counts.items())
        rows.append((text(label or _pretty(item)), text(summary), integer(len(values))))
        raw.append({"item": item, "characteristic": label or item, "summary": summary,
                    "n": len(values)})
    if not rows:
        return None
    view = TableView("table-participants-demographics",
                     "Characteristics of the participants (thesis Table 6.1)",
                     ("Characteristic", "Details", Markup("<i>n</i>")), tuple(rows),
                     csv="tables/demographics.csv")
    return view, pd.DataFrame(raw)


def data_notes(run: ReportRun, opts: DataNotesOptions, title: str) -> Section:
    """What was found while reading the logs (not errors)."""
    sid = "data_notes"
    title = title or "Data notes"
    study = run.inputs.study
    notes = study.notes
    if not notes:
        return Section(sid, title, note="Nothing unusual was found while reading the logs.")
    limit = opts.max_notes
    lines = collapse_notes(notes, [t.id for t in (*study.participants, *study.references)])
    shown = lines[:limit]
    rows = tuple((integer(i), text(n)) for i, n in enumerate(shown, start=1))
    remarks: tuple[str, ...] = ()
    if len(lines) < len(notes):
        remarks += (f"Notes that say the same of several participants are shown as one line; "
                    f"all {len(notes)} are in tables/data_notes.csv.",)
    if len(lines) > limit:
        remarks += (f"{len(lines) - limit} more lines are in tables/data_notes.csv.",)
    table = TableView("table-data-notes", "What was found while reading the logs (not errors)",
                      ("#", "Note"), rows, csv="tables/data_notes.csv")
    return Section(sid, title, tables=(table,), remarks=remarks,
                   csv_tables={"data_notes": pd.DataFrame({"note": list(notes)})})
