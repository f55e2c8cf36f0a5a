"""Request body limit for everything but file uploads (issue 18, HTTP hygiene).

Uploads (multipart/form-data) have their own limit, UPLOAD_MAX_BYTES, checked while they are
spooled to disk. Every other body (JSON, forms) is refused past BODY_MAX_BYTES with 413 and a
problem+json that says the limit: by its Content-Length before anything is read, or, for a
chunked body, as soon as the bytes received pass the limit. Nothing of it reaches a route.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send


class TooLarge(Exception):
    pass


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or _is_upload(scope):
            await self.app(scope, receive, send)
            return
        declared = _content_length(scope)
        if declared is not None and declared > self.max_bytes:
            await self._refuse(send)
            return
        seen, over, started = 0, False, False

        async def counted() -> Message:
            nonlocal seen, over
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    over = True
                    raise TooLarge
            return message

        async def tracked(message: Message) -> None:
            # the app's own answer to the interrupted body (FastAPI: 400 "error parsing the
            # body") is replaced by the 413
            nonlocal started
            if over:
                if not started:
                    started = True
                    await self._refuse(send)
                return
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted, tracked)
        except TooLarge:
            if not started:
                await self._refuse(send)

    async def _refuse(self, send: Send) -> None:
        body = json.dumps(
            {
                "type": "about:blank",
                "title": "Request body too large",
                "status": 413,
                "detail": f"request bodies are limited to {self.max_bytes} bytes "
                "(BODY_MAX_BYTES; file uploads: UPLOAD_MAX_BYTES)",
            }
        ).encode()
        headers = [(b"content-type", b"application/problem+json"), (b"connection", b"close")]
        await send({"type": "http.response.start", "status": 413, "headers": headers})
        await send({"type": "http.response.body", "body": body})


def _header(scope: Scope, name: bytes) -> bytes | None:
    return next((v for k, v in scope.get("headers", []) if k.lower() == name), None)


def _is_upload(scope: Scope) -> bool:
    ctype = _header(scope, b"content-type") or b""
    return ctype.lower().startswith(b"multipart/form-data")


def _content_length(scope: Scope) -> int | None:
    raw = _header(scope, b"content-length")
    try:
        return int(raw) if raw is not None else None
    except ValueError:
        return None
