"""Experimenter accounts and their dashboard logins: argon2 password hashes, server-side sessions.

The shell (`hcsf user add|list|disable`) and the web app's set-up page both create accounts
here; every change is one audit row in the caller's transaction. A login's cookie token is
random and only its SHA-256 is stored, so a copy of the database logs nobody in.
"""

from __future__ import annotations

import hashlib
import re
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.store import audit
from hcsf.store.base import utcnow
from hcsf.store.session_models import Experimenter, LoginSession

USERNAME = re.compile(r"[a-z][a-z0-9._-]{1,39}")
USERNAME_RULE = "a username is 2–40 characters: a lower-case letter, then a–z, 0–9, '.', '_' or '-'"
MIN_PASSWORD = 10
LOGIN_LIFETIME = timedelta(hours=12)
_HASHER = PasswordHasher()


class AccountError(HcsfError):
    """An account, password or login is refused."""


@dataclass(frozen=True)
class Login:
    """A live dashboard login: who, and the CSRF token its forms must carry."""

    username: str
    display_name: str
    csrf_token: str


def sha256(token: str) -> str:
    """The stored form of a secret token."""
    return hashlib.sha256(token.encode()).hexdigest()


def check_username(username: str) -> str:
    if not USERNAME.fullmatch(username):
        raise AccountError(f"username {username[:40]!r} is not valid: {USERNAME_RULE}")
    return username


def check_password(password: str) -> str:
    if len(password) < MIN_PASSWORD:
        raise AccountError(f"a password needs at least {MIN_PASSWORD} characters")
    return password


def has_active_account(session: Session) -> bool:
    """Whether any experimenter can log in (the lab network needs one before serving)."""
    return bool(
        session.scalar(select(func.count()).select_from(Experimenter).where(Experimenter.active))
    )


def add_experimenter(
    session: Session, username: str, password: str, actor: str, display_name: str = ""
) -> Experimenter:
    """Create an active account with an argon2 hash of `password`; a taken username is refused."""
    check_username(username)
    check_password(password)
    if session.scalar(select(Experimenter).where(Experimenter.username == username)) is not None:
        raise AccountError(f"experimenter {username!r} already exists")
    person = Experimenter(
        username=username, display_name=display_name, password_hash=_HASHER.hash(password)
    )
    session.add(person)
    session.flush()
    audit.record(session, "experimenter_added", actor, username=username)
    return person


def list_experimenters(session: Session) -> list[Experimenter]:
    return list(session.scalars(select(Experimenter).order_by(Experimenter.id)))


def disable_experimenter(session: Session, username: str, actor: str) -> Experimenter:
    """Disable an account and end its logins; it stays in the table for the audit trail."""
    person = session.scalar(select(Experimenter).where(Experimenter.username == username))
    if person is None:
        raise AccountError(f"no experimenter {username!r}")
    if not person.active:
        raise AccountError(f"experimenter {username!r} is already disabled")
    person.active = False
    now = utcnow()
    for login in session.scalars(
        select(LoginSession).where(
            LoginSession.experimenter_id == person.id, LoginSession.ended_at.is_(None)
        )
    ):
        login.ended_at = now
    audit.record(session, "experimenter_disabled", actor, username=username)
    return person


def authenticate(session: Session, username: str, password: str) -> Experimenter | None:
    """The active account whose password this is, else None (same answer for every failure)."""
    person = session.scalar(select(Experimenter).where(Experimenter.username == username))
    if person is None or not person.active or not person.password_hash:
        _HASHER.hash(password)  # about the same time as a real check: no user enumeration by timing
        return None
    try:
        _HASHER.verify(person.password_hash, password)
    except (VerificationError, InvalidHashError):
        return None
    return person


def record_failed_login(session: Session, username: str, client: str) -> None:
    """One `login_failed` audit row: the username as typed (its first 80 characters) and the
    client's address; the actor is "unknown", as no one was logged in."""
    audit.record(session, "login_failed", "unknown", username=username[:80], client=client)


def start_login(session: Session, person: Experimenter, now: datetime | None = None) -> str:
    """Open a login for `person`; returns the cookie token (stored only as its hash)."""
    token = secrets.token_urlsafe(32)
    now = now or utcnow()
    session.add(
        LoginSession(
            token_sha256=sha256(token),
            experimenter_id=person.id,
            csrf_token=secrets.token_urlsafe(32),
            created_at=now,
            expires_at=now + LOGIN_LIFETIME,
        )
    )
    audit.record(session, "login", person.username)
    return token


def find_login(session: Session, token: str) -> Login | None:
    """The live login behind a cookie token: not logged out, not expired, account active."""
    row = session.execute(
        select(LoginSession, Experimenter)
        .join(Experimenter, Experimenter.id == LoginSession.experimenter_id)
        .where(LoginSession.token_sha256 == sha256(token))
    ).first()
    if row is None:
        return None
    login, person = row
    if login.ended_at is not None or not person.active or aware(login.expires_at) <= utcnow():
        return None
    return Login(person.username, person.display_name, login.csrf_token)


def end_login(session: Session, token: str) -> None:
    """Log out: the cookie token stops working at once."""
    login = session.get(LoginSession, sha256(token))
    if login is not None and login.ended_at is None:
        login.ended_at = utcnow()
        person = session.get(Experimenter, login.experimenter_id)
        audit.record(session, "logout", person.username if person else "unknown")


def aware(moment: datetime) -> datetime:
    """SQLite hands back naive datetimes; every stored time is UTC."""
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)
