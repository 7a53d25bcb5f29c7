"""A UDP relay between the adapter and the plugin's ego port, for faults the plugin never makes.

The adapter talks to the relay's port as if it were the plugin's; the relay passes every
datagram on, both ways. On the way to the adapter it can drop, duplicate or hold back (and
send after the next one) state datagrams, drawn from a seeded generator and logged, and
``inject`` sends raw bytes to the adapter as if the plugin had sent them.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
from dataclasses import dataclass

import numpy as np


@dataclass
class Faults:
    """Shares of state datagrams dropped, duplicated and held back (exclusive per datagram)."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    seed: int = 0


@dataclass
class FaultLog:
    """What the relay did to the plugin's state datagrams."""

    states: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0


class UdpRelay:
    """Relays ``127.0.0.1:port`` (``port`` attribute) to the plugin's ego port."""

    def __init__(self, plugin_port: int, faults: Faults | None = None) -> None:
        self.plugin = ("127.0.0.1", plugin_port)
        self.faults = faults or Faults()
        self.log = FaultLog()
        self._rng = np.random.default_rng(self.faults.seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.adapter: tuple[str, int] | None = None
        self._held: bytes | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def inject(self, raw: bytes) -> None:
        """Send ``raw`` to the adapter as if the plugin had sent it."""
        assert self.adapter is not None, "the adapter has not spoken yet"
        self.front.sendto(raw, self.adapter)

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                with contextlib.suppress(OSError):
                    data, addr = sock.recvfrom(65536)
                    if sock is self.front:
                        self.adapter = addr
                        self.back.sendto(data, self.plugin)
                    elif self.adapter is not None:
                        self._to_adapter(data)

    def _to_adapter(self, data: bytes) -> None:
        if not data.startswith(b"{"):  # identified, disconnect: passed as they are
            self.front.sendto(data, self.adapter)
            return
        f, log = self.faults, self.log
        log.states += 1
        draw = self._rng.random()
        out: list[bytes] = []
        if draw < f.loss:
            log.dropped += 1
        elif draw < f.loss + f.duplicate:
            log.duplicated += 1
            out = [data, data]
        elif draw < f.loss + f.duplicate + f.reorder and self._held is None:
            log.reordered += 1
            self._held = data
        else:
            out = [data]
        if out and self._held is not None:
            out.append(self._held)  # the held one arrives after a newer one
            self._held = None
        for d in out:
            self.front.sendto(d, self.adapter)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.front.close()
        self.back.close()
