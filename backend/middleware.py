"""ASGI middleware every HTTP request passes: a turn in the queue, body limits, JSON depth,
security headers.

`RequestGuard` reads each request body before the app sees it, with a size cap (413), a
deadline for the whole body (408: a client that trickles its body holds no task for long)
and, for JSON bodies, a nesting cap (422 naming the body): Python's JSON parser recurses,
so a body nested 1,500 deep was a 500 on any route, including the login. `SecurityHeaders`
adds a Content-Security-Policy and the other browser hardening headers to every response.
Both are pure ASGI (no BaseHTTPMiddleware), and websockets pass through untouched.
"""

from __future__ import annotations

import asyncio
import base64
import hashlib
import json
import re
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from starlette.datastructures import Headers, MutableHeaders

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

# A JSON string (with escapes) or one bracket; brackets inside strings are skipped.
_JSON_TOKENS = re.compile(rb'"(?:[^"\\]|\\.)*"|[\[\]{}]')


def json_depth_exceeds(body: bytes, limit: int) -> bool:
    """Whether the JSON text `body` nests arrays and objects more than `limit` deep.

    A scan over strings and brackets only (no parse), linear in the body's length.
    """
    if body.count(b"[") + body.count(b"{") <= limit:
        return False
    depth = 0
    for token in _JSON_TOKENS.finditer(body):
        char = token.group()[:1]
        if char in (b"[", b"{"):
            depth += 1
            if depth > limit:
                return True
        elif char in (b"]", b"}"):
            depth -= 1
    return False


def _is_json(content_type: str) -> bool:
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or media.endswith("+json")


async def send_json(
    send: Send,
    status: int,
    detail: Any,
    *,
    close: bool = False,
    headers: list[tuple[bytes, bytes]] | None = None,
) -> None:
    """Send `{"detail": detail}` as the whole response (the API's one error shape)."""
    body = json.dumps({"detail": detail}).encode()
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", b"%d" % len(body)),
        *(headers or []),
    ]
    if close:
        headers.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class RequestQueue:
    """At most `limit` HTTP requests are worked on at once; the others wait their turn.

    Every request in progress adds its steps to each turn of the event loop: with 64
    clients submitting jobs back to back, a turn took ~200 ms and `/health` answered in
    seconds. A request waiting here costs nothing per turn, and throughput stays what the
    CPU allows. Paths in `express` (the health check a load balancer polls) never wait. A
    request that waits longer than `wait_s` is answered 503 with Retry-After (nothing was
    done, so nothing is lost). Websockets pass through: they hold a connection for hours.
    """

    def __init__(self, app: ASGIApp, *, limit: int, wait_s: float, express: frozenset[str]) -> None:
        self.app = app
        self.wait_s = wait_s
        self.express = express
        self._slots = asyncio.Semaphore(limit) if limit else None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if self._slots is None or scope["type"] != "http" or scope["path"] in self.express:
            await self.app(scope, receive, send)
            return
        try:
            async with asyncio.timeout(self.wait_s):
                await self._slots.acquire()
        except TimeoutError:
            message = f"the server is busy: no turn within {self.wait_s:g} s, try again"
            await send_json(send, 503, message, headers=[(b"retry-after", b"1")])
            return
        try:
            await self.app(scope, receive, send)
        finally:
            self._slots.release()


class _TooLarge(Exception):
    pass


class RequestGuard:
    """Read the whole request body first: at most `max_body_bytes`, within `body_timeout_s`.

    JSON bodies nested deeper than `max_json_depth` are answered 422 before any parser runs.
    """

    def __init__(
        self, app: ASGIApp, *, max_body_bytes: int, body_timeout_s: float, max_json_depth: int
    ) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes
        self.body_timeout_s = body_timeout_s
        self.max_json_depth = max_json_depth

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        declared = headers.get("content-length", "")
        if declared.isdigit() and int(declared) > self.max_body_bytes:
            await self._too_large(send)
            return
        try:
            async with asyncio.timeout(self.body_timeout_s):
                body, disconnected = await self._read(receive)
        except TimeoutError:
            message = f"the request body did not arrive within {self.body_timeout_s:g} s"
            await send_json(send, 408, message, close=True)
            return
        except _TooLarge:
            await self._too_large(send)
            return
        if disconnected:
            return
        problem = self._json_problem(body) if _is_json(headers.get("content-type", "")) else None
        if problem is not None:
            await send_json(send, 422, [{"loc": ["body"], "msg": problem[1], "type": problem[0]}])
            return
        await self.app(scope, _replay(body, receive), send)

    def _json_problem(self, body: bytes) -> tuple[str, str] | None:
        """(type, message) of a JSON body no parser should see, or None."""
        try:
            body.decode("utf-8")
        except UnicodeDecodeError as exc:  # FastAPI would answer 400
            return "json_invalid", f"JSON body is not UTF-8 (byte {exc.start})"
        if json_depth_exceeds(body, self.max_json_depth):
            return "json_too_deep", f"JSON nested deeper than {self.max_json_depth} levels"
        return None

    async def _read(self, receive: Receive) -> tuple[bytes, bool]:
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return b"", True
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                raise _TooLarge
            chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks), False

    async def _too_large(self, send: Send) -> None:
        limit_mb = self.max_body_bytes / (1024 * 1024)
        message = f"the request body is larger than {limit_mb:g} MB"
        await send_json(send, 413, {"message": message}, close=True)


def _replay(body: bytes, receive: Receive) -> Receive:
    """A `receive` that gives the app the body read already, then the client's disconnect."""
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay


# ------------------------------------------------------------ security headers

# The web app (frontend/dist): its own scripts and styles only, no inline code; the events
# websocket is same-origin ('self' covers ws: and wss: to the same host, CSP level 3); the
# live view is framed from /live/. Images may be data: URLs (icons in the CSS).
APP_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "font-src 'self'; connect-src 'self'; frame-src 'self'; frame-ancestors 'self'; "
    "base-uri 'self'; form-action 'self'; object-src 'none'"
)
# The live 3D view (viser's client, proxied under /live/): its one HTML file unpacks its
# code from an inline script into inline <script> and <style> elements, compiles WASM and
# evaluates strings as code, so it needs 'unsafe-inline' and 'unsafe-eval' (found by
# tests/browser/test_security_headers.py). It is only ever framed by the app.
LIVE_POLICY = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' 'unsafe-eval' blob:; "
    "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
    "connect-src 'self' data: blob:; worker-src 'self' blob:; frame-ancestors 'self'; "
    "base-uri 'self'; object-src 'none'"
)
# FastAPI's /docs and /redoc load Swagger UI / ReDoc from a CDN; the one inline script of
# /docs is allowed by its hash (filled in per response).
DOCS_POLICY = (
    "default-src 'self'; script-src 'self' https://cdn.jsdelivr.net {hashes}; "
    "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net https://fonts.googleapis.com; "
    "font-src 'self' https://fonts.gstatic.com; img-src 'self' data: https:; "
    "worker-src 'self' blob:; connect-src 'self'; frame-ancestors 'none'; "
    "base-uri 'self'; object-src 'none'"
)
# JSON and file downloads: nothing to run, nothing to frame.
API_POLICY = "default-src 'none'; frame-ancestors 'none'; base-uri 'none'"

COMMON_HEADERS = {
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
    "cross-origin-opener-policy": "same-origin",
    "permissions-policy": "camera=(), microphone=(), geolocation=(), payment=(), usb=()",
}
_INLINE_SCRIPT = re.compile(rb"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", re.S | re.I)


def policy_for(path: str) -> str:
    """The Content-Security-Policy for a response to `path`."""
    if path == "/live" or path.startswith("/live/"):
        return LIVE_POLICY
    if path.startswith(("/api/", "/openapi.json")):
        return API_POLICY
    if path.startswith(("/docs", "/redoc")):
        return DOCS_POLICY
    return APP_POLICY


def inline_script_hashes(html: bytes) -> str:
    """`'sha256-...'` sources for each inline <script> of an HTML page."""
    hashes = [
        "'sha256-" + base64.b64encode(hashlib.sha256(m.group(1)).digest()).decode() + "'"
        for m in _INLINE_SCRIPT.finditer(html)
    ]
    return " ".join(hashes)


class SecurityHeaders:
    """Add CSP, X-Frame-Options, nosniff and friends to every HTTP response lacking them."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        policy = policy_for(scope["path"])
        frame = "DENY" if "frame-ancestors 'none'" in policy else "SAMEORIGIN"
        if policy is DOCS_POLICY:
            await self._docs(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                _add(message, policy, frame)
            await send(message)

        await self.app(scope, receive, send_with_headers)

    async def _docs(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Buffer the (small) docs page to allow its inline script by hash."""
        start: Message | None = None
        body: list[bytes] = []

        async def buffer(message: Message) -> None:
            nonlocal start
            if message["type"] == "http.response.start":
                start = message
                return
            if message["type"] != "http.response.body" or start is None:
                await send(message)
                return
            body.append(message.get("body", b""))
            if message.get("more_body", False):
                return
            html = b"".join(body)
            _add(start, DOCS_POLICY.format(hashes=inline_script_hashes(html)), "DENY")
            await send(start)
            await send({"type": "http.response.body", "body": html})

        await self.app(scope, receive, buffer)


def _add(message: Message, policy: str, frame: str) -> None:
    message.setdefault("headers", [])
    headers = MutableHeaders(scope=message)
    headers.setdefault("content-security-policy", policy.replace(" {hashes}", ""))
    headers.setdefault("x-frame-options", frame)
    for name, value in COMMON_HEADERS.items():
        headers.setdefault(name, value)
