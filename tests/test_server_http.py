"""The HTTP service over a real uvicorn and a real pool: bytes equal the library's, caching headers,
content codings, metadata endpoints, metrics, single-flight."""

from __future__ import annotations

import asyncio
import gzip
import json
from collections.abc import Iterator

import httpx
import pytest
import zstandard
from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

from worldgen import World, wire
from worldgen.coords import CHUNK_SIZE, CHUNK_X_RANGE

SEED = "hello"
IDENTITY = {"accept-encoding": "identity"}
# A surface chunk (terrain, water or trees), one underground, one deep (solid rock), one sky.
COORDS = [(0, 0, 0), (1, 0, -1), (0, -1, 0), (3, -20, 2), (0, 5, 0)]


def library_mesh(world: World, coord: tuple[int, int, int], layout: str, ao: int, mesher: str) -> bytes:
    return bytes(world.chunk_mesh(*coord, layout=layout, ao=ao, mesher=mesher))


def mesh_url(server: RunningServer, coord: tuple[int, int, int], seed: str = SEED, query: str = "") -> str:  # noqa: F811
    cx, cy, cz = coord
    return f"{server.url}/v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh{query}"


@pytest.fixture(scope="module")
def client(server: RunningServer) -> httpx.Client:  # noqa: F811
    with httpx.Client(timeout=30.0) as c:
        yield c  # type: ignore[misc]


@pytest.mark.parametrize("layout", ["compact", "standard"])
@pytest.mark.parametrize("ao", [4, 3])
def test_mesh_bytes_equal_the_library(
    server: RunningServer, client: httpx.Client, world: World, layout: str, ao: int  # noqa: F811
) -> None:
    for coord in COORDS:
        r = client.get(mesh_url(server, coord, query=f"?layout={layout}&ao={ao}"), headers=IDENTITY)
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "application/vnd.voxel-worldgen.mesh.v1"
        assert r.content == library_mesh(world, coord, layout, ao, "culled"), coord


def test_defaults_are_the_library_defaults(
    server: RunningServer, client: httpx.Client, world: World  # noqa: F811
) -> None:
    coord = COORDS[0]
    r = client.get(mesh_url(server, coord), headers=IDENTITY)
    assert r.content == library_mesh(world, coord, "compact", 4, "culled")
    greedy = client.get(mesh_url(server, coord, query="?mesher=greedy"), headers=IDENTITY)
    assert greedy.content == library_mesh(world, coord, "compact", 4, "greedy")
    assert greedy.headers["etag"] != r.headers["etag"]


@pytest.mark.parametrize("padding", [0, 1])
def test_voxels_bytes_equal_the_library(
    server: RunningServer, client: httpx.Client, world: World, padding: int  # noqa: F811
) -> None:
    for coord in COORDS[:3]:
        cx, cy, cz = coord
        url = f"{server.url}/v1/worlds/{SEED}/chunks/{cx}/{cy}/{cz}/voxels?padding={padding}"
        r = client.get(url, headers=IDENTITY)
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "application/vnd.voxel-worldgen.voxels.v1"
        expected = wire.encode_voxels(world.chunk_voxels(cx, cy, cz, padding=padding), coord, padding=padding)
        assert r.content == expected
        decoded = wire.decode_voxels(r.content)
        assert decoded is not None


def test_decimal_text_seeds_are_that_integer(server: RunningServer, client: httpx.Client) -> None:  # noqa: F811
    for text, value in (("42", 42), ("-5", -5)):
        r = client.get(mesh_url(server, COORDS[0], seed=text), headers=IDENTITY)
        assert r.content == library_mesh(World(value), COORDS[0], "compact", 4, "culled")
    tags = {client.get(mesh_url(server, COORDS[0], seed=s), headers=IDENTITY).headers["etag"] for s in "ab"}
    assert len(tags) == 2


def test_etag_and_304(server: RunningServer, client: httpx.Client) -> None:  # noqa: F811
    url = mesh_url(server, COORDS[1])
    r = client.get(url, headers=IDENTITY)
    etag = r.headers["etag"]
    assert etag.startswith('"') and etag.endswith('"') and not etag.startswith("W/")
    assert r.headers["cache-control"] == "public, max-age=31536000, immutable"
    assert r.headers["vary"] == "Accept-Encoding"
    for inm in (etag, f'"nope", {etag}', f"W/{etag}", "*"):
        again = client.get(url, headers={**IDENTITY, "if-none-match": inm})
        assert again.status_code == 304, inm
        assert again.content == b""
        assert again.headers["etag"] == etag
        assert again.headers["cache-control"].endswith("immutable")
    miss = client.get(url, headers={**IDENTITY, "if-none-match": '"something-else"'})
    assert miss.status_code == 200 and miss.content == r.content
    # Every option is part of the tag.
    tags = {
        client.get(mesh_url(server, COORDS[1], query=q), headers=IDENTITY).headers["etag"]
        for q in ("", "?layout=standard", "?ao=3", "?mesher=greedy")
    }
    assert len(tags) == 4


@pytest.mark.parametrize("encoding", ["gzip", "zstd"])
def test_content_codings_decode_to_the_same_bytes(
    server: RunningServer, client: httpx.Client, encoding: str  # noqa: F811
) -> None:
    url = mesh_url(server, COORDS[0], query="?layout=standard")
    plain = client.get(url, headers=IDENTITY)
    # Read the raw (still encoded) body: httpx would otherwise decode gzip itself.
    with client.stream("GET", url, headers={"accept-encoding": encoding}) as r:
        raw = b"".join(r.iter_raw())
        headers = r.headers
    assert headers["content-encoding"] == encoding
    assert headers["vary"] == "Accept-Encoding"
    assert headers["etag"] == plain.headers["etag"][:-1] + f'-{encoding}"'
    if encoding == "gzip":
        decoded = gzip.decompress(raw)
    else:
        decoded = zstandard.ZstdDecompressor().decompressobj().decompress(raw)
    assert decoded == plain.content
    assert len(raw) < len(plain.content)
    # The variant is cached: the same bytes again, and its own ETag revalidates.
    with client.stream("GET", url, headers={"accept-encoding": encoding}) as r2:
        assert b"".join(r2.iter_raw()) == raw
    r304 = client.get(url, headers={"accept-encoding": encoding, "if-none-match": headers["etag"]})
    assert r304.status_code == 304


def test_accept_encoding_negotiation(server: RunningServer, client: httpx.Client) -> None:  # noqa: F811
    url = mesh_url(server, COORDS[0])
    cases = {
        "gzip, deflate, br, zstd": "zstd",
        "gzip;q=1.0, zstd;q=0": "gzip",
        "br": None,
        "*": "gzip",
        "identity": None,
    }
    for header, expected in cases.items():
        with client.stream("GET", url, headers={"accept-encoding": header}) as r:
            assert r.headers.get("content-encoding") == expected, header


def test_blocks_info_columns_map(server: RunningServer, client: httpx.Client, world: World) -> None:  # noqa: F811
    blocks = client.get(f"{server.url}/v1/blocks").json()
    assert blocks[0] == {"id": 0, "name": "air", "color": [0, 0, 0], "render_class": "air"}
    assert [b["id"] for b in blocks] == list(range(len(blocks)))

    info = client.get(f"{server.url}/v1/info").json()
    assert info["chunk_size"] == CHUNK_SIZE
    assert info["versions"]["wire_format"] == wire.FORMAT_VERSION
    assert info["coordinates"]["chunk_x"] == list(CHUNK_X_RANGE)
    assert info["limits"]["max_radius"] == server.settings.max_radius

    col = client.get(f"{server.url}/v1/worlds/{SEED}/columns/5/-7")
    assert col.status_code == 200
    assert col.json() == json.loads(json.dumps(world.column(5, -7).as_dict()))

    png = client.get(f"{server.url}/v1/worlds/{SEED}/map.png?x0=-32&z0=-32&width=32&height=24&scale=2")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content == world.render_map(-32, -32, 32, 24, scale=2)
    assert client.get(f"{server.url}/healthz").json() == {"status": "ok"}
    assert client.get(f"{server.url}/readyz").json() == {"ready": True, "workers": 2}


def test_single_flight_over_http(server: RunningServer) -> None:  # noqa: F811
    pool = server.app.state.pool
    url = mesh_url(server, (7, 0, 7), seed="single-flight")

    async def burst() -> list[bytes]:
        async with httpx.AsyncClient(timeout=30.0) as c:
            rs = await asyncio.gather(*(c.get(url, headers=IDENTITY) for _ in range(12)))
        assert all(r.status_code == 200 for r in rs)
        return [r.content for r in rs]

    before = pool.submitted
    bodies = asyncio.run(burst())
    assert len(set(bodies)) == 1
    assert pool.submitted == before + 1


def test_metrics(server: RunningServer, client: httpx.Client) -> None:  # noqa: F811
    client.get(mesh_url(server, COORDS[0]), headers=IDENTITY)
    text = client.get(f"{server.url}/metrics").text
    route = "/v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh"
    count = "worldgen_http_request_duration_seconds_count"
    assert f'{count}{{method="GET",route="{route}",status="200"}}' in text
    for stage in ("fill", "mesh", "encode"):
        assert f'worldgen_chunk_build_seconds_count{{stage="{stage}"}}' in text
    for name in (
        "worldgen_queue_depth",
        "worldgen_jobs_in_flight",
        'worldgen_cache_hits_total{kind="mesh"}',
        'worldgen_cache_misses_total{kind="mesh"}',
        'worldgen_bytes_served_total{encoding="identity"}',
        "worldgen_worker_restarts_total",
        "worldgen_pool_ready 1.0",
    ):
        assert name in text, name
    assert "/v1/worlds/hello" not in text  # routes are labelled by template, never by raw path


def _fast_responses(client: httpx.Client, server: RunningServer) -> float:  # noqa: F811
    for line in client.get(f"{server.url}/metrics").text.splitlines():
        if line.startswith("worldgen_fastpath_responses_total "):
            return float(line.split()[1])
    raise AssertionError("no fast-path metric")


def _get_raw(client: httpx.Client, url: str, headers: dict[str, str]) -> tuple[int, dict[str, str], bytes]:
    with client.stream("GET", url, headers=headers) as r:
        body = b"".join(r.iter_raw())
        return r.status_code, {k: v for k, v in r.headers.items() if k != "date"}, body


@pytest.mark.parametrize(
    ("query", "kind", "encoding"),
    [
        ("", "mesh", "identity"),
        ("?layout=standard&ao=3&mesher=greedy", "mesh", "gzip"),
        ("?ao=4", "mesh", "zstd"),
        ("?padding=0", "voxels", "identity"),
        ("", "voxels", "zstd"),
    ],
)
@pytest.mark.parametrize("first", ["routes", "fast path"])
def test_fast_path_equals_the_routes(
    server: RunningServer, client: httpx.Client, query: str, kind: str, encoding: str, first: str  # noqa: F811
) -> None:
    url = f"{server.url}/v1/worlds/fast-{kind}-{encoding}-{first}/chunks/1/0/-1/{kind}{query}"
    # An extra query parameter is ignored by the routes but makes the fast path step aside.
    via_routes = url + ("&" if "?" in url else "?") + "via=routes"
    headers = {"accept-encoding": encoding}
    order = [via_routes, url] if first == "routes" else [url, via_routes]
    before = _fast_responses(client, server)
    miss = _get_raw(client, order[0], headers)  # builds and compresses
    hit = _get_raw(client, order[1], headers)  # from the cache
    assert _fast_responses(client, server) == before + 1
    assert miss[0] == hit[0] == 200
    assert miss == hit
    # Conditional requests agree too.
    for u in (url, via_routes):
        r304 = client.get(u, headers={**headers, "if-none-match": hit[1]["etag"]})
        assert r304.status_code == 304 and r304.headers["etag"] == hit[1]["etag"]


def test_unusual_requests_fall_through_to_the_routes(server: RunningServer, client: httpx.Client) -> None:  # noqa: F811
    url = mesh_url(server, COORDS[0])
    client.get(url, headers=IDENTITY)
    before = _fast_responses(client, server)
    assert client.get(url + "?unknown=1", headers=IDENTITY).status_code == 200
    assert client.get(url + "?layout=compact&layout=compact", headers=IDENTITY).status_code == 200
    assert client.get(url + "?ao=5", headers=IDENTITY).status_code == 422
    assert client.get(mesh_url(server, (0, 99, 0)), headers=IDENTITY).status_code == 422
    assert _fast_responses(client, server) == before


@pytest.fixture(scope="module")
def asgi_server() -> Iterator[RunningServer]:
    """A second server with direct replies off: chunk GETs take the ASGI fast path."""
    from server_fixtures import start_server

    with start_server(workers=1, direct_replies=False) as running:
        yield running


def _metric_count(client: httpx.Client, url: str, prefix: str) -> float:
    lines = client.get(f"{url}/metrics").text.splitlines()
    return sum(float(line.split()[-1]) for line in lines if line.startswith(prefix))


def test_direct_replies_equal_the_asgi_fast_path(
    server: RunningServer, asgi_server: RunningServer, client: httpx.Client  # noqa: F811
) -> None:
    """The protocol's direct replies (the shared server) and the ASGI fast path (direct replies off)
    answer every kind of chunk request with the same status, headers (but the date) and bytes: a
    miss, a hit, each content coding, 304 and a failed condition, HEAD, a route's 422 and an
    unusual query (both left to the routes); and both count the request in the latency histogram."""
    paths = [
        "/v1/worlds/direct/chunks/0/0/0/mesh",
        "/v1/worlds/direct/chunks/0/0/0/mesh",  # now a hit
        "/v1/worlds/direct/chunks/2/0/1/mesh?layout=standard&ao=3&mesher=greedy",
        "/v1/worlds/direct/chunks/2/0/1/voxels?padding=0",
        "/v1/worlds/direct/chunks/0/9/0/voxels",  # sky: the constant fast path in the worker
        "/v1/worlds/direct/chunks/0/99/0/mesh",  # 422 from the routes
        "/v1/worlds/direct/chunks/0/0/0/mesh?ao=5",  # 422 from the routes
        "/v1/worlds/direct/chunks/0/0/0/mesh?extra=1",  # 200 from the routes
    ]
    direct = server.server.config.http.limits.direct  # type: ignore[union-attr]
    refusals_only = asgi_server.server.config.http.limits.direct  # type: ignore[union-attr]
    replies = (direct.replies, refusals_only.replies)
    count = "worldgen_http_request_duration_seconds_count{"
    for base in (server.url, asgi_server.url):
        assert httpx.get(base + "/readyz", timeout=60).status_code == 200
    before = {u: _metric_count(client, u, count) for u in (server.url, asgi_server.url)}
    requests = 0
    bases = (server.url, asgi_server.url)
    for path in paths:
        for encoding in ("identity", "gzip", "zstd"):
            got = [_get_raw(client, base + path, {"accept-encoding": encoding}) for base in bases]
            assert got[0] == got[1], (path, encoding, got[0][:2], got[1][:2])
            requests += 1
            status, headers, _ = got[0]
            if status != 200:
                continue
            for cond, want in ((headers["etag"], 304), ('"other"', 200)):
                h = {"accept-encoding": encoding, "if-none-match": cond}
                got = [_get_raw(client, base + path, h) for base in bases]
                assert got[0] == got[1] and got[0][0] == want, (path, encoding, cond)
                requests += 1
            heads = [client.head(base + path, headers={"accept-encoding": encoding}) for base in bases]
            assert heads[0].status_code == heads[1].status_code
            requests += 1
    for u in (server.url, asgi_server.url):
        assert _metric_count(client, u, count) - before[u] >= requests  # (+ the /metrics scrapes)
    # The GETs of the 5 fast-path paths (3 codings x plain, 304, failed condition) were answered
    # directly by one server, none by the other (HEAD and the last 3 paths go to the routes).
    assert direct.replies - replies[0] == 5 * 3 * 3 and refusals_only.replies == replies[1] == 0


def test_a_client_that_leaves_withdraws_its_queued_build() -> None:
    """A chunk miss answered directly is a task waiting on the pool; the client closing its
    connection cancels it, and a queued job nobody waits for any more is dropped before a worker
    gets it (with the ASGI path the request would run on and build it anyway)."""
    import socket
    import time

    from server_fixtures import start_server

    from server.service import MeshOptions
    from worldgen.coords import ChunkCoord
    from worldgen.seeds import seed_to_int

    with start_server(workers=1, queue_limit=4, build_delay=2.0) as running:
        pool = running.app.state.pool
        service = running.app.state.chunks
        port = int(running.url.rsplit(":", 1)[1])
        socks: dict[str, socket.socket] = {}
        try:
            for i in range(pool.per_worker + 1):  # the worker's slots full, one more in our queue
                s = socket.create_connection(("127.0.0.1", port))
                s.sendall(f"GET /v1/worlds/leave/chunks/{i}/0/0/mesh HTTP/1.1\r\nhost: t\r\n\r\n".encode())
                socks[service.mesh_etag(seed_to_int("leave"), ChunkCoord(i, 0, 0), MeshOptions())] = s
            deadline = time.monotonic() + 5
            while pool.queue_depth() < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert pool.queue_depth() == 1
            queued = next(iter(pool._pending))  # whichever request came last
            socks.pop(queued).close()
            while pool.queue_depth() and time.monotonic() < deadline:
                time.sleep(0.01)
            assert pool.queue_depth() == 0 and not pool.has_job(queued), "the build was not withdrawn"
        finally:
            for s in socks.values():
                s.close()

