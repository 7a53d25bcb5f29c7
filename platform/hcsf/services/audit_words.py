"""Each audit row as one line in the experimenter's words ("P013 assigned to HCSF (allocation
12)", "demo logged in"), with participant codes and the protocol's group labels.

Example::

    sentence(row, code="P013", labels={"hcsf": "HCSF"})   # "P013 assigned to HCSF (allocation 12)"
"""

from __future__ import annotations

from collections.abc import Callable

from hcsf.store.models import AuditLog

Words = Callable[[AuditLog, str, dict[str, str]], str]


def _d(row: AuditLog, key: str, default: object = "?") -> object:
    return (row.detail or {}).get(key, default)


def _session(row: AuditLog) -> str:
    number = _d(row, "session_number", None)
    return f"session {number}" if number is not None else "the session"


def _seconds(value: object) -> str:
    return f"{float(value):.0f} s" if isinstance(value, int | float) else "?"


def _ordinal(k: object) -> object:
    """The stored draw index (0 for the study's first allocation) counted from 1."""
    return k + 1 if isinstance(k, int) else k


WORDS: dict[str, Words] = {
    "study_created": lambda r, p, g: f"{r.actor} created the study {r.study_id}",
    "protocol_changed": lambda r, p, g: f"{r.actor} changed the study's protocol",
    "protocol_adopted": lambda r, p, g: f"{r.actor} adopted a new protocol for the study",
    "participant_added": lambda r, p, g: f"{p} registered (skill {_d(r, 'skill')}) by {r.actor}",
    "assignment": lambda r, p, g: (
        f"{p} assigned to {g.get(str(_d(r, 'arm')), _d(r, 'arm'))} "
        f"(allocation {_ordinal(_d(r, 'allocation_number'))})"
    ),
    "assignment_override": lambda r, p, g: (
        f"{p} moved by hand to {g.get(str(_d(r, 'arm')), _d(r, 'arm'))} by {r.actor}: "
        f"{_d(r, 'reason', '')}"
    ),
    "session_start": lambda r, p, g: (
        f"{p}'s {_session(r)} started "
        f"({g.get(str(_d(r, 'condition')), _d(r, 'condition'))}) "
        f"by {r.actor}"
    ),
    "session_clock_start": lambda r, p, g: f"{p}'s session clock started",
    "session_stop": lambda r, p, g: (
        f"{p}'s session {_d(r, 'status')} after {_seconds(_d(r, 'duration_s'))}"
    ),
    "session_paused": lambda r, p, g: f"{p}'s {_session(r)} paused by {r.actor}",
    "session_resumed": lambda r, p, g: f"{p}'s {_session(r)} resumed by {r.actor}",
    "session_abort_requested": lambda r, p, g: (
        f"{r.actor} asked to abort {p}'s {_session(r)}: {_d(r, 'reason', '')}"
    ),
    "live_session_start": lambda r, p, g: (
        f"{r.actor} started {p}'s {_session(r)} on the rig ({_d(r, 'driver')} driving)"
    ),
    "drive_view_lost": lambda r, p, g: f"the drive view of {p}'s {_session(r)} lost its link",
    "tablet_opened": lambda r, p, g: f"{r.actor} opened the tablet for {p}'s {_session(r)}",
    "tablet_joined": lambda r, p, g: f"another tablet joined {p}'s {_session(r)} questionnaire",
    "answer_changed": lambda r, p, g: (
        f"{p} changed the answer to {_d(r, 'item')} after "
        f"{_session(r)} from {_d(r, 'previous')} to "
        f"{_d(r, 'rating')}"
    ),
    "questionnaire_answered": lambda r, p, g: (
        f"{p} finished the questionnaire after {_session(r)} ({_d(r, 'answers')} answers)"
    ),
    "export": lambda r, p, g: f"{r.actor} exported the study",
    "rig_calibrated": lambda r, p, g: f"{r.actor} calibrated the rig ({_d(r, 'device')})",
    "experimenter_added": lambda r, p, g: f"{r.actor} added the account {_d(r, 'username')}",
    "experimenter_disabled": lambda r, p, g: f"{r.actor} disabled the account {_d(r, 'username')}",
    "login": lambda r, p, g: f"{r.actor} logged in",
    "login_failed": lambda r, p, g: f"a login as {_d(r, 'username')} failed",
    "logout": lambda r, p, g: f"{r.actor} logged out",
}


def sentence(row: AuditLog, code: str | None, labels: dict[str, str]) -> str:
    """The row as one line: its kind's words, or the kind and actor for a kind not worded yet."""
    words = WORDS.get(row.action)
    if words is None:
        who = f" ({code})" if code else ""
        return f"{row.action.replace('_', ' ')} by {row.actor}{who}"
    return words(row, code or "a participant", labels)
