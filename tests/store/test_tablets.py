"""Tablet links (SQLite and PostgreSQL): one participant, one driven session, until the visit ends."""

from __future__ import annotations

from datetime import timedelta

import pytest

from hcsf.store.base import utcnow
from hcsf.store.db import transaction
from hcsf.store.models import Study
from hcsf.store.participants import add_participant
from hcsf.store.sessions import finish_session
from hcsf.store.tablets import (
    DEVICE_ID,
    TABLET_LIFETIME,
    DeviceError,
    TabletError,
    check_device,
    new_device_id,
    open_tablet,
    tablet_scope,
)
from hcsf.study.assignment import assign
from hcsf.study.schedule import start_session


def test_a_link_opens_after_the_session_and_names_its_participant_and_session(
    engine, study_id, protocol
):
    with transaction(engine) as s:
        study = s.get(Study, study_id)
        add_participant(s, study_id, "P001", 3, "tester")
        assign(s, protocol, study, "P001", "tester")
        with pytest.raises(TabletError, match="not due: the session is not started"):
            open_tablet(s, protocol, study, "P001", 1, "tester")
        run = start_session(s, protocol, study, "P001", 1, "embedded", "tester")
        with pytest.raises(TabletError, match="not due: the session is still running"):
            open_tablet(s, protocol, study, "P001", 1, "tester")
        finish_session(s, run.id, "completed", 600.0, "tester")
        token = open_tablet(s, protocol, study, "P001", 1, "tester")
    with transaction(engine) as s:
        scope = tablet_scope(s, token)
        assert (scope.code, scope.session, scope.study_id) == ("P001", 1, study_id)
        with pytest.raises(TabletError, match="has expired"):
            tablet_scope(s, token, now=utcnow() + TABLET_LIFETIME + timedelta(seconds=1))
        with pytest.raises(TabletError, match="not valid"):
            tablet_scope(s, "guess")


def test_each_tablet_gets_a_device_id_of_its_link_and_another_links_is_refused(
    engine, study_id, protocol
):
    with transaction(engine) as s:
        study = s.get(Study, study_id)
        add_participant(s, study_id, "P001", 3, "tester")
        assign(s, protocol, study, "P001", "tester")
        run = start_session(s, protocol, study, "P001", 1, "embedded", "tester")
        finish_session(s, run.id, "completed", 600.0, "tester")
        first = tablet_scope(s, open_tablet(s, protocol, study, "P001", 1, "tester"))
        second = tablet_scope(s, open_tablet(s, protocol, study, "P001", 1, "tester"))
    assert first.opened_at <= second.opened_at <= utcnow()
    one, two = new_device_id(first), new_device_id(first)
    assert one != two and DEVICE_ID.fullmatch(one)
    check_device(first, one)
    check_device(first, two)
    with pytest.raises(DeviceError, match="is not one of this tablet link's; reload the page"):
        check_device(second, one)
    with pytest.raises(DeviceError, match="is not a device id"):
        check_device(first, "my-tablet")
