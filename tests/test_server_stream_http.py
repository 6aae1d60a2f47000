"""HTTP streams against a real uvicorn on loopback with a real process pool (tests/server_fixtures.py)."""
# ruff: noqa: F811  (test functions take the imported `server` fixture by name)

from __future__ import annotations

import time
from collections.abc import Iterator

import httpx
import pytest
from _stream_helpers import library_mesh, metric, open_raw_stream, stream_coords, wait_until
from server_fixtures import RunningServer, server, start_server  # noqa: F401  (pytest fixture)

from server.streaming.ordering import Region, normalise_direction, order_coords, plan
from worldgen.coords import ChunkCoord
from worldgen.wire import decode_frame

SEED = "stream-http"
STREAM = f"/v1/worlds/{SEED}/stream"


def ring(centre: ChunkCoord, coord: ChunkCoord) -> bool:
    return max(abs(a - b) for a, b in zip(coord, centre, strict=True)) <= 1


def check_nearest_first(got: list[ChunkCoord], expected: list[ChunkCoord], window: int) -> None:
    """Jobs are submitted in plan order with at most ``window`` in flight, so the i-th frame to
    arrive is at most ``window - 1`` places later in the plan than i."""
    rank = {c: i for i, c in enumerate(expected)}
    assert sorted(got) == sorted(expected), "every chunk exactly once"
    for i, c in enumerate(got):
        assert rank[c] < i + window, f"frame {i} is {c}, plan position {rank[c]}"


def test_get_stream_is_nearest_first_complete_and_byte_identical(server: RunningServer) -> None:
    centre = ChunkCoord(3, 0, -2)
    r = httpx.get(server.url + STREAM, params={"cx": 3, "cy": 0, "cz": -2, "radius": 3, "vradius": 1}, timeout=60)
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/vnd.voxel-worldgen.frames.v1"
    frames = stream_coords(r.content)
    expected = plan(Region(centre, 3, 1))
    assert int(r.headers["x-chunk-count"]) == len(expected) == len(frames) == 29 * 3
    got = [c for c, _ in frames]
    check_nearest_first(got, expected, server.settings.stream_window)
    n_ring = sum(ring(centre, c) for c in expected)
    assert all(ring(centre, c) for c in got[: n_ring - server.settings.stream_window + 1])
    for coord, payload in frames:
        assert payload == library_mesh(SEED, coord), coord


def test_get_stream_with_options_and_view_direction(server: RunningServer) -> None:
    params = {"cx": 0, "cy": 1, "cz": 0, "radius": 2, "vradius": 0, "dir": "1,0,0.5"}
    params |= {"layout": "standard", "ao": 3, "mesher": "greedy"}
    r = httpx.get(server.url + STREAM, params=params, timeout=60)
    assert r.status_code == 200
    frames = stream_coords(r.content)
    expected = plan(Region(ChunkCoord(0, 1, 0), 2, 0), normalise_direction([1, 0, 0.5]))
    check_nearest_first([c for c, _ in frames], expected, server.settings.stream_window)
    for coord, payload in frames:
        assert payload == library_mesh(SEED, coord, layout="standard", ao=3, mesher="greedy"), coord


@pytest.mark.parametrize("layout", ["compact", "standard"])
def test_streams_carry_the_payloads_of_the_asked_format(server: RunningServer, layout: str) -> None:
    """``format=1`` (query of the GET, body of the POST): the frames carry wire v1 payloads, the
    library's ``format=1`` bytes; the default is v2."""
    params = {"cx": 1, "cy": 0, "cz": 1, "radius": 1, "vradius": 0, "layout": layout}
    for fmt in (1, 2):
        r = httpx.get(server.url + STREAM, params={**params, "format": fmt}, timeout=60)
        assert r.status_code == 200, r.text
        frames = stream_coords(r.content)
        assert len(frames) == 5
        for coord, payload in frames:
            assert payload == library_mesh(SEED, coord, layout=layout, format=fmt), (fmt, coord)
    default = stream_coords(httpx.get(server.url + STREAM, params=params, timeout=60).content)
    assert all(payload == library_mesh(SEED, coord, layout=layout) for coord, payload in default)
    body = {"coords": [[1, 0, 1], [-3, 1, 2]], "layout": layout, "format": 1}
    posted = stream_coords(httpx.post(server.url + STREAM, json=body, timeout=60).content)
    assert [c for c, _ in posted] == [ChunkCoord(1, 0, 1), ChunkCoord(-3, 1, 2)]
    for coord, payload in posted:
        assert payload == library_mesh(SEED, coord, layout=layout, format=1), coord


def test_post_stream_sends_each_listed_chunk_once(server: RunningServer) -> None:
    coords = [[5, 0, 5], [0, 0, 0], [5, 0, 5], [2, -1, 0], [0, 0, 0], [-7, 2, 3]]
    r = httpx.post(server.url + STREAM, json={"coords": coords, "centre": [0, 0, 0], "ao": 3}, timeout=60)
    assert r.status_code == 200
    frames = stream_coords(r.content)
    expected = order_coords([ChunkCoord(*c) for c in coords], ChunkCoord(0, 0, 0))
    assert int(r.headers["x-chunk-count"]) == 4
    check_nearest_first([c for c, _ in frames], expected, server.settings.stream_window)
    for coord, payload in frames:
        assert payload == library_mesh(SEED, coord, ao=3)


MALFORMED = [
    # (method, params or json body, status, field)
    ("GET", {"cx": 0, "cy": 0, "cz": 0}, 422, "radius"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 9999}, 422, "radius"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": -1}, 422, "radius"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "vradius": 99}, 422, "vradius"),
    ("GET", {"cx": 0, "cy": 99, "cz": 0, "radius": 2}, 422, "cy"),
    ("GET", {"cx": "east", "cy": 0, "cz": 0, "radius": 2}, 422, "cx"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "dir": "0,0,0"}, 422, "dir"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "dir": "1,x,0"}, 422, "dir"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "dir": "1,0"}, 422, "dir"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "layout": "fancy"}, 422, "layout"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "ao": 5}, 422, "ao"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "format": 3}, 422, "format"),
    ("GET", {"cx": 0, "cy": 0, "cz": 0, "radius": 2, "format": "v1"}, 422, "format"),
    ("POST", {"coords": []}, 422, "coords"),
    ("POST", {"coords": [[0, 99, 0]]}, 422, "coords"),
    ("POST", {"coords": [[0, 0]]}, 422, "coords"),
    ("POST", {"coords": [[0, 0, 0]], "mesher": "smooth"}, 422, "mesher"),
    ("POST", {"coords": [[0, 0, 0]], "format": 0}, 422, "format"),
    ("POST", {"coords": [[0, 0, 0]], "format": "1"}, 422, "format"),
    ("POST", {"coords": [[0, 0, 0]], "colour": 1}, 422, "colour"),
    ("POST", {"coords": [[0, 0, 0]], "dir": [1, 0, 0]}, 422, "dir"),
    ("POST", {"coords": [[0, 0, 0]] * 1025}, 422, "coords"),
]


@pytest.mark.parametrize(("method", "payload", "status", "field"), MALFORMED)
def test_malformed_stream_requests(server: RunningServer, method: str, payload: dict, status: int, field: str) -> None:
    if method == "GET":
        r = httpx.get(server.url + STREAM, params=payload, timeout=10)
    else:
        r = httpx.post(server.url + STREAM, json=payload, timeout=10)
    assert r.status_code == status, r.text
    body = r.json()
    assert body["field"] == field, body
    assert field in body["detail"]


def test_post_body_not_json_and_too_large(server: RunningServer) -> None:
    r = httpx.post(server.url + STREAM, content=b"{not json", timeout=10)
    assert r.status_code == 422
    r = httpx.post(server.url + STREAM, content=b" " * (server.settings.stream_max_body_bytes + 1), timeout=10)
    assert r.status_code == 413
    assert "larger than" in r.json()["detail"]


# -- limits and cancellation: a server of its own, with slow builds so that timing is unambiguous ----

BUILD_DELAY = 0.5


@pytest.fixture(scope="module")
def slow() -> Iterator[RunningServer]:
    with start_server(build_delay=BUILD_DELAY, stream_window=8, max_streams_per_client=2) as running:
        yield running


def _pool_idle(url: str) -> bool:
    return metric(url, "worldgen_queue_depth") == 0 and metric(url, "worldgen_jobs_in_flight") == 0


def test_disconnect_cancels_queued_builds(slow: RunningServer) -> None:
    assert wait_until(lambda: _pool_idle(slow.url), 10)
    cancelled_before = metric(slow.url, "worldgen_stream_builds_cancelled_total", 'protocol="http"')
    frames = 0
    with (
        httpx.Client(timeout=30) as client,
        client.stream(
            "GET", slow.url + "/v1/worlds/cancel-http/stream", params={"cx": 0, "cy": 0, "cz": 0, "radius": 6}
        ) as r,
    ):
        assert r.status_code == 200
        assert int(r.headers["x-chunk-count"]) > 100
        buf = b""
        for part in r.iter_bytes():
            buf += part
            while len(buf) >= 24:
                try:
                    _, end = decode_frame(buf)
                except ValueError:
                    break
                buf, frames = buf[end:], frames + 1
            if frames >= 2:
                break
        # Leaving the block without reading the rest closes the connection.
    # The server notices at once (it listens for http.disconnect) and withdraws the queued jobs;
    # the two jobs already in the workers finish within one build delay, and nothing else starts.
    assert wait_until(lambda: metric(slow.url, "worldgen_streams_open", 'protocol="http"') == 0, 2)
    assert metric(slow.url, "worldgen_queue_depth") == 0
    assert wait_until(lambda: _pool_idle(slow.url), BUILD_DELAY + 0.4)
    cancelled = metric(slow.url, "worldgen_stream_builds_cancelled_total", 'protocol="http"') - cancelled_before
    assert cancelled >= 6  # at least the queued ones of the window of 8
    assert not wait_until(lambda: not _pool_idle(slow.url), 1.0), "the pool kept building for a gone client"


def test_concurrent_streams_per_client_are_limited(slow: RunningServer) -> None:
    path = "/v1/worlds/limit-http/stream?cx=0&cy=0&cz=0&radius=6"
    held = [open_raw_stream(slow.url, path) for _ in range(2)]
    try:
        assert all(b" 200 " in head.split(b"\r\n", 1)[0] for _, head in held)
        r = httpx.get(slow.url + path, timeout=10)
        assert r.status_code == 429
        assert r.headers["retry-after"] == "1"
        assert "too many concurrent streams" in r.json()["detail"]
    finally:
        for sock, _ in held:
            sock.close()
    assert wait_until(lambda: metric(slow.url, "worldgen_streams_open", 'protocol="http"') == 0, 3)
    r = httpx.get(slow.url + "/v1/worlds/limit-http/stream?cx=0&cy=0&cz=0&radius=0", timeout=30)
    assert r.status_code == 200
    assert len(stream_coords(r.content)) == 1


def test_stream_rides_out_a_full_queue() -> None:
    """A window larger than the pool's capacity: builds meet Overloaded, back off, retry; the stream
    still delivers every chunk exactly once."""
    with start_server(build_delay=0.02, stream_window=8, queue_limit=1) as tight:
        assert tight.settings.workers + tight.settings.queue_limit < tight.settings.stream_window
        r = httpx.get(
            tight.url + "/v1/worlds/overload-http/stream",
            params={"cx": 0, "cy": 0, "cz": 0, "radius": 2, "vradius": 1},
            timeout=60,
        )
        assert r.status_code == 200
        got = [c for c, _ in stream_coords(r.content)]
        assert sorted(got) == sorted(plan(Region(ChunkCoord(0, 0, 0), 2, 1)))
        assert metric(tight.url, "worldgen_stream_overload_retries_total", 'protocol="http"') > 0


def test_a_chunk_that_cannot_be_built_ends_the_http_stream_and_is_reported_on_the_ws() -> None:
    """Every build times out: the HTTP body ends without its last chunk (an incomplete read for the
    client, never a hang); the WebSocket reports a chunk_error and carries on."""
    import json

    from websockets.sync.client import connect

    with start_server(build_delay=0.4, job_timeout=0.1) as failing:
        with pytest.raises(httpx.RemoteProtocolError):
            httpx.get(
                failing.url + "/v1/worlds/fail-http/stream",
                params={"cx": 0, "cy": 0, "cz": 0, "radius": 1, "vradius": 0},
                timeout=20,
            )
        with connect(failing.url.replace("http://", "ws://") + "/v1/worlds/fail-ws/ws", open_timeout=10) as ws:
            ws.send(json.dumps({"type": "position", "cx": 0, "cy": 0, "cz": 0, "radius": 0, "seq": 3}))
            messages = [json.loads(ws.recv(timeout=10)) for _ in range(3)]
        assert [m["type"] for m in messages] == ["plan", "chunk_error", "complete"]
        assert messages[1]["chunk"] == [0, 0, 0] and "longer than" in messages[1]["detail"]
        assert messages[2] == {"type": "complete", "seq": 3, "sent": 0}


def test_a_client_that_stops_reading_loses_its_stream() -> None:
    """A reader that never reads: once the socket buffers are full the write blocks, and after
    stream_send_timeout the server drops the stream and frees the client's slot."""
    import socket

    with start_server(stream_send_timeout=0.5, max_streams_per_client=1) as srv:
        host, port = srv.url.removeprefix("http://").split(":")
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect((host, int(port)))
        try:
            path = "/v1/worlds/slow-reader/stream?cx=0&cy=0&cz=0&radius=8"
            sock.sendall(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
            assert wait_until(lambda: metric(srv.url, "worldgen_streams_open", 'protocol="http"') == 1, 5)
            assert wait_until(lambda: metric(srv.url, "worldgen_streams_open", 'protocol="http"') == 0, 30)
            r = httpx.get(srv.url + "/v1/worlds/slow-reader/stream?cx=0&cy=0&cz=0&radius=0", timeout=30)
            assert r.status_code == 200
        finally:
            sock.close()


def test_a_greedy_client_does_not_starve_another() -> None:
    """One address opens as many huge streams as it may; each holds at most stream_window builds, so
    another client's cold chunk waits behind at most (streams x window) jobs, not the whole queue.
    The second client connects from 127.0.0.2 (all of 127/8 is loopback on Linux)."""
    delay, window, streams = 0.1, 4, 4
    with start_server(build_delay=delay, stream_window=window, max_streams_per_client=streams) as srv:
        # Distinct regions: identical chunks would share one job (single-flight).
        path = "/v1/worlds/greedy/stream?cx={}&cy=0&cz=0&radius=8"
        held = [open_raw_stream(srv.url, path.format(100 * i)) for i in range(streams)]
        try:
            # Every stream's window of builds is out: queued, or handed to the workers.
            outstanding = lambda: metric(srv.url, "worldgen_queue_depth") + metric(srv.url, "worldgen_jobs_in_flight")  # noqa: E731
            assert wait_until(lambda: outstanding() >= streams * window, 5)
            assert httpx.get(srv.url + path.format(-100), timeout=10).status_code == 429  # this address is full
            other = httpx.Client(transport=httpx.HTTPTransport(local_address="127.0.0.2"), timeout=30)
            with other:
                t0 = time.monotonic()
                r = other.get(srv.url + "/v1/worlds/greedy/chunks/50/0/50/mesh")
                waited = time.monotonic() - t0
                assert r.status_code == 200
                # Behind at most streams * window = 16 jobs on 2 workers: ~0.9 s; the whole queue
                # (64 jobs) would be ~3.3 s.
                assert waited < (streams * window / srv.settings.workers + 1) * delay + 1.0, waited
                r = other.get(srv.url + "/v1/worlds/greedy/stream?cx=9&cy=0&cz=9&radius=0")
                assert r.status_code == 200 and len(stream_coords(r.content)) == 1
        finally:
            for sock, _ in held:
                sock.close()
        # Every greedy stream ends with its connection, blocked writer or not (this once caught a
        # cancellation swallowed by asyncio.wait_for: a stream kept building for a gone client).
        assert wait_until(lambda: metric(srv.url, "worldgen_streams_open", 'protocol="http"') == 0, 2)
        assert wait_until(lambda: _pool_idle(srv.url), 1.0)
