"""The plugin's management port: one persistent TCP connection, one command at a time.

The plugin (``simulation_management_server_task`` in ``sensors_par.py``) serves one client
at a time, answers each command on the same connection and waits for the next; it never
closes it, so a reply is read until it is complete (``ReplyReader``: its brackets close),
not until the connection ends. It reads each command with one ``recv(1024)`` and compares
it whole, so two commands that arrive together are one unknown command, which ends the
connection: a command goes only after the previous one's reply, and ``reset`` (which has no
reply) is followed by a pause before the next. A reply that does not come within the
timeout closes the connection, so that it cannot be taken for the next command's reply;
the next request opens a new one. Only the four commands the plugin knows are ever sent.
"""

from __future__ import annotations

import contextlib
import socket
import time

from hcsf.rig import ac_messages as msg
from hcsf.rig.base import RigNotResponding, RigProtocolError

COMMANDS = ("reset", "get_track_info", "get_static_info", "get_config")
#: Seconds between ``reset`` and the next command, so that the two never arrive together.
AFTER_RESET = 0.2


class _Dropped(Exception):
    """The connection ended under a request (the plugin restarted or ended the race)."""


class Management:
    """Requests on the management port of ``host:port`` (connected on first use)."""

    def __init__(self, host: str, port: int, timeout: float) -> None:
        self.where = f"{host}:{port}"
        self.address = (host, port)
        self.timeout = timeout
        self.connections = 0  # connections opened (1 unless one failed or timed out)
        self._sock: socket.socket | None = None
        self._quiet_until = 0.0

    def request(self, command: str, *, retry_for: float = 0.0) -> str:
        """Send ``command``; its complete reply as text ("" for ``reset``).

        ``retry_for`` seconds of refused connections are waited out (the plugin opens this
        port a second after its ego port).
        """
        if command not in COMMANDS:
            raise ValueError(f"the plugin knows no command {command!r}")
        if self._sock is not None:  # a kept connection may be one a restarted plugin dropped
            try:
                return self._request(self._sock, command)
            except _Dropped:
                self.close()
        try:
            return self._request(self._connected(retry_for), command)
        except _Dropped as exc:
            self.close()
            raise RigNotResponding(str(exc)) from None

    def _request(self, sock: socket.socket, command: str) -> str:
        """One command and its reply on ``sock`` (``_Dropped``: the connection was gone)."""
        wait = self._quiet_until - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        try:
            sock.sendall(command.encode())
            if command == "reset":
                self._quiet_until = time.monotonic() + AFTER_RESET
                return ""
            return self._read_reply(sock, command)
        except TimeoutError:
            self.close()
            raise RigNotResponding(
                f"Assetto Corsa's management port {self.where} did not answer '{command}' "
                f"within {self.timeout:g} s"
            ) from None
        except OSError as exc:
            raise _Dropped(f"lost Assetto Corsa's management port {self.where}: {exc}") from None

    def _read_reply(self, sock: socket.socket, command: str) -> str:
        reader = msg.ReplyReader()
        deadline = time.monotonic() + self.timeout
        while True:
            sock.settimeout(max(deadline - time.monotonic(), 0.001))
            chunk = sock.recv(1 << 16)
            if not chunk:
                raise _Dropped(
                    f"Assetto Corsa's management port {self.where} closed the connection "
                    f"before answering '{command}'"
                )
            try:
                reply = reader.feed(chunk)
            except msg.MessageError as exc:
                self.close()
                raise RigProtocolError(f"'{command}' reply from {self.where}: {exc}") from None
            if reply is not None:
                break
        if reader.buf.strip():  # more than one reply: the stream is out of step
            self.close()
            raise RigProtocolError(f"'{command}' reply from {self.where} has trailing bytes")
        try:
            return msg.decode_text(reply, msg.MAX_REPLY)
        except msg.MessageError as exc:
            raise RigProtocolError(f"'{command}' reply from {self.where}: {exc}") from None

    def _connected(self, retry_for: float) -> socket.socket:
        if self._sock is not None:
            return self._sock
        deadline = time.monotonic() + retry_for
        while True:
            try:
                sock = socket.create_connection(self.address, timeout=self.timeout)
                break
            except ConnectionRefusedError as exc:
                if time.monotonic() >= deadline:
                    raise RigNotResponding(
                        f"cannot reach Assetto Corsa at {self.where}: {exc}"
                    ) from None
                time.sleep(0.1)
            except OSError as exc:
                raise RigNotResponding(
                    f"cannot reach Assetto Corsa at {self.where}: {exc}"
                ) from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        self.connections += 1
        return sock

    def close(self) -> None:
        """Close the connection (the next request opens a new one)."""
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.close()
            self._sock = None
