"""The shared Redis cache (server/core/shared_cache.py) against a REAL redis-server on loopback.

Each test that needs Redis gets its own redis-server (random free port, no persistence, daemonized
with a pidfile) and stops it at the end whatever happens. Outages are real: the process is killed
(down) or SIGSTOPped (slow: connections are accepted by the kernel but never answered).
"""

from __future__ import annotations

import asyncio
import os
import re
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
import redis
from prometheus_client import CollectorRegistry
from server_fixtures import RunningServer, free_port, start_server

from server.core.shared_cache import BreakerState, CircuitBreaker, SharedCache, SharedCacheMetrics
from worldgen import World

pytestmark = [
    pytest.mark.external,
    pytest.mark.skipif(
        shutil.which("redis-server") is None,
        reason="redis-server is not installed (scripts/install-system-deps installs it)",
    ),
]

SEED = "hello"
MESH = "/v1/worlds/hello/chunks/{x}/{y}/{z}/mesh"


# -- a real redis-server ------------------------------------------------------------------------
@dataclass
class RedisServer:
    port: int
    pidfile: Path
    workdir: Path

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    @property
    def pid(self) -> int | None:
        try:
            return int(self.pidfile.read_text().strip())
        except (OSError, ValueError):
            return None

    def client(self) -> redis.Redis:
        return redis.Redis(host="127.0.0.1", port=self.port, socket_timeout=2)

    def start(self) -> None:
        subprocess.run(
            [
                "redis-server",
                "--bind", "127.0.0.1",
                "--port", str(self.port),
                "--save", "",
                "--appendonly", "no",
                "--daemonize", "yes",
                "--pidfile", str(self.pidfile),
                "--dir", str(self.workdir),
                "--logfile", str(self.workdir / "redis.log"),
            ],
            check=True,
            timeout=10,
        )
        deadline = time.monotonic() + 10
        while True:
            try:
                if self.client().ping():
                    return
            except redis.RedisError:
                if time.monotonic() > deadline:
                    raise
            time.sleep(0.02)

    def kill(self) -> None:
        """Stop the server at once (SIGKILL) and wait until it is gone."""
        pid = self.pid
        if pid is None:
            return
        for sig in (signal.SIGCONT, signal.SIGKILL):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                break
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.02)
        self.pidfile.unlink(missing_ok=True)

    def pause(self) -> None:
        assert self.pid is not None
        os.kill(self.pid, signal.SIGSTOP)

    def resume(self) -> None:
        assert self.pid is not None
        os.kill(self.pid, signal.SIGCONT)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a killed daemon is a zombie until init reaps it
    try:
        return "State:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False


@pytest.fixture
def redis_server(tmp_path: Path) -> Iterator[RedisServer]:
    server = RedisServer(free_port(), tmp_path / "redis.pid", tmp_path)
    server.start()
    try:
        yield server
    finally:
        server.kill()


def _cache(server: RedisServer, **kw: object) -> SharedCache:
    return SharedCache(server.url, metrics=SharedCacheMetrics(CollectorRegistry()), **kw)  # type: ignore[arg-type]


def _value(cache: SharedCache, name: str, **labels: str) -> float:
    assert cache.metrics.registry is not None
    value = cache.metrics.registry.get_sample_value(name, labels or None)
    return 0.0 if value is None else float(value)


# -- the breaker alone ---------------------------------------------------------------------------
def test_breaker_opens_after_threshold_probes_once_and_closes() -> None:
    now = [0.0]
    b = CircuitBreaker(threshold=3, cooldown=10.0, clock=lambda: now[0])
    for _ in range(2):
        assert b.allow()
        b.failure()
    assert b.state == BreakerState.CLOSED
    b.success()  # a success resets the count: failures must be consecutive
    for _ in range(3):
        assert b.allow()
        b.failure()
    assert b.state == BreakerState.OPEN and b.trips == 1
    assert not b.allow()
    now[0] = 10.0
    assert b.state == BreakerState.HALF_OPEN
    assert b.allow()  # the single probe
    assert not b.allow()  # others wait for it
    b.failure()  # the probe failed: open again for a whole cool-down
    assert b.state == BreakerState.OPEN and b.trips == 2
    now[0] = 15.0
    assert not b.allow()
    now[0] = 20.0
    assert b.allow()
    b.success()
    assert b.state == BreakerState.CLOSED and b.allow()


def test_a_cancelled_probe_does_not_leave_the_breaker_half_open_forever() -> None:
    async def run() -> None:
        cache = SharedCache(
            "redis://127.0.0.1:9/0", timeout=5.0, failure_threshold=1, cooldown=0.0,
            metrics=SharedCacheMetrics(CollectorRegistry()),
        )
        cache.breaker.failure()  # open, with no cool-down: the next call is the probe
        started = asyncio.Event()

        async def hang() -> bytes:
            started.set()
            await asyncio.sleep(60)
            return b""

        probe = asyncio.create_task(cache._call("get", hang))
        await started.wait()
        assert not cache.breaker.allow()  # the probe is out
        probe.cancel()
        with pytest.raises(asyncio.CancelledError):
            await probe
        assert cache.breaker.allow(), "the cancelled probe must be given back"
        await cache.close()

    asyncio.run(run())


# -- SharedCache against redis-server ------------------------------------------------------------
def test_round_trip_ttl_prefix_and_size_cap(redis_server: RedisServer) -> None:
    async def run() -> None:
        cache = _cache(redis_server, ttl=123, max_body_bytes=1000)
        try:
            assert await cache.get('"e1"') is None
            assert await cache.put('"e1"', b"\x00body\xff")
            assert await cache.get('"e1"') == b"\x00body\xff"
            assert not await cache.put('"big"', b"x" * 1001)  # over the cap: not stored
            assert await cache.get('"big"') is None
        finally:
            await cache.close()
        assert _value(cache, "worldgen_shared_cache_hits_total") == 1
        assert _value(cache, "worldgen_shared_cache_misses_total") == 2
        assert _value(cache, "worldgen_shared_cache_stores_total") == 1
        assert _value(cache, "worldgen_shared_cache_too_large_total") == 1
        assert _value(cache, "worldgen_shared_cache_errors_total", op="get") == 0

    asyncio.run(run())
    r = redis_server.client()
    assert r.get('worldgen:"e1"') == b"\x00body\xff"
    assert 0 < r.ttl('worldgen:"e1"') <= 123
    assert not r.exists('worldgen:"big"')


def test_redis_down_is_a_fast_miss_then_the_breaker_skips_it_then_recovers(redis_server: RedisServer) -> None:
    async def run() -> None:
        cache = _cache(redis_server, timeout=0.2, failure_threshold=3, cooldown=0.5)
        try:
            assert await cache.put('"k"', b"v")
            redis_server.kill()
            for _ in range(3):  # refused connections: failures, each well within the timeout
                start = time.perf_counter()
                assert await cache.get('"k"') is None
                assert time.perf_counter() - start < 1.0
            assert cache.breaker.state == BreakerState.OPEN
            assert _value(cache, "worldgen_shared_cache_breaker_state") == 1
            assert await cache.get('"k"') is None  # skipped: Redis is not even asked
            assert not await cache.put('"k2"', b"v2")
            assert _value(cache, "worldgen_shared_cache_skipped_total", op="get") == 1
            assert _value(cache, "worldgen_shared_cache_skipped_total", op="set") == 1
            assert _value(cache, "worldgen_shared_cache_errors_total", op="get") == 3
            assert _value(cache, "worldgen_shared_cache_degraded_total") == 4
            assert _value(cache, "worldgen_shared_cache_breaker_trips_total") == 1
            # Redis comes back (empty: nothing was persisted); after the cool-down one probe closes it.
            redis_server.start()
            await asyncio.sleep(0.6)
            assert cache.breaker.state == BreakerState.HALF_OPEN
            assert await cache.get('"k"') is None  # the probe: a real miss
            assert cache.breaker.state == BreakerState.CLOSED
            assert _value(cache, "worldgen_shared_cache_breaker_state") == 0
            assert await cache.put('"k"', b"v") and await cache.get('"k"') == b"v"
        finally:
            await cache.close()

    asyncio.run(run())


def test_slow_redis_times_out_and_opens_the_breaker(redis_server: RedisServer) -> None:
    async def run() -> None:
        cache = _cache(redis_server, timeout=0.1, failure_threshold=2, cooldown=30.0)
        try:
            assert await cache.put('"k"', b"v")  # the connection is open and pooled
            redis_server.pause()  # SIGSTOP: the socket stays open, nothing answers
            try:
                for _ in range(2):
                    start = time.perf_counter()
                    assert await cache.get('"k"') is None
                    assert time.perf_counter() - start < 1.0, "a stalled Redis must cost one timeout, no more"
                assert cache.breaker.state == BreakerState.OPEN
                start = time.perf_counter()
                assert await cache.get('"k"') is None
                assert time.perf_counter() - start < 0.09  # open: no timeout waited (0.1 s)
            finally:
                redis_server.resume()
            assert _value(cache, "worldgen_shared_cache_errors_total", op="get") == 2
            assert _value(cache, "worldgen_shared_cache_breaker_state") == 1
        finally:
            await cache.close()

    asyncio.run(run())


# -- through real servers: two replicas sharing one Redis ----------------------------------------
def _metric(server: RunningServer, name: str) -> float:
    text = httpx.get(server.url + "/metrics", timeout=10).text
    m = re.search(rf"^{re.escape(name)} ([0-9.e+-]+)$", text, re.M)
    return float(m.group(1)) if m else 0.0


@pytest.fixture
def replicas(redis_server: RedisServer) -> Iterator[tuple[RunningServer, RunningServer]]:
    settings: dict[str, Any] = {"workers": 1, "redis_url": redis_server.url, "redis_timeout": 0.2,
                "redis_failure_threshold": 3, "redis_cooldown": 60.0}
    a = start_server(**settings)
    try:
        b = start_server(**settings)
        try:
            yield a, b
        finally:
            b.stop()
    finally:
        a.stop()


def test_a_chunk_built_by_one_replica_is_a_redis_hit_on_the_other(
    replicas: tuple[RunningServer, RunningServer], redis_server: RedisServer, world: World
) -> None:
    a, b = replicas
    path = MESH.format(x=3, y=2, z=-5)
    identity = {"Accept-Encoding": "identity"}
    ra = httpx.get(a.url + path, headers=identity, timeout=30)
    assert ra.status_code == 200
    assert _metric(a, "worldgen_shared_cache_misses_total") == 1
    assert _metric(a, "worldgen_shared_cache_stores_total") == 1
    rb = httpx.get(b.url + path, headers=identity, timeout=30)
    assert rb.status_code == 200
    assert _metric(b, "worldgen_shared_cache_hits_total") == 1
    assert _metric(b, "worldgen_shared_cache_stores_total") == 0  # B did not build it
    assert ra.content == rb.content == world.chunk_mesh(3, 2, -5)
    assert ra.headers["etag"] == rb.headers["etag"]
    assert redis_server.client().get("worldgen:" + ra.headers["etag"]) == ra.content
    # compressed variants are made by each replica from the shared identity bytes
    rz = httpx.get(b.url + path, headers={"Accept-Encoding": "gzip"}, timeout=30)
    assert rz.headers["content-encoding"] == "gzip" and rz.content == ra.content


def test_requests_are_served_while_redis_is_down_and_the_metric_says_so(
    replicas: tuple[RunningServer, RunningServer], redis_server: RedisServer, world: World
) -> None:
    a, _ = replicas
    assert httpx.get(a.url + MESH.format(x=0, y=2, z=0), timeout=30).status_code == 200
    redis_server.kill()
    coords = [(x, 2, 7) for x in range(6)]
    for x, y, z in coords:
        start = time.perf_counter()
        r = httpx.get(a.url + MESH.format(x=x, y=y, z=z), timeout=30)
        assert r.status_code == 200, r.text
        assert r.content == world.chunk_mesh(x, y, z)
        assert time.perf_counter() - start < 10
    assert _metric(a, "worldgen_shared_cache_degraded_total") == len(coords)
    assert _metric(a, "worldgen_shared_cache_breaker_state") == 1  # opened after 3 failures
    assert _metric(a, "worldgen_shared_cache_breaker_trips_total") == 1
    assert _metric(a, 'worldgen_shared_cache_skipped_total{op="get"}') >= 1


def test_requests_are_served_while_redis_is_stalled(
    replicas: tuple[RunningServer, RunningServer], redis_server: RedisServer, world: World
) -> None:
    a, _ = replicas
    assert httpx.get(a.url + MESH.format(x=1, y=2, z=1), timeout=30).status_code == 200
    redis_server.pause()
    try:
        for x in range(4):
            r = httpx.get(a.url + MESH.format(x=x, y=2, z=9), timeout=30)
            assert r.status_code == 200 and r.content == world.chunk_mesh(x, 2, 9)
    finally:
        redis_server.resume()
    errors = sum(_metric(a, f'worldgen_shared_cache_errors_total{{op="{op}"}}') for op in ("get", "set"))
    assert errors == 3  # the threshold: timeouts of gets and of the sets after builds
    assert _metric(a, "worldgen_shared_cache_breaker_state") == 1
