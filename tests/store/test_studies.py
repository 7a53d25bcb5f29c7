"""A study is pinned to its protocol: followed while it has no participants, refused after,
changed only by an adoption (audited), on SQLite and PostgreSQL."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from hcsf.protocol import Protocol
from hcsf.store.db import read_only, transaction
from hcsf.store.models import AuditLog, ProtocolSession, Study
from hcsf.store.participants import add_participant
from hcsf.store.studies import ProtocolMismatch, adopt_protocol, ensure_study, study_pins


def retitled(protocol: Protocol, title: str, source: str) -> Protocol:
    """The protocol with another title (so another fingerprint), marked as read from `source`."""
    study = protocol.study.model_copy(update={"title": title})
    return protocol.model_copy(update={"study": study}).from_source(source)


def lengthened(protocol: Protocol, source: str) -> Protocol:
    """The protocol with session 2 two minutes longer, marked as read from `source`."""
    sessions = [
        s.model_copy(update={"duration_min": s.duration_min + 2}) if s.number == 2 else s
        for s in protocol.sessions
    ]
    return protocol.model_copy(update={"sessions": sessions}).from_source(source)


def pin(engine) -> tuple[str, str, str]:
    with read_only(engine) as s:
        study = s.scalars(select(Study)).one()
        return study.title, study.protocol_sha256, study.protocol_source


def actions(engine) -> list[str]:
    with read_only(engine) as s:
        return list(s.scalars(select(AuditLog.action).order_by(AuditLog.id)))


def test_a_study_follows_its_protocol_until_it_has_participants(engine, protocol):
    pilot = retitled(protocol, "pilot", "/lab/pilot")
    with transaction(engine) as s:
        ensure_study(s, protocol, "t")
    with transaction(engine) as s:
        ensure_study(s, pilot, "t")
        add_participant(s, pilot.study.id, "P001", 2, "t")
    assert pin(engine) == ("pilot", pilot.sha256(), "/lab/pilot")
    assert actions(engine) == ["study_created", "protocol_changed", "participant_added"]
    with pytest.raises(ProtocolMismatch) as refused, transaction(engine) as s:
        ensure_study(s, retitled(protocol, "other", "/lab/other"), "t")
    assert str(refused.value).startswith(
        f"study 'hcsf-racing' (1 participants) is pinned to protocol {pilot.sha256()[:12]} "
        f"(from /lab/pilot), but protocol "
    )
    assert pin(engine) == ("pilot", pilot.sha256(), "/lab/pilot")


def test_an_adoption_pins_the_study_its_tables_follow_and_one_audit_row_says_so(engine, protocol):
    with transaction(engine) as s:
        add_participant(s, ensure_study(s, protocol, "t").id, "P001", 2, "t")
    longer = lengthened(protocol, "/lab/longer")
    with transaction(engine) as s:
        done = adopt_protocol(s, longer, "alice")
    assert (done.participants, done.old_sha256, done.new_sha256, done.changed) == (
        1, protocol.sha256(), longer.sha256(), True,
    )  # fmt: skip
    with read_only(engine) as s:
        assert s.get(ProtocolSession, ("hcsf-racing", 2)).duration_s == 720
        row = s.scalars(select(AuditLog).where(AuditLog.action == "protocol_adopted")).one()
        [stored] = study_pins(s)
    assert row.actor == "alice" and row.detail["source"] == "/lab/longer"
    assert (stored.sha256, stored.source, stored.participants) == (
        longer.sha256(),
        "/lab/longer",
        1,
    )
    with transaction(engine) as s:
        assert ensure_study(s, longer, "t").protocol_sha256 == longer.sha256()
        assert not adopt_protocol(s, longer, "alice").changed
    assert actions(engine).count("protocol_adopted") == 1
