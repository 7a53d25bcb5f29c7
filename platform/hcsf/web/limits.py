"""What the JSON API refuses before a route runs: bodies over a size limit, and requests
that do not match the schema (said in one line: which field, and what is wrong with it)."""

from __future__ import annotations

import json

from fastapi.exceptions import RequestValidationError
from starlette.types import ASGIApp, Message, Receive, Scope, Send

MAX_BODY_BYTES = 4096
"""An answer is a few dozen bytes; nothing the API takes comes near this."""


class BodyLimit:
    """Answer 413 to a request under `prefix` whose body is over `limit` bytes, whether it
    says so in Content-Length or sends it in chunks; the route never sees such a request."""

    def __init__(self, app: ASGIApp, prefix: str, limit: int = MAX_BODY_BYTES) -> None:
        self.app, self.prefix, self.limit = app, prefix, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not scope["path"].startswith(self.prefix):
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.limit):
            await _too_large(send, self.limit)
            return
        body, more = b"", True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > self.limit:
                await _too_large(send, self.limit)
                return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


async def _too_large(send: Send, limit: int) -> None:
    payload = json.dumps({"detail": f"the request body is over the limit of {limit} bytes"})
    await send({"type": "http.response.start", "status": 413,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(payload)).encode())]})  # fmt: skip
    await send({"type": "http.response.body", "body": payload.encode()})


def validation_message(exc: RequestValidationError) -> tuple[int, str]:
    """The status and one line for a request that does not match the schema: 400 for a body
    that is not JSON at all, 422 naming the first field that is wrong otherwise."""
    errors = exc.errors()
    first = errors[0] if errors else {"loc": (), "msg": "invalid request", "type": ""}
    if first.get("type") == "json_invalid":
        return (
            400,
            f"the request body is not valid JSON ({first.get('ctx', {}).get('error', 'malformed')})",
        )
    where = ".".join(str(part) for part in first.get("loc", ()) if part != "body") or "body"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return 422, f"{where}: {first.get('msg', 'invalid')}{more}"
