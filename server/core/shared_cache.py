"""SharedCache: an optional Redis layer under the in-process :class:`~server.cache.ResponseCache`.

Replicas of the service are stateless; generation is deterministic, so a chunk built by one replica
is valid for all of them. With ``WORLDGEN_REDIS_URL`` set, every body is stored in Redis under
``worldgen:mac2:<ETag>`` (the ETag holds the generator and format versions, so a new version never
reads old bodies) with a TTL, and a miss in the process cache asks Redis before building::

    ChunkService._get -> ResponseCache (memory)  hit -> done
                      -> SharedCache.get (Redis) hit -> into memory -> done
                      -> WorkerPool (build + zstd, in a worker) -> into memory
                                                 -> SharedCache.put (queued; the request goes on)

Cheap on the event loop, which every request shares: the look-ups made in one turn of the loop go
to Redis as one ``MGET`` (one round trip for all of them); stores are queued and written as one
pipeline of ``SET`` commands while the request is already answered; Redis keeps a body's zstd variant
(made by the worker that built it) rather than its identity bytes where that is smaller, so a
replica sends a quarter of the bytes, and a hit for a zstd client needs no compression (identity is
decompressed from it, ~1.5 GB/s); and the worker tags what Redis keeps (:meth:`SharedCache.sealing`),
so the event loop never hashes a body it stores. The client is the project's own small one
(:mod:`server.core.resp`): with redis-py's asyncio client a one-key MGET cost 165 us of CPU and a
one-SET pipeline 272 us, and under a closed loop of cold chunks look-ups and stores mostly go one
at a time.

Redis is an optimisation, never a dependency: every call is bounded by a short timeout (default
100 ms, no retries), any failure is counted and treated as a miss, and a circuit breaker skips Redis
entirely after ``failure_threshold`` consecutive failures for ``cooldown`` seconds, then lets one
probe through (half-open) and closes again on success. While Redis is slow or down every request
is still served by building the chunk, and ``worldgen_shared_cache_degraded_total`` says so. A call
is one round trip (an MGET of many look-ups, a pipeline of many stores). Stores beyond
``max_queued_bytes`` waiting are dropped (``..._store_dropped_total``): a slow Redis never holds
the replica's memory.

Metrics (:class:`SharedCacheMetrics`, on the app's registry): ``worldgen_shared_cache_hits_total``,
``..._misses_total``, ``..._errors_total{op}``, ``..._skipped_total{op}`` (breaker open), ``..._stores_total``,
``..._too_large_total``, ``..._store_dropped_total``, ``..._degraded_total``, ``..._breaker_state``
(0 closed, 1 open, 2 half-open), ``..._breaker_trips_total``, ``..._rejected_total{reason}``,
``..._round_trips_total{op}`` and ``..._seconds{op}`` (per round trip).

Integrity: Redis is shared, so a replica never trusts what it reads there. Every value is
``MAGIC || tag || coding || body`` where ``coding`` is one byte (``i`` identity, ``z`` zstd) and
``tag`` is a keyed BLAKE2b-256 MAC over the Redis key (length-prefixed), the coding and the body,
with a key the replicas share (``WORLDGEN_REDIS_MAC_KEY`` / ``..._FILE``). A value whose tag does
not verify (``reason="mac"``: written by someone without the key, or under another key), that
has no tag (``reason="untagged"``: a stray or foreign write, or an older replica's format) or whose
verified body does not decode (``reason="corrupt"``: an unknown coding, broken zstd) is a
miss: counted in ``worldgen_shared_cache_rejected_total{reason}`` (and in ``..._misses_total``),
logged as one WARNING with the key at most every ``warn_interval`` seconds (a poisoned Redis cannot
flood the log), and the chunk is built and its right value stored over the bad one. Each value
format lives under its own prefix (``worldgen:mac2:``; ``worldgen:mac1:`` held identity bodies
without the coding byte; ``worldgen:`` untagged ones), so replicas of other versions never read
each other's values during a rolling update. Without a MAC key (``mac_key=None``, only for
embedding and tests: the settings refuse a Redis URL without one) the tag is an unkeyed BLAKE2b
checksum bound to the key: it catches corruption and stray writes, not forgery, and a WARNING says
so at start.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import functools
import hmac
import logging
import time
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from server.codings import Variants
from server.core.resp import Arg, RedisError, RespClient
from server.seal import CODING_BYTES, HEADER_BYTES, MAGIC, derive_mac_key, kept, seal, tag, tagged

__all__ = ["BreakerState", "CircuitBreaker", "SharedCache", "SharedCacheMetrics", "derive_mac_key", "tagged"]

log = logging.getLogger("server.shared_cache")

T = TypeVar("T")

_IDENTITY, _ZSTD = CODING_BYTES["identity"], CODING_BYTES["zstd"]
_HEADER = HEADER_BYTES
REJECT_REASONS = ("untagged", "mac", "corrupt")
_WHY = {"untagged": "no tag", "mac": "its MAC does not verify", "corrupt": "its body does not decode"}

_BUCKETS = (0.0002, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25)


class BreakerState(enum.IntEnum):
    CLOSED = 0
    OPEN = 1
    HALF_OPEN = 2


class CircuitBreaker:
    """Consecutive-failure breaker: ``threshold`` failures open it for ``cooldown`` seconds; then one
    probe is allowed (half-open): its success closes the breaker, its failure opens it again."""

    def __init__(self, threshold: int, cooldown: float, clock: Callable[[], float] = time.monotonic) -> None:
        if threshold < 1:
            raise ValueError("threshold must be >= 1")
        self.threshold = threshold
        self.cooldown = cooldown
        self._clock = clock
        self._failures = 0
        self._opened_at: float | None = None
        self._probing = False
        self.trips = 0

    @property
    def state(self) -> BreakerState:
        if self._opened_at is None:
            return BreakerState.CLOSED
        if self._probing or self._clock() - self._opened_at >= self.cooldown:
            return BreakerState.HALF_OPEN
        return BreakerState.OPEN

    def allow(self) -> bool:
        """Whether a call may go to Redis now (claims the single probe when half-open)."""
        if self._opened_at is None:
            return True
        if self._probing or self._clock() - self._opened_at < self.cooldown:
            return False
        self._probing = True
        return True

    def release(self) -> None:
        """Give the probe back unused (its call was cancelled), so the next call may probe."""
        self._probing = False

    def success(self) -> None:
        self._failures = 0
        self._opened_at = None
        self._probing = False

    def failure(self) -> None:
        self._failures += 1
        if self._probing or (self._opened_at is None and self._failures >= self.threshold):
            self._opened_at = self._clock()
            self._probing = False
            self.trips += 1


class SharedCacheMetrics:
    """The shared cache's metrics; create once per registry (one app), pass to each SharedCache."""

    def __init__(self, registry: CollectorRegistry | None) -> None:
        self.registry = registry
        r = registry
        p = "worldgen_shared_cache"
        self.hits = Counter(f"{p}_hits", "Bodies found in the shared (Redis) cache", registry=r)
        self.misses = Counter(f"{p}_misses", "Bodies not in the shared (Redis) cache", registry=r)
        self.errors = Counter(
            f"{p}_errors", "Shared cache calls that failed or timed out", ["op"], registry=r
        )
        self.skipped = Counter(
            f"{p}_skipped", "Shared cache calls skipped because the circuit breaker is open", ["op"], registry=r
        )
        self.stores = Counter(f"{p}_stores", "Bodies written to the shared cache", registry=r)
        self.too_large = Counter(
            f"{p}_too_large", "Bodies not written because they exceed the size cap", registry=r
        )
        self.degraded = Counter(
            f"{p}_degraded",
            "Lookups answered without Redis (error, timeout or breaker open): the chunk was built instead",
            registry=r,
        )
        self.breaker_state = Gauge(
            f"{p}_breaker_state", "Circuit breaker: 0 closed, 1 open, 2 half-open", registry=r
        )
        self.breaker_trips = Counter(f"{p}_breaker_trips", "Times the circuit breaker opened", registry=r)
        self.rejected = Counter(
            f"{p}_rejected",
            "Values read from Redis and refused (no tag, or a tag that does not verify): served as misses",
            ["reason"],
            registry=r,
        )
        for reason in REJECT_REASONS:
            self.rejected.labels(reason)  # exported at 0 from the start
        self.round_trips = Counter(
            f"{p}_round_trips",
            "Redis round trips (one MGET per event-loop turn of look-ups, one pipeline per batch of stores)",
            ["op"],
            registry=r,
        )
        self.dropped = Counter(
            f"{p}_store_dropped",
            "Bodies not queued for Redis because the store queue was full (Redis slower than the builds)",
            registry=r,
        )
        self.seconds = Histogram(
            f"{p}_seconds", "Shared cache call latency (successful calls)", ["op"], buckets=_BUCKETS, registry=r
        )


class SharedCache:
    """Bodies by ETag in Redis (:class:`~server.core.resp.RespClient`), bounded in time, behind a circuit breaker,
    each value tagged with a keyed MAC over its key and body and verified on every read."""

    def __init__(
        self,
        url: str,
        *,
        ttl: int = 7 * 24 * 3600,
        max_body_bytes: int = 4 * 1024 * 1024,
        timeout: float = 0.1,
        failure_threshold: int = 5,
        cooldown: float = 10.0,
        prefix: str = "worldgen:mac2:",
        max_queued_bytes: int = 64 * 1024 * 1024,
        store_delay: float = 0.005,
        metrics: SharedCacheMetrics | None = None,
        mac_key: bytes | str | None = None,
        warn_interval: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.url = url
        if mac_key is None:
            self._mac_key = b""
            log.warning(
                "shared cache: no MAC key: values in Redis are checked with an unkeyed checksum bound to "
                "their key, which catches corruption and stray writes but not forgery "
                "(set WORLDGEN_REDIS_MAC_KEY or WORLDGEN_REDIS_MAC_KEY_FILE)"
            )
        else:
            if not mac_key:
                raise ValueError("mac_key must not be empty")
            self._mac_key = derive_mac_key(mac_key)
        self.warn_interval = warn_interval
        self._clock = clock
        self._warned_at = -float("inf")
        self._unwarned = 0  # rejections since the last warning
        self.ttl = ttl
        self.max_body_bytes = max_body_bytes
        self.timeout = timeout
        self.prefix = prefix
        self.breaker = CircuitBreaker(failure_threshold, cooldown)
        self.metrics = metrics if metrics is not None else SharedCacheMetrics(CollectorRegistry())
        self.metrics.breaker_state.set_function(lambda: float(self.breaker.state))
        # No retries anywhere: a miss is cheaper than waiting. The timeout bounds each call (_call).
        self._client = RespClient(url, connect_timeout=timeout)
        self.max_queued_bytes = max_queued_bytes
        self.store_delay = store_delay
        self._lookups: dict[str, list[asyncio.Future[tuple[bool, bytes | None]]]] = {}
        """The look-ups of the next MGET: each key's waiters (one future each, so one that is
        cancelled leaves the others waiting)."""
        self._lookup_task: asyncio.Task[None] | None = None
        self._stores: dict[str, tuple[bytes, asyncio.Future[bool]]] = {}
        """Values queued for the next pipeline, by Redis key."""
        self._writing: dict[str, tuple[bytes, asyncio.Future[bool]]] = {}
        """Values of the pipeline being written."""
        self._queued_bytes = 0
        self._store_task: asyncio.Task[None] | None = None
        self._zstd: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        # each call's metric children, looked up once (labels() costs microseconds a call)
        self._per_op = {
            op: (self.metrics.seconds.labels(op), self.metrics.round_trips.labels(op)) for op in ("get", "set", "ping")
        }

    def key(self, etag: str) -> str:
        return self.prefix + etag

    async def _call(self, op: str, make: Callable[[], Awaitable[T]]) -> tuple[bool, T | None]:
        """(True, result) on success; (False, None) when skipped or failed (counted, breaker fed)."""
        if not self.breaker.allow():
            self.metrics.skipped.labels(op).inc()
            return False, None
        start = time.perf_counter()
        try:
            # the socket timeouts bound each read and connect; this bounds the whole call
            async with asyncio.timeout(self.timeout):
                result = await make()
        except asyncio.CancelledError:
            self.breaker.release()  # a cancelled probe must not leave the breaker half-open forever
            raise
        except Exception as exc:  # any Redis, socket or timeout error: behave as a miss
            trips = self.breaker.trips
            self.breaker.failure()
            self.metrics.errors.labels(op).inc()
            if self.breaker.trips != trips:
                self.metrics.breaker_trips.inc()
                log.warning(
                    "shared cache: %s failed (%s); skipping Redis for %.0f s",
                    op,
                    type(exc).__name__ or repr(exc),
                    self.breaker.cooldown,
                )
            return False, None
        self.breaker.success()
        latency, count = self._per_op[op]
        latency.observe(time.perf_counter() - start)
        count.inc()
        return True, result

    # -- look-ups: one MGET for every look-up of one event-loop turn ------------------------------
    async def get(self, etag: str) -> tuple[bytes, Variants] | None:
        """The body stored under ``etag`` and its variants, as (identity bytes, variants), or None
        (absent, refused, Redis failed, or breaker open). The look-ups made in one turn of the
        event loop share one round trip (MGET)."""
        key = self.key(etag)
        loop = self._running_loop()
        waiter: asyncio.Future[tuple[bool, bytes | None]] = loop.create_future()
        waiters = self._lookups.get(key)
        if waiters is None:
            self._lookups[key] = [waiter]
        else:
            waiters.append(waiter)
        if self._lookup_task is None:  # runs after the look-ups made in this turn have queued up
            self._lookup_task = loop.create_task(self._lookup())
        ok, value = await waiter
        if not ok:
            self.metrics.degraded.inc()
            return None
        if value is None:
            self.metrics.misses.inc()
            return None
        return self._open(key, value)

    async def _lookup(self) -> None:
        try:
            while self._lookups:
                batch, self._lookups = self._lookups, {}
                keys = list(batch)
                ok, values = await self._call("get", functools.partial(self._mget, keys))
                for key, value in zip(keys, values if ok and values is not None else [None] * len(keys), strict=True):
                    for waiter in batch[key]:
                        if not waiter.done():
                            waiter.set_result((ok, value))
        finally:
            self._lookup_task = None
            for waiters in self._lookups.values():  # cancelled (shutdown): the rest are misses
                for waiter in waiters:
                    if not waiter.done():
                        waiter.set_result((False, None))

    def _open(self, key: str, value: bytes) -> tuple[bytes, Variants] | None:
        """The body of a value read from Redis, or None (a miss) if it does not verify."""
        view = memoryview(value)
        if len(view) < _HEADER or view[: len(MAGIC)] != MAGIC:
            self._reject(key, "untagged")
            return None
        coding, payload = view[_HEADER - 1 : _HEADER], view[_HEADER:]
        if not hmac.compare_digest(view[len(MAGIC) : _HEADER - 1], tag(self._mac_key, key, coding, payload)):
            self._reject(key, "mac")
            return None
        if coding == _IDENTITY:
            self.metrics.hits.inc()
            return bytes(payload), ()
        zstd = bytes(payload)
        try:  # a verified value comes from a replica; one that does not decode is still a miss, never a 500
            if coding != _ZSTD:
                raise ValueError(f"unknown coding {bytes(coding)!r}")
            data: bytes = self._decompressor().decompress(zstd, max_output_size=self.max_body_bytes)
        except Exception:
            self._reject(key, "corrupt")
            return None
        self.metrics.hits.inc()
        return data, (("zstd", zstd),)

    def _decompressor(self) -> Any:
        if self._zstd is None:
            import zstandard

            self._zstd = zstandard.ZstdDecompressor()
        return self._zstd

    def _reject(self, key: str, reason: str) -> None:
        """A value that failed verification: a miss, counted, and a warning at most every warn_interval."""
        self.metrics.rejected.labels(reason).inc()
        self.metrics.misses.inc()
        now = self._clock()
        if now - self._warned_at < self.warn_interval:
            self._unwarned += 1
            return
        more = f"; {self._unwarned} more rejected since the last warning" if self._unwarned else ""
        self._warned_at, self._unwarned = now, 0
        log.warning(
            "shared cache: rejected the value under %r (%s: %s)%s; treated as a miss, the body is rebuilt",
            key,
            reason,
            _WHY[reason],
            more,
        )

    # -- stores: queued, written in pipelines off the request's path --------------------------
    def sealing(self, etag: str) -> tuple[bytes, str]:
        """(MAC key, Redis key) for a worker to tag ``etag``'s body with (:func:`server.seal.tag`)."""
        return self._mac_key, self.key(etag)

    def put(
        self, etag: str, data: bytes, zstd: bytes | None = None, tag_: bytes | None = None
    ) -> asyncio.Future[bool] | None:
        """Queue ``etag``'s body for Redis (with the TTL) and return at once: the stores queued
        meanwhile go out in one pipeline. Redis keeps ``zstd`` (the body's zstd variant, ``b""``
        or None: there is none smaller) in its place when there is one, a quarter of the bytes to
        send. ``tag_`` is the tag of what is kept if the worker that built it made it (with
        :meth:`sealing`), else it is made here. Returns a future of whether the store succeeded,
        or None when it is not made (too large, already queued, or the queue holds
        ``max_queued_bytes``)."""
        if len(data) > self.max_body_bytes:
            self.metrics.too_large.inc()
            return None
        key = self.key(etag)
        if key in self._stores or key in self._writing:
            return None
        coding, payload = kept(data, zstd)
        if self._queued_bytes + len(payload) > self.max_queued_bytes:
            self.metrics.dropped.inc()
            return None
        value = seal(tag_ if tag_ else tag(self._mac_key, key, coding, payload), coding, payload)
        loop = self._running_loop()
        done: asyncio.Future[bool] = loop.create_future()
        self._stores[key] = (value, done)
        self._queued_bytes += len(payload)
        if self._store_task is None:
            self._store_task = loop.create_task(self._store())
        return done

    async def store(self, etag: str, data: bytes, zstd: bytes | None = None) -> bool:
        """:meth:`put` and wait for it: True once Redis holds the value (for tests and tools)."""
        done = self.put(etag, data, zstd)
        return False if done is None else await done

    def _running_loop(self) -> asyncio.AbstractEventLoop:
        # asyncio.get_running_loop() makes a getpid() system call each time (3.11): kept per loop
        loop = self._loop
        if loop is None or loop.is_closed():
            loop = self._loop = asyncio.get_running_loop()
        return loop

    async def _store(self) -> None:
        try:
            # Off the request's path, a store may wait a little: the stores of the next few
            # milliseconds of builds go out in the same pipeline (one write and one read for all).
            await asyncio.sleep(self.store_delay)
            while self._stores:
                self._writing, self._stores = self._stores, {}
                ok, _ = await self._call("set", self._pipeline)
                for value, done in self._writing.values():
                    self._queued_bytes -= len(value) - _HEADER
                    if not done.done():
                        done.set_result(bool(ok))
                if ok:
                    self.metrics.stores.inc(len(self._writing))
                self._writing = {}
        finally:
            self._store_task = None
            for _, done in (*self._writing.values(), *self._stores.values()):
                if not done.done():
                    done.set_result(False)
            self._writing, self._stores, self._queued_bytes = {}, {}, 0

    async def _mget(self, keys: list[str]) -> list[bytes | None]:
        (reply,) = await self._client.execute(["MGET", *keys])
        if not isinstance(reply, list) or len(reply) != len(keys):
            raise reply if isinstance(reply, RedisError) else RedisError(f"MGET answered {reply!r}")
        return [value if isinstance(value, bytes) else None for value in reply]

    async def _pipeline(self) -> None:
        ttl = self.ttl
        commands: list[list[Arg]] = [["SET", key, value, "EX", ttl] for key, (value, _) in self._writing.items()]
        replies = await self._client.execute(*commands)
        for reply in replies:
            if reply != b"OK":
                raise reply if isinstance(reply, RedisError) else RedisError(f"SET answered {reply!r}")

    async def drain(self, timeout: float = 1.0) -> None:
        """Wait (at most ``timeout`` s) for the queued stores to be written (at shutdown)."""
        task = self._store_task
        if task is not None:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(task), timeout)

    async def ping(self) -> bool:
        ok, _ = await self._call("ping", functools.partial(self._client.execute, ["PING"]))
        return ok

    async def close(self) -> None:
        await self.drain()
        try:
            await self._client.aclose()
        except Exception:  # closing a broken connection must not fail the shutdown
            log.debug("shared cache: close failed", exc_info=True)
