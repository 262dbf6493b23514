"""The FastAPI application: settings → database → control loop → routers (DESIGN.md §4).

``create_app(settings)`` builds the app; its lifespan upgrades the database schema, connects the
board, starts the control loop thread and the event recorder, and on shutdown stops them and
joins the loop (the board is left in its safe state). ``app.state`` holds ``settings``, ``db``,
``loop``, ``audit`` and ``idempotency`` for the routers.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import sys
from collections.abc import AsyncIterator
from pathlib import Path

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles
from starlette.routing import NoMatchFound

from backend.api import openapi_roles, problems
from backend.api.limits import BodyLimit, SecurityHeaders
from backend.settings import Settings

log = logging.getLogger("shieldcare")
API_PREFIX = "/api/v1"


def _frontend_dir(settings: Settings) -> Path:
    if settings.frontend_dir is not None:
        return settings.frontend_dir
    return Path(__file__).resolve().parent.parent / "frontend" / "dist"


def create_app(settings: Settings | None = None, *, board: object | None = None) -> FastAPI:
    """The service. ``board`` overrides the one the settings name (tests pass a SimBoard)."""
    from backend.api import (
        auth_routes,
        board_routes,
        command_routes,
        event_routes,
        health_routes,
        history_routes,
        live_routes,
        patient_routes,
        session_routes,
        settings_routes,
        training_routes,
        users_routes,
    )
    from backend.api.idempotency import IdempotencyCache
    from backend.service.runtime import Runtime
    from backend.storage.audit import AuditLog
    from backend.storage.db import Database

    settings = settings or Settings()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        sys.setswitchinterval(settings.switch_interval_s)
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        db = Database(settings.db_url)
        db.upgrade()
        audit = AuditLog(db)
        runtime = Runtime(settings, audit, board=board)
        app.state.db = db
        app.state.audit = audit
        app.state.runtime = runtime
        app.state.loop = runtime.loop
        runtime.start()
        log.info("ShieldCare serving on %s board; data in %s", settings.board, settings.data_dir)
        try:
            yield
        finally:
            training_routes.shutdown_pool(app)
            await asyncio.to_thread(runtime.stop)
            db.dispose()

    app = FastAPI(
        title="ShieldCare",
        version="0.1.0",
        description="Control service of the deformable shield (FAVIC force control). "
        "Errors are application/problem+json (RFC 9457).",
        lifespan=lifespan,
        docs_url="/docs",
        openapi_url="/openapi.json",
    )
    app.state.settings = settings
    app.state.idempotency = IdempotencyCache()
    problems.install(app)
    routers = (
        health_routes,
        auth_routes,
        users_routes,
        command_routes,
        patient_routes,
        history_routes,
        session_routes,
        board_routes,
        settings_routes,
        event_routes,
        training_routes,
        live_routes,
    )
    for module in routers:
        app.include_router(module.router, prefix=API_PREFIX, responses=problems.ERROR_RESPONSES)
    openapi_roles.install(app, [(API_PREFIX, m.router) for m in routers])
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_credentials=True,
            allow_methods=["GET", "POST", "PUT", "PATCH", "DELETE"],
            allow_headers=["Content-Type", "X-CSRF-Token", "Idempotency-Key", "Authorization"],
        )
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(SecurityHeaders)
    ui = _frontend_dir(settings)
    if ui.is_dir():
        app.mount("/", StaticFiles(directory=ui, html=True), name="ui")
    _build_routes(app)
    return app


def _build_routes(app: FastAPI) -> None:
    """Have FastAPI build its per-route machinery (validators, dependency graphs: ~11 000
    objects) now, not at each route's first request.

    Why: the control loop freezes what exists when it starts out of the garbage collector's
    reach (loop.py). Built later, these objects stay in the collector's oldest generation for
    the life of the process, and every full collection walks them with the GIL held — a stall
    of the loop (docs/PERFORMANCE.md, the soak). Looking up a name no route has walks every
    route, which builds them; the lookup's failure is the expected outcome.
    """
    with contextlib.suppress(NoMatchFound):
        app.url_path_for("__shieldcare_build_routes__")
