"""RequestQueue: a bounded number of requests in progress, the health check never waits."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from backend.middleware import RequestQueue

HEALTH = "/api/v1/health"


def _scope(path: str, kind: str = "http") -> dict[str, Any]:
    return {"type": kind, "path": path, "method": "GET", "headers": []}


class _SlowApp:
    """An app whose HTTP answers wait until `release` is set (except the health check)."""

    def __init__(self) -> None:
        self.release = asyncio.Event()
        self.started: list[str] = []

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        self.started.append(scope["path"])
        if scope["path"] != HEALTH and scope["type"] == "http":
            await self.release.wait()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"{}"})


async def _call(queue: RequestQueue, path: str, kind: str = "http") -> list[dict[str, Any]]:
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b""}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    await queue(_scope(path, kind), receive, send)
    return sent


def test_requests_beyond_the_limit_wait_and_health_does_not() -> None:
    async def scenario() -> None:
        app = _SlowApp()
        queue = RequestQueue(app, limit=2, wait_s=5, express=frozenset({HEALTH}))
        first = [asyncio.create_task(_call(queue, f"/api/v1/jobs/{n}")) for n in range(3)]
        await asyncio.sleep(0.05)
        assert app.started == ["/api/v1/jobs/0", "/api/v1/jobs/1"]  # the third waits
        health = await asyncio.wait_for(_call(queue, HEALTH), 1)
        assert health[0]["status"] == 200
        sockets = await asyncio.wait_for(_call(queue, "/api/v1/events", "websocket"), 1)
        assert sockets[0]["status"] == 200  # websockets are not queued either
        app.release.set()
        answers = await asyncio.gather(*first)
        assert [a[0]["status"] for a in answers] == [200, 200, 200]
        assert app.started[-1] == "/api/v1/jobs/2"

    asyncio.run(scenario())


def test_a_request_that_waits_too_long_gets_503_with_retry_after() -> None:
    async def scenario() -> None:
        app = _SlowApp()
        queue = RequestQueue(app, limit=1, wait_s=0.1, express=frozenset({HEALTH}))
        holder = asyncio.create_task(_call(queue, "/api/v1/jobs/1"))
        await asyncio.sleep(0.02)
        refused = await asyncio.wait_for(_call(queue, "/api/v1/jobs/2"), 2)
        assert refused[0]["status"] == 503
        assert (b"retry-after", b"1") in refused[0]["headers"]
        assert "busy" in json.loads(refused[1]["body"])["detail"]
        assert app.started == ["/api/v1/jobs/1"]  # the refused request never ran
        app.release.set()
        assert (await holder)[0]["status"] == 200
        # The slot was given back: the next request runs at once.
        app.release = asyncio.Event()
        app.release.set()
        assert (await asyncio.wait_for(_call(queue, "/api/v1/jobs/3"), 1))[0]["status"] == 200

    asyncio.run(scenario())
