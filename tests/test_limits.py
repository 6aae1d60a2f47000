"""Request limits on a real uvicorn (server/limits.py and the settings they read): request head
size, slow bodies, the WebSocket protocol-level size cap, and the response cache's byte budget.
Slow heads, idle sockets and clients that never read are nginx's in the deployed stack
(tests/test_nginx_limits.py).

Per-request bounds proven elsewhere (see docs/reliability.md): radius, coordinates, options and the
POST body size in tests/test_server_stream_http.py and tests/test_server_errors.py, the WS message
size (1009) and fields in tests/test_server_stream_ws.py, streams/WebSockets per client address in
both, the queue budget (503 at once) in tests/test_server_overload.py and tests/test_server_pool.py.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator

import httpx
import pytest
from _stream_helpers import metric, wait_until
from server_fixtures import RunningServer, start_server

READ_TIMEOUT = 1.0
KEEP_ALIVE = 1
STALL = 1.0
CACHE_BYTES = 256 * 1024


@pytest.fixture(scope="module")
def srv() -> Iterator[RunningServer]:
    with start_server(
        workers=1,
        request_read_timeout=READ_TIMEOUT,
        keep_alive_timeout=KEEP_ALIVE,
        stream_send_timeout=STALL,
        cache_bytes=CACHE_BYTES,
        heap_trim_bytes=CACHE_BYTES,
        heap_trim_interval=0.05,
        max_radius=32,
        stream_max_chunks=500,
    ) as running:
        yield running


def _addr(srv: RunningServer) -> tuple[str, int]:
    host, port = srv.url.removeprefix("http://").split(":")
    return host, int(port)


def _connections(srv: RunningServer) -> int:
    return len(srv.server.server_state.connections)


def _read_until_closed(sock: socket.socket, timeout: float) -> tuple[bytes, float]:
    """Everything the server sends until it closes (or resets) the connection, and when that was."""
    sock.settimeout(timeout)
    data = b""
    t0 = time.monotonic()
    try:
        while chunk := sock.recv(65536):
            data += chunk
    except ConnectionResetError:
        pass
    return data, time.monotonic() - t0


def _status(data: bytes) -> int:
    return int(data.split(b" ", 2)[1]) if data.startswith(b"HTTP/1.1 ") else 0


def test_an_idle_keep_alive_connection_is_closed(srv: RunningServer) -> None:
    """uvicorn's keep-alive timeout (``keep_alive_timeout``): after a response, an idle connection
    is closed."""
    with socket.create_connection(_addr(srv)) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        data, waited = _read_until_closed(s, 5)
    assert _status(data) == 200 and data.count(b"HTTP/1.1") == 1
    assert waited < KEEP_ALIVE + 1.5, waited


def test_requests_spaced_on_one_connection_are_each_timed_on_their_own(srv: RunningServer) -> None:
    """The read timeout bounds one request, not a connection: a keep-alive client that sends a
    request every 0.6 s for 3 s (longer than the read timeout) is served every time."""
    with httpx.Client(timeout=5) as client:
        for _ in range(5):
            assert client.get(srv.url + "/healthz").status_code == 200
            time.sleep(0.6)
        assert client.get(srv.url + "/v1/info").status_code == 200


def _send_head(srv: RunningServer, head: bytes, chunk: int = 16384) -> bytes:
    with socket.create_connection(_addr(srv)) as s:
        try:
            for i in range(0, len(head), chunk):
                s.sendall(head[i : i + chunk])
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server refused and closed before we finished sending
        return _read_until_closed(s, 5)[0]


def test_request_head_limits(srv: RunningServer) -> None:
    limit = srv.settings.max_header_bytes
    ok = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Pad: " + b"a" * (limit - 200) + b"\r\n\r\n"
    assert _status(_send_head(srv, ok)) == 200
    big = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Pad: " + b"a" * (limit + 100) + b"\r\n\r\n"
    assert _status(_send_head(srv, big)) == 431
    url = b"GET /healthz?" + b"q" * (limit + 100) + b" HTTP/1.1\r\nHost: x\r\n\r\n"
    assert _status(_send_head(srv, url)) == 431
    many = b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + b"".join(b"X-%d: 1\r\n" % i for i in range(150)) + b"\r\n"
    assert _status(_send_head(srv, many)) == 431
    assert wait_until(lambda: _connections(srv) == 0, 2)


def test_a_body_sent_too_slowly_gets_408(srv: RunningServer) -> None:
    with socket.create_connection(_addr(srv)) as s:
        s.sendall(
            b"POST /v1/worlds/1/stream HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b'Content-Length: 100\r\n\r\n{"coords":'
        )
        data, waited = _read_until_closed(s, 5)
    assert _status(data) == 408
    assert waited < READ_TIMEOUT + 1.5


def test_a_websocket_outlives_the_read_timeout_and_the_protocol_caps_message_size(srv: RunningServer) -> None:
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    url = srv.url.replace("http://", "ws://") + "/v1/worlds/limits/ws"
    with connect(url, open_timeout=5, max_size=None) as ws:
        time.sleep(READ_TIMEOUT + 0.5)  # the HTTP read timer must not fire after the upgrade
        ws.send(json.dumps({"type": "ping"}))
        assert json.loads(ws.recv(timeout=5)) == {"type": "pong"}
        ws.send("x" * (srv.settings.ws_max_size + 1))  # above the protocol-level cap
        with pytest.raises(ConnectionClosed) as closed:
            while True:
                ws.recv(timeout=5)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009


def test_the_response_cache_stays_within_its_byte_budget(srv: RunningServer) -> None:
    with httpx.Client(timeout=30) as client:
        total = 0
        for i in range(24):
            for enc in ("identity", "gzip", "zstd"):
                r = client.get(f"{srv.url}/v1/worlds/budget/chunks/{i}/0/0/mesh", headers={"Accept-Encoding": enc})
                assert r.status_code == 200
                total += len(r.content)
                assert metric(srv.url, "worldgen_cache_bytes") <= CACHE_BYTES
    assert total > 2 * CACHE_BYTES  # more was served than fits: the cache evicted
    cache = srv.app.state.cache
    assert 0 < cache.nbytes <= CACHE_BYTES
    # the churn (more than heap_trim_bytes stored) gave the free heap pages back (server/heap.py)
    from server import heap

    if not heap.available():
        return  # no malloc_trim in this C library: the server runs no trimmer
    deadline = time.monotonic() + 5
    while metric(srv.url, "worldgen_heap_trims_total") < 1:
        assert time.monotonic() < deadline, "no malloc_trim after the cache churned"
        time.sleep(0.05)
    assert metric(srv.url, "worldgen_heap_trim_seconds_total") > 0


def test_a_region_larger_than_stream_max_chunks_is_refused(srv: RunningServer) -> None:
    """radius 10 x vradius 4 is about 2,800 chunks, over stream_max_chunks (500 here): refused before
    anything is built, on the HTTP stream (422) and on the WebSocket (1008), both naming radius."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    params = {"cx": 0, "cy": 0, "cz": 0, "radius": 10, "vradius": 4}
    r = httpx.get(srv.url + "/v1/worlds/big/stream", params=params, timeout=10)
    assert r.status_code == 422 and r.json()["field"] == "radius", r.text
    assert httpx.get(srv.url + "/v1/worlds/big/stream", params={**params, "radius": 3}, timeout=30).status_code == 200
    with connect(srv.url.replace("http://", "ws://") + "/v1/worlds/big/ws", open_timeout=5) as ws:
        ws.send(json.dumps({"type": "position", **params}))
        error = json.loads(ws.recv(timeout=5))
        assert error["code"] == 1008 and error["field"] == "radius", error
        with pytest.raises(ConnectionClosed):
            ws.recv(timeout=5)


def test_info_reports_the_limits_in_force(srv: RunningServer) -> None:
    limits = httpx.get(srv.url + "/v1/info", timeout=10).json()["limits"]
    assert limits["request_read_timeout_seconds"] == READ_TIMEOUT
    assert limits["keep_alive_timeout_seconds"] == KEEP_ALIVE
    assert limits["send_timeout_seconds"] == STALL
    assert limits["stream_max_chunks"] == 500 and limits["max_radius"] == 32
    assert limits["max_header_bytes"] == srv.settings.max_header_bytes
    assert limits["cache_bytes"] == CACHE_BYTES
