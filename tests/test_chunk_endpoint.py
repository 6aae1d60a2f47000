"""The chunk endpoint answers a failing build itself (once), with the app's error responses."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from server.chunks.endpoint import ChunkEndpoint
from server.errors import BuildFailed
from server.metrics import Metrics
from worldgen.errors import OptionError


class _FailingService:
    def __init__(self, exc: Exception) -> None:
        self.exc = exc
        self.builds = 0

    def mesh_etag(self, *args: Any) -> str:
        return '"etag"'

    def cached(self, *args: Any) -> None:
        return None

    def refusal(self, *args: Any) -> None:
        return None

    async def mesh(self, *args: Any, **kwargs: Any) -> Any:
        self.builds += 1
        raise self.exc


def _get(exc: Exception) -> tuple[int, dict[str, Any], int, bool]:
    service = _FailingService(exc)
    fell_through = False

    async def routes(scope: Any, receive: Any, send: Any) -> None:
        nonlocal fell_through
        fell_through = True

    app = ChunkEndpoint(routes, lambda: service, Metrics())  # type: ignore[arg-type,return-value]
    sent: list[dict[str, Any]] = []

    received: list[int] = []

    async def receive() -> dict[str, Any]:  # as uvicorn: the (empty) body, then wait for a disconnect
        received.append(1)
        if len(received) > 1:
            await asyncio.Event().wait()
        return {"type": "http.request", "body": b""}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {
        "type": "http", "method": "GET", "path": "/v1/worlds/hello/chunks/0/0/0/mesh", "query_string": b"",
        "headers": [], "http_version": "1.1", "scheme": "http", "server": ("127.0.0.1", 80),
        "client": ("127.0.0.1", 1), "root_path": "", "raw_path": b"", "app": None,
    }
    asyncio.run(app(scope, receive, send))
    body = json.loads(b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body"))
    return sent[0]["status"], body, service.builds, fell_through


def test_a_failed_build_is_a_500_built_once() -> None:
    status, body, builds, fell_through = _get(BuildFailed("boom"))
    assert (status, builds, fell_through) == (500, 1, False)
    assert body == {"detail": "internal error while building the chunk", "field": None}


def test_a_library_error_is_a_422_naming_the_field_built_once() -> None:
    status, body, builds, fell_through = _get(OptionError("ao", "bad"))
    assert (status, builds, fell_through) == (422, 1, False)
    assert body["field"] == "ao"
