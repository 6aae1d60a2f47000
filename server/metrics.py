"""Prometheus metrics, on a registry owned by one app (nothing is created at import time).

The ASGI middleware here times every HTTP request by its *route template*
(``/v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh``), never the raw path, so label cardinality stays
bounded; unmatched paths are labelled ``<unmatched>``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, ProcessCollector
from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["Metrics", "MetricsMiddleware", "build_labels", "package_version"]


def package_version() -> str:
    """The installed voxel-worldgen distribution's version ("unknown" when run from a bare tree)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("voxel-worldgen")
    except PackageNotFoundError:
        return "unknown"


def build_labels() -> tuple[str, str, str]:
    """(package version, generator version, wire formats served, e.g. "1,2")."""
    from worldgen.options import FORMATS
    from worldgen.version import GENERATOR_VERSION

    return package_version(), str(GENERATOR_VERSION), ",".join(str(f) for f in FORMATS)

_LATENCY_BUCKETS = (0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)
_BUILD_BUCKETS = (0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 1.0)


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.request_seconds = Histogram(
            "worldgen_http_request_duration_seconds",
            "HTTP request latency by route template",
            ["method", "route", "status"],
            buckets=_LATENCY_BUCKETS,
            registry=r,
        )
        self.build_seconds = Histogram(
            "worldgen_chunk_build_seconds",
            "Time spent in each build stage, measured in the worker (fill, mesh, encode, ...)",
            ["stage"],
            buckets=_BUILD_BUCKETS,
            registry=r,
        )
        self.queue_depth = Gauge("worldgen_queue_depth", "Jobs waiting for a pool worker", registry=r)
        self.jobs_in_flight = Gauge("worldgen_jobs_in_flight", "Jobs running in pool workers", registry=r)
        self.pool_ready = Gauge("worldgen_pool_ready", "1 once every worker has warmed up", registry=r)
        self.cache_hits = Counter("worldgen_cache_hits", "Response cache hits", ["kind"], registry=r)
        self.cache_misses = Counter("worldgen_cache_misses", "Response cache misses", ["kind"], registry=r)
        self.cache_bytes = Gauge("worldgen_cache_bytes", "Bytes held by the response cache", registry=r)
        self.heap_trims = Counter(
            "worldgen_heap_trims", "malloc_trim runs after cache churn (server/heap.py)", registry=r
        )
        self.heap_trim_seconds = Counter(
            "worldgen_heap_trim_seconds", "Seconds spent in malloc_trim (in a thread)", registry=r
        )
        self.bytes_served = Counter(
            "worldgen_bytes_served", "Body bytes sent, by content coding", ["encoding"], registry=r
        )
        self.worker_restarts = Counter(
            "worldgen_worker_restarts", "Pool workers replaced after one died or was killed (timeout)", registry=r
        )
        self.overloaded = Counter(
            "worldgen_overloaded", "Requests refused with 503 because the queue was full", registry=r
        )
        # RSS, CPU seconds, open and max fds, start time of this process (process_* series)
        ProcessCollector(registry=r)
        self.build_info = Gauge(
            "worldgen_build_info",
            "Always 1; its labels say what this process serves (package, generator and wire format versions)",
            ["package", "generator", "wire_formats"],
            registry=r,
        )
        self.build_info.labels(*build_labels()).set(1)
        self._children: dict[tuple[int, tuple[str, ...]], Any] = {}
        self._requests: dict[tuple[str, str, int], Any] = {}

    def observe_request(self, method: str, template: str, status: int, seconds: float) -> None:
        """One request in the latency histogram, labelled by method, route template and status."""
        key = (method, template, status)
        child = self._requests.get(key)
        if child is None:
            child = self._requests[key] = self.request_seconds.labels(method, template, str(status))
        child.observe(seconds)

    def child(self, metric: Any, *labels: str) -> Any:
        """``metric.labels(*labels)``, memoised: labels() costs a few us, and the hot paths (cache
        hits, bytes served) would pay it per request; the label sets are few."""
        key = (id(metric), labels)
        child = self._children.get(key)
        if child is None:
            child = self._children[key] = metric.labels(*labels)
        return child

    def bind(
        self,
        queue_depth: Callable[[], float],
        in_flight: Callable[[], float],
        ready: Callable[[], float],
        cache_bytes: Callable[[], float],
    ) -> None:
        """Read the live gauges from their owners at scrape time."""
        self.queue_depth.set_function(queue_depth)
        self.jobs_in_flight.set_function(in_flight)
        self.pool_ready.set_function(ready)
        self.cache_bytes.set_function(cache_bytes)


class MetricsMiddleware:
    """Pure ASGI middleware (cheaper than BaseHTTPMiddleware on the cached-hit path)."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = [500]

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route: Any = scope.get("route")
            template = getattr(route, "path", None) or scope.get("route_template") or "<unmatched>"
            self.metrics.observe_request(scope["method"], template, status[0], time.perf_counter() - start)
