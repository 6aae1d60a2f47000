"""ChunkService: the one interface the routes (HTTP, stream, WebSocket) use to get chunk bytes.

::

    route -> ChunkService.mesh/voxels -> ResponseCache (hit: done)
                                      -> SharedCache (Redis, optional; hit: into ResponseCache, done)
                                      -> WorkerPool.run (single-flight, bounded queue, timeout)
                                         -> worker process: fill -> mesh -> encode -> bytes
                                      -> ResponseCache.put, SharedCache.put

Exceptions a caller must expect (all map to HTTP responses in :mod:`server.errors`)::

    ServiceUnavailable            503 + Retry-After
    ├── Overloaded                the job queue is full; raised at once, nothing was queued
    ├── BuildTimeout              the job did not finish within ``job_timeout``
    └── WorkerCrashed             a worker died twice while building this job
    worldgen.errors.WorldgenError 422 naming the field (bad seed, coordinate, option)

Concurrency contract for streaming callers: keep at most ``service.capacity`` misses outstanding
(``capacity`` = 2 x workers + queue_limit), otherwise later requests get :class:`Overloaded`.
Cancelling an awaiting coroutine withdraws it from the job; a job nobody waits for any more is
removed from the queue before a worker starts it.
"""

from __future__ import annotations

import asyncio
import gzip
import hashlib
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from . import worker
from .errors import BuildTimeout, Overloaded, ServiceUnavailable, WorkerCrashed

if TYPE_CHECKING:
    from worldgen.coords import ChunkCoord

    from .cache import ResponseCache
    from .metrics import Metrics
    from .pool import Job, WorkerPool
    from .shared_cache import SharedCache

__all__ = [
    "Body",
    "BuildTimeout",
    "Building",
    "ChunkService",
    "Encoding",
    "MeshOptions",
    "Overloaded",
    "ServiceUnavailable",
    "WorkerCrashed",
    "variant_etag",
]

Encoding = Literal["identity", "gzip", "zstd"]


@dataclass(frozen=True)
class MeshOptions:
    """Mesh options; the defaults are the library's defaults."""

    layout: Literal["compact", "standard"] = "compact"
    ao: Literal[3, 4] = 4
    mesher: Literal["culled", "greedy"] = "culled"


@dataclass(frozen=True)
class Body:
    """The identity (uncompressed) bytes of one wire payload and its strong ETag (quoted)."""

    data: bytes
    etag: str


@dataclass(frozen=True)
class Building:
    """A miss whose build was queued (or joined) synchronously: see ChunkService.start_mesh."""

    etag: str
    job: Job


def variant_etag(etag: str, encoding: Encoding) -> str:
    """The strong ETag of a content-coded variant: ``"abc"`` -> ``"abc-gzip"`` (identity unchanged)."""
    if encoding == "identity":
        return etag
    return f'{etag[:-1]}-{encoding}"'


def _versions() -> tuple[int, int]:
    from worldgen.version import GENERATOR_VERSION
    from worldgen.wire import FORMAT_VERSION

    return int(GENERATOR_VERSION), int(FORMAT_VERSION)


class ChunkService:
    """Chunk bytes by (seed, coordinate, options): cached, single-flight, built in the pool."""

    def __init__(
        self,
        pool: WorkerPool,
        cache: ResponseCache,
        metrics: Metrics,
        *,
        gzip_level: int = 1,
        zstd_level: int = 3,
        shared: SharedCache | None = None,
    ) -> None:
        self._pool = pool
        self._shared = shared
        self._cache = cache
        self._metrics = metrics
        self._gzip_level = gzip_level
        self._zstd_level = zstd_level
        self._versions = _versions()
        self._arriving = 0
        self._admitted = 0
        self._arriving_at = 0.0
        self._local = threading.local()

    # -- identity -----------------------------------------------------------------------------
    def _etag(self, *key: object) -> str:
        gen, fmt = self._versions
        digest = hashlib.blake2b(repr(key).encode(), digest_size=12).hexdigest()
        return f'"g{gen}f{fmt}-{digest}"'

    def mesh_etag(self, seed: int, coord: ChunkCoord, opts: MeshOptions) -> str:
        """The ETag :meth:`mesh` would return, without building anything (for If-None-Match)."""
        return self._etag("mesh", seed, tuple(coord), opts.layout, opts.ao, opts.mesher)

    def voxels_etag(self, seed: int, coord: ChunkCoord, padding: int) -> str:
        return self._etag("voxels", seed, tuple(coord), padding)

    def column_etag(self, seed: int, x: int, z: int) -> str:
        return self._etag("column", seed, x, z)

    def map_etag(self, seed: int, x0: int, z0: int, width: int, height: int, scale: int) -> str:
        return self._etag("map", seed, x0, z0, width, height, scale)

    # -- bodies -------------------------------------------------------------------------------
    async def mesh(self, seed: int, coord: ChunkCoord, opts: MeshOptions) -> Body:
        """The encoded mesh (wire format), byte-identical to ``World(seed).chunk_mesh(...)``."""
        etag = self.mesh_etag(seed, coord, opts)
        return await self._get("mesh", etag, worker.build_mesh, seed, tuple(coord), opts.layout, opts.ao, opts.mesher)

    async def voxels(self, seed: int, coord: ChunkCoord, padding: int) -> Body:
        """The encoded block ids of a chunk (``padding`` 0: 32^3, 1: 34^3)."""
        etag = self.voxels_etag(seed, coord, padding)
        return await self._get("voxels", etag, worker.build_voxels, seed, tuple(coord), padding)

    async def column(self, seed: int, x: int, z: int) -> Body:
        """The JSON description of one column (biome, height, climate)."""
        etag = self.column_etag(seed, x, z)
        return await self._get("column", etag, worker.build_column, seed, x, z)

    async def map_png(self, seed: int, x0: int, z0: int, width: int, height: int, scale: int) -> Body:
        """A PNG preview map."""
        etag = self.map_etag(seed, x0, z0, width, height, scale)
        return await self._get("map", etag, worker.build_map, seed, x0, z0, width, height, scale)

    # -- early shedding (server.fastpath.DirectChunks) -----------------------------------------
    # The HTTP protocol decides as each request head arrives, but the requests it lets through to
    # the app (direct replies off, or ones it could not parse) reach the service only when their
    # tasks run, after the rest of the loop iteration: in a burst of thousands it would let them
    # all through (and the app would refuse most of them, at full cost). So the chunk requests let
    # through are counted until they arrive (``arriving``), and among them those that may queue a
    # job (``admitted``: misses, and any not looked at). Counts not refreshed for half a second are
    # dropped (requests that never arrived, e.g. their clients left).
    def pressure(self) -> int:
        """Jobs running and queued, plus chunk requests on their way: worth a closer look when high."""
        # time.monotonic, not the loop's clock: asyncio.get_running_loop() costs a getpid() syscall.
        if self._arriving and time.monotonic() - self._arriving_at > 0.5:
            self._arriving = self._admitted = 0
        return self._pool.running() + self._pool.queue_depth() + self._arriving

    def refusal(self, etag: str) -> Overloaded | None:
        """The :class:`Overloaded` a request for ``etag`` should get now, or ``None`` (cached, being
        built, room in the queue, or a shared cache that may hold it). No side effect."""
        if not self._would_queue(etag):
            return None
        load = self._pool.running() + self._pool.queue_depth() + self._admitted
        return self._pool.overloaded() if load >= self._pool.capacity else None

    def let_through(self, etag: str | None) -> int:
        """Count a request the protocol lets through; returns its mark for the scope: 1 if it is
        known not to queue a job (cached or in flight), else 2 (a miss, or not looked at: ``etag``
        None for a request the fast path could not parse, counted as a possible miss so that it
        is not forgotten once the queue fills)."""
        self._arriving += 1
        self._arriving_at = time.monotonic()
        if etag is not None and not self._would_queue(etag):
            return 1
        self._admitted += 1
        return 2

    def _would_queue(self, etag: str) -> bool:
        """A request for ``etag`` would queue a new job (not cached here, none in flight, and no
        shared cache that might hold it)."""
        return self._shared is None and etag not in self._cache and not self._pool.has_job(etag)

    def arrived(self, mark: int) -> None:
        """A request counted by :meth:`let_through` (with its ``mark``) has reached the fast path."""
        if self._arriving:
            self._arriving -= 1
        if mark == 2 and self._admitted:
            self._admitted -= 1

    def cached(self, kind: str, etag: str) -> Body | None:
        """The body for ``etag`` if this process's cache holds it (counted as a hit), else None."""
        body = self._cache.get(etag)
        if body is not None:
            self._metrics.child(self._metrics.cache_hits, kind).inc()
        return body

    # -- a miss started synchronously (server.fastpath.DirectChunks) ---------------------------
    def start_mesh(self, seed: int, coord: ChunkCoord, opts: MeshOptions, etag: str) -> Building | None:
        """The synchronous part of :meth:`mesh` for a chunk known not to be cached here (``etag``:
        its :meth:`mesh_etag`, which the caller has already computed to look it up): its build is
        queued (or joined) now; await :meth:`finish` for the body. Raises :class:`Overloaded` at
        once when the queue is full. None with a shared cache (a miss here is looked up there
        first: use :meth:`mesh`)."""
        return self._start("mesh", etag, worker.build_mesh, seed, tuple(coord), opts.layout, opts.ao, opts.mesher)

    def start_voxels(self, seed: int, coord: ChunkCoord, padding: int, etag: str) -> Building | None:
        """:meth:`start_mesh` for :meth:`voxels` (``etag``: its :meth:`voxels_etag`)."""
        return self._start("voxels", etag, worker.build_voxels, seed, tuple(coord), padding)

    def _start(self, kind: str, etag: str, fn: Any, *args: Any) -> Building | None:
        if self._shared is not None:
            return None
        self._metrics.child(self._metrics.cache_misses, kind).inc()
        return Building(etag, self._pool.submit(etag, fn, *args))

    async def finish(self, building: Building) -> Body:
        """The body of a build started by :meth:`start_mesh` / :meth:`start_voxels` (cancelling
        withdraws it, as for :meth:`mesh`)."""
        return await self._built(building.etag, building.job)

    def abandon(self, building: Building) -> None:
        """Give up a build from :meth:`start_mesh` without awaiting :meth:`finish` (its task was
        cancelled before it ran): withdrawn if no one else waits for it."""
        self._pool.release(building.job)

    @property
    def loop(self) -> asyncio.AbstractEventLoop:
        """The event loop the pool runs on (``asyncio.get_running_loop()`` costs a getpid())."""
        return self._pool.loop

    async def _get(self, kind: str, etag: str, fn: Any, *args: Any) -> Body:
        body = self.cached(kind, etag)
        if body is not None:
            return body
        self._metrics.child(self._metrics.cache_misses, kind).inc()
        if self._shared is not None:  # second level, shared by replicas (None when Redis fails)
            shared = await self._shared.get(etag)
            if shared is not None:
                body = Body(shared, etag)
                self._cache.put(body)
                return body
        return await self._built(etag, self._pool.submit(etag, fn, *args))

    async def _built(self, etag: str, job: Job) -> Body:
        data, timings = await self._pool.wait(job)
        for stage, seconds in timings:
            self._metrics.child(self._metrics.build_seconds, stage).observe(seconds)
        body = Body(data, etag)
        self._cache.put(body)
        if self._shared is not None:
            await self._shared.put(etag, data)
        return body

    async def encoded(self, body: Body, encoding: Encoding) -> bytes:
        """``body`` in a content coding; each variant is computed once (off the loop) and cached."""
        if encoding == "identity":
            return body.data
        cached = self._cache.get_variant(body.etag, encoding)
        if cached is not None:
            return cached
        data = await asyncio.to_thread(self._compress, body.data, encoding)
        self._cache.put_variant(body.etag, encoding, data)
        return data

    def _compress(self, data: bytes, encoding: Encoding) -> bytes:
        if encoding == "gzip":
            return gzip.compress(data, compresslevel=self._gzip_level, mtime=0)
        compressor = getattr(self._local, "zstd", None)
        if compressor is None:  # one per compression thread: a new one allocates its context (MBs)
            import zstandard

            compressor = self._local.zstd = zstandard.ZstdCompressor(level=self._zstd_level)
        out = compressor.compress(data)
        # zstandard (0.26) allocates its output for the worst case (about the input's size) and
        # only marks it shorter: kept as is, a 30 KB variant of a 200 KB mesh holds ~200 KB. The
        # cache counts 30 KB, so with zstd clients the process grew ~1 GB past a 1 GiB budget.
        # A copy of the exact size costs ~3 us, here in the compression thread.
        return bytes(memoryview(out))

    # -- state --------------------------------------------------------------------------------
    def queue_depth(self) -> int:
        """Jobs waiting for a worker (not yet started)."""
        return self._pool.queue_depth()

    def in_flight(self) -> int:
        """Jobs handed to workers (running, or next in line in a worker)."""
        return self._pool.running()

    @property
    def capacity(self) -> int:
        """Misses that can be outstanding at once before :class:`Overloaded` (pool slots + queue limit)."""
        return self._pool.capacity

    @property
    def cache(self) -> ResponseCache:
        return self._cache

    @property
    def workers(self) -> int:
        return self._pool.workers

    @property
    def ready(self) -> bool:
        """True once every pool worker has run its initializer (kernels compiled/loaded)."""
        return self._pool.ready
