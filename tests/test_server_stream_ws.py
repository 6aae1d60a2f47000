"""The chunk WebSocket against a real uvicorn on loopback with a real process pool."""
# ruff: noqa: F811  (test functions take the imported `server` fixture by name)

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from _stream_helpers import library_mesh, metric, wait_until
from server_fixtures import RunningServer, server, start_server  # noqa: F401  (pytest fixture)
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from server.streaming.ordering import Region, plan
from worldgen.coords import ChunkCoord
from worldgen.wire import decode_frame

SEED = "stream-ws"


def ws_url(base: str, seed: str = SEED) -> str:
    return base.replace("http://", "ws://") + f"/v1/worlds/{seed}/ws"


def position(cx: int, cy: int, cz: int, radius: int, **extra: Any) -> str:
    return json.dumps({"type": "position", "cx": cx, "cy": cy, "cz": cz, "radius": radius, **extra})


class Client:
    """A test client that records frames and control messages."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.frames: list[tuple[ChunkCoord, bytes]] = []

    def recv(self, timeout: float = 10.0) -> dict[str, Any] | ChunkCoord:
        msg = self.ws.recv(timeout=timeout)
        if isinstance(msg, bytes):
            frame, end = decode_frame(msg)
            assert end == len(msg), "one frame per WebSocket message"
            self.frames.append((frame.coord, frame.payload))
            return frame.coord
        parsed: dict[str, Any] = json.loads(msg)
        return parsed

    def until(
        self, kind: str, *, ack: bool, timeout: float = 30.0
    ) -> tuple[dict[str, Any], list[ChunkCoord]]:
        """Receive (acking each frame if ``ack``) until a control message of ``kind``."""
        coords = []
        while True:
            msg = self.recv(timeout)
            if isinstance(msg, dict):
                assert msg["type"] != "error", msg
                if msg["type"] == kind:
                    return msg, coords
            else:
                coords.append(msg)
                if ack:
                    self.ws.send(json.dumps({"type": "ack", "n": 1}))

    def frames_within(self, seconds: float) -> list[ChunkCoord]:
        out = []
        while True:
            try:
                msg = self.recv(seconds)
            except TimeoutError:
                return out
            if not isinstance(msg, dict):
                out.append(msg)


@pytest.fixture
def client(server: RunningServer) -> Iterator[Client]:
    with connect(ws_url(server.url), max_size=None, open_timeout=10) as ws:
        yield Client(ws)


def test_ws_streams_region_nearest_first_and_follows_a_moving_client(
    server: RunningServer, client: Client
) -> None:
    a = Region(ChunkCoord(0, 0, 0), 2, 1)
    client.ws.send(position(0, 0, 0, 2, vradius=1, window=16, seq=1))
    plan_msg, _ = client.until("plan", ack=True)
    assert plan_msg["seq"] == 1 and plan_msg["pending"] == len(plan(a)) == 13 * 3
    done, got_a = client.until("complete", ack=True)
    assert done == {"type": "complete", "seq": 1, "sent": len(got_a)}
    expected = plan(a)
    assert sorted(got_a) == sorted(expected)
    rank = {c: i for i, c in enumerate(expected)}
    window = server.settings.stream_window
    assert all(rank[c] < i + window for i, c in enumerate(got_a))

    # Two chunks east: only the chunks that are new in range arrive, each once.
    b = Region(ChunkCoord(2, 0, 0), 2, 1)
    client.ws.send(position(2, 0, 0, 2, vradius=1, seq=2))
    plan_msg, before = client.until("plan", ack=True)
    assert before == []
    new = set(plan(b)) - set(plan(a))
    assert plan_msg["pending"] == len(new)
    done, got_b = client.until("complete", ack=True)
    assert sorted(got_b) == sorted(new) and done["sent"] == len(new)
    for coord, payload in client.frames:
        assert payload == library_mesh(SEED, coord), coord


def test_ws_drops_chunks_that_fell_out_of_range(server: RunningServer, client: Client) -> None:
    far = Region(ChunkCoord(100, 0, 0), 1, 0)
    client.ws.send(position(-100, 0, 0, 6, vradius=2, window=2, seq=1))
    client.until("plan", ack=False)
    first = client.frames_within(1.0)
    assert len(first) == 2  # the window, not acked yet
    client.ws.send(position(100, 0, 0, 1, vradius=0, seq=2))
    client.ws.send(json.dumps({"type": "ack", "n": 2}))
    plan_msg, _ = client.until("plan", ack=True)
    assert plan_msg["seq"] == 2 and plan_msg["dropped"] > 0 and plan_msg["pending"] == 5
    done, got = client.until("complete", ack=True)
    assert sorted(got) == sorted(plan(far)) and done["sent"] == 5
    assert all(far.contains(c) for c in got), "a chunk of the old region arrived after the re-plan"


def test_ws_window_limits_frames_in_flight(client: Client) -> None:
    client.ws.send(position(40, 0, 40, 4, vradius=1, window=3, seq=7))
    plan_msg, _ = client.until("plan", ack=False)
    assert plan_msg["window"] == 3
    assert len(client.frames_within(1.5)) == 3  # nothing more without acks
    client.ws.send(json.dumps({"type": "ack", "n": 2}))
    assert len(client.frames_within(1.5)) == 2
    client.ws.send(json.dumps({"type": "ping"}))
    assert client.recv() == {"type": "pong"}
    client.ws.send(json.dumps({"type": "ack", "n": 3}))
    assert len(client.frames_within(1.0)) == 3


def test_ws_option_change_resends_in_the_new_format(client: Client) -> None:
    client.ws.send(position(0, 2, 0, 0, vradius=0, seq=1))
    client.until("complete", ack=True)
    client.ws.send(position(0, 2, 0, 0, vradius=0, seq=2, layout="standard", ao=3))
    done, got = client.until("complete", ack=True)
    assert done["seq"] == 2
    assert got == [ChunkCoord(0, 2, 0)]
    assert client.frames[-1][1] == library_mesh(SEED, ChunkCoord(0, 2, 0), layout="standard", ao=3)


def test_ws_format_1_sends_wire_v1_and_a_format_change_resends(client: Client) -> None:
    centre = ChunkCoord(0, 2, 0)
    client.ws.send(position(0, 2, 0, 0, vradius=0, seq=1, layout="standard", format=1))
    client.until("complete", ack=True)
    assert client.frames[-1][1] == library_mesh(SEED, centre, layout="standard", format=1)
    client.ws.send(position(0, 2, 0, 0, vradius=0, seq=2))  # options omitted: kept, still v1
    client.ws.send(position(0, 2, 0, 0, vradius=0, seq=3, format=2))
    done, got = client.until("complete", ack=True)
    assert done["seq"] == 3 and got[-1:] == [centre]
    assert client.frames[-1][1] == library_mesh(SEED, centre, layout="standard", format=2)


BAD_MESSAGES: list[tuple[str | bytes, int, str | None]] = [
    # (message, close code, field named in the error)
    ("not json", 1007, None),
    (b"\x00\x01", 1003, None),
    ("[1, 2, 3]", 1008, None),
    ('{"type": "teleport"}', 1008, "type"),
    ('{"cx": 0}', 1008, "type"),
    ('{"type": "position", "cy": 0, "cz": 0, "radius": 1}', 1008, "cx"),
    (position(0, 99, 0, 1), 1008, "cy"),
    (position(10**7, 0, 0, 1), 1008, "cx"),
    (json.dumps({"type": "position", "cx": True, "cy": 0, "cz": 0, "radius": 1}), 1008, "cx"),
    ('{"type": "position", "cx": 0, "cy": 0, "cz": 0}', 1008, "radius"),
    (position(0, 0, 0, 999), 1008, "radius"),
    (position(0, 0, 0, "3"), 1008, "radius"),
    (position(0, 0, 0, 2, vradius=-1), 1008, "vradius"),
    (position(0, 0, 0, 2, dir=[0, 0, 0]), 1008, "dir"),
    (position(0, 0, 0, 2, dir="north"), 1008, "dir"),
    (position(0, 0, 0, 2, layout="fancy"), 1008, "layout"),
    (position(0, 0, 0, 2, ao=5), 1008, "ao"),
    (position(0, 0, 0, 2, mesher=None), 1008, "mesher"),
    (position(0, 0, 0, 2, format=3), 1008, "format"),
    (position(0, 0, 0, 2, format="1"), 1008, "format"),
    (position(0, 0, 0, 2, format=True), 1008, "format"),
    (position(0, 0, 0, 2, window=0), 1008, "window"),
    (position(0, 0, 0, 2, window=10_000), 1008, "window"),
    (position(0, 0, 0, 2, colour="red"), 1008, "colour"),
    ('{"type": "ack", "n": 1}', 1008, "n"),
    ('{"type": "ack", "n": "all"}', 1008, "n"),
    ('{"type": "ack"}', 1008, "n"),
    (json.dumps({"type": "ping", "pad": "x" * 5000}), 1009, None),
]


@pytest.mark.parametrize(("message", "code", "field"), BAD_MESSAGES)
def test_malformed_ws_messages_get_an_error_and_a_close_code(
    server: RunningServer, message: str | bytes, code: int, field: str | None
) -> None:
    with connect(ws_url(server.url), open_timeout=10) as ws:
        ws.send(message)
        error = json.loads(ws.recv(timeout=10))
        assert error["type"] == "error" and error["code"] == code and error["field"] == field, error
        if field is not None:
            assert field in error["detail"]
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(timeout=10)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == code


@pytest.mark.parametrize("seed", ["%ff", "%fe", "a%80b"])
def test_a_seed_that_is_not_utf8_is_refused_not_replaced(server: RunningServer, seed: str) -> None:
    with connect(ws_url(server.url, seed=seed), open_timeout=10) as ws:
        error = json.loads(ws.recv(timeout=10))
        assert error["code"] == 1008 and error["field"] == "seed", error


def test_bad_seed_is_refused(server: RunningServer) -> None:
    with connect(ws_url(server.url, seed="x" * 65), open_timeout=10) as ws:
        error = json.loads(ws.recv(timeout=10))
        assert error["code"] == 1008 and error["field"] == "seed"
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(timeout=10)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008


# -- limits, idle timeout and cancellation: a server of its own with slow builds --------------------

BUILD_DELAY = 0.5


@pytest.fixture(scope="module")
def slow() -> Iterator[RunningServer]:
    overrides = {
        "build_delay": BUILD_DELAY,
        "stream_window": 8,
        "max_ws_per_client": 2,
        "ws_idle_timeout": 1.0,
    }
    with start_server(**overrides) as running:
        yield running


def _pool_idle(url: str) -> bool:
    return metric(url, "worldgen_queue_depth") == 0 and metric(url, "worldgen_jobs_in_flight") == 0


def test_ws_disconnect_cancels_queued_builds(slow: RunningServer) -> None:
    assert wait_until(lambda: _pool_idle(slow.url), 10)
    before = metric(slow.url, "worldgen_stream_builds_cancelled_total", 'protocol="ws"')
    with connect(ws_url(slow.url, "cancel-ws"), open_timeout=10) as ws:
        c = Client(ws)
        ws.send(position(0, 0, 0, 6, window=64))
        c.until("plan", ack=False)
        assert isinstance(c.recv(), ChunkCoord)  # one frame arrived: the pool is busy for us
    assert wait_until(lambda: metric(slow.url, "worldgen_streams_open", 'protocol="ws"') == 0, 2)
    assert metric(slow.url, "worldgen_queue_depth") == 0
    assert wait_until(lambda: _pool_idle(slow.url), BUILD_DELAY + 0.4)
    assert metric(slow.url, "worldgen_stream_builds_cancelled_total", 'protocol="ws"') - before >= 6
    assert not wait_until(lambda: not _pool_idle(slow.url), 1.0), "the pool kept building for a gone client"


def test_ws_per_client_limit_and_idle_timeout(slow: RunningServer) -> None:
    url = ws_url(slow.url, "limit-ws")
    with connect(url, open_timeout=10) as a, connect(url, open_timeout=10) as b:
        a.send(json.dumps({"type": "ping"}))
        b.send(json.dumps({"type": "ping"}))
        assert json.loads(a.recv(timeout=5)) == {"type": "pong"}
        assert json.loads(b.recv(timeout=5)) == {"type": "pong"}
        with connect(url, open_timeout=10) as c:
            error = json.loads(c.recv(timeout=5))
            assert error["code"] == 1013 and "too many WebSockets" in error["detail"]
            with pytest.raises(ConnectionClosed) as closed:
                c.recv(timeout=5)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1013
        # Both stay silent: each is closed after the idle timeout (1 s here) with 1001.
        for ws in (a, b):
            error = json.loads(ws.recv(timeout=5))
            assert error["code"] == 1001 and "ping" in error["detail"]
            with pytest.raises(ConnectionClosed) as closed:
                ws.recv(timeout=5)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1001
    assert wait_until(lambda: metric(slow.url, "worldgen_streams_open", 'protocol="ws"') == 0, 2)


def test_ws_repeated_identical_position_does_not_replan(client: Client) -> None:
    client.ws.send(position(-30, 1, 30, 1, vradius=0, seq=1))
    plan_msg, _ = client.until("plan", ack=True)
    assert plan_msg["pending"] == 5
    for seq in range(2, 12):
        client.ws.send(position(-30, 1, 30, 1, vradius=0, seq=seq))
    done, got = client.until("complete", ack=True)
    assert done["seq"] == 1 and sorted(got) == sorted(plan(Region(ChunkCoord(-30, 1, 30), 1, 0)))
    client.ws.send(json.dumps({"type": "ping"}))
    assert client.recv() == {"type": "pong"}  # no further plan, no repeated frames
