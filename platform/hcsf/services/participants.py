"""Registering and assigning participants, and opening a tablet link for one.

Example::

    register(engine, protocol, "P001", 3, actor="alice")
    assign(engine, protocol, "P001", actor="alice").arm              # "hcsf"
    assign(engine, protocol, "P002", "alice", arm="lrsf", reason="pilot").kind  # "override"
"""

from __future__ import annotations

from sqlalchemy import Engine

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store.db import transaction
from hcsf.store.models import Assignment
from hcsf.store.participants import add_participant
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import assign as allocate
from hcsf.study.assignment import override


def register(engine: Engine, protocol: Protocol, code: str, skill: int, actor: str) -> None:
    """Register participant ``code`` with a level of the skill scale (the study is made on the
    first registration); one transaction and its audit row."""
    with transaction(engine) as s:
        study = ensure_study(s, protocol, actor)
        add_participant(s, study.id, code, skill, actor)


def assign(
    engine: Engine,
    protocol: Protocol,
    code: str,
    actor: str,
    arm: str | None = None,
    reason: str | None = None,
) -> Assignment:
    """Allocate ``code`` by the protocol's method, or put them in ``arm`` by hand with a
    ``reason`` (an override); one transaction and its audit row."""
    if arm is None and reason is not None:
        raise HcsfError("--reason applies only with --override")
    with transaction(engine) as s:
        study = ensure_study(s, protocol, actor)
        if arm is None:
            return allocate(s, protocol, study, code, actor)
        return override(s, protocol, study, code, arm, reason or "", actor)


def tablet_link(engine: Engine, protocol: Protocol, code: str, number: int, actor: str) -> str:
    """A new tablet link token for ``code``'s questionnaire after session ``number`` (refused
    until that session was driven)."""
    from hcsf.store.tablets import open_tablet

    with transaction(engine) as s:
        study = ensure_study(s, protocol, actor)
        return open_tablet(s, protocol, study, code, number, actor)
