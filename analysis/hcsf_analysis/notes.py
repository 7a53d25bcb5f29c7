"""The report's notes as a reader gets them: each thing said once.

The loader, the metrics, the procedure, the figures and the tables each note what they had
to skip, so one missing file is noted by several of them ("steps.parquet is missing …",
"No steps: …", "No steps: … figures skipped") and a missing questionnaire by every metric
("Likert agency: no responses, not tested." eight times). `tidy` folds those into one line
per missing file and one line per reason a measure was not tested.
"""

from __future__ import annotations

import re

__all__ = ["tidy"]

_MISSING = re.compile(r"(?P<file>\S+) is missing: the analyses that need it are skipped\.")
_NO = re.compile(r"No (?P<subject>[^:]+): (?P<what>.+?)\.?")
_NOT_TESTED = re.compile(r"(?P<what>[^:]+(?:: [^:]+)?): (?P<why>[^:,]+), not tested\.")

SUBJECT_FILES = {
    "sessions.csv": "sessions.csv",
    "events.csv": "events.csv",
    "lap events": "events.csv",
    "steps": "steps.parquet",
    "Likert responses": "responses.csv",
    "participant skill data": "participants.csv",
    "ablation.csv": "ablation.csv",
}
"""What a "No …:" note is about → the export file whose absence explains it."""


def tidy(notes: list[str]) -> list[str]:
    """``notes`` without repeats: a missing file's consequences joined to its own note, the
    measures not tested for one reason listed in one note, each in the place of the first."""
    notes = list(dict.fromkeys(notes))
    missing = {m["file"]: i for i, n in enumerate(notes) if (m := _MISSING.fullmatch(n))}
    merged: dict[int, list[str]] = {i: [] for i in missing.values()}
    untested: dict[str, list[str]] = {}
    out: list[str | tuple[str, str]] = []
    for note in notes:
        no = _NO.fullmatch(note)
        home = missing.get(SUBJECT_FILES.get(no["subject"], "")) if no else None
        if home is not None:
            merged[home].append(no["what"])
            continue
        nt = _NOT_TESTED.fullmatch(note)
        if nt:
            if nt["why"] not in untested:
                out.append(("untested", nt["why"]))
            untested.setdefault(nt["why"], []).append(nt["what"])
            continue
        out.append(note)
    lines = []
    for entry in out:
        if isinstance(entry, tuple):
            why = entry[1]
            lines.append(_sentence(f"Not tested ({why}): {'; '.join(untested[why])}"))
            continue
        m = _MISSING.fullmatch(entry)
        consequences = merged.get(missing.get(m["file"], -1), []) if m else []
        if consequences:
            entry = _sentence(f"{m['file']} is missing: {'; '.join(consequences)}")
        lines.append(entry)
    return lines


def _sentence(text: str) -> str:
    """``text`` ending in one full stop (a list may end in "I.M.")."""
    return text if text.endswith(".") else text + "."
