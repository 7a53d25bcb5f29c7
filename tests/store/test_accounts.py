"""Experimenter accounts and logins (SQLite and PostgreSQL): argon2 hashes, server-side sessions."""

from __future__ import annotations

from datetime import timedelta

import pytest
from sqlalchemy import select

from hcsf.store.accounts import (
    AccountError,
    add_experimenter,
    authenticate,
    disable_experimenter,
    end_login,
    find_login,
    has_active_account,
    sha256,
    start_login,
)
from hcsf.store.base import utcnow
from hcsf.store.db import transaction
from hcsf.store.models import AuditLog
from hcsf.store.session_models import Experimenter, LoginSession

PASSWORD = "correct horse battery"


def test_an_account_stores_an_argon2_hash_and_checks_the_password(engine):
    with transaction(engine) as s:
        assert not has_active_account(s)
        add_experimenter(s, "alice", PASSWORD, "tester", "Alice A.")
    with transaction(engine) as s:
        person = s.scalars(select(Experimenter)).one()
        assert (
            person.password_hash.startswith("$argon2id$") and PASSWORD not in person.password_hash
        )
        assert has_active_account(s)
        assert authenticate(s, "alice", PASSWORD).id == person.id
        assert authenticate(s, "alice", PASSWORD + "x") is None
        assert authenticate(s, "nobody", PASSWORD) is None
        rows = s.scalars(select(AuditLog)).all()
    assert [(r.action, r.actor, r.detail) for r in rows] == [
        ("experimenter_added", "tester", {"username": "alice"})
    ]


@pytest.mark.parametrize(
    ("username", "password", "message"),
    [
        ("Alice", PASSWORD, "username 'Alice' is not valid"),
        ("a", PASSWORD, "username 'a' is not valid"),
        ("bob smith", PASSWORD, "is not valid"),
        ("bob", "short", "at least 10 characters"),
    ],
)
def test_bad_usernames_and_short_passwords_are_refused(engine, username, password, message):
    with pytest.raises(AccountError, match=message), transaction(engine) as s:
        add_experimenter(s, username, password, "tester")


def test_a_login_token_is_stored_only_as_its_hash_and_ends_on_logout(engine):
    with transaction(engine) as s:
        person = add_experimenter(s, "alice", PASSWORD, "tester")
        token = start_login(s, person)
    with transaction(engine) as s:
        row = s.scalars(select(LoginSession)).one()
        assert row.token_sha256 == sha256(token) and token not in (row.token_sha256, row.csrf_token)
        login = find_login(s, token)
        assert login.username == "alice" and login.csrf_token == row.csrf_token
        assert find_login(s, token + "x") is None
        end_login(s, token)
    with transaction(engine) as s:
        assert find_login(s, token) is None


def test_an_expired_login_or_a_disabled_account_logs_nobody_in(engine):
    with transaction(engine) as s:
        person = add_experimenter(s, "alice", PASSWORD, "tester")
        old = start_login(s, person, now=utcnow() - timedelta(hours=13))
        live = start_login(s, person)
    with transaction(engine) as s:
        assert find_login(s, old) is None and find_login(s, live) is not None
        disable_experimenter(s, "alice", "tester")
    with transaction(engine) as s:
        assert find_login(s, live) is None
        assert authenticate(s, "alice", PASSWORD) is None
        assert not has_active_account(s)
        with pytest.raises(AccountError, match="already disabled"):
            disable_experimenter(s, "alice", "tester")
