"""Build the RRC app: `create_app(settings)`; `uvicorn backend.main:app` serves it."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from backend.api.routes import api_router
from backend.bootstrap import ensure_admin, ensure_map
from backend.db.migrate import upgrade_head
from backend.db.session import make_engine, make_session_factory
from backend.fleet.bus import EventBus
from backend.fleet.dispatcher import HighestBatteryDispatcher
from backend.fleet.hub import FleetHub
from backend.fleet.leases import FifoLeaseScheduler
from backend.frontend import mount_frontend
from backend.settings import Settings

log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The FastAPI app; migrations, bootstrap, hub and live view run in its lifespan."""
    settings = settings or Settings()
    secret_key = settings.resolved_secret_key()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        upgrade_head(settings.database_url)
        engine = make_engine(
            settings.database_url, settings.database_pool_size, settings.database_max_overflow
        )
        sessions = make_session_factory(engine)
        ensure_admin(sessions, settings)
        ensure_map(sessions, settings)
        bus = EventBus()
        hub = FleetHub(
            settings,
            sessions,
            bus,
            HighestBatteryDispatcher(settings.min_battery_percent),
            FifoLeaseScheduler(settings.lease_timeout_s),
        )
        app.state.sessions = sessions
        app.state.bus = bus
        app.state.hub = hub
        await hub.start()
        live_view = None
        if settings.live_view_enabled:
            from backend.live_view import LiveView

            live_view = LiveView(hub, settings.live_view_host, settings.live_view_port)
            await live_view.start()
        app.state.live_view = live_view
        try:
            yield
        finally:
            if live_view is not None:
                await live_view.stop()
            await hub.stop()
            bus.close()
            engine.dispose()

    app = FastAPI(
        title="LabFleet RRC",
        version="1",
        summary="Fleet manager for multifloor lab transport robots",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.secret_key = secret_key
    app.include_router(api_router)
    if settings.live_view_enabled:
        from backend.live_proxy import router as live_router

        app.include_router(live_router)
    if not mount_frontend(app, settings.frontend_dir):
        log.info("no built frontend at %s; serving the API only", settings.frontend_dir)
    return app


def app() -> FastAPI:  # pragma: no cover - `uvicorn --factory backend.main:app`
    return create_app()
