"""Shutdown of a real ``worldgen serve`` process: SIGTERM drains the requests in flight, then stops
the pool, within a bound, leaving no process behind; a stream that would not end cannot stall it;
and even a SIGKILLed server leaves no orphan workers (they exit when their pipe closes)."""

from __future__ import annotations

import concurrent.futures
import json
import signal
import socket
import subprocess
import time
from collections.abc import Callable

import httpx
import pytest
from _proc_server import ProcServer, alive, proc_server  # noqa: F401  (pytest fixture)
from _stream_helpers import open_raw_stream, wait_until

from worldgen import World

BUILD_DELAY = 1.5


def _wait_exit(server: ProcServer, timeout: float) -> float:
    t0 = time.monotonic()
    try:
        server.proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the server did not exit within {timeout} s:\n{server.output()}")
    return time.monotonic() - t0


def _no_orphans(pids: list[int], timeout: float = 3.0) -> None:
    assert pids
    assert wait_until(lambda: not any(alive(p) for p in pids), timeout), [p for p in pids if alive(p)]


def test_sigterm_drains_in_flight_requests_then_stops_the_pool(
    proc_server: Callable[..., ProcServer],  # noqa: F811
) -> None:
    srv = proc_server(workers=2, build_delay=BUILD_DELAY, graceful_timeout=10)
    children = [p.pid for p in srv.children()]
    assert len(srv.workers()) == 2
    world = World("drain")
    coords = [(0, 0, 0), (1, 0, 1)]
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        pending = [
            ex.submit(httpx.get, f"{srv.url}/v1/worlds/drain/chunks/{cx}/{cy}/{cz}/mesh", timeout=30)
            for cx, cy, cz in coords
        ]
        assert wait_until(lambda: srv.metric("worldgen_jobs_in_flight") == 2, 10)
        t0 = time.monotonic()
        srv.signal(signal.SIGTERM)
        # New connections are refused at once while the two requests finish.
        host, port = srv.url.removeprefix("http://").split(":")
        assert wait_until(lambda: _refused(host, int(port)), 2)
        responses = [p.result(timeout=30) for p in pending]
    assert [r.status_code for r in responses] == [200, 200]
    assert [r.content for r in responses] == [world.chunk_mesh(*c) for c in coords]
    _wait_exit(srv, 20)
    assert time.monotonic() - t0 < BUILD_DELAY + 8
    # uvicorn re-raises the captured SIGTERM after its graceful shutdown: exit by that signal.
    assert srv.proc.returncode in (0, -signal.SIGTERM)
    out = srv.output()
    assert "Application shutdown complete" in out and "Traceback" not in out, out
    _no_orphans(children)


def _refused(host: str, port: int) -> bool:
    try:
        socket.create_connection((host, port), timeout=0.5).close()
    except OSError:
        return True
    return False


def test_a_stream_that_does_not_end_cannot_stall_shutdown(
    proc_server: Callable[..., ProcServer],  # noqa: F811
) -> None:
    """A radius-8 HTTP stream whose client never reads, and an idle WebSocket: both are cut off
    after graceful_timeout (2 s), the pool stops, the process exits."""
    from websockets.sync.client import connect

    srv = proc_server(workers=2, build_delay=0.2, graceful_timeout=2)
    children = [p.pid for p in srv.children()]
    sock, head = open_raw_stream(srv.url, "/v1/worlds/linger/stream?cx=0&cy=0&cz=0&radius=8")
    try:
        with connect(srv.url.replace("http://", "ws://") + "/v1/worlds/linger/ws", open_timeout=10) as ws:
            assert b" 200 " in head.split(b"\r\n", 1)[0]
            ws.send(json.dumps({"type": "ping"}))
            assert json.loads(ws.recv(timeout=5)) == {"type": "pong"}
            srv.signal(signal.SIGTERM)
            waited = _wait_exit(srv, 20)
        # graceful_timeout + the pool's close (workers finish their current 0.2 s job) + margin
        assert waited < 2 + 6, waited
    finally:
        sock.close()
    assert srv.proc.returncode in (0, -signal.SIGTERM)
    _no_orphans(children)


def test_a_killed_server_leaves_no_orphan_workers(proc_server: Callable[..., ProcServer]) -> None:  # noqa: F811
    """SIGKILL gives the server no chance to stop its pool: each worker notices its pipe closing
    (idle: at once; busy: after the job it runs) and exits."""
    srv = proc_server(workers=2, build_delay=BUILD_DELAY)
    workers = srv.workers()
    assert len(workers) == 2
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        busy = ex.submit(httpx.get, f"{srv.url}/v1/worlds/orphan/chunks/0/0/0/mesh", timeout=30)
        assert wait_until(lambda: srv.metric("worldgen_jobs_in_flight") == 1, 10)
        srv.signal(signal.SIGKILL)
        with pytest.raises(httpx.TransportError):
            busy.result(timeout=30)
    srv.proc.wait(timeout=10)
    _no_orphans(workers, timeout=BUILD_DELAY + 3)
