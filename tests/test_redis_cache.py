"""The shared Redis cache (server/core/shared_cache.py) against a REAL redis-server on loopback.

Each test that needs Redis gets its own redis-server (random free port, no persistence, daemonized
with a pidfile) and stops it at the end whatever happens. Outages are real: the process is killed
(down) or SIGSTOPped (slow: connections are accepted by the kernel but never answered). Poisoning
is real too: wrong bytes are written straight into Redis under the keys the replicas read.
"""

from __future__ import annotations

import asyncio
import logging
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
from urllib.parse import quote

import httpx
import pytest
import redis
import zstandard
from prometheus_client import CollectorRegistry
from server_fixtures import RunningServer, free_port, start_server

from server.core.resp import RedisError, RespClient, parse_url
from server.core.shared_cache import (
    MAGIC,
    BreakerState,
    CircuitBreaker,
    SharedCache,
    SharedCacheMetrics,
    derive_mac_key,
    tagged,
)
from server.settings import Settings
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
MAC_KEY = "test-mac-key-0123456789abcdef"  # the secret the test replicas share


# -- a real redis-server ------------------------------------------------------------------------
@dataclass
class RedisServer:
    port: int
    pidfile: Path
    workdir: Path
    password: str | None = None

    @property
    def url(self) -> str:
        """The URL without the password (the replicas get it as WORLDGEN_REDIS_PASSWORD)."""
        return f"redis://127.0.0.1:{self.port}/0"

    @property
    def pid(self) -> int | None:
        try:
            return int(self.pidfile.read_text().strip())
        except (OSError, ValueError):
            return None

    def client(self) -> redis.Redis:
        return redis.Redis(host="127.0.0.1", port=self.port, socket_timeout=2, password=self.password)

    def start(self) -> None:
        auth = [] if self.password is None else ["--requirepass", self.password]
        subprocess.run(
            [
                "redis-server",
                *auth,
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


@pytest.fixture
def locked_redis(tmp_path: Path) -> Iterator[RedisServer]:
    """A redis-server that requires a password (``--requirepass``), as every shipped deployment runs it."""
    server = RedisServer(free_port(), tmp_path / "redis.pid", tmp_path, password="s3cret-redis-pw")
    server.start()
    try:
        yield server
    finally:
        server.kill()


def _cache(server: RedisServer, **kw: object) -> SharedCache:
    kw.setdefault("mac_key", MAC_KEY)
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
            assert await cache.store('"e1"', b"\x00body\xff")
            assert await cache.get('"e1"') == (b"\x00body\xff", ())
            assert not await cache.store('"big"', b"x" * 1001)  # over the cap: not stored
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
    key = 'worldgen:mac2:"e1"'  # each value format has its own prefix: other versions never read it
    assert r.get(key) == tagged(derive_mac_key(MAC_KEY), key, b"\x00body\xff")
    assert r.get(key).startswith(MAGIC)  # type: ignore[union-attr]
    assert 0 < r.ttl(key) <= 123
    assert not r.exists('worldgen:mac2:"big"')


def test_redis_down_is_a_fast_miss_then_the_breaker_skips_it_then_recovers(redis_server: RedisServer) -> None:
    async def run() -> None:
        cache = _cache(redis_server, timeout=0.2, failure_threshold=3, cooldown=0.5)
        try:
            assert await cache.store('"k"', b"v")
            redis_server.kill()
            for _ in range(3):  # refused connections: failures, each well within the timeout
                start = time.perf_counter()
                assert await cache.get('"k"') is None
                assert time.perf_counter() - start < 1.0
            assert cache.breaker.state == BreakerState.OPEN
            assert _value(cache, "worldgen_shared_cache_breaker_state") == 1
            assert await cache.get('"k"') is None  # skipped: Redis is not even asked
            assert not await cache.store('"k2"', b"v2")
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
            assert await cache.store('"k"', b"v") and await cache.get('"k"') == (b"v", ())
        finally:
            await cache.close()

    asyncio.run(run())


def test_slow_redis_times_out_and_opens_the_breaker(redis_server: RedisServer) -> None:
    async def run() -> None:
        cache = _cache(redis_server, timeout=0.1, failure_threshold=2, cooldown=30.0)
        try:
            assert await cache.store('"k"', b"v")  # the connection is open and pooled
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


def _stored(server: RunningServer, stores: float) -> None:
    """Wait until ``server`` has stored ``stores`` bodies in Redis: a store is queued when the body
    is built and written after the response has gone (off the request's path)."""
    deadline = time.monotonic() + 10
    while _metric(server, "worldgen_shared_cache_stores_total") < stores:
        assert time.monotonic() < deadline, f"{server.url} did not store {stores} bodies within 10 s"
        time.sleep(0.02)


@pytest.fixture
def replicas(redis_server: RedisServer) -> Iterator[tuple[RunningServer, RunningServer]]:
    settings: dict[str, Any] = {"workers": 1, "redis_url": redis_server.url, "redis_timeout": 0.2,
                "redis_failure_threshold": 3, "redis_cooldown": 60.0, "redis_mac_key": MAC_KEY}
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
    _stored(a, 1)
    rb = httpx.get(b.url + path, headers=identity, timeout=30)
    assert rb.status_code == 200
    assert _metric(b, "worldgen_shared_cache_hits_total") == 1
    assert _metric(b, "worldgen_shared_cache_stores_total") == 0  # B did not build it
    assert ra.content == rb.content == world.chunk_mesh(3, 2, -5)
    assert ra.headers["etag"] == rb.headers["etag"]
    # Redis keeps the zstd variant A's worker made (an identity client asked: zstd is what the
    # shared cache keeps), tagged; B served identity from it, and serves zstd without compressing.
    key = "worldgen:mac2:" + ra.headers["etag"]
    stored = redis_server.client().get(key)
    zstd = zstandard.ZstdCompressor(level=Settings().zstd_level).compress(ra.content)
    assert stored == tagged(derive_mac_key(MAC_KEY), key, zstd, "zstd") and stored.startswith(MAGIC)
    rz = httpx.get(b.url + path, headers={"Accept-Encoding": "zstd"}, timeout=30)
    assert rz.headers["content-encoding"] == "zstd" and rz.content == ra.content  # httpx decodes it
    assert _metric(b, "worldgen_shared_cache_hits_total") == 1  # the same cached body: no new look-up
    # another coding is made from the shared bytes (in B's pool)
    rg = httpx.get(b.url + path, headers={"Accept-Encoding": "gzip"}, timeout=30)
    assert rg.headers["content-encoding"] == "gzip" and rg.content == ra.content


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
    # the threshold (timeouts of gets and of the stores after builds), and a store that was already
    # waiting for Redis when the breaker opened
    assert 3 <= errors <= 4
    assert _metric(a, "worldgen_shared_cache_breaker_state") == 1


# -- integrity: nothing read from Redis is served unverified (issue 15, item 11) -------------------
class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def _redis_key(server: RedisServer, etag: str) -> str:
    """The Redis key a replica stored ``etag``'s body under (whatever its prefix)."""
    keys = [k.decode() for k in server.client().scan_iter(count=1000) if k.decode().endswith(etag)]
    assert len(keys) == 1, keys
    return keys[0]


def test_untagged_and_mistagged_values_are_misses_counted_and_warned_about_rate_limited(
    redis_server: RedisServer,
) -> None:
    now = [0.0]
    handler = _Records()
    logger = logging.getLogger("server.shared_cache")
    logger.addHandler(handler)

    async def run() -> None:
        cache = _cache(redis_server, warn_interval=60.0, clock=lambda: now[0])
        other = _cache(redis_server, mac_key="another-key-0123456789")
        r = redis_server.client()
        try:
            assert await cache.store('"good"', b"right bytes")
            good = r.get(cache.key('"good"'))
            assert good is not None
            r.set(cache.key('"old"'), b"right bytes")  # untagged: an older replica's (or anyone's) write
            r.set(cache.key('"short"'), MAGIC + b"x")  # too short to hold a tag
            r.set(cache.key('"swap"'), good)  # a valid value, under another key
            assert await other.store('"forged"', b"wrong bytes")  # a well-formed tag, with a key we do not share
            flipped = bytearray(good)
            flipped[-1] ^= 1
            r.set(cache.key('"flip"'), bytes(flipped))  # one bit of the body changed
            for etag in ('"old"', '"short"', '"swap"', '"forged"', '"flip"'):
                assert await cache.get(etag) is None, etag
            now[0] = 61.0  # the next rejection after the interval is logged again, with the count
            assert await cache.get('"old"') is None
            assert await cache.get('"good"') == (b"right bytes", ())
            # a rebuilt body stored over the poison verifies again
            assert await cache.store('"flip"', b"right bytes") and await cache.get('"flip"') == (b"right bytes", ())
        finally:
            await cache.close()
            await other.close()
        assert _value(cache, "worldgen_shared_cache_rejected_total", reason="untagged") == 3
        assert _value(cache, "worldgen_shared_cache_rejected_total", reason="mac") == 3
        assert _value(cache, "worldgen_shared_cache_misses_total") == 6  # a rejection is a miss
        assert _value(cache, "worldgen_shared_cache_hits_total") == 2

    try:
        asyncio.run(run())
    finally:
        logger.removeHandler(handler)
    warnings = [rec.getMessage() for rec in handler.records if "rejected" in rec.getMessage()]
    assert len(warnings) == 2, warnings  # six rejections, one warning per interval
    assert 'worldgen:mac2:"old"' in warnings[0] and "untagged" in warnings[0]  # names the key
    assert "4 more rejected" in warnings[1]


def test_a_wrong_body_written_straight_into_redis_is_refused_and_the_replica_serves_the_right_bytes(
    replicas: tuple[RunningServer, RunningServer], redis_server: RedisServer, world: World
) -> None:
    a, b = replicas
    identity = {"Accept-Encoding": "identity"}
    r = redis_server.client()
    cases = [
        # (chunk, what is written over the body replica A stored)
        ((4, 2, 6), lambda key, right, wrong: wrong),  # raw bytes: a real mesh, of another chunk
        ((4, 2, 7), lambda key, right, wrong: tagged(derive_mac_key("attacker-key-0123456789"), key, wrong)),
        # the right tag over the body, but the coding byte changed (zstd bytes read as identity)
        ((4, 2, 9), lambda key, right, wrong: right[: len(MAGIC) + 32] + b"i" + right[len(MAGIC) + 33 :]),
        ((4, 2, 8), lambda key, right, wrong: right[:-1] + bytes([right[-1] ^ 1])),  # one bit flipped
    ]
    for i, ((x, y, z), poison) in enumerate(cases, start=1):
        path = MESH.format(x=x, y=y, z=z)
        ra = httpx.get(a.url + path, headers=identity, timeout=30)  # A builds it and stores it in Redis
        assert ra.status_code == 200
        _stored(a, i)
        etag = ra.headers["etag"]
        key = _redis_key(redis_server, etag)
        right = r.get(key)
        assert right is not None
        wrong = world.chunk_mesh(x + 1, y, z)
        assert wrong != ra.content
        r.set(key, poison(key, right, wrong))
        rb = httpx.get(b.url + path, headers=identity, timeout=30)
        assert rb.status_code == 200
        assert rb.content == world.chunk_mesh(x, y, z), f"case {i}: B served the poisoned bytes"
        assert rb.headers["etag"] == etag
        assert _metric(b, "worldgen_shared_cache_hits_total") == 0
        _stored(b, i)
        assert r.get(key) == right, "B rebuilt the body and stored the right value over the poison"
    assert _metric(b, 'worldgen_shared_cache_rejected_total{reason="untagged"}') == 1
    assert _metric(b, 'worldgen_shared_cache_rejected_total{reason="mac"}') == 3
    assert _metric(b, "worldgen_shared_cache_stores_total") == 4


def test_a_valid_value_copied_under_another_key_is_refused(
    replicas: tuple[RunningServer, RunningServer], redis_server: RedisServer, world: World
) -> None:
    """The tag binds the key: a replica's own value of one chunk, replayed under another chunk's key."""
    a, b = replicas
    identity = {"Accept-Encoding": "identity"}
    r = redis_server.client()
    one = httpx.get(a.url + MESH.format(x=9, y=2, z=9), headers=identity, timeout=30)
    two = httpx.get(a.url + MESH.format(x=9, y=2, z=10), headers=identity, timeout=30)
    _stored(a, 2)
    key_one, key_two = _redis_key(redis_server, one.headers["etag"]), _redis_key(redis_server, two.headers["etag"])
    r.set(key_two, r.get(key_one))  # type: ignore[arg-type]
    rb = httpx.get(b.url + MESH.format(x=9, y=2, z=10), headers=identity, timeout=30)
    assert rb.status_code == 200 and rb.content == world.chunk_mesh(9, 2, 10) == two.content
    assert _metric(b, 'worldgen_shared_cache_rejected_total{reason="mac"}') == 1


def test_replicas_sign_with_the_shared_key_so_a_forger_without_it_is_refused(
    replicas: tuple[RunningServer, RunningServer], redis_server: RedisServer, world: World
) -> None:
    a, b = replicas
    identity = {"Accept-Encoding": "identity"}
    r = redis_server.client()
    ra = httpx.get(a.url + MESH.format(x=12, y=2, z=3), headers=identity, timeout=30)
    _stored(a, 1)
    key = _redis_key(redis_server, ra.headers["etag"])
    zstd = zstandard.ZstdCompressor(level=Settings().zstd_level).compress(ra.content)
    assert r.get(key) == tagged(derive_mac_key(MAC_KEY), key, zstd, "zstd")  # signed with WORLDGEN_REDIS_MAC_KEY
    # a forger who knows the format and the key, but not the secret: the unkeyed checksum
    r.set(key, tagged(b"", key, world.chunk_mesh(13, 2, 3)))
    rb = httpx.get(b.url + MESH.format(x=12, y=2, z=3), headers=identity, timeout=30)
    assert rb.content == world.chunk_mesh(12, 2, 3)
    assert _metric(b, 'worldgen_shared_cache_rejected_total{reason="mac"}') == 1


# -- a Redis that requires a password --------------------------------------------------------------
def test_settings_refuse_a_redis_url_without_a_mac_key_and_read_the_secret_files(tmp_path: Path) -> None:
    from pydantic import ValidationError

    assert Settings().redis_url is None  # no Redis, no key needed
    with pytest.raises(ValidationError, match="WORLDGEN_REDIS_MAC_KEY"):
        Settings(redis_url="redis://redis:6379/0")
    with pytest.raises(ValidationError, match="at least 16 characters"):
        Settings(redis_url="redis://redis:6379/0", redis_mac_key="too-short")
    with pytest.raises(ValidationError, match="cannot read"):
        Settings(redis_url="redis://redis:6379/0", redis_mac_key_file=tmp_path / "missing")
    (tmp_path / "password").write_text("p@ss/wo:rd\n")
    (tmp_path / "mac_key").write_text("k" * 32 + "\n")
    s = Settings(
        redis_url="redis://redis:6379/0",
        redis_password_file=tmp_path / "password",
        redis_mac_key_file=tmp_path / "mac_key",
    )
    assert s.redis_url == "redis://:p%40ss%2Fwo%3Ard@redis:6379/0"  # what redis-py authenticates with
    assert s.redis_mac_key_bytes() == b"k" * 32
    assert "p%40ss" not in repr(s) and "p@ss" not in repr(s) and "kkkk" not in repr(s)
    assert Settings(redis_url="redis://:own@r/0", redis_password="other", redis_mac_key="k" * 16).redis_url == (
        "redis://:own@r/0"
    )


def test_a_password_protected_redis_works_with_the_password_and_a_wrong_one_costs_no_request(
    locked_redis: RedisServer, world: World
) -> None:
    assert locked_redis.password is not None
    with pytest.raises(redis.RedisError):  # Redis refuses clients without the password
        redis.Redis(host="127.0.0.1", port=locked_redis.port, socket_timeout=2).set("worldgen:x", b"y")
    secret = locked_redis.workdir / "redis_password"
    secret.write_text(locked_redis.password + "\n")  # as compose, swarm and Kubernetes mount it
    base: dict[str, Any] = {"workers": 1, "redis_url": locked_redis.url, "redis_timeout": 0.2,
                            "redis_failure_threshold": 2, "redis_cooldown": 60.0, "redis_mac_key": MAC_KEY}
    identity = {"Accept-Encoding": "identity"}
    path = MESH.format(x=6, y=2, z=-6)
    with start_server(**base, redis_password_file=str(secret)) as a:
        ra = httpx.get(a.url + path, headers=identity, timeout=30)
        assert ra.status_code == 200 and ra.content == world.chunk_mesh(6, 2, -6)
        _stored(a, 1)
        assert _metric(a, 'worldgen_shared_cache_errors_total{op="get"}') == 0
    with start_server(**base, redis_password=locked_redis.password) as b:
        rb = httpx.get(b.url + path, headers=identity, timeout=30)
        assert rb.status_code == 200 and rb.content == ra.content
        assert _metric(b, "worldgen_shared_cache_hits_total") == 1  # A's body, through AUTH
    with start_server(**base, redis_password="not-the-password") as c:
        for x in range(4):
            rc = httpx.get(c.url + MESH.format(x=x, y=2, z=-6), headers=identity, timeout=30)
            assert rc.status_code == 200 and rc.content == world.chunk_mesh(x, 2, -6)
        assert _metric(c, "worldgen_shared_cache_hits_total") == 0
        assert _metric(c, "worldgen_shared_cache_degraded_total") == 4
        errors = sum(_metric(c, f'worldgen_shared_cache_errors_total{{op="{op}"}}') for op in ("get", "set"))
        assert errors == 2  # the threshold (the first get and the set after its build): then the breaker opened
        assert _metric(c, "worldgen_shared_cache_breaker_state") == 1


# -- the RESP client (server/core/resp.py) against redis-server ----------------------------------
def test_redis_urls_parse_to_their_targets() -> None:
    t = parse_url("redis://:p%40ss@redis:6380/3")
    assert (t.host, t.port, t.password, t.username, t.db) == ("redis", 6380, "p@ss", None, 3)
    assert not t.tls and t.path is None
    assert parse_url("rediss://user:pw@h").tls and parse_url("rediss://user:pw@h").username == "user"
    assert parse_url("redis://127.0.0.1").port == 6379 and parse_url("redis://127.0.0.1").db == 0
    u = parse_url("unix:///run/redis.sock?db=2&password=x")
    assert (u.path, u.db, u.password, u.host) == ("/run/redis.sock", 2, "x", None)
    for bad in ("http://redis:6379", "unix://", "redis://h:6379/x"):
        with pytest.raises(ValueError):
            parse_url(bad)


def test_the_resp_client_pipelines_commands_and_parses_every_reply(redis_server: RedisServer) -> None:
    big = os.urandom(3 * 1024 * 1024)  # arrives in many reads

    async def run() -> None:
        client = RespClient(redis_server.url)
        try:
            assert await client.execute(["SET", "big", big], ["GET", "big"], ["GET", "absent"]) == [b"OK", big, None]
            assert await client.execute(["MGET", "big", "absent", "big"]) == [[big, None, big]]
            assert await client.execute(["INCR", "n"], ["INCR", "n"], ["PING"]) == [1, 2, b"PONG"]
            (error,) = await client.execute(["INCR", "big"])  # an error reply is a value, not a failure
            assert isinstance(error, RedisError) and "not an integer" in str(error)
            assert await client.execute(["RPUSH", "l", "a", "b"], ["LRANGE", "l", 0, -1]) == [2, [b"a", b"b"]]
            # many callers at once share the connection; each gets its own replies, in order
            replies = await asyncio.gather(*(client.execute(["SET", f"k{i}", i], ["GET", f"k{i}"]) for i in range(300)))
            assert replies == [[b"OK", str(i).encode()] for i in range(300)]
        finally:
            await client.aclose()

    asyncio.run(run())


def test_the_resp_client_reconnects_after_redis_restarts_and_a_cancelled_call(redis_server: RedisServer) -> None:
    async def run() -> None:
        client = RespClient(redis_server.url, connect_timeout=0.5)
        try:
            assert await client.execute(["SET", "a", "1"]) == [b"OK"]
            redis_server.kill()
            with pytest.raises(ConnectionError):
                await client.execute(["GET", "a"])
            with pytest.raises((ConnectionError, OSError)):
                await client.execute(["GET", "a"])  # refused: no server
            redis_server.start()
            assert await client.execute(["GET", "a"]) == [None]  # a new server, a new connection
            redis_server.pause()
            try:
                with pytest.raises(TimeoutError):
                    async with asyncio.timeout(0.2):
                        await client.execute(["GET", "a"])
            finally:
                redis_server.resume()
            # the cancelled command's reply can no longer be matched: the connection was dropped
            assert await client.execute(["SET", "b", "2"], ["GET", "b"]) == [b"OK", b"2"]
        finally:
            await client.aclose()

    asyncio.run(run())


def test_the_resp_client_authenticates_and_selects_its_database(locked_redis: RedisServer) -> None:
    password = quote(locked_redis.password or "", safe="")

    async def run() -> None:
        good = RespClient(f"redis://:{password}@127.0.0.1:{locked_redis.port}/3")
        bad = RespClient(f"redis://:wrong@127.0.0.1:{locked_redis.port}/0")
        none = RespClient(f"redis://127.0.0.1:{locked_redis.port}/0")
        try:
            assert await good.execute(["SET", "in3", "yes"]) == [b"OK"]
            with pytest.raises(RedisError):
                await bad.execute(["PING"])
            (refused,) = await none.execute(["GET", "in3"])
            assert isinstance(refused, RedisError) and "NOAUTH" in str(refused)
        finally:
            for c in (good, bad, none):
                await c.aclose()

    asyncio.run(run())
    r = redis.Redis(host="127.0.0.1", port=locked_redis.port, password=locked_redis.password, db=3)
    assert r.get("in3") == b"yes"


def test_a_verified_value_that_does_not_decode_is_a_miss(redis_server: RedisServer) -> None:
    async def run() -> None:
        cache = _cache(redis_server)
        r = redis_server.client()
        try:
            key = cache.key('"broken"')
            r.set(key, tagged(derive_mac_key(MAC_KEY), key, b"not zstd at all", "zstd"))
            assert await cache.get('"broken"') is None
        finally:
            await cache.close()
        assert _value(cache, "worldgen_shared_cache_rejected_total", reason="corrupt") == 1
        assert _value(cache, "worldgen_shared_cache_hits_total") == 0

    asyncio.run(run())
