"""SharedCache: an optional Redis layer under the in-process :class:`~server.cache.ResponseCache`.

Replicas of the service are stateless; generation is deterministic, so a chunk built by one replica
is valid for all of them. With ``WORLDGEN_REDIS_URL`` set, the identity bytes of every body are
stored in Redis under ``worldgen:<ETag>`` (the ETag holds the generator and format versions, so a
new version never reads old bodies) with a TTL, and a miss in the process cache asks Redis before
building::

    ChunkService._get -> ResponseCache (memory)  hit -> done
                      -> SharedCache.get (Redis) hit -> into memory -> done
                      -> WorkerPool.run (build)  -> into memory -> SharedCache.put

Redis is an optimisation, never a dependency: every call is bounded by a short timeout (default
100 ms, no retries), any failure is counted and treated as a miss, and a circuit breaker skips Redis
entirely after ``failure_threshold`` consecutive failures for ``cooldown`` seconds, then lets one
probe through (half-open) and closes again on success. While Redis is slow or down every request
is still served by building the chunk, and ``worldgen_shared_cache_degraded_total`` says so.

Metrics (:class:`SharedCacheMetrics`, on the app's registry): ``worldgen_shared_cache_hits_total``,
``..._misses_total``, ``..._errors_total{op}``, ``..._skipped_total{op}`` (breaker open), ``..._stores_total``,
``..._too_large_total``, ``..._degraded_total``, ``..._breaker_state`` (0 closed, 1 open,
2 half-open), ``..._breaker_trips_total`` and ``..._seconds{op}``.
"""

from __future__ import annotations

import asyncio
import enum
import logging
import time
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

__all__ = ["BreakerState", "CircuitBreaker", "SharedCache", "SharedCacheMetrics"]

log = logging.getLogger("server.shared_cache")

T = TypeVar("T")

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
        self.seconds = Histogram(
            f"{p}_seconds", "Shared cache call latency (successful calls)", ["op"], buckets=_BUCKETS, registry=r
        )


class SharedCache:
    """Bodies by ETag in Redis (redis-py asyncio client), bounded in time, behind a circuit breaker."""

    def __init__(
        self,
        url: str,
        *,
        ttl: int = 7 * 24 * 3600,
        max_body_bytes: int = 4 * 1024 * 1024,
        timeout: float = 0.1,
        failure_threshold: int = 5,
        cooldown: float = 10.0,
        prefix: str = "worldgen:",
        metrics: SharedCacheMetrics | None = None,
        client: Any = None,
    ) -> None:
        self.url = url
        self.ttl = ttl
        self.max_body_bytes = max_body_bytes
        self.timeout = timeout
        self.prefix = prefix
        self.breaker = CircuitBreaker(failure_threshold, cooldown)
        self.metrics = metrics if metrics is not None else SharedCacheMetrics(CollectorRegistry())
        self.metrics.breaker_state.set_function(lambda: float(self.breaker.state))
        if client is None:
            try:  # the optional extra: only a service with a shared cache needs it
                import redis.asyncio as aioredis
                from redis.asyncio.retry import Retry
                from redis.backoff import NoBackoff
            except ImportError as exc:
                raise RuntimeError(
                    "WORLDGEN_REDIS_URL is set but redis is not installed: pip install 'voxel-worldgen[redis]'"
                ) from exc

            client = aioredis.Redis.from_url(
                url,
                socket_timeout=timeout,
                socket_connect_timeout=timeout,
                retry=Retry(NoBackoff(), 0),  # no retries: a miss is cheaper than waiting
                health_check_interval=0,
                max_connections=64,
            )
        self._client = client
        self._storing: set[str] = set()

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
        self.metrics.seconds.labels(op).observe(time.perf_counter() - start)
        return True, result

    async def get(self, etag: str) -> bytes | None:
        """The body stored under ``etag``, or None (absent, Redis failed, or breaker open)."""
        ok, value = await self._call("get", lambda: self._client.get(self.key(etag)))
        if not ok:
            self.metrics.degraded.inc()
            return None
        if value is None:
            self.metrics.misses.inc()
            return None
        self.metrics.hits.inc()
        return bytes(value)

    async def put(self, etag: str, data: bytes) -> bool:
        """Store ``data`` under ``etag`` with the TTL; False if too large, already being stored, or failed."""
        if len(data) > self.max_body_bytes:
            self.metrics.too_large.inc()
            return False
        if etag in self._storing:
            return False
        self._storing.add(etag)
        try:
            ok, _ = await self._call("set", lambda: self._client.set(self.key(etag), data, ex=self.ttl))
        finally:
            self._storing.discard(etag)
        if ok:
            self.metrics.stores.inc()
        return ok

    async def ping(self) -> bool:
        ok, _ = await self._call("ping", self._client.ping)
        return ok

    async def close(self) -> None:
        try:
            await self._client.aclose()
        except Exception:  # closing a broken connection must not fail the shutdown
            log.debug("shared cache: close failed", exc_info=True)
