"""The application factory: ``create_app(settings)`` wires settings, pool, cache, service and routes.

Nothing is created at import time; the pool starts in the lifespan (warming in the background, see
``/readyz``) and is shut down with it.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from .cache import ResponseCache
from .errors import install_error_handlers
from .fastpath import ChunkFastPath
from .metrics import Metrics, MetricsMiddleware
from .pool import WorkerPool
from .routes import chunks, meta, stream, viewer, ws
from .service import ChunkService
from .settings import Settings

__all__ = ["create_app"]

_DESCRIPTION = """Deterministic cubic voxel chunks (32^3), meshed with packed ambient occlusion.

Every chunk payload is a pure function of (generator version, wire format version, seed, coordinates,
options): responses carry a strong ETag and `Cache-Control: immutable`. Errors are JSON
`{"detail": ..., "field": ...}` where `field` names the offending parameter.
"""


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings if settings is not None else Settings()
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = WorkerPool(
            settings.workers,
            settings.queue_limit,
            settings.job_timeout,
            build_delay=settings.build_delay,
            numba_cache_dir=settings.numba_cache_dir,
            start_method=settings.start_method,
            on_restart=metrics.worker_restarts.inc,
        )
        cache = ResponseCache(settings.cache_bytes)
        service = ChunkService(
            pool, cache, metrics, gzip_level=settings.gzip_level, zstd_level=settings.zstd_level
        )
        metrics.bind(
            queue_depth=pool.queue_depth,
            in_flight=pool.running,
            ready=lambda: float(pool.ready),
            cache_bytes=lambda: cache.nbytes,
        )
        await pool.start()
        app.state.pool = pool
        app.state.cache = cache
        app.state.chunks = service
        try:
            yield
        finally:
            await pool.close()

    app = FastAPI(
        title="voxel-worldgen",
        version="1",
        description=_DESCRIPTION,
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.blocks_json = meta.blocks_json()
    install_error_handlers(app)
    app.include_router(chunks.router)
    app.include_router(meta.router)
    app.include_router(stream.router)
    app.include_router(ws.router)
    viewer.include_viewer(app)
    app.add_middleware(ChunkFastPath, service=lambda: getattr(app.state, "chunks", None), metrics=metrics)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST"],
            allow_headers=["*"],
            expose_headers=["ETag", "Retry-After"],
        )
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    return app
