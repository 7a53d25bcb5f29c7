"""The participant use cases the CLI and the dashboard both call: register, assign, tablet link."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from hcsf.errors import HcsfError
from hcsf.services.participants import assign, register, tablet_link
from hcsf.store.db import read_only
from hcsf.store.models import AuditLog
from hcsf.store.participants import list_participants


def _actions(engine) -> list[str]:
    with read_only(engine) as s:
        return list(s.scalars(select(AuditLog.action).order_by(AuditLog.id)))


def test_register_then_assign_is_one_audited_transaction_each(engine, protocol):
    register(engine, protocol, "P001", 3, "alice")
    row = assign(engine, protocol, "P001", "alice")
    assert row.arm in protocol.condition_codes and row.kind != "override"
    with read_only(engine) as s:
        [person] = list_participants(s, protocol.study.id)
    assert (person.code, person.skill, person.group) == ("P001", 3, row.arm)
    assert _actions(engine)[-2:] == ["participant_added", "assignment"]


def test_an_override_needs_its_arm_and_a_reason_alone_is_refused(sqlite_url, protocol):
    from hcsf.store import migrate
    from hcsf.store.db import make_engine

    engine = make_engine(sqlite_url)
    migrate.upgrade(engine)
    register(engine, protocol, "P001", 2, "alice")
    before = _actions(engine)
    with pytest.raises(HcsfError, match="--reason applies only with --override"):
        assign(engine, protocol, "P001", "alice", reason="because")
    assert _actions(engine) == before  # nothing written
    row = assign(engine, protocol, "P001", "alice", arm="lrsf", reason="pilot")
    assert (row.arm, row.kind) == ("lrsf", "override")


def test_a_tablet_link_is_refused_until_its_session_was_driven(sqlite_url, protocol):
    from hcsf.store import migrate
    from hcsf.store.db import make_engine

    engine = make_engine(sqlite_url)
    migrate.upgrade(engine)
    register(engine, protocol, "P001", 2, "alice")
    assign(engine, protocol, "P001", "alice")
    with pytest.raises(HcsfError, match="is not due: the session is not started"):
        tablet_link(engine, protocol, "P001", 1, "alice")
