"""The one drive view that steers the rig, and what its connection counted.

A rig has one screen and one wheel: ``DriveLink.attach`` lets one drive view connect and
refuses a second (saying which one holds the rig, and since when) until the first is gone.
The counters are what the experimenter sees on ``/drive/status``: inputs applied, messages
refused and why, the page's frame rate, dropped connections. They start again for each
session (``for_session``).
"""

from __future__ import annotations

import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from hcsf.web.drive_messages import InputMessage


@dataclass
class LinkCounters:
    """One session's drive-view connection, counted (read by the experimenter's status page)."""

    session: tuple[str, int] | None = None
    inputs: int = 0
    ignored: int = 0
    """Inputs that arrived while no person's session could take them (none running, a synthetic
    driver, or an ended session): well-formed, not applied."""
    refused: int = 0
    reasons: deque[str] = field(default_factory=lambda: deque(maxlen=20))
    drops: int = 0
    fps: float | None = None
    last_input: InputMessage | None = None
    last_input_at: float | None = None
    """``time.monotonic()`` when the newest input was applied."""

    def as_json(self, now: float | None = None) -> dict[str, object]:
        now = time.monotonic() if now is None else now
        age = None if self.last_input_at is None else round((now - self.last_input_at) * 1000, 1)
        return {
            "inputs": self.inputs,
            "ignored": self.ignored,
            "refused": self.refused,
            "last_refusals": list(self.reasons),
            "drops": self.drops,
            "fps": self.fps,
            "last_input_age_ms": age,
            "last_input": None if self.last_input is None else list(self.last_input.u),
        }


class DriveLink:
    """Who holds the rig's drive view, and the counters of the current session (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._holder: str | None = None
        self.peer: str = ""
        self.since: float | None = None
        self.counters = LinkCounters()

    def attach(self, peer: str) -> tuple[str | None, str]:
        """(token, '') for the new holder, or (None, why it is refused) while one is connected."""
        with self._lock:
            if self._holder is not None:
                since = time.strftime("%H:%M:%S", time.localtime(self.since or 0))
                return None, (
                    f"another drive view is already connected to this rig (from {self.peer}, "
                    f"since {since}); only one may steer: close it before opening this one"
                )
            self._holder = secrets.token_hex(8)
            self.peer, self.since = peer, time.time()
            return self._holder, ""

    def detach(self, token: str) -> None:
        with self._lock:
            if self._holder == token:
                self._holder, self.peer, self.since = None, "", None

    @property
    def connected(self) -> bool:
        return self._holder is not None

    def for_session(self, session: tuple[str, int] | None) -> LinkCounters:
        """The counters of ``session``, new ones when it is another than before."""
        with self._lock:
            if self.counters.session != session:
                self.counters = LinkCounters(session=session)
            return self.counters

    def status(self) -> dict[str, object]:
        """The link as the experimenter's status page shows it."""
        with self._lock:
            c = self.counters
            return {
                "connected": self._holder is not None,
                "peer": self.peer,
                "since": self.since,
                "session": None if c.session is None else {"code": c.session[0],
                                                          "number": c.session[1]},
                **c.as_json(),
            }  # fmt: skip
