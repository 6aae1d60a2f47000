"""Service exceptions and the handlers that turn every expected error into a JSON 4xx/503.

Every error body has the same shape, ``{"detail": "<message>", "field": "<name>" | null}``; for a
validation error ``field`` names the offending parameter (``"seed"``, ``"cx"``, ``"layout"``, ...) and
``detail`` starts with it.
"""

from __future__ import annotations

import functools
import logging
import math

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match, Mount
from starlette.types import Scope

from worldgen.errors import WorldgenError

__all__ = [
    "BuildFailed",
    "BuildTimeout",
    "ErrorBody",
    "Overloaded",
    "ServiceUnavailable",
    "WorkerCrashed",
    "allowed_methods",
    "field_of_loc",
    "install_error_handlers",
    "unavailable_response",
]

log = logging.getLogger("server.errors")


class ServiceUnavailable(Exception):
    """The service cannot take this job now; retry after ``retry_after`` seconds (503)."""

    def __init__(self, message: str, retry_after: float = 1.0) -> None:
        super().__init__(message)
        self.message = message
        self.retry_after = retry_after


class Overloaded(ServiceUnavailable):
    """The job queue is full: raised at once, nothing was queued."""


class BuildTimeout(ServiceUnavailable):
    """The job did not finish within the job timeout."""


class WorkerCrashed(ServiceUnavailable):
    """A worker process died (twice) while building the job."""


class BuildFailed(Exception):
    """The library raised an unexpected exception in a worker (a bug: 500)."""


class ErrorBody(BaseModel):
    """The JSON body of every error response."""

    detail: str
    field: str | None = None


_LOC_SOURCES = {"path", "query", "header", "cookie", "body"}


def field_of_loc(loc: tuple[int | str, ...] | list[int | str]) -> str | None:
    """The parameter name in a pydantic/FastAPI error location (``("path", "cx")`` -> ``"cx"``)."""
    names = [str(p) for p in loc if not isinstance(p, int)]
    if names and names[0] in _LOC_SOURCES:
        names = names[1:]
    return ".".join(names) or None


def _error(status: int, detail: str, field: str | None, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse({"detail": detail, "field": field}, status_code=status, headers=headers)


async def _validation_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = exc.errors()
    if not errors:
        return _error(422, "invalid request", None)
    first = errors[0]
    field = field_of_loc(tuple(first.get("loc", ())))
    msg = str(first.get("msg", "invalid value"))
    others = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return _error(422, f"{field}: {msg}{others}" if field else msg + others, field)


def worldgen_error_response(exc: WorldgenError) -> JSONResponse:
    """The 422 for a library error, naming its field."""
    return _error(422, str(exc), exc.field)


def build_failed_response(exc: BuildFailed) -> JSONResponse:
    log.error("chunk build failed: %s", exc)
    return _error(500, "internal error while building the chunk", None)


async def _worldgen_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, WorldgenError)
    return worldgen_error_response(exc)


def unavailable_response(exc: ServiceUnavailable) -> JSONResponse:
    """The 503 for ``exc``, with ``Retry-After`` in whole seconds (at least 1)."""
    return _unavailable(exc.message, max(1, math.ceil(exc.retry_after)))


@functools.lru_cache(maxsize=64)
def _unavailable(message: str, retry_after: int) -> JSONResponse:
    # Under overload most answers are these, and their messages and whole-second Retry-After
    # values are few: each is serialised once (a response can be sent any number of times).
    return _error(503, message, None, {"Retry-After": str(retry_after)})


async def _unavailable_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ServiceUnavailable)
    if isinstance(exc, Overloaded):
        request.app.state.metrics.overloaded.inc()
    return unavailable_response(exc)


async def _http_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    headers = dict(exc.headers or {})
    if exc.status_code == 405:
        # Starlette names the methods of the one route it tried; RFC 9110 15.5.6 wants all of the path's.
        headers = {k: v for k, v in headers.items() if k.lower() != "allow"}
        headers["Allow"] = ", ".join(allowed_methods(request.app, request.scope))
    return _error(exc.status_code, str(exc.detail), None, headers)


_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def allowed_methods(app: FastAPI, scope: Scope) -> list[str]:
    """Every method some route of ``app`` answers at ``scope``'s path (a static mount: GET, HEAD)."""
    methods: list[str] = []
    for method in _METHODS:
        probe: Scope = {
            "type": "http",
            "method": method,
            "path": scope["path"],
            "root_path": scope.get("app_root_path", scope.get("root_path", "")),
            "headers": [],
        }
        for route in app.router.routes:
            match, _ = route.matches(probe)
            if match is Match.FULL:
                if not isinstance(route, Mount) or method in ("GET", "HEAD"):
                    methods.append(method)
                break
    return methods


async def _failed_handler(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, BuildFailed)
    return build_failed_response(exc)


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _validation_handler)
    app.add_exception_handler(WorldgenError, _worldgen_handler)
    app.add_exception_handler(ServiceUnavailable, _unavailable_handler)
    app.add_exception_handler(StarletteHTTPException, _http_handler)
    app.add_exception_handler(BuildFailed, _failed_handler)
