"""Shared fixtures for the server tests: a REAL uvicorn (uvloop + httptools) on 127.0.0.1 with a
real process pool, started once per session and reused.

Use in a test module::

    from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

    def test_x(server: RunningServer) -> None:
        r = httpx.get(server.url + "/v1/info")

``start_server(**settings)`` starts an extra server with other settings (for overload tests);
stop it with ``.stop()`` (or use it as a context manager). ``ready_pool(...)`` is a real
WorkerPool of its own, started and warmed, closed on exit (``async with``).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import threading
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

import httpx
import pytest
import uvicorn

from server.cli import uvicorn_config
from server.pool.pool import WorkerPool
from server.settings import Settings

__all__ = ["RunningServer", "free_port", "ready_pool", "server", "start_server"]

@contextlib.asynccontextmanager
async def ready_pool(workers: int, **kwargs: Any) -> AsyncIterator[WorkerPool]:
    """A started WorkerPool whose workers have all warmed up; closed on exit."""
    pool = WorkerPool(workers, **kwargs)
    await pool.start()
    try:
        while not pool.ready:
            await asyncio.sleep(0.05)
        yield pool
    finally:
        await pool.close()


DEFAULT_SETTINGS: dict[str, Any] = {
    "workers": 2,
    "queue_limit": 64,
    "job_timeout": 20.0,
    "cache_bytes": 64 * 1024 * 1024,
    "max_map_size": 128,
    "max_map_scale": 8,
    "log_level": "warning",
}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class RunningServer:
    url: str
    settings: Settings
    server: uvicorn.Server
    thread: threading.Thread

    @property
    def app(self) -> Any:
        return self.server.config.app

    def wait_ready(self, timeout: float = 180.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not self.thread.is_alive():
                raise RuntimeError("the server thread exited during start-up")
            try:
                if httpx.get(self.url + "/readyz", timeout=2.0).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.05)
        raise TimeoutError(f"{self.url} was not ready within {timeout} s")

    def wait_listening(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise TimeoutError(f"{self.url} did not start listening")
            time.sleep(0.01)

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=30)

    def __enter__(self) -> RunningServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start_server(*, wait: bool = True, **overrides: Any) -> RunningServer:
    """Start uvicorn in a thread on a free loopback port with ``DEFAULT_SETTINGS | overrides``."""
    port = free_port()
    settings = Settings(**{**DEFAULT_SETTINGS, **overrides, "host": "127.0.0.1", "port": port})
    server = uvicorn.Server(uvicorn_config(settings))
    thread = threading.Thread(target=server.run, name=f"uvicorn-{port}", daemon=True)
    thread.start()
    running = RunningServer(f"http://127.0.0.1:{port}", settings, server, thread)
    running.wait_listening()
    if wait:
        running.wait_ready()
    return running


_shared: RunningServer | None = None


def _stop_shared() -> None:
    global _shared
    if _shared is not None:
        _shared.stop()
        _shared = None


@pytest.fixture(scope="session")
def server(request: pytest.FixtureRequest) -> RunningServer:
    """The shared server: 2 pool workers, ready (every worker warmed up).

    Each test module that imports this fixture gets its own fixture definition from pytest, so the
    instance is kept here: one server per session however many modules use it.
    """
    global _shared
    if _shared is None:
        _shared = start_server()
    request.addfinalizer(_stop_shared)
    return _shared
