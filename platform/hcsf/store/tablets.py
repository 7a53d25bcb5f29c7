"""Tablet links: one participant's questionnaire after one session, without an experimenter login.

An experimenter opens a link from the dashboard once that session has been driven; its
random token (stored only as a SHA-256) reads and writes that participant's answers for
that session and nothing else, and expires at the end of the visit. Each tablet that opens
a link gets a device id of that link (`new_device_id`: a random part and its HMAC under the
link's secret, so nothing is stored for it); a tap from a device id that is not the link's
is refused (`check_device`).
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.accounts import aware, sha256
from hcsf.store.base import is_driven, utcnow
from hcsf.store.models import Participant, Study
from hcsf.store.participants import get_participant
from hcsf.store.session_models import SessionRun, TabletToken

TABLET_LIFETIME = timedelta(hours=3)
"""A visit's length, with room to spare: three sessions and their questionnaires."""


DEVICE_ID = re.compile(r"d[0-9a-f]{16}\.[0-9a-f]{16}")
"""What a device id looks like: `d`, 16 random hex digits, `.`, 16 hex digits of their HMAC."""


class TabletError(HcsfError):
    """A tablet link is refused: unknown, expired, or its questionnaire is not due."""


class DeviceError(TabletError):
    """A tap's device id is malformed or was not made for this tablet link."""


@dataclass(frozen=True)
class TabletScope:
    """What one tablet token may touch: this participant's questionnaire after this session."""

    study_id: str
    code: str
    session: int
    csrf_token: str
    opened_at: datetime
    """When the link was opened: no tap on it can be older."""


def open_tablet(
    session: Session, protocol: Protocol, study: Study, code: str, number: int, actor: str
) -> str:
    """A new tablet link token for participant `code`'s questionnaire after session `number`;
    refused until that session has been driven (its run is no longer running)."""
    protocol.session(number)
    participant = get_participant(session, study.id, code)
    run = session.scalar(
        select(SessionRun).where(
            SessionRun.participant_id == participant.id, SessionRun.session == number
        )
    )
    if not is_driven(None if run is None else run.status):
        state = "not started" if run is None else "still running"
        raise TabletError(
            f"the questionnaire after session {number} of {code!r} is not due: the session is {state}"
        )
    token = secrets.token_urlsafe(24)
    now = utcnow()
    session.add(
        TabletToken(
            token_sha256=sha256(token),
            study_id=study.id,
            participant_id=participant.id,
            session=number,
            csrf_token=secrets.token_urlsafe(32),
            created_by=actor,
            created_at=now,
            expires_at=now + TABLET_LIFETIME,
        )
    )
    audit.record(session, "tablet_opened", actor, study_id=study.id,
                 participant_id=participant.id, session_number=number)  # fmt: skip
    return token


_TABLET, _PERSON = TabletToken.__table__.c, Participant.__table__.c
_SCOPE = (
    select(
        _TABLET.study_id,
        _PERSON.code,
        _TABLET.session,
        _TABLET.csrf_token,
        _TABLET.created_at,
        _TABLET.expires_at,
    )
    .join_from(TabletToken.__table__, Participant.__table__, _PERSON.id == _TABLET.participant_id)
    .where(_TABLET.token_sha256 == bindparam("token_sha256"))
)
"""Every tap asks it: one Core statement on the tables, built once (no ORM objects loaded)."""


def tablet_scope(session: Session, token: str, now: datetime | None = None) -> TabletScope:
    """The participant and session a token is for; an unknown or expired token is refused."""
    row = session.execute(_SCOPE, {"token_sha256": sha256(token)}).first()
    if row is None:
        raise TabletError("this tablet link is not valid; ask the experimenter for a new one")
    study_id, code, number, csrf_token, created_at, expires_at = row
    if aware(expires_at) <= (now or utcnow()):
        raise TabletError("this tablet link has expired; ask the experimenter for a new one")
    return TabletScope(study_id, code, number, csrf_token, aware(created_at))


def _device_mac(scope: TabletScope, nonce: str) -> str:
    key = scope.csrf_token.encode()
    return hmac.new(key, f"device:{nonce}".encode(), hashlib.sha256).hexdigest()[:16]


def new_device_id(scope: TabletScope) -> str:
    """A fresh device id of this link, for a tablet opening it (each browser keeps its own)."""
    nonce = secrets.token_hex(8)
    return f"d{nonce}.{_device_mac(scope, nonce)}"


def check_device(scope: TabletScope, device_id: str) -> None:
    """Refuse a device id that is malformed or was made for another tablet link."""
    if not DEVICE_ID.fullmatch(device_id):
        raise DeviceError(
            f"device_id {device_id[:40]!r} is not a device id (GET /api/v1/tablet gives one)"
        )
    nonce, mac = device_id[1:].split(".")
    if not hmac.compare_digest(mac, _device_mac(scope, nonce)):
        raise DeviceError(
            f"device_id {device_id!r} is not one of this tablet link's; reload the page"
        )
