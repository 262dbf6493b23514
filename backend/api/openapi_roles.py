"""Each protected operation's role in the OpenAPI document (``x-required-role``).

Read off the routes' own ``require(role)`` dependencies, so the document cannot disagree with
what the server enforces; the UI and the tests (every protected operation answers 401 without
credentials, 403 below its role) read it from /openapi.json.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from fastapi import APIRouter, FastAPI
from fastapi.dependencies.models import Dependant
from fastapi.routing import APIRoute, APIWebSocketRoute

PREFIX = "require_"


def _role_of(dep: Dependant) -> str | None:
    for sub in dep.dependencies:
        name = getattr(sub.call, "__name__", "")
        if name.startswith(PREFIX):
            return name[len(PREFIX):]
        found = _role_of(sub)
        if found:
            return found
    return None


def roles(routers: Iterable[tuple[str, APIRouter]]) -> dict[tuple[str, str], str]:
    """(method, path) → role for every route of ``routers`` (prefix, router) that needs one."""
    out: dict[tuple[str, str], str] = {}
    for prefix, router in routers:
        for route in router.routes:
            if isinstance(route, APIRoute):
                role = _role_of(route.dependant)
                if role:
                    for m in route.methods or ():
                        out[m.lower(), prefix + route.path] = role
            elif isinstance(route, APIWebSocketRoute):
                continue  # /live authenticates in the handler (cookie or key), any role
    return out


def install(app: FastAPI, routers: Iterable[tuple[str, APIRouter]]) -> None:
    """Make ``app.openapi()`` carry ``x-required-role`` on every protected operation."""
    table = roles(list(routers))
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = build()
            for path, ops in schema.get("paths", {}).items():
                for method, op in ops.items():
                    role = table.get((method, path))
                    if role:
                        op["x-required-role"] = role
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
