"""Security headers on every response (issue 18, HTTP hygiene).

One Content-Security-Policy fits the dashboard (its scripts are files of StartLab: htmx,
Plotly, the page modules; Plotly and htmx set inline styles). Two places need more and get
it alone: viser's client under /viewer/ (one self-contained HTML file with inline scripts,
web workers and WebAssembly) and the API docs (/docs, /redoc: an inline start-up script).
Every response also carries nosniff, a same-origin referrer policy and frames from this
origin only.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

BASE = {
    "default-src": "'self'",
    "script-src": "'self'",
    "style-src": "'self' 'unsafe-inline'",
    "img-src": "'self' data: blob:",
    "font-src": "'self' data:",
    "connect-src": "'self'",
    "frame-src": "'self'",
    "worker-src": "'self'",
    "frame-ancestors": "'self'",
    "base-uri": "'self'",
    "form-action": "'self'",
    "object-src": "'none'",
}
# path prefix -> what that page needs beyond BASE
EXTRA = {
    "/viewer/": {
        "script-src": "'self' 'unsafe-inline' 'unsafe-eval' 'wasm-unsafe-eval' blob:",
        "worker-src": "'self' blob:",
        "connect-src": "'self' data: blob:",
    },
    "/docs": {"script-src": "'self' 'unsafe-inline'"},
    "/redoc": {"script-src": "'self' 'unsafe-inline'", "worker-src": "'self' blob:"},
}


def policy(path: str) -> str:
    rules = dict(BASE)
    for prefix, extra in EXTRA.items():
        if path.startswith(prefix):
            rules.update(extra)
    return "; ".join(f"{k} {v}" for k, v in rules.items())


class SecurityHeaders:
    """Pure ASGI middleware (streams and server-sent events pass through untouched)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        extra = [
            (b"content-security-policy", policy(scope.get("path", "")).encode()),
            (b"x-content-type-options", b"nosniff"),
            (b"referrer-policy", b"same-origin"),
            (b"x-frame-options", b"SAMEORIGIN"),
        ]

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                names = {k.lower() for k, _ in message.get("headers", [])}
                headers = list(message.get("headers", []))
                headers += [(k, v) for k, v in extra if k not in names]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)
