"""Pure-ASGI guards that run before any route: header limits, the bearer token, the body-size limit.

They are ASGI middleware rather than dependencies so they cover every path, including the
OpenAPI document, the docs page and unknown URLs (issue 5: a token is checked on *all* routes).
The server bounds the header block itself (uvicorn's h11 ``max_incomplete_event_size``, set by
``hermite-heart serve``); :class:`HeaderLimit` adds the count, which no parser setting bounds
(issue 26: 10 000 headers were answered 200).
"""

from __future__ import annotations

import hmac
import json
from typing import Any, cast

Scope = dict[str, Any]
Message = dict[str, Any]


async def _reply(
    send: Any, status: int, detail: str, headers: list[tuple[bytes, bytes]] | None = None
) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *(headers or []),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class BearerToken:
    """Refuse requests whose ``Authorization`` is not ``Bearer <token>`` (constant-time compare).

    The scheme is case-insensitive and may be followed by several spaces (RFC 7235 §2.1:
    ``credentials = auth-scheme [ 1*SP token68 ]``; RFC 6750 §2.1 uses this grammar).
    """

    def __init__(self, app: Any, token: str) -> None:
        self.app = app
        self.expected = token.encode()

    def _authorised(self, header: bytes) -> bool:
        scheme, _, credentials = header.partition(b" ")
        given = credentials.strip(b" ")
        ok_scheme = scheme.lower() == b"bearer"
        # compare_digest on every path: no early return that times the token's prefix.
        return hmac.compare_digest(given, self.expected) and ok_scheme

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] == "http":
            values = [v for k, v in scope["headers"] if k == b"authorization"]
            if len(values) > 1:  # which one counts would depend on the proxy in front (RFC 9110 §5.3)
                await _reply(send, 400, f"{len(values)} Authorization headers; send exactly one")
                return
            given = values[0] if values else b""
            if not self._authorised(given):
                await _reply(
                    send,
                    401,
                    "missing or wrong bearer token",
                    [(b"www-authenticate", b'Bearer realm="hermite-heart"')],
                )
                return
        await self.app(scope, receive, send)


class HeaderLimit:
    """Refuse requests of more than ``max_count`` header fields or ``max_bytes`` of them (431)."""

    def __init__(self, app: Any, max_count: int, max_bytes: int) -> None:
        self.app = app
        self.max_count = max_count
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] == "http":
            headers = scope["headers"]
            if len(headers) > self.max_count:
                await _reply(
                    send, 431, f"{len(headers)} request header fields; the limit is {self.max_count}"
                )
                return
            size = sum(len(k) + len(v) + 4 for k, v in headers)  # "name: value\r\n"
            if size > self.max_bytes:
                await _reply(send, 431, f"request headers of {size} bytes; the limit is {self.max_bytes}")
                return
        await self.app(scope, receive, send)


class BodyLimit:
    """Refuse bodies over ``max_bytes``: by ``Content-Length`` at once, else while streaming."""

    def __init__(self, app: Any, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None:
            try:
                declared = int(length)
            except ValueError:
                await _reply(send, 400, "malformed Content-Length header")
                return
            if declared > self.max_bytes:
                await _reply(
                    send, 413, f"request body of {declared} bytes exceeds the limit of {self.max_bytes}"
                )
                return
            await self.app(scope, receive, send)
            return
        # No Content-Length (chunked upload): buffer up to the limit, then replay the body.
        # Raising from inside receive() would meet Starlette's error middleware first (a 500).
        chunks: list[bytes] = []
        seen = 0
        more = True
        while more:
            message: Message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            seen += len(chunk)
            if seen > self.max_bytes:
                await _reply(send, 413, f"request body exceeds the limit of {self.max_bytes} bytes")
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": b"".join(chunks), "more_body": False}
            return cast(Message, await receive())

        await self.app(scope, replay, send)
