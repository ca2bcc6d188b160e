"""Questionnaire answers of simulated participants, written as the survey exports of a real study.

Answers come from each participant's latent traits (:data:`simstudy.humans.TRAITS`, standard
normal) and from the performance they experienced; items, keys, subscales and answer labels are
read from the instrument files of :mod:`hrcstats.instruments`, so the answers are keyed exactly as
``hrcstats`` scores them. Every export is written as the original study's form exports it: the
header row is the form's (:meth:`hrcstats.instruments.Form.header_row` of the shipped forms
``thesis-q1``, ``thesis-joc`` and ``thesis-q2``), and the ``[[surveys]]`` entries name the form
instead of mapping columns, so a simulated study is read through the same path as a real export:

* Questionnaire 1, before the game (``surveys/questionnaire1.xlsx``): the Google Sheets download
  of the study's Google Form, sheet "Απαντήσεις φόρμας 1", in Greek as administered: the
  timestamp, the participant code (``Κωδικός Συμμετέχοντα `` with its trailing space), the
  demographics and gaming questions, the IPIP-50 as a grid under an empty title (`` [text]``,
  answered with the Greek labels ``1 - Καθόλου`` ... ``5 -Πολύ``; factor scores follow Big Five
  traits), the PVQ-21 under its Greek portraits as bare numbers 1-6 in Schwartz coding (6 = "very
  much like me", the coding the form declares), the three AI-knowledge questions, and the GAAIS
  as a grid (``text [A:]``, the row label being a Greek capital alpha; answered with labels, the
  attention check at form position 13 answered "strongly agree" by nearly everyone).
* Judgement of control after every test block (``surveys/joc.csv``): a Google Forms CSV with one
  response per participant and block (the block label in the ``Block`` column), 1-9, rising
  with practice and with the block's mean score.
* Questionnaire 2 at the end (``surveys/questionnaire2.csv``): a Google Forms CSV download with
  the thesis's wording of the items (the Greek wording of the real form is not public) answered
  with the Greek anchor labels, driven by the last blocks' performance, agreeableness and
  attitude to AI, plus its three unscored extras (a 1-5 rating of the last tests; who made the
  result; empty comments).

The answers to the AI-knowledge questions are drawn from their own random stream, so adding them
left every other answer (and every score) as it was. The workbook is written
byte-deterministically: fixed document times and zip entry times, so the same seed still gives a
byte-identical study folder.
"""

from __future__ import annotations

import csv
import io
import re
import zipfile
from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np

from hrcstats.instruments import Instrument, load_form
from hrcstats.manifest import Survey
from simstudy.records import StudyRecords

__all__ = ["SurveyExport", "survey_exports"]


@dataclass(frozen=True, slots=True)
class SurveyExport:
    """One questionnaire export: its ``[[surveys]]`` entry (``survey.file`` is where it goes in
    the study folder) and the file's bytes."""

    survey: Survey
    data: bytes

_SHEET = "Απαντήσεις φόρμας 1"
_FIRST_SESSION = datetime(2024, 1, 8, 10, 0, 0)
"""Date of the first simulated session (the timestamps only need to look like a real study's)."""

_BIG_FIVE = {"E": "extraversion", "A": "agreeableness", "C": "conscientiousness",
             "ES": "neuroticism", "I": "openness"}
"""IPIP-50 factor -> latent trait (Emotional Stability is the reverse of neuroticism)."""
_VALUE_TRAITS = {
    "SD": {"openness": 0.4}, "ST": {"openness": 0.3, "extraversion": 0.2},
    "HE": {"extraversion": 0.3}, "AC": {"conscientiousness": 0.2, "extraversion": 0.2},
    "PO": {"extraversion": 0.2, "agreeableness": -0.3}, "SE": {"conscientiousness": 0.2},
    "CF": {"conscientiousness": 0.3}, "TR": {"openness": -0.2}, "BE": {"agreeableness": 0.4},
    "UN": {"openness": 0.3, "agreeableness": 0.2},
}
"""PVQ-21 basic value -> weights of the Big Five traits (signs as in Roccas et al. 2002)."""
_DEMOGRAPHICS = ("dem_gender", "dem_age", "dem_hand", "dem_neuro", "dem_myopia", "game_exp",
                 "game_platform")
"""The demographics and gaming questions of Questionnaire 1 that the export holds, in form order."""
_RESPONSIBLE = ["Και οι δύο", "Εγώ", "Ο πράκτορας"]  # noqa: RUF001 (Greek, not Latin look-alikes)
"""Answers to Questionnaire 2's "who was responsible for this performance": both, I, the agent."""
_AI_ANSWERS = {
    "ai_relation": ["Θετική", "Ουδέτερη", "Επιφυλακτική"],
    "ai_contact": ["Ναι", "Όχι"],  # noqa: RUF001
    "ai_source": ["Διαδίκτυο", "Μέσα κοινωνικής δικτύωσης", "Σπουδές ή εργασία"],
}
"""Answers to the three AI-knowledge questions. The real options are not published (the thesis
lists none); these are plausible Greek answers, and hrcstats keeps such answers as given."""


def _subscale_of(inst: Instrument, subscales: set[str]) -> dict[str, str]:
    return {i: sub.id for sub in inst.subscales if sub.id in subscales for i in sub.items}


def _answers(inst: Instrument, level: dict[str, float], spread: float,
             rng: np.random.Generator, subscales: set[str]) -> dict[str, int]:
    """Integer answers: the scale's middle, moved by the item's subscale level along its key."""
    lo, hi = int(inst.scale.min), int(inst.scale.max)
    middle, half = (lo + hi) / 2, (hi - lo) / 2
    sub_of = _subscale_of(inst, subscales)
    out = {}
    for item in inst.items:
        if item.attention_correct:
            correct = int(item.attention_correct[0])
            out[item.id] = correct if rng.random() > 0.03 else int(np.clip(correct - 1, lo, hi))
            continue
        z = level.get(sub_of.get(item.id, ""), 0.0)
        key = -1.0 if item.key < 0 else 1.0
        value = middle + half * (0.45 * key * z + spread * rng.standard_normal())
        out[item.id] = int(np.clip(np.rint(value), lo, hi))
    return out


def _demographics(inst: Instrument, traits: dict[str, float], rng: np.random.Generator,
                  ) -> dict[str, object]:
    """The answers to :data:`_DEMOGRAPHICS` (Greek category labels; age a number)."""
    cats = {item.id: {c.code: c.el for c in item.categories} for item in inst.items}
    gaming = traits.get("gaming", 0.0)
    years = ["none", "lt1", "1to3", "3to5", "gt5"][int(np.clip(np.rint(2 + 1.3 * gaming), 0, 4))]
    platform = "none" if years == "none" else str(rng.choice(["laptop", "console", "mobile"]))
    codes = {"dem_gender": "woman" if rng.random() < 0.45 else "man",
             "dem_hand": "right" if rng.random() < 0.9 else "left", "dem_neuro": "no",
             "dem_myopia": "yes" if rng.random() < 0.4 else "no", "game_exp": years,
             "game_platform": platform}
    age = int(np.clip(np.rint(24 + 4 * rng.standard_normal()), 19, 45))
    return {item: age if item == "dem_age" else cats[item][codes[item]] for item in _DEMOGRAPHICS}


def _csv_bytes(header: list[str], rows: list[list[object]]) -> bytes:
    """UTF-8 CSV with CRLF line ends (as Google Forms downloads), the same bytes on every OS."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue().encode("utf-8")


def _forms_stamp(t: datetime) -> str:
    """A Google Forms CSV timestamp as the original study's export writes it, e.g.
    ``2024/01/08 3:07:00 pm EET`` (Athens time: EEST from the last Sunday of March to the last
    Sunday of October)."""

    def last_sunday(month: int) -> datetime:
        day = datetime(t.year, month, 31)
        return day - timedelta(days=(day.weekday() + 1) % 7)

    zone = "EEST" if last_sunday(3) <= t < last_sunday(10) else "EET"
    hour = t.hour % 12 or 12
    return f"{t:%Y/%m/%d} {hour}:{t:%M:%S} {'am' if t.hour < 12 else 'pm'} {zone}"


def _xlsx_bytes(sheet: str, header: list[str], rows: list[list[object]],
                when: datetime) -> bytes:
    """A one-sheet workbook like a Google Sheets download, byte-identical for the same input.

    openpyxl stamps the document's modification time and every zip entry with the time of
    writing; both are set to ``when`` here.
    """
    import openpyxl

    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = sheet
    ws.append(header)
    for row in rows:
        ws.append(row)
    for cell in ws["A"][1:]:
        cell.number_format = "d/m/yyyy h:mm:ss"
    wb.properties.creator = "simstudy"
    wb.properties.created = when
    buf = io.BytesIO()
    wb.save(buf)
    stamp = f"{when:%Y-%m-%dT%H:%M:%SZ}"
    out = io.BytesIO()
    with zipfile.ZipFile(buf) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "docProps/core.xml":
                data = re.sub(rb"(<dcterms:(?:created|modified)[^>]*>)[^<]*", rb"\g<1>"
                              + stamp.encode(), data)
            if info.filename == "docProps/app.xml":  # names the openpyxl version
                data = re.sub(rb"<Application>[^<]*</Application>",
                              b"<Application>simstudy</Application>", data)
                data = re.sub(rb"<AppVersion>[^<]*</AppVersion>", b"", data)
            entry = zipfile.ZipInfo(info.filename, date_time=when.timetuple()[:6])
            entry.compress_type = zipfile.ZIP_DEFLATED
            entry.create_system = 3  # the same header bytes on every OS
            entry.external_attr = 0o600 << 16
            dst.writestr(entry, data)
    return out.getvalue()


def survey_exports(records: StudyRecords, seed: int) -> list[SurveyExport]:
    """The three survey exports of the simulated participants, answered as the module says."""
    rng = np.random.default_rng([seed, 20_240_101])
    ai_rng = np.random.default_rng([seed, 20_240_102])  # its own stream: see the module doc
    n = len(records.ids)
    # one session per participant: two a day, at 10:00 and 14:30
    sessions = [_FIRST_SESSION + timedelta(days=i // 2, hours=4.5 * (i % 2)) for i in range(n)]
    traits = [p.traits for p in records.profiles]
    q1_form = load_form("thesis-q1")
    q1_insts = q1_form.loaded
    ipip, pvq, gaais = (q1_insts[i] for i in ("ipip50", "pvq21", "gaais"))
    demographics = q1_insts["demographics"]
    joc_form = load_form("thesis-joc")
    q2_form = load_form("thesis-q2")
    q2_insts = q2_form.loaded
    q2 = q2_insts["hrc_questionnaire2"]

    # Questionnaire 1 ------------------------------------------------------------------
    rows1: list[list[object]] = []
    for i in range(n):
        t = traits[i]
        big_five = {f: (-1 if f == "ES" else 1) * t.get(trait, 0.0)
                    for f, trait in _BIG_FIVE.items()}
        ipip_a = _answers(ipip, big_five, 0.55, rng, set(_BIG_FIVE))
        values = {v: sum(w * t.get(k, 0.0) for k, w in weights.items()) / 0.45
                  for v, weights in _VALUE_TRAITS.items()}
        mrat = 0.9 + 0.35 * rng.standard_normal()  # people use the PVQ scale's upper half
        pvq_a = _answers(pvq, {v: z + mrat for v, z in values.items()}, 0.45, rng,
                         set(_VALUE_TRAITS))
        ai = t.get("ai_attitude", 0.0)
        # scored directions: "negative" is reverse-keyed, higher = fewer concerns about AI;
        # people mildly agree with the concerns (a negative level) and less so the keener they are
        gaais_a = _answers(gaais, {"positive": 0.3 + 1.4 * ai, "negative": -0.3 + 1.4 * ai},
                           0.5, rng, {"positive", "negative"})
        cells: dict[str, object] = {
            "timestamp": sessions[i] - timedelta(minutes=20), "participant": records.ids[i]}
        for item, answer in _demographics(demographics, t, rng).items():
            cells[f"demographics:{item}"] = answer
        for item, options in _AI_ANSWERS.items():
            cells[f"demographics:{item}"] = str(ai_rng.choice(options))
        cells.update({f"ipip50:{k}": ipip.scale.anchor_label(v, "el") for k, v in ipip_a.items()})
        cells.update({f"pvq21:{k}": v for k, v in pvq_a.items()})  # bare numbers, Schwartz coding
        cells.update({f"gaais:{k}": gaais.scale.anchor_label(v, "el")
                      for k, v in gaais_a.items()})
        rows1.append([cells[c] for c in q1_form.columns])
    q1 = _xlsx_bytes(_SHEET, list(q1_form.header_row()), rows1,
                     when=sessions[-1] + timedelta(days=1))

    # Judgement of control after each test block: one form response per block ------------------
    labels = sorted({g["block"] for g in records.games[0] if g["phase"] == "test"})
    block_label = {1: "Baseline", **{b: str(b) for b in labels if b > 1}}
    rows_joc: list[list[object]] = []
    last_scores = np.zeros(n)
    for i in range(n):
        scores = {b: np.mean([g["reward_sum"] + 150 for g in records.games[i]
                              if g["phase"] == "test" and g["block"] == b]) for b in labels}
        last_scores[i] = np.mean([scores[b] for b in labels[-2:]])
        control = traits[i].get("gaming", 0.0)
        joc = [int(np.clip(np.rint(3.0 + 0.7 * (b - 1) + 0.04 * scores[b] + 0.4 * control
                                   + 0.8 * rng.standard_normal()), 1, 9)) for b in labels]
        for k, (b, rating) in enumerate(zip(labels, joc, strict=True)):
            stamp = _forms_stamp(sessions[i] + timedelta(minutes=15 + 17 * k))
            cells = {"timestamp": stamp, "participant": records.ids[i],
                     "occasion": block_label[b], "joc:joc": rating}
            rows_joc.append([cells[c] for c in joc_form.columns])
    joc_data = _csv_bytes(list(joc_form.header_row()), rows_joc)

    # Questionnaire 2 at the end -----------------------------------------------------------
    rows2: list[list[object]] = []
    perf = (last_scores - last_scores.mean()) / (last_scores.std() + 1e-9)
    q2_subscales = {sub.id for sub in q2.subscales}
    for i in range(n):
        t = traits[i]
        level = 0.6 * perf[i] + 0.4 * t.get("agreeableness", 0.0) + 0.4 * t.get("ai_attitude",
                                                                                  0.0)
        q2_a = _answers(q2, dict.fromkeys(q2_subscales, level + 0.3), 0.55, rng, q2_subscales)
        end = sessions[i] + timedelta(hours=2, minutes=5)
        # the three unscored extras: a 1-5 rating of the last tests, who made the result, and
        # the open comments
        extras = {"q2_x1": int(np.clip(np.rint(3 + perf[i] + 0.7 * rng.standard_normal()), 1, 5)),
                  "q2_x2": str(rng.choice(_RESPONSIBLE, p=[0.6, 0.25, 0.15])),
                  "q2_x3": ""}  # open comments: most people leave them empty
        cells = {"timestamp": _forms_stamp(end), "participant": records.ids[i]}
        cells.update({f"hrc_questionnaire2:{item.id}":
                      q2.scale.anchor_label(q2_a[item.id], "el") if item.type == "likert"
                      else extras[item.id] for item in q2.items})
        rows2.append([cells[c] for c in q2_form.columns])
    q2_data = _csv_bytes(list(q2_form.header_row()), rows2)
    return [SurveyExport(Survey("surveys/questionnaire1.xlsx", {"form": q1_form.id}), q1),
            SurveyExport(Survey("surveys/joc.csv", {"form": joc_form.id}), joc_data),
            SurveyExport(Survey("surveys/questionnaire2.csv", {"form": q2_form.id}), q2_data)]
