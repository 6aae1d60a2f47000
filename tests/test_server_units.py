"""Small pure pieces of the server: settings from the environment, the LRU byte budget, content
negotiation, ETag comparison, error locations, and the app factory's lack of import-time state."""

from __future__ import annotations

import os

import pytest

from server.chunks.reply import etag_matches, negotiate_encoding
from server.core.body import Body, variant_etag
from server.core.cache import ResponseCache
from server.errors import field_of_loc
from server.settings import Settings


def test_settings_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WORLDGEN_PORT", "9001")
    monkeypatch.setenv("WORLDGEN_CORS_ORIGINS", "https://a.example, https://b.example")
    monkeypatch.setenv("WORLDGEN_JSON_LOGS", "true")
    monkeypatch.setenv("WORLDGEN_LOG_LEVEL", "DEBUG")
    s = Settings()
    assert s.port == 9001
    assert s.cors_origins == ["https://a.example", "https://b.example"]
    assert s.json_logs is True and s.log_level == "debug"
    monkeypatch.setenv("WORLDGEN_CORS_ORIGINS", '["https://c.example"]')
    assert Settings().cors_origins == ["https://c.example"]


def test_settings_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in list(os.environ):
        if key.startswith("WORLDGEN_"):
            monkeypatch.delenv(key)
    s = Settings()
    assert s.workers == (os.cpu_count() or 1)
    assert s.cors_origins == []
    assert s.host == "127.0.0.1"


def test_settings_reject_bad_values(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WORLDGEN_WORKERS", "0")
    with pytest.raises(ValueError, match="workers"):
        Settings()


def test_cache_byte_budget_evicts_least_recently_used() -> None:
    cache = ResponseCache(max_bytes=3100)
    bodies = [Body(bytes(800), f'"{i}"') for i in range(3)]
    for b in bodies:
        cache.put(b)
    assert len(cache) == 3 and cache.nbytes <= 3100
    assert cache.get('"0"') is bodies[0]  # 0 is now the most recent
    cache.put(Body(bytes(800), '"3"'))
    assert cache.get('"1"') is None and cache.get('"0"') is bodies[0]
    cache.put_variant('"0"', "gzip", bytes(700))
    assert cache.nbytes <= 3100
    assert cache.get_variant('"0"', "gzip") == bytes(700)
    cache.put(Body(bytes(5000), '"huge"'))  # larger than the budget: never stored
    assert cache.get('"huge"') is None


def test_negotiate_encoding() -> None:
    assert negotiate_encoding(None) == "identity"
    assert negotiate_encoding("gzip, deflate, br, zstd") == "zstd"
    assert negotiate_encoding("zstd;q=0, gzip;q=0.5") == "gzip"
    assert negotiate_encoding("GZIP") == "gzip"
    assert negotiate_encoding("gzip;q=oops") == "identity"
    assert negotiate_encoding("*") == "gzip"
    assert negotiate_encoding("br, identity") == "identity"


@pytest.mark.parametrize(
    ("accept", "coding"),
    [
        ("gzip;q=0.5, zstd;q=0.1", "gzip"),  # the highest q wins, not the server's preference
        ("zstd;q=0.1, gzip;q=0.5", "gzip"),
        ("gzip;q=0.5, zstd;q=0.5", "zstd"),  # a tie: zstd > gzip
        ("gzip, zstd", "zstd"),
        ("zstd;q=0.001, gzip;q=0", "zstd"),
        ("x-gzip", "gzip"),  # RFC 9110 8.4.1.3
        ("X-GZIP;q=0.9, zstd;q=0.8", "gzip"),
        ("gzip;q=0, x-gzip", "gzip"),
        ("gzip;q=0.5, identity", "identity"),  # identity named with a higher q
        ("gzip;q=0.5, identity;q=0.5", "gzip"),
        ("*;q=0.3, zstd;q=0.2", "gzip"),  # "*" stands for gzip when gzip is not named
        ("*, gzip;q=0", "identity"),
        ("gzip;q=2", "identity"),  # not a qvalue
        ("gzip;q=nan, zstd;q=inf", "identity"),
        ("gzip ; q=0.7 , zstd ; q=0.6", "gzip"),
        (", ,gzip", "gzip"),
    ],
)
def test_negotiate_encoding_by_q_values(accept: str, coding: str) -> None:
    assert negotiate_encoding(accept) == coding


@pytest.mark.parametrize("encoding", ["gzip", "zstd"])
def test_a_variant_not_smaller_than_identity_is_not_used(encoding: str) -> None:
    import asyncio
    import random

    from server.core.service import ChunkService
    from server.metrics import Metrics

    cache = ResponseCache(1 << 20)
    service = ChunkService(None, cache, Metrics())  # type: ignore[arg-type]
    noise = Body(random.Random(3).randbytes(4096), '"noise"')  # incompressible: a coding only adds bytes
    tiny = Body(b"VXWM", '"tiny"')
    mesh = Body(bytes(4096), '"zeros"')
    for body in (noise, tiny, mesh):
        cache.put(body)

    async def run() -> list[tuple[str, bytes]]:
        return [await service.variant(b, encoding) for b in (noise, tiny, mesh, noise)]  # type: ignore[arg-type]

    (n, n_data), (t, t_data), (m, m_data), (again, again_data) = asyncio.run(run())
    assert (n, n_data) == ("identity", noise.data) == (again, again_data)  # decided once, kept
    assert (t, t_data) == ("identity", tiny.data)
    assert m == encoding and len(m_data) < len(mesh.data)


def test_etag_matching_and_variants() -> None:
    assert variant_etag('"abc"', "gzip") == '"abc-gzip"'
    assert variant_etag('"abc"', "identity") == '"abc"'
    assert etag_matches('W/"abc", "x"', '"abc"')
    assert etag_matches("*", '"abc"')
    assert not etag_matches('"abc-gzip"', '"abc"')
    assert not etag_matches(None, '"abc"')


def test_field_of_loc() -> None:
    assert field_of_loc(("path", "cx")) == "cx"
    assert field_of_loc(["query", "layout"]) == "layout"
    assert field_of_loc(("body", "coords", 3, "cx")) == "coords.cx"
    assert field_of_loc(()) is None


def test_create_app_starts_nothing() -> None:
    from server.app import create_app

    app = create_app(Settings(workers=1))
    assert not hasattr(app.state, "pool")  # the pool exists only inside the lifespan
    assert "/v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh" in app.openapi()["paths"]


def test_lifespan_freezes_the_startup_heap_and_unfreezes_it_on_shutdown() -> None:
    """The long-lived start-up objects are kept out of the collector while the app runs (full
    collections walked them all: ~30 ms of stalled event loop each), and handed back at shutdown."""
    import asyncio
    import gc

    from server.app import create_app

    app = create_app(Settings(workers=1))

    async def run() -> int:
        async with app.router.lifespan_context(app):
            return gc.get_freeze_count()

    gc.unfreeze()  # a server another module started in this process may have frozen its own heap
    assert gc.get_freeze_count() == 0
    assert asyncio.run(run()) > 20_000
    assert gc.get_freeze_count() == 0


@pytest.mark.parametrize("encoding", ["gzip", "zstd"])
def test_a_compressed_variant_holds_no_more_memory_than_its_size(encoding: str) -> None:
    """The cache counts a variant by its length, so its allocation must be about that length.
    zstandard's compress() returns a bytes object allocated for the worst case (about the input's
    size) and only marked shorter: kept as is, zstd variants held several times the bytes counted,
    and a server with zstd clients grew ~1 GB past a 1 GiB budget (benchmarks/LOAD.md)."""
    import ctypes
    import random
    import sys

    if sys.flags.dev_mode or os.environ.get("PYTHONMALLOC"):
        pytest.skip("a debug allocator puts the object elsewhere in its malloc block")
    from server.codings import compress

    libc = ctypes.CDLL("libc.so.6")
    libc.malloc_usable_size.restype = ctypes.c_size_t
    libc.malloc_usable_size.argtypes = [ctypes.c_void_p]
    rnd = random.Random(7)
    # A mesh-like body: compressible, but to well over pymalloc's 512-byte limit (so malloc holds it).
    data = bytes(rnd.choice(b"\x00\x01\x02\x03\x10\x20\x40\x80") for _ in range(200_000))
    out = compress(data, encoding, 3)  # type: ignore[arg-type]
    assert 4096 < len(out) < len(data) / 2
    held = libc.malloc_usable_size(id(out))  # a bytes object is one malloc block, header included
    assert held < len(out) + 4096, f"{held} bytes held for a {len(out)}-byte variant"
