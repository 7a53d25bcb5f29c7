"""The experimenter's handle on a running session: pause, resume and abort from any thread.

The web app (or the CLI's Ctrl-C handler) calls ``pause``, ``resume`` and ``abort`` from its
own thread; the session loop only reads the flags between ticks and waits while paused, so a
call never blocks the loop and the loop never blocks the caller.
"""

from __future__ import annotations

import threading


class SessionControl:
    """Thread-safe pause / resume / abort flags of one session run, with the reason shown.

    ``paused_by`` is ``"experimenter"`` or ``"rig"`` (a rig that stopped answering pauses the
    session itself); ``message`` says why, for a dashboard or the CLI.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._running = threading.Event()
        self._running.set()
        self.aborted = threading.Event()
        self.paused_by: str | None = None
        self.message: str = ""
        self.pauses = 0

    def pause(
        self, message: str = "paused by the experimenter", *, by: str = "experimenter"
    ) -> None:
        """Hold the session after the current tick (no tick is recorded while paused)."""
        with self._lock:
            if self._running.is_set():
                self.pauses += 1
            self.paused_by, self.message = by, message
            self._running.clear()

    def resume(self) -> None:
        """Go on driving from the next tick."""
        with self._lock:
            self.paused_by, self.message = None, ""
            self._running.set()

    def abort(self, message: str = "aborted by the experimenter") -> None:
        """End the session after the current tick as ``aborted``; its data is kept."""
        with self._lock:
            self.message = message
            self.aborted.set()
            self._running.set()  # wake a paused loop so that it can end

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    def wait_while_paused(self, timeout: float | None = None) -> bool:
        """Block while paused (up to ``timeout`` s); True once running or aborted."""
        return self._running.wait(timeout)
