"""The ASGI fast path answers a failing build itself instead of handing it to the routes (which
would build the chunk a second time)."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from server.errors import BuildFailed
from server.fastpath import ChunkFastPath
from server.metrics import Metrics
from worldgen.errors import OptionError


class _FailingService:
    def __init__(self, exc: Exception) -> None:
        self.exc = exc
        self.builds = 0

    def mesh_etag(self, *args: Any) -> str:
        return '"etag"'

    async def mesh(self, *args: Any) -> Any:
        self.builds += 1
        raise self.exc


def _get(exc: Exception) -> tuple[int, dict[str, Any], int, bool]:
    service = _FailingService(exc)
    fell_through = False

    async def routes(scope: Any, receive: Any, send: Any) -> None:
        nonlocal fell_through
        fell_through = True

    app = ChunkFastPath(routes, lambda: service, Metrics())  # type: ignore[arg-type,return-value]
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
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


class _BuildingService:
    """Just enough of ChunkService for DirectChunks' miss path: records what happened to a build."""

    capacity = 100

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.abandoned: list[object] = []
        self.finishing: list[object] = []
        self.cache: Any = None

    def mesh_etag(self, *args: Any) -> str:
        return '"etag"'

    def pressure(self) -> int:
        return 0

    def cached(self, kind: str, etag: str) -> None:
        return None

    def start_mesh(self, *args: Any) -> object:
        return "the build"

    def abandon(self, building: object) -> None:
        self.abandoned.append(building)

    async def finish(self, building: object) -> Any:
        self.finishing.append(building)
        await asyncio.sleep(10)


def _direct_miss(cancel_after_steps: int) -> _BuildingService:
    from server.fastpath import DirectChunks

    async def run() -> _BuildingService:
        service = _BuildingService(asyncio.get_running_loop())
        hook = DirectChunks(lambda: service, Metrics())  # type: ignore[arg-type,return-value]
        task = hook(b"GET", b"/v1/worlds/hello/chunks/0/0/0/mesh", [])
        assert isinstance(task, asyncio.Task)
        for _ in range(cancel_after_steps):
            await asyncio.sleep(0)
        task.cancel()
        for _ in range(3):
            await asyncio.sleep(0)
        assert task.cancelled()
        return service

    return asyncio.run(run())


def test_a_direct_miss_cancelled_before_its_task_ran_releases_its_build() -> None:
    """The build is queued when the request head is parsed; if the client leaves before the task's
    first step, the task never reaches ChunkService.finish, so the build is released here."""
    service = _direct_miss(cancel_after_steps=0)
    assert service.finishing == [] and service.abandoned == ["the build"]


def test_a_direct_miss_cancelled_while_waiting_is_released_by_the_wait_itself() -> None:
    service = _direct_miss(cancel_after_steps=1)
    assert service.finishing == ["the build"] and service.abandoned == []
