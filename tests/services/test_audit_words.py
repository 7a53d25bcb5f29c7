"""Every kind of audit row the platform writes has its sentence, and one it does not know yet
still reads as a line."""

from __future__ import annotations

import re
from pathlib import Path

from hcsf.services.audit_words import WORDS, sentence
from hcsf.store.models import AuditLog

PLATFORM = Path(__file__).resolve().parents[2] / "platform" / "hcsf"
WRITES = re.compile(
    r"(?:audit\.record\(\s*(?:s|session),\s*|record_run_event\([^\"]*|self\._audit\(live,\s*)"
    r"\"([a-z_]+)\""
)


def _kinds_written() -> set[str]:
    """The action names passed to audit.record, record_run_event and the live host's _audit."""
    found = set()
    for path in PLATFORM.rglob("*.py"):
        found.update(WRITES.findall(path.read_text()))
    return found


def test_every_kind_the_platform_writes_has_its_words():
    written = _kinds_written()
    assert {"assignment", "session_start", "login", "tablet_opened"} <= written
    assert written - WORDS.keys() == set()


def test_an_unknown_kind_reads_as_its_name_and_actor():
    row = AuditLog(action="rig_unplugged", actor="alice", detail={"port": 3})
    assert sentence(row, "P007", {}) == "rig unplugged by alice (P007)"
    stop = AuditLog(action="session_stop", actor="x", detail={"status": "aborted",
                                                               "duration_s": 61.6})  # fmt: skip
    assert sentence(stop, "P007", {}) == "P007's session aborted after 62 s"
