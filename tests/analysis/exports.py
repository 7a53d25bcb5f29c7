"""Small hand-written export folders for the loader and metric tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from hcsf_analysis.conditions import Conditions, parse_conditions

# The conditions study.json declares (protocol.conditions), as the shipped protocol states them.
CONDITIONS = [
    {"code": "hcsf", "label": "HCSF", "filter": "hcsf", "gamma": 0.7, "candidates": 2000},
    {"code": "lrsf", "label": "LRSF", "filter": "lrsf", "threshold": 0.0},
    {"code": "unassisted", "label": "None", "filter": "none"},
]


# The questionnaire study.json declares (protocol.questionnaire): the metrics (id, label, group)
# and the items responses_csv() answers, as `hcsf export` writes them.
QUESTIONNAIRE = {
    "metrics": [
        {"id": "agency", "label": "Agency", "group": "core"},
        {"id": "comfort", "label": "Comfort", "group": "core"},
    ],
    "items": [
        {"id": f"{m}_{p[0]}", "metric": m, "polarity": p, "text": f"{p} {m} statement"}
        for m in ("agency", "comfort")
        for p in ("affirmative", "negated")
    ],
}


def paper_conditions() -> Conditions:
    """The three conditions above, as the analysis reads them."""
    return parse_conditions(CONDITIONS)


PARTICIPANTS = """participant,group,skill,assigned_at,notes
P01,hcsf,2,2026-01-01T10:00:00Z,left-handed
P02,lrsf,3,2026-01-01T11:00:00Z,
P03,unassisted,1,2026-01-01T12:00:00Z,
"""

SESSIONS_ROWS = [
    (p, s, cond, "completed", dur)
    for p, g in (("P01", "hcsf"), ("P02", "lrsf"), ("P03", "unassisted"))
    for s, cond, dur in ((1, "unassisted", 300.0), (2, g, 600.0), (3, "unassisted", 300.0))
]


def sessions_csv() -> str:
    lines = ["participant,session,condition,status,duration_s"]
    lines += [f"{p},{s},{c},{st},{d}" for p, s, c, st, d in SESSIONS_ROWS]
    return "\n".join(lines) + "\n"


EVENTS = """participant,session,t,kind,value
P01,1,10.0,out_of_track,
P01,1,10.1,reset,
P01,1,200.0,lap,95.5
P01,1,290.0,lap,88.0
P03,2,50.0,collision,
P03,2,50.1,reset,
P03,2,70.0,out_of_track,
P03,2,70.1,reset,
"""


def responses_csv() -> str:
    lines = ["participant,session,item,metric,polarity,rating,answered_at"]
    for p in ("P01", "P02", "P03"):
        for s in (1, 2):
            for m in ("agency", "comfort"):
                lines.append(f"{p},{s},{m}_a,{m},affirmative,{4 if p == 'P01' else 3},")
                lines.append(f"{p},{s},{m}_n,{m},negated,2,")
    return "\n".join(lines) + "\n"


def steps_frame(n: int = 90) -> pd.DataFrame:
    """Three sessions of P01 at 30 Hz, straight-line constant-velocity driving."""
    rows = []
    for s in (1, 2, 3):
        t = np.arange(n) / 30.0
        rows.append(
            pd.DataFrame(
                {
                    "participant": "P01",
                    "session": s,
                    "step": np.arange(n),
                    "t": t,
                    "human_steer": 0.1,
                    "human_throttle": 0.5,
                    "human_brake": 0.0,
                    "steer": 0.1,
                    "throttle": 0.5,
                    "brake": 0.0,
                    "intervened": False,
                    "q_human": np.nan,
                    "v": np.nan,
                    "margin": 1.0,
                    "x": 10.0 * t,
                    "y": 0.0,
                    "z": 0.0,
                    "speed": 10.0,
                    "opponent_distance": 5.0,
                    "lap": 0,
                    "extra_column": "kept out",
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


def write_export(folder: Path, **overrides: str | pd.DataFrame | None) -> Path:
    """Write a small valid export; an override of None leaves that file out."""
    folder.mkdir(parents=True, exist_ok=True)
    files: dict[str, str | pd.DataFrame | None] = {
        "study.json": json.dumps(
            {
                "study": "tiny",
                "protocol": {"conditions": CONDITIONS, "questionnaire": QUESTIONNAIRE},
                "software": {},
            }
        ),
        "participants.csv": PARTICIPANTS,
        "sessions.csv": sessions_csv(),
        "events.csv": EVENTS,
        "responses.csv": responses_csv(),
        "steps.parquet": steps_frame(),
    }
    files.update(
        {k.replace("_csv", ".csv").replace("_json", ".json"): v for k, v in overrides.items()}
    )
    for name, content in files.items():
        if content is None:
            continue
        if isinstance(content, pd.DataFrame):
            content.to_parquet(folder / name, index=False)
        else:
            (folder / name).write_text(content, encoding="utf-8")
    return folder
