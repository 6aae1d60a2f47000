"""Where bodies are compressed: a cold chunk in the pool worker that builds it, a cached body asked
for in another coding by a pool job, never a large body on the server's event loop; and what a
request gets when the pool cannot take that job (identity, at once)."""

from __future__ import annotations

import asyncio
import ctypes
import os
import pickle
import re
import sys
from collections.abc import Iterator
from typing import Any

import httpx
import pool_jobs
import pytest
import zstandard
from server_fixtures import start_server

import server.core.service as service_module
from server.codings import compress_plan
from server.core.body import Body
from server.core.cache import ResponseCache
from server.core.service import INLINE_BYTES, ChunkService
from server.metrics import Metrics
from server.pool import worker
from server.pool.pool import WorkerPool
from worldgen import World
from worldgen.options import MeshOptions

MESH = "/v1/worlds/hello/chunks/{}/{}/{}/mesh"


def _stage_count(text: str, stage: str) -> float:
    m = re.search(rf'^worldgen_chunk_build_seconds_count{{stage="{stage}"}} ([0-9.e+-]+)$', text, re.M)
    return float(m.group(1)) if m else 0.0


@pytest.fixture
def inline_calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The sizes of the bodies the server process compresses itself (the service's inline path)."""
    sizes: list[int] = []

    def recording(data: bytes, plan: Any) -> Any:
        sizes.append(len(data))
        return compress_plan(data, plan)

    monkeypatch.setattr(service_module, "compress_plan", recording)
    return sizes


def test_a_cold_zstd_chunk_is_compressed_by_its_worker_and_never_on_the_event_loop(
    inline_calls: list[int], world: World
) -> None:
    with start_server(workers=1) as srv:
        path = MESH.format(3, -1, 4)  # the surface layer here (sea floor): a mesh of ~100 KB
        expected = world.chunk_mesh(3, -1, 4)
        assert len(expected) > INLINE_BYTES
        r = httpx.get(srv.url + path, headers={"Accept-Encoding": "zstd"}, timeout=30)
        assert r.status_code == 200 and r.headers["content-encoding"] == "zstd"
        assert r.content == expected  # httpx decodes zstd
        metrics = httpx.get(srv.url + "/metrics", timeout=10).text
        assert _stage_count(metrics, "compress") == 1  # in the build job, beside fill, mesh, encode
        assert _stage_count(metrics, "mesh") == 1
        # the same body in gzip: one pool job compresses it (the build is not repeated)
        g = httpx.get(srv.url + path, headers={"Accept-Encoding": "gzip"}, timeout=30)
        assert g.headers["content-encoding"] == "gzip" and g.content == expected
        # zstd and gzip again, and identity: all cached now
        for enc in ("zstd", "gzip", "identity"):
            again = httpx.get(srv.url + path, headers={"Accept-Encoding": enc}, timeout=30)
            assert again.content == expected and again.headers.get("content-encoding", "identity") == enc
        metrics = httpx.get(srv.url + "/metrics", timeout=10).text
        assert _stage_count(metrics, "compress") == 2
        assert _stage_count(metrics, "mesh") == 1
        # an identity cold chunk makes no variant at all
        httpx.get(srv.url + MESH.format(3, -1, 5), headers={"Accept-Encoding": "identity"}, timeout=30)
        assert _stage_count(httpx.get(srv.url + "/metrics", timeout=10).text, "compress") == 2
        # a small body (a column's JSON) is compressed in place: cheaper than a pool job's round trip
        c = httpx.get(srv.url + "/v1/worlds/hello/columns/10/20", headers={"Accept-Encoding": "gzip"}, timeout=30)
        assert c.status_code == 200
    assert all(size <= INLINE_BYTES for size in inline_calls), inline_calls


def test_a_workers_variant_is_exactly_its_size_once_received() -> None:
    """The cache counts a variant by its length; what arrives from a worker (unpickled, as the pool
    does) must hold no more memory than that (zstd's own output is allocated for the worst case)."""
    if sys.flags.dev_mode or os.environ.get("PYTHONMALLOC"):
        pytest.skip("a debug allocator puts the object elsewhere in its malloc block")
    libc = ctypes.CDLL("libc.so.6")
    libc.malloc_usable_size.restype = ctypes.c_size_t
    libc.malloc_usable_size.argtypes = [ctypes.c_void_p]
    built = worker.build_mesh(7, (2, -1, 2), MeshOptions(), (("zstd", 3),))
    data, variants, tag, timings = pickle.loads(pickle.dumps(built, protocol=pickle.HIGHEST_PROTOCOL))
    assert tag == b""  # no sealing asked for
    assert [stage for stage, _ in timings] == ["fill", "mesh", "encode", "compress"]
    ((coding, coded),) = variants
    assert coding == "zstd" and zstandard.ZstdDecompressor().decompress(coded) == data == World(7).chunk_mesh(2, -1, 2)
    assert 600 < len(coded) < len(data)
    held = libc.malloc_usable_size(id(coded))
    assert held < len(coded) + 4096, f"{held} bytes held for a {len(coded)}-byte variant"


class _Loop:
    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()

    def run(self, coro: Any) -> Any:
        return self.loop.run_until_complete(asyncio.wait_for(coro, 120))


@pytest.fixture(scope="module")
def one_worker() -> Iterator[tuple[_Loop, WorkerPool]]:
    """A real pool of one worker and no queue: two jobs fill it (the one running and the next)."""
    lp = _Loop()
    pool = WorkerPool(1, queue_limit=0, job_timeout=30.0)
    lp.run(pool.start())

    async def ready() -> None:
        while not pool.ready:
            await asyncio.sleep(0.05)

    lp.run(ready())
    try:
        yield lp, pool
    finally:
        lp.run(pool.close())
        lp.loop.close()


def test_a_variant_the_pool_cannot_make_now_is_sent_as_identity_and_not_cached(
    one_worker: tuple[_Loop, WorkerPool],
) -> None:
    lp, pool = one_worker
    cache = ResponseCache(1 << 24)
    service = ChunkService(pool, cache, Metrics())
    body = Body(pool_jobs.pattern(50_000), '"big"')
    cache.put(body)

    async def while_full() -> tuple[Any, Any]:
        busy = [asyncio.ensure_future(pool.run(("busy", i), pool_jobs.sleep_job, 0.5)) for i in range(2)]
        await asyncio.sleep(0)
        assert pool.full()
        during = await service.variant(body, "zstd")
        await asyncio.gather(*busy)
        after = await service.variant(body, "zstd")
        return during, after

    during, after = lp.run(while_full())
    assert during == ("identity", body.data)  # at once: no 503 for a body the server holds
    assert after[0] == "zstd" and zstandard.ZstdDecompressor().decompress(after[1]) == body.data
    assert cache.get_variant(body.etag, "zstd") == after[1]


def test_a_variant_while_the_pool_warms_up_is_identity() -> None:
    async def run() -> tuple[Any, Any]:
        pool = WorkerPool(1, queue_limit=4, job_timeout=30.0)
        await pool.start()
        try:
            service = ChunkService(pool, ResponseCache(1 << 24), Metrics())
            big = Body(bytes(50_000), '"zeros"')
            small = Body(bytes(1000), '"small"')
            assert not pool.ready
            return await service.variant(big, "gzip"), await service.variant(small, "gzip")
        finally:
            await pool.close()

    (big_coding, big_data), (small_coding, small_data) = asyncio.run(run())
    assert big_coding == "identity" and big_data == bytes(50_000)
    assert small_coding == "gzip" and len(small_data) < 100  # a small body is compressed in place
