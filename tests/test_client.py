"""voxel_client (sync, asyncio, WebSocket) against a REAL uvicorn on loopback with a real process pool
(tests/server_fixtures.py). The 503/Retry-After retry rule and malformed streams are tested with
httpx.MockTransport (a real server cannot be made to send bad frames, and a real 503 is already
pinned by test_server_overload.py); a real 503 is mapped once too, on a 1-worker server."""
# ruff: noqa: F811  (test functions take the imported `server` fixture by name)

from __future__ import annotations

import asyncio
import dataclasses
import functools
import itertools
import time
from collections.abc import Callable

import httpx
import numpy as np
import pytest
from server_fixtures import RunningServer, server, start_server  # noqa: F401  (pytest fixture)

import voxel_client
import worldgen.wire
from server.streaming.ordering import Region, normalise_direction, plan
from voxel_client import (
    AsyncClient,
    BadRequest,
    Client,
    ColumnInfo,
    DecodedMesh,
    Overloaded,
    ProtocolError,
    SessionError,
    StreamIncomplete,
)
from worldgen import BLOCKS, World
from worldgen.coords import ChunkCoord
from worldgen.wire import decode_mesh, encode_frame

SEED = "client-tests"


@functools.lru_cache(maxsize=4)
def world(seed: str = SEED) -> World:
    return World(seed)


def assert_same_mesh(a: DecodedMesh, b: DecodedMesh | worldgen.wire.DecodedMesh) -> None:
    """The client's decoded mesh equals the library's (the client has its own decoder and types)."""
    assert (a.coord, a.layout, a.ao, a.mesher, a.generator_version) == (
        b.coord,
        b.layout,
        b.ao,
        b.mesher,
        b.generator_version,
    )
    for pa, pb in zip(a.passes, b.passes, strict=True):
        assert pa.vertices.dtype == pb.vertices.dtype
        assert np.array_equal(pa.vertices, pb.vertices)
        assert pa.indices.dtype == pb.indices.dtype
        assert np.array_equal(pa.indices, pb.indices)


def check_nearest_first(got: list[ChunkCoord], expected: list[ChunkCoord], window: int) -> None:
    """As tests/test_server_stream_http.py: builds are submitted in plan order with at most ``window``
    in flight, so the i-th frame to arrive is at most ``window - 1`` places later in the plan than i."""
    rank = {c: i for i, c in enumerate(expected)}
    assert sorted(got) == sorted(expected), "every chunk exactly once"
    assert len(set(got)) == len(got)
    for i, c in enumerate(got):
        assert rank[c] < i + window, f"frame {i} is {c}, plan position {rank[c]}"


# -- single requests -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("coord", "opts"),
    [
        ((0, -1, 0), {}),
        ((-3, -1, 5), {"layout": "standard", "ao": 3, "mesher": "greedy"}),
    ],
)
def test_get_mesh_equals_the_library(server: RunningServer, coord: tuple[int, int, int], opts: dict) -> None:
    expected_bytes = world().chunk_mesh(*coord, **opts)
    with Client(server.url, SEED) as client:
        assert client.get_mesh_bytes(*coord, **opts) == expected_bytes
        mesh = client.get_mesh(*coord, **opts)
    assert_same_mesh(mesh, decode_mesh(expected_bytes))
    assert sum(len(p) for p in mesh.passes) > 0


def test_client_default_options_apply(server: RunningServer) -> None:
    with Client(server.url, SEED, layout="standard", ao=3) as client:
        mesh = client.get_mesh(1, -1, 1)
    assert (mesh.layout, mesh.ao, mesh.mesher) == ("standard", 3, "culled")
    assert_same_mesh(mesh, decode_mesh(world().chunk_mesh(1, -1, 1, layout="standard", ao=3)))


def test_get_voxels_equals_the_library(server: RunningServer) -> None:
    with Client(server.url, SEED) as client:
        for padding in (1, 0):
            got = client.get_voxels(2, -1, -1, padding=padding)
            expected = world().chunk_voxels(2, -1, -1, padding=padding)
            assert got.dtype == np.uint8
            assert got.shape == expected.shape == ((32 + 2 * padding),) * 3
            assert np.array_equal(got, expected)


def test_info_blocks_column(server: RunningServer) -> None:
    with Client(server.url, SEED) as client:
        info = client.info()
        assert info["chunk_size"] == 32
        assert info["versions"]["wire_format"] == 2 and info["versions"]["wire_formats"] == [1, 2]
        blocks = client.blocks()
        # The client's BlockInfo / ColumnInfo are its own classes with the library's fields.
        assert [dataclasses.astuple(b) for b in blocks] == [dataclasses.astuple(b) for b in BLOCKS]
        assert [b.render_class.name for b in blocks] == [b.render_class.name for b in BLOCKS]
        column = client.column(100, -250)
        assert isinstance(column, ColumnInfo)
        assert column.as_dict() == world().column(100, -250).as_dict()


def test_async_single_requests_and_etag_cache(server: RunningServer) -> None:
    async def go() -> None:
        async with AsyncClient(server.url, SEED, cache_size=8) as client:
            mesh, vox, column = await asyncio.gather(
                client.get_mesh(0, -1, 0), client.get_voxels(0, -1, 0), client.column(5, 6)
            )
            assert_same_mesh(mesh, decode_mesh(world().chunk_mesh(0, -1, 0)))
            assert np.array_equal(vox, world().chunk_voxels(0, -1, 0))
            assert column.as_dict() == world().column(5, 6).as_dict()
            assert client.config.cache.hits == 0
            # Revalidated with If-None-Match: a 304, served from the cache.
            assert await client.get_mesh_bytes(0, -1, 0) == world().chunk_mesh(0, -1, 0)
            assert client.config.cache.hits == 1

    asyncio.run(go())


# -- HTTP streams ----------------------------------------------------------------------------------


def test_sync_stream_region_every_chunk_exactly_once(server: RunningServer) -> None:
    centre = ChunkCoord(4, -1, -3)
    expected = plan(Region(centre, 2, 1))
    with Client(server.url, SEED) as client, client.stream_region(*centre, 2, vradius=1) as stream:
        got = list(stream)
        assert stream.chunk_count == len(expected) == 13 * 3
    coords = [c for c, _ in got]
    check_nearest_first(coords, expected, server.settings.stream_window)
    for coord, mesh in got:
        assert mesh.coord == coord
    # Spot-check decoded values against the library (every chunk would repeat the HTTP test).
    for coord, mesh in got[:4]:
        assert_same_mesh(mesh, decode_mesh(world().chunk_mesh(*coord)))


def test_async_stream_region_is_nearest_first_and_byte_identical(server: RunningServer) -> None:
    centre = ChunkCoord(-6, -1, 2)
    direction = (1.0, 0.0, 0.5)
    expected = plan(Region(centre, 3, 1), normalise_direction(direction))

    async def go() -> list[tuple[ChunkCoord, bytes]]:
        async with AsyncClient(server.url, SEED) as client:
            stream = client.stream_region_raw(*centre, 3, vradius=1, direction=direction)
            async with stream:
                return [item async for item in stream]

    got = asyncio.run(go())
    assert len(got) == len(expected) == 29 * 3
    check_nearest_first([c for c, _ in got], expected, server.settings.stream_window)
    for coord, payload in got:
        assert payload == world().chunk_mesh(*coord), coord


def test_async_stream_decoded_with_options(server: RunningServer) -> None:
    centre = ChunkCoord(0, -1, 9)

    async def go() -> list[tuple[ChunkCoord, DecodedMesh]]:
        async with AsyncClient(server.url, SEED, mesher="greedy") as client:
            return [item async for item in client.stream_region(*centre, 1, vradius=0, ao=3)]

    got = asyncio.run(go())
    check_nearest_first([c for c, _ in got], plan(Region(centre, 1, 0)), server.settings.stream_window)
    for coord, mesh in got:
        assert_same_mesh(mesh, decode_mesh(world().chunk_mesh(*coord, ao=3, mesher="greedy")))


def test_post_stream_chunks_sends_each_once(server: RunningServer) -> None:
    coords = [(5, 0, 5), (0, 0, 0), (5, 0, 5), (2, -1, 0)]
    with Client(server.url, SEED) as client:
        got = list(client.stream_chunks(coords, centre=(0, 0, 0)))
    assert sorted(c for c, _ in got) == sorted({ChunkCoord(*c) for c in coords})


def test_stopping_a_stream_early_closes_it(server: RunningServer) -> None:
    with Client(server.url, SEED) as client:
        with client.stream_region(0, 0, 0, 5) as stream:
            first = next(stream)
            assert stream.chunk_count is not None and stream.chunk_count > 100
        assert first[0] == ChunkCoord(0, 0, 0) or max(abs(v) for v in first[0]) <= 1
        assert list(stream) == []  # closed: nothing more
        # The connection pool is usable afterwards.
        assert client.get_mesh(0, 0, 0).coord == (0, 0, 0)


# -- WebSocket session ------------------------------------------------------------------------------


def region_set(centre: ChunkCoord, radius: int, vradius: int) -> set[ChunkCoord]:
    return set(plan(Region(centre, radius, vradius)))


def test_session_follows_a_moving_position(server: RunningServer) -> None:
    a, b = ChunkCoord(0, -1, 0), ChunkCoord(3, -1, 1)

    async def go() -> None:
        async with AsyncClient(server.url, SEED) as client, client.session(window=2) as s:
            # A window of 2 with ~39 chunks: the plan only completes because every frame is acked.
            await s.move(*a, radius=2, vradius=1)
            first: dict[ChunkCoord, DecodedMesh] = {}
            async for coord, mesh in s.until_complete(timeout=30):
                assert coord not in first
                first[coord] = mesh
            assert set(first) == region_set(a, 2, 1)
            assert s.plan is not None and s.plan.centre == a and s.plan.vradius == 1
            assert s.complete
            assert s.acked == s.received == len(first)
            for coord in list(first)[:3]:
                assert_same_mesh(first[coord], decode_mesh(world().chunk_mesh(*coord)))

            # Move: only the chunks new in range arrive, all around the new position.
            await s.move(*b, radius=2, vradius=1, direction=(1, 0, 0))
            assert not s.complete
            second = {coord async for coord, _ in s.until_complete(timeout=30)}
            assert second == region_set(b, 2, 1) - region_set(a, 2, 1)
            assert all(s.in_range(c) for c in second)
            assert not s.in_range(ChunkCoord(-2, -1, 0))
            assert s.acked == s.received == len(first) + len(second) + s.dropped

            # Moving back: the chunks that left the range come again (the server forgot them).
            await s.move(*a, radius=2, vradius=1)
            third = {coord async for coord, _ in s.until_complete(timeout=30)}
            assert third == region_set(a, 2, 1) - region_set(b, 2, 1)

            # The same position again changes nothing: complete at once, no frames.
            await s.move(*a, radius=2, vradius=1)
            assert s.complete
            assert [c async for c, _ in s.until_complete(timeout=5)] == []

            # The plain iterator keeps going across moves; ping is answered (pong is swallowed).
            await s.ping()
            c = ChunkCoord(a.cx, a.cy, a.cz - 3)
            await s.move(*c, radius=2, vradius=0)
            new = region_set(c, 2, 0) - region_set(a, 2, 1)
            got = set()
            async for coord, _ in s:
                got.add(coord)
                if len(got) == len(new):
                    break
            assert got == new
            assert s.chunk_errors == []

    asyncio.run(go())


def test_session_errors_carry_the_servers_field(server: RunningServer) -> None:
    async def go() -> None:
        async with AsyncClient(server.url, SEED) as client, client.session() as s:
            await s.move(0, 0, 0, radius=99)
            with pytest.raises(SessionError) as exc:
                async for _ in s:
                    pass
            assert (exc.value.code, exc.value.field) == (1008, "radius")

        async with AsyncClient(server.url, "x" * 65) as client, client.session() as s:
            with pytest.raises(SessionError) as exc:
                await s.move(0, 0, 0, radius=1)
                async for _ in s:
                    pass
            assert (exc.value.code, exc.value.field) == (1008, "seed")

    asyncio.run(go())


# -- errors -----------------------------------------------------------------------------------------


def test_bad_requests_map_to_bad_request_with_field(server: RunningServer) -> None:
    with Client(server.url, "x" * 65) as client:
        with pytest.raises(BadRequest) as exc:
            client.get_mesh(0, 0, 0)
        assert (exc.value.status, exc.value.field) == (422, "seed")
        assert "seed" in exc.value.detail
        with pytest.raises(BadRequest) as exc:
            next(iter(client.stream_region(0, 0, 0, 1)))
        assert exc.value.field == "seed"
    with Client(server.url, SEED) as client:
        with pytest.raises(BadRequest) as exc:
            client.get_voxels(0, 99, 0)
        assert exc.value.field == "cy"
        with pytest.raises(BadRequest) as exc:
            list(client.stream_region(0, 0, 0, 999))
        assert exc.value.field == "radius"

    async def go() -> None:
        async with AsyncClient(server.url, SEED) as client:
            with pytest.raises(BadRequest) as exc:
                await client.get_mesh(0, 0, 0, layout="fancy")  # type: ignore[arg-type]
            assert exc.value.field == "layout"
            with pytest.raises(BadRequest) as exc:
                await client.column(10**9, 0)
            assert exc.value.field == "x"

    asyncio.run(go())


@pytest.mark.slow
def test_a_real_503_maps_to_overloaded() -> None:
    """A server of its own (1 worker, a queue of 1, slow builds): of 6 distinct chunks asked at once,
    those beyond what the worker and the queue hold are refused at once with 503 + Retry-After."""
    with start_server(workers=1, queue_limit=1, build_delay=0.6, job_timeout=10.0) as tiny:

        async def go() -> list[BaseException | DecodedMesh]:
            async with AsyncClient(tiny.url, "overload-client") as client:

                async def one(i: int) -> DecodedMesh:
                    await asyncio.sleep(0.05 * i)
                    return await client.get_mesh(i, 0, 0)

                return await asyncio.gather(*(one(i) for i in range(6)), return_exceptions=True)

        results = asyncio.run(go())
    refused = [r for r in results if isinstance(r, Overloaded)]
    assert refused, results
    assert all(isinstance(r, Overloaded | DecodedMesh) for r in results), results
    for r in refused:
        assert r.status == 503 and r.retry_after >= 1 and r.field is None and "queue" in r.detail


# -- mock transport: retries and malformed streams ---------------------------------------------------


def mock(handler: Callable[[httpx.Request], httpx.Response]) -> httpx.MockTransport:
    return httpx.MockTransport(handler)


def test_503_retry_honours_retry_after_and_is_bounded() -> None:
    body = world().chunk_mesh(0, 0, 0)
    calls: list[float] = []

    def handler(request: httpx.Request) -> httpx.Response:
        calls.append(time.monotonic())
        if len(calls) <= 2:
            return httpx.Response(503, headers={"Retry-After": "0.2"}, json={"detail": "queue full", "field": None})
        return httpx.Response(200, content=body)

    with Client("http://mock", SEED, retries=2, transport=mock(handler)) as client:
        assert client.get_mesh_bytes(0, 0, 0) == body
    assert len(calls) == 3
    assert all(b - a >= 0.19 for a, b in itertools.pairwise(calls))

    calls.clear()
    with Client("http://mock", SEED, retries=1, transport=mock(handler)) as client, pytest.raises(Overloaded) as exc:
        client.get_mesh(0, 0, 0)
    assert len(calls) == 2, "one retry, then the 503 is raised"
    assert exc.value.retry_after == pytest.approx(0.2)
    assert exc.value.detail == "queue full"

    calls.clear()
    with Client("http://mock", SEED, transport=mock(handler)) as client, pytest.raises(Overloaded):
        client.get_mesh(0, 0, 0)
    assert len(calls) == 1, "no retries by default"

    # A huge Retry-After is capped by max_retry_wait (async client this time).
    def slow_handler(request: httpx.Request) -> httpx.Response:
        calls.append(time.monotonic())
        if len(calls) == 1:
            return httpx.Response(503, headers={"Retry-After": "3600"}, json={"detail": "busy", "field": None})
        return httpx.Response(200, content=body)

    async def go() -> bytes:
        transport = httpx.MockTransport(slow_handler)
        async with AsyncClient("http://mock", SEED, retries=3, max_retry_wait=0.05, transport=transport) as c:
            return await c.get_mesh_bytes(0, 0, 0)

    calls.clear()
    t0 = time.monotonic()
    assert asyncio.run(go()) == body
    assert time.monotonic() - t0 < 2 and len(calls) == 2


def frames_of(*coords: tuple[int, int, int]) -> bytes:
    return b"".join(encode_frame(c, world().chunk_mesh(*c), "mesh") for c in coords)


def stream_handler(body: bytes, count: int) -> Callable[[httpx.Request], httpx.Response]:
    def handler(request: httpx.Request) -> httpx.Response:
        slices = (body[i : i + 1000] for i in range(0, len(body), 1000))  # frames straddle slices
        return httpx.Response(200, headers={"X-Chunk-Count": str(count)}, content=slices)

    return handler


def test_malformed_and_short_streams() -> None:
    good = frames_of((0, 0, 0), (1, 0, 0))
    # Well-formed, delivered in odd slices: frames are not aligned to HTTP chunks.
    with Client("http://mock", SEED, transport=mock(stream_handler(good, 2))) as client:
        assert [c for c, _ in client.stream_region(0, 0, 0, 1)] == [(0, 0, 0), (1, 0, 0)]
    cases: list[tuple[bytes, int, type[Exception], str]] = [
        (good, 3, StreamIncomplete, "stream"),  # fewer frames than X-Chunk-Count
        (good[:-10], 2, StreamIncomplete, "stream"),  # ends inside a frame
        (b"JUNK" + good[4:], 2, ProtocolError, "frame.magic"),
        (good, 1, ProtocolError, "frame"),  # more frames than announced
        (frames_of((0, 0, 0), (0, 0, 0)), 2, ProtocolError, "frame.coord"),  # a chunk twice
    ]
    for body, count, error, field in cases:
        with Client("http://mock", SEED, transport=mock(stream_handler(body, count))) as client:
            with pytest.raises(error) as exc:
                list(client.stream_region(0, 0, 0, 1))
            assert isinstance(exc.value, ProtocolError) and exc.value.field == field, (field, exc.value)
    # A corrupted payload inside a valid frame is caught by the mesh decoder.
    bad = bytearray(frames_of((0, 0, 0)))
    bad[24 + 25] = 9  # the mesh's ao byte
    with Client("http://mock", SEED, transport=mock(stream_handler(bytes(bad), 1))) as client:
        with pytest.raises(ProtocolError) as exc:
            list(client.stream_region(0, 0, 0, 0))
        assert exc.value.field == "ao"
    # A mesh for another chunk than asked is refused too.
    other = world().chunk_mesh(1, 0, 0)
    with Client("http://mock", SEED, transport=mock(lambda r: httpx.Response(200, content=other))) as client:
        with pytest.raises(ProtocolError) as exc:
            client.get_mesh(0, 0, 0)
        assert exc.value.field == "coord"


def test_public_api() -> None:
    for name in voxel_client.__all__:
        assert hasattr(voxel_client, name), name
    assert issubclass(voxel_client.Overloaded, voxel_client.ClientError)
    assert issubclass(voxel_client.StreamIncomplete, voxel_client.ProtocolError)
