"""Build the RRC app: `create_app(settings)`; `uvicorn backend.main:app` serves it."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from anyio import to_thread
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.middleware.gzip import DEFAULT_EXCLUDED_CONTENT_TYPES, GZipMiddleware

from backend import heap
from backend.api.principals import Principals
from backend.api.responses import document_errors, validation_failed
from backend.api.routes import ROUTERS, api_router
from backend.api.routes.map_survey import SHEET_MEDIA_TYPES
from backend.api.sockets import OpenSockets
from backend.api.throttle import LoginThrottle, Offenders
from backend.api.tickets import Tickets
from backend.bootstrap import ensure_admin, ensure_map
from backend.data_dir import make_private
from backend.db.migrate import upgrade_head
from backend.db.session import make_engine, make_session_factory
from backend.failover import Leadership, StandbyGate
from backend.fleet.bus import EventBus
from backend.fleet.dispatcher import HighestBatteryDispatcher
from backend.fleet.hub import FleetHub, Overloaded
from backend.fleet.leases import FifoLeaseScheduler
from backend.fleet.store import StoreFailed
from backend.frontend import mount_frontend
from backend.logs import install_redaction, quiet_connections
from backend.middleware import RequestGuard, RequestQueue, SecurityHeaders
from backend.settings import Settings
from backend.webhooks.sender import WebhookSender

log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The FastAPI app; migrations, bootstrap, hub and live view run in its lifespan."""
    settings = settings or Settings()
    secret_key = settings.resolved_secret_key()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        install_redaction()  # after uvicorn set up its loggers
        if not settings.access_log:
            quiet_connections()
        # Blocking request work (sync routes, password hashing) runs on this many threads;
        # the pool has a connection for each; the fleet's writer is a process of its own.
        to_thread.current_default_thread_limiter().total_tokens = settings.worker_threads
        fleet = contextlib.AsyncExitStack()
        leadership: Leadership = app.state.leadership
        try:
            # Active: the fleet runs before the port opens. Standby: it starts on a takeover.
            await leadership.start(lambda: _start_fleet(app, settings, fleet))
            yield
        finally:
            await leadership.stop()
            await fleet.aclose()  # while this server still holds the lock
            await leadership.release()

    app = FastAPI(
        # No telemetry leaves a lab (and its per-request checks cost time).
        telemetry={"tracing": False, "metrics": False, "logs": False},
        title="LabFleet RRC",
        version="1",
        summary="Fleet manager for multifloor lab transport robots",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.secret_key = secret_key
    app.state.leadership = Leadership(
        settings.database_url, settings.failover_poll_s, settings.failover_check_s
    )
    app.state.offenders = Offenders(
        limit=settings.offender_failures, trusted=frozenset(settings.trusted_proxies)
    )
    app.state.tickets = Tickets()
    # Set by `labfleet serve`, the app's own process: its connections can be handed to
    # robot gateways, and its heap is settled once the fleet runs (backend/heap.py).
    app.state.own_process = False
    app.state.robot_gateways = None
    app.state.login_throttle = LoginThrottle(offenders=app.state.offenders)
    app.add_exception_handler(RequestValidationError, validation_failed)
    app.add_exception_handler(Overloaded, _unavailable)
    app.add_exception_handler(StoreFailed, _unavailable)
    app.add_middleware(
        RequestGuard,
        max_body_bytes=settings.max_body_bytes,
        body_timeout_s=settings.body_timeout_s,
        max_json_depth=settings.max_json_depth,
    )
    app.add_middleware(StandbyGate, leadership=app.state.leadership)  # before any body
    app.add_middleware(
        RequestQueue,
        limit=settings.max_concurrent_requests,
        wait_s=settings.request_queue_wait_s,
        express=frozenset({f"{api_router.prefix}/health"}),
    )
    if settings.gzip_min_bytes:
        # Websockets pass through it untouched; event streams and packed files (XLSX is a
        # zip) are not compressed again; large bodies are compressed off the event loop.
        app.add_middleware(
            GZipMiddleware,
            minimum_size=settings.gzip_min_bytes,
            compresslevel=6,
            exclude_content_types=(*DEFAULT_EXCLUDED_CONTENT_TYPES, SHEET_MEDIA_TYPES["xlsx"]),
        )
    app.add_middleware(SecurityHeaders)  # outermost: also on the guard's 408/413/422
    app.include_router(api_router)
    document_errors(app, ROUTERS, api_router.prefix)
    if settings.live_view_enabled:
        from backend.live_proxy import router as live_router

        app.include_router(live_router)
    if not mount_frontend(app, settings.frontend_dir):
        log.info("no built frontend at %s; serving the API only", settings.frontend_dir)
    return app


async def _start_fleet(app: FastAPI, settings: Settings, fleet: contextlib.AsyncExitStack) -> None:
    """Migrate, bootstrap, load the fleet from the database and run it (and the live view);
    what stops them again goes on `fleet`."""
    await asyncio.to_thread(upgrade_head, settings.database_url)
    await asyncio.to_thread(make_private, settings.data_dir, settings.database_url)
    engine = make_engine(
        settings.database_url,
        settings.sqlite_synchronous,
        settings.database_pool_size or settings.worker_threads + 2,
        settings.database_max_overflow,
    )
    fleet.callback(engine.dispose)
    sessions = make_session_factory(engine)
    await asyncio.to_thread(ensure_admin, sessions, settings)
    await asyncio.to_thread(ensure_map, sessions, settings)
    bus = EventBus(settings.events_interval_s)
    fleet.push_async_callback(bus.close)
    hub = FleetHub(
        settings,
        sessions,
        bus,
        HighestBatteryDispatcher(settings.min_battery_percent),
        FifoLeaseScheduler(),
    )
    app.state.sessions = sessions
    app.state.principals = Principals(sessions, app.state.secret_key)
    app.state.sockets = OpenSockets()
    app.state.bus = bus
    app.state.hub = hub
    await hub.start()
    if settings.robot_gateway_processes and app.state.own_process:
        from backend.gateway.link import RobotGateways

        gateways = RobotGateways(hub, app.state.offenders, settings)
        await gateways.start()
        # Stopped after the hub, which says goodbye to each robot through them first.
        fleet.push_async_callback(gateways.stop)
        fleet.push_async_callback(hub.stop)
        app.state.robot_gateways = gateways
        fleet.callback(setattr, app.state, "robot_gateways", None)  # no more hand-overs
    else:
        fleet.push_async_callback(hub.stop)
    loop = asyncio.get_running_loop()

    def webhook_failing(text: str) -> None:  # called on the sender's thread
        asyncio.run_coroutine_threadsafe(
            hub.submit(hub.alerts.raise_, "webhook_failing", text), loop
        )

    sender = WebhookSender(settings, sessions, hub.store, hub.outbox, webhook_failing)
    hub.outbox.on_recorded = lambda: hub.store.then(sender.wake)
    fleet.push_async_callback(sender.stop)  # before the hub and its store stop
    await sender.start()  # (stopped even if this start is cancelled: a takeover cut short)
    app.state.webhooks = sender
    app.state.vda5050 = None
    if settings.vda5050_broker_url:  # VDA 5050 vehicles as robots of this hub (issue 22)
        from backend.vda5050.bridge import Vda5050Bridge

        bridge = Vda5050Bridge(hub, settings)
        await bridge.start()
        fleet.push_async_callback(bridge.stop)  # before the hub stops
        app.state.vda5050 = bridge
    app.state.live_view = None
    if settings.live_view_enabled:
        from backend.live_view import LiveView

        live_view = LiveView(
            hub, settings.live_view_host, settings.live_view_port, settings.live_view_rate_hz
        )
        await live_view.start()
        fleet.push_async_callback(live_view.stop)
        app.state.live_view = live_view
    if app.state.own_process:
        heap.settle()  # modules, app and fleet, as loaded, out of the collector's way


async def _unavailable(request: Request, exc: Exception) -> JSONResponse:
    """The fleet is overloaded or its database unavailable: try again shortly (nothing
    was acknowledged, so nothing is lost)."""
    return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": "1"})


def app() -> FastAPI:  # pragma: no cover - `uvicorn --factory backend.main:app`
    return create_app()
