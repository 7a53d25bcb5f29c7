"""One exclusion policy for every analysis, applied once, before any metric is computed.

A session whose status is not ``completed`` (``running``, ``aborted``, ``interrupted``) is left out of
every measure: its trajectory metrics, its steps and events, and its questionnaire
answers. A participant missing a session is then missing from the repeated-measures tests
that need it (a mixed ANOVA needs both sessions), exactly as for the trajectory metrics.
Each exclusion is returned as a record (for stats.json) and a sentence (for the notes).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pandas as pd

from hcsf_analysis.load import StudyData

__all__ = ["POLICY", "apply_exclusions"]

POLICY = (
    "Sessions not completed (running, aborted or interrupted) are excluded from every analysis: "
    "their trajectory metrics, steps, events and questionnaire answers."
)


def _drop_sessions(frame: pd.DataFrame, keys: pd.DataFrame) -> pd.DataFrame:
    """``frame`` without the rows of the (participant, session) pairs in ``keys``."""
    if frame.empty or keys.empty:
        return frame
    names = frame["participant"].astype("str").to_numpy()
    session = frame["session"].to_numpy()
    drop = np.zeros(len(frame), dtype=bool)
    for p, s in keys[["participant", "session"]].itertuples(index=False):
        drop |= (names == p) & (session == s)
    return frame[~drop].reset_index(drop=True) if drop.any() else frame


def _count(frame: pd.DataFrame, p: str, s: int) -> int:
    if frame.empty:
        return 0
    return int(((frame["participant"].astype("str") == p) & (frame["session"] == s)).sum())


def apply_exclusions(data: StudyData) -> tuple[StudyData, list[dict[str, Any]], list[str]]:
    """``data`` without the sessions the policy excludes, the exclusion records and notes.

    Returns
    -------
    (StudyData, list of dict, list of str)
        The filtered data (a copy; ``data`` is unchanged); one record per excluded session
        (participant, session, status, reason, and how many steps, events and responses
        it removed); one note per excluded session.
    """
    sessions = data.sessions
    if sessions.empty:
        return data, [], []
    dropped = sessions[sessions["status"] != "completed"]
    if dropped.empty:
        return data, [], []
    records, notes = [], []
    for p, s, status in dropped[["participant", "session", "status"]].itertuples(index=False):
        counts = {
            "steps": _count(data.steps, p, s),
            "events": _count(data.events, p, s),
            "responses": _count(data.responses, p, s),
        }
        records.append(
            {
                "participant": p,
                "session": int(s),
                "status": status,
                "reason": f"session {status}, not completed",
                **counts,
            }
        )
        notes.append(
            f"Excluded {p} session {s} ({status}): its trajectory metrics, "
            f"{counts['steps']} steps, {counts['events']} events and "
            f"{counts['responses']} questionnaire answers are left out of every analysis."
        )
    keys = dropped[["participant", "session"]]
    kept = replace(
        data,
        sessions=sessions[sessions["status"] == "completed"].reset_index(drop=True),
        steps=_drop_sessions(data.steps, keys),
        events=_drop_sessions(data.events, keys),
        responses=_drop_sessions(data.responses, keys),
        notes=list(data.notes),
    )
    return kept, records, notes
