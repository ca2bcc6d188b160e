"""Helpers for the report tests: a tiny synthetic study folder (the example study's generator,
:func:`hrcstats.datasets.make_example_study`, with fewer teams and blocks) and questionnaire
exports for it. Both write ``study.toml`` through :class:`hrcstats.manifest.Manifest`. The
report tests run the real statistics engine (``hrcstats.stats``); there are no stand-ins."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from hrcstats.datasets import make_example_study
from hrcstats.manifest import Manifest, Survey


def write_tiny_study(root: Path, *, per_group: int = 3, blocks: int = 3, seed: int = 7,
                     reference: bool = True, title: str = "Tiny study") -> Path:
    """A valid ros1-csv study folder: groups NoTL (N1, N2 ...) and TL (T1, T2 ...), ``blocks``
    test blocks and ``blocks - 1`` training blocks of 10 games, the expert as reference team
    when ``reference``; no questionnaires."""
    ids = [f"{g}{i}" for g in "NT" for i in range(1, per_group + 1)]
    return make_example_study(root, seed=seed, games_per_block=10, training_sessions=blocks - 1,
                              participants_per_group=per_group, surveys=False,
                              reference=reference, title=title, participant_ids=ids)


def add_surveys(root: Path, *surveys: Survey) -> None:
    """Append ``[[surveys]]`` entries to the study.toml of ``root``."""
    manifest = Manifest.read(root)
    dataclasses.replace(manifest, surveys=manifest.surveys + surveys).write(root)


# ---- questionnaire exports for the tiny study ------------------------------------------------


def write_tiny_surveys(root: Path, *, seed: int = 5, blocks: int = 4) -> None:
    """Wide CSV exports (Questionnaire 1 and 2, judgement of control per block) for the
    participants of a tiny study, and their ``[[surveys]]`` entries in its study.toml."""
    from hrcstats.instruments import load_instrument

    rng = np.random.default_rng(seed)
    ids = [p.id for p in Manifest.read(root).participants]
    q1_items = [it.id for name in ("ipip50", "gaais") for it in load_instrument(name).items]
    q2_items = [it.id for it in load_instrument("hrc_questionnaire2").items]
    surveys = root / "surveys"
    surveys.mkdir(exist_ok=True)
    rows1, rows2, rows3 = [], [], []
    for pid in ids:
        demo = {"Participant code": pid, "dem_gender": rng.choice(["Woman", "Man"]),
                "dem_age": int(rng.integers(18, 40)), "dem_hand": rng.choice(["Right", "Left"]),
                "game_exp": rng.choice(["None", ">5 years", "1-3 years"]),
                "game_platform": rng.choice(["Laptop", "Console", "Mobile"])}
        rows1.append({**demo, **{i: int(rng.integers(1, 6)) for i in q1_items}})
        rows2.append({"Participant code": pid, **{i: int(rng.integers(1, 6)) for i in q2_items}})
        for b in range(1, blocks + 1):
            rows3.append({"Participant code": pid, "block": "Baseline" if b == 1 else str(b),
                          "joc": int(np.clip(rng.integers(1, 6) + b, 1, 9))})
    pd.DataFrame(rows1).to_csv(surveys / "q1.csv", index=False)
    pd.DataFrame(rows2).to_csv(surveys / "q2.csv", index=False)
    pd.DataFrame(rows3).to_csv(surveys / "joc.csv", index=False)
    code = {"participant_column": "Participant code"}
    add_surveys(
        root,
        Survey("surveys/q1.csv", {"instruments": ["demographics", "ipip50", "gaais"], **code,
                                  "optional": ["gaais:thesis_difference"]}),
        Survey("surveys/q2.csv", {"instruments": ["hrc_questionnaire2"], **code,
                                  "occasion": "post"}),
        Survey("surveys/joc.csv", {"instruments": ["joc"], **code, "occasion_column": "block"}),
    )
