"""Web security pieces that need no database: loopback checks, the login rate limit,
the one-time set-up link, CSRF comparison and the headers every response carries."""

from __future__ import annotations

import hmac
import ipaddress
import secrets
import threading
import time
from collections import deque

from starlette.types import ASGIApp, Message, Receive, Scope, Send

LOGIN_COOKIE = "hcsf_login"
FORM_COOKIE = "hcsf_form"
"""A random value in a cookie that the login and set-up forms repeat (double-submit CSRF)."""


def is_loopback(host: str | None) -> bool:
    """Whether `host` (an address or 'localhost') is this machine only."""
    if host is None:
        return False
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def same_token(given: str | None, expected: str | None) -> bool:
    """Constant-time comparison; a missing token never matches."""
    return bool(given) and bool(expected) and hmac.compare_digest(given, expected)


class LoginRateLimit:
    """At most `attempts` failed logins per client address within `window_s`; then refused
    until the oldest failure leaves the window. Kept in memory: a restart clears it."""

    def __init__(self, attempts: int = 5, window_s: float = 300.0) -> None:
        self.attempts, self.window_s = attempts, window_s
        self._failures: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, client: str, now: float) -> deque[float]:
        failures = self._failures.setdefault(client, deque())
        while failures and failures[0] <= now - self.window_s:
            failures.popleft()
        return failures

    def retry_after(self, client: str) -> int:
        """Seconds until `client` may try again; 0 when it may now."""
        now = time.monotonic()
        with self._lock:
            failures = self._recent(client, now)
            if len(failures) < self.attempts:
                return 0
            return max(1, int(failures[0] + self.window_s - now + 0.999))

    def failed(self, client: str) -> None:
        with self._lock:
            self._recent(client, time.monotonic()).append(time.monotonic())

    def succeeded(self, client: str) -> None:
        with self._lock:
            self._failures.pop(client, None)


class SetupLink:
    """The one-time link where the first experimenter creates their account: a random
    token, valid once, for this server process only."""

    def __init__(self) -> None:
        self.token: str | None = secrets.token_urlsafe(24)
        self.lock = threading.Lock()
        """Held while an account is made from the link, so two submissions cannot both use it."""

    def matches(self, token: str) -> bool:
        return self.token is not None and same_token(token, self.token)

    def spend(self) -> None:
        """The link has made its account: it never works again."""
        self.token = None


class SecurityHeaders:
    """Add `headers` to every HTTP response that does not set them itself.

    Plain ASGI, not Starlette's BaseHTTPMiddleware (which runs each request in a task group
    of its own with streams between: CPU that every tablet tap paid).
    """

    def __init__(self, app: ASGIApp, headers: dict[str, str]) -> None:
        self.app = app
        self.headers = [
            (k.lower().encode("latin-1"), v.encode("latin-1")) for k, v in headers.items()
        ]

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                own = list(message.get("headers", []))
                present = {bytes(key).lower() for key, _ in own}
                own += [(k, v) for k, v in self.headers if k not in present]
                message = {**message, "headers": own}
            await send(message)

        await self.app(scope, receive, send_with_headers)
