"""Simulated players for voxel-worldgen (locust). See loadtest/README.md for the commands.

Each simulated player behaves as a game client does: it spawns at a random place in a world, moves
one chunk along a path every ``LOADTEST_STEP_SECONDS``, and keeps the chunks within its view radius
loaded. Two kinds of player:

* :class:`HttpPlayer` (FastHttpUser): streams its spawn region over the HTTP stream (with the typed
  client, :mod:`voxel_client`), then fetches each chunk that comes into range with a single GET
  (4 in parallel, as a browser would). A chunk it had before (it patrols back and forth) is
  revalidated with ``If-None-Match`` (expected: 304).
* :class:`WsPlayer`: one WebSocket per player that sends its position on every move and acks every
  frame; now and then it quits in the middle of a plan and reconnects (the server must cancel the
  pending builds).

Some players share a few worlds (``shared-*``: their spawn area is warmed before the test, so most of
their chunks are cache hits), the others each have a private world (every chunk a miss). Requests
for chunks of the warmed area are named ``... [warm]``: those are the *cached* chunks of the figures.

Every player connects from its own loopback address (127.0.x.y) when the host is loopback, as real
players come from their own addresses: the server's per-address limits (4 streams, 4 WebSockets)
are then per player, as in production.

With ``LOADTEST_SUMMARY=FILE`` the run writes a JSON summary (exact time-to-chunk percentiles,
overall and for cached chunks; chunks, 304s, 503s and other errors) when it stops; the benchmark
(benchmarks/bench_load.py) reads it.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import random
import socket
import time
import uuid
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

import gevent
import gevent.pool
import gevent.select
import httpx
import websocket
import zstandard
from locust import FastHttpUser, User, between, constant, events, task
from locust.contrib.fasthttp import FastResponse
from locust.env import Environment

Coord = tuple[int, int, int]

# -- configuration (environment) -----------------------------------------------------------------


def _env_float(name: str, default: float) -> float:
    return float(os.environ.get(name, default))


def _env_int(name: str, default: int) -> int:
    return int(os.environ.get(name, default))


RADIUS = _env_int("LOADTEST_RADIUS", 3)  # view radius in chunks (horizontal)
VRADIUS = _env_int("LOADTEST_VRADIUS", 1)  # vertical view radius
STEP_SECONDS = _env_float("LOADTEST_STEP_SECONDS", 2.0)  # one chunk of movement per step
SHARED_WORLDS = _env_int("LOADTEST_SHARED_WORLDS", 2)
SHARED_FRACTION = _env_float("LOADTEST_SHARED_FRACTION", 0.6)  # players in a shared world
SPAWN_SPREAD = _env_int("LOADTEST_SPAWN_SPREAD", 2)  # shared-world spawns within +-this of (0, 0)
WARM_RADIUS = _env_int("LOADTEST_WARM_RADIUS", RADIUS + SPAWN_SPREAD + 2)  # warmed area of shared worlds
WARM = os.environ.get("LOADTEST_WARM", "1") != "0"
WS_QUIT = _env_float("LOADTEST_WS_QUIT", 0.1)  # per step: a WS player quits mid-plan and reconnects
ENCODING = os.environ.get("LOADTEST_ENCODING", "zstd")  # Accept-Encoding of the single GETs
RUN_ID = os.environ.get("LOADTEST_RUN_ID", "")  # prefix of the world names (fresh worlds per run)
SPREAD_ADDRESSES = os.environ.get("LOADTEST_SPREAD_ADDRESSES", "1") != "0"
SUMMARY = os.environ.get("LOADTEST_SUMMARY")
CY = 0  # the surface layer over most of the world
GET_PARALLEL = 4

_DIRECTIONS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]


def shared_world(i: int) -> str:
    return f"{RUN_ID}shared-{i}"


# -- geometry ------------------------------------------------------------------------------------


def view_region(centre: Coord, radius: int = RADIUS, vradius: int = VRADIUS) -> list[Coord]:
    """The server's view cylinder (server/streaming/ordering.py), nearest first (as the player wants them)."""
    cx, cy, cz = centre
    out = []
    for dx in range(-radius, radius + 1):
        for dz in range(-radius, radius + 1):
            if dx * dx + dz * dz > radius * radius:
                continue
            for dy in range(-vradius, vradius + 1):
                if -32 <= cy + dy <= 31:
                    out.append((cx + dx, cy + dy, cz + dz))
    out.sort(key=lambda c: (c[0] - cx) ** 2 + (c[1] - cy) ** 2 + (c[2] - cz) ** 2)
    return out


def warm_set() -> frozenset[Coord]:
    return frozenset(view_region((0, CY, 0), WARM_RADIUS, VRADIUS))


WARM_SET = warm_set()

_addresses = itertools.count(2)


def next_source_address(host: str) -> str | None:
    """A loopback address of its own for each player (127.0.0.2, 127.0.0.3, ...), or None."""
    if not SPREAD_ADDRESSES or not host.startswith("127."):
        return None
    n = next(_addresses)
    return f"127.0.{(n // 250) % 250}.{n % 250 + 2}"


@dataclass
class Walker:
    """A player's position and path: straight legs of a few chunks, then turn back or aside (so a
    player revisits chunks it unloaded, as players patrolling an area do)."""

    world: str
    shared: bool
    pos: Coord
    heading: tuple[int, int]
    leg: int = 0
    rng: random.Random = field(default_factory=random.Random)

    @classmethod
    def spawn(cls) -> Walker:
        rng = random.Random()
        if rng.random() < SHARED_FRACTION and SHARED_WORLDS > 0:
            world = shared_world(rng.randrange(SHARED_WORLDS))
            x, z = rng.randint(-SPAWN_SPREAD, SPAWN_SPREAD), rng.randint(-SPAWN_SPREAD, SPAWN_SPREAD)
            shared = True
        else:
            world = f"{RUN_ID}solo-{uuid.uuid4().hex[:12]}"
            x, z = rng.randint(-100_000, 100_000), rng.randint(-100_000, 100_000)
            shared = False
        return cls(world, shared, (x, CY, z), rng.choice(_DIRECTIONS), rng.randint(2, 5), rng)

    def move(self) -> None:
        if self.leg <= 0:
            if self.rng.random() < 0.5:
                self.heading = (-self.heading[0], -self.heading[1])  # back: revisits
            else:
                self.heading = self.rng.choice(_DIRECTIONS)
            self.leg = self.rng.randint(2, 5)
        self.leg -= 1
        x, y, z = self.pos
        self.pos = (x + self.heading[0], y, z + self.heading[1])

    def is_warm(self, coord: Coord) -> bool:
        return self.shared and coord in WARM_SET

    def direction(self) -> list[float]:
        return [float(self.heading[0]), 0.0, float(self.heading[1])]


_zstd = zstandard.ZstdDecompressor()  # one per process: greenlets never decode concurrently


def read_body(r: FastResponse) -> bytes:
    """The whole body of a streamed response, decoded as a game client would (geventhttpclient
    decodes gzip, deflate and br only; zstd, the coding game clients ask for, is decoded here)."""
    data = b"".join(r.iter_content(65536, decode_content=False))
    if data and (r.headers.get("content-encoding") or "").lower() == "zstd":
        return bytes(_zstd.decompress(data))
    return data  # a 304 carries the coding of the 200 it revalidates, and no body


def mesh_path(world: str, coord: Coord) -> str:
    return f"/v1/worlds/{world}/chunks/{coord[0]}/{coord[1]}/{coord[2]}/mesh"


# -- the run's own record (exact percentiles for the benchmark) -------------------------------------


class Overloaded503(Exception):
    """A deliberate 503 + Retry-After from the server (load shedding)."""


CHUNK_NAMES = {"GET mesh", "GET mesh [warm]", "WS chunk", "WS chunk [warm]", "STREAM chunk", "STREAM chunk [warm]"}
REVISIT_NAME = "GET mesh revisit [If-None-Match]"


@dataclass
class Record:
    started: float = 0.0
    stopped: float = 0.0
    ttc: list[float] = field(default_factory=list)  # time-to-chunk (ms), every chunk served
    ttc_cached: list[float] = field(default_factory=list)  # chunks of the warmed area
    get_cached: list[float] = field(default_factory=list)  # single GETs of warmed (cached) chunks
    revisit: list[float] = field(default_factory=list)  # If-None-Match revalidations (ms)
    http_requests: int = 0
    chunk_bytes: int = 0
    not_modified: int = 0
    overloaded: int = 0
    errors: dict[str, int] = field(default_factory=dict)

    def error(self, kind: str) -> None:
        self.errors[kind] = self.errors.get(kind, 0) + 1


RECORD = Record()


def _pct(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, math.ceil(q * len(ordered)) - 1)]


def summary(record: Record) -> dict[str, Any]:
    seconds = max(1e-9, (record.stopped or time.time()) - record.started)
    chunks = len(record.ttc)
    other_errors = sum(record.errors.values())
    attempts = chunks + record.not_modified + record.overloaded + other_errors
    return {
        "seconds": seconds,
        "http_requests": record.http_requests,
        "requests_per_s": record.http_requests / seconds,
        "chunks": chunks,
        "chunks_per_s": chunks / seconds,
        "chunks_cached": len(record.ttc_cached),
        "chunk_mib_per_s": record.chunk_bytes / seconds / 2**20,
        "not_modified": record.not_modified,
        "overloaded_503": record.overloaded,
        "errors": dict(record.errors),
        "error_rate": other_errors / attempts if attempts else 0.0,
        "rate_503": record.overloaded / attempts if attempts else 0.0,
        "ttc_ms": {f"p{q}": _pct(record.ttc, q / 100) for q in (50, 95, 99)},
        "ttc_cached_ms": {f"p{q}": _pct(record.ttc_cached, q / 100) for q in (50, 95, 99)},
        "get_cached_ms": {f"p{q}": _pct(record.get_cached, q / 100) for q in (50, 95, 99)},
        "revisit_ms": {f"p{q}": _pct(record.revisit, q / 100) for q in (50, 95, 99)},
    }


@events.request.add_listener
def _on_request(
    request_type: str, name: str, response_time: float, response_length: int, exception: Any = None, **kw: Any
) -> None:
    if request_type in ("GET", "STREAM"):
        RECORD.http_requests += 1
    if exception is not None:
        if isinstance(exception, Overloaded503) or str(exception).startswith("503"):
            RECORD.overloaded += 1
        else:
            RECORD.error(f"{request_type} {name}: {str(exception)[:80]}")
        return
    if name in CHUNK_NAMES:
        RECORD.ttc.append(response_time)
        RECORD.chunk_bytes += response_length
        if name.endswith("[warm]"):
            RECORD.ttc_cached.append(response_time)
        if name == "GET mesh [warm]":
            RECORD.get_cached.append(response_time)
    elif name == REVISIT_NAME:
        RECORD.revisit.append(response_time)
        RECORD.not_modified += 1


@events.test_start.add_listener
def _on_test_start(environment: Environment, **kw: Any) -> None:
    RECORD.started = time.time()
    try:
        if WARM and SHARED_WORLDS > 0 and environment.host:
            warm_up(environment.host)
    finally:
        RECORD.started = time.time()


@events.test_stop.add_listener
def _on_test_stop(environment: Environment, **kw: Any) -> None:
    RECORD.stopped = time.time()
    if SUMMARY:
        with open(SUMMARY, "w") as f:
            json.dump(summary(RECORD), f, indent=2)


def warm_up(host: str) -> None:
    """Build the warmed area of every shared world (one POST stream per world, in slices)."""
    coords = sorted(WARM_SET)
    with httpx.Client(base_url=host, timeout=120) as c:
        for i in range(SHARED_WORLDS):
            for k in range(0, len(coords), 512):
                body = {"coords": [list(x) for x in coords[k : k + 512]]}
                with c.stream("POST", f"/v1/worlds/{shared_world(i)}/stream", json=body) as r:
                    r.raise_for_status()
                    for _ in r.iter_raw():
                        pass


# -- players -------------------------------------------------------------------------------------


def _fire(env: Environment, request_type: str, name: str, ms: float, length: int = 0, exc: Any = None) -> None:
    env.events.request.fire(
        request_type=request_type,
        name=name,
        response_time=ms,
        response_length=length,
        exception=exc,
        context={},
    )


class HttpPlayer(FastHttpUser):
    """Spawn stream, then single GETs for chunks coming into range, If-None-Match for revisits."""

    weight = 2
    concurrency = GET_PARALLEL
    wait_time = constant(0)  # step() paces itself

    def on_start(self) -> None:
        self.walker = Walker.spawn()
        self.loaded: set[Coord] = set()
        self.etags: dict[Coord, str] = {}
        self.address = next_source_address(urlsplit(self.host or "").hostname or "")
        self.spawn_stream()

    def spawn_stream(self) -> None:
        from voxel_client import Client, ClientError, Overloaded, TooManyStreams

        w = self.walker
        transport = httpx.HTTPTransport(local_address=self.address) if self.address else None
        t0 = time.perf_counter()
        n = nbytes = 0
        exc: Exception | None = None
        try:
            with (
                Client(self.host or "", seed=w.world, timeout=60, transport=transport, trust_env=False) as client,
                client.stream_region_raw(*w.pos, RADIUS, vradius=VRADIUS) as frames,
            ):
                for coord, payload in frames:
                    ms = (time.perf_counter() - t0) * 1000
                    c = (coord.cx, coord.cy, coord.cz)
                    name = "STREAM chunk [warm]" if w.is_warm(c) else "STREAM chunk"
                    _fire(self.environment, "STREAM", name, ms, len(payload))
                    self.loaded.add(c)
                    n += 1
                    nbytes += len(payload)
        except (Overloaded, TooManyStreams) as e:
            exc = Overloaded503(f"503/429 on the spawn stream: {e}")
        except ClientError as e:
            exc = e
        _fire(self.environment, "STREAM", "STREAM spawn region", (time.perf_counter() - t0) * 1000, nbytes, exc)

    @task
    def step(self) -> None:
        t0 = time.perf_counter()
        self.walker.move()
        self.load_view()
        gevent.sleep(max(0.0, STEP_SECONDS - (time.perf_counter() - t0)))

    def load_view(self) -> None:
        region = view_region(self.walker.pos)
        self.loaded.intersection_update(region)  # unload what left the range (the tag is kept)
        missing = [c for c in region if c not in self.loaded]
        pool = gevent.pool.Pool(GET_PARALLEL)
        for coord in missing:
            pool.spawn(self.get_chunk, coord)
        pool.join()

    def get_chunk(self, coord: Coord) -> None:
        etag = self.etags.get(coord)
        # Per request: locust's FastHttpSession adds "gzip, deflate, br" to any request without its
        # own Accept-Encoding, whatever the client-level default headers say.
        headers = {"Accept-Encoding": ENCODING}
        if etag:
            headers["If-None-Match"] = etag
        name = REVISIT_NAME if etag else "GET mesh [warm]" if self.walker.is_warm(coord) else "GET mesh"
        try:
            self._get(coord, headers, name, etag)
        except Exception as exc:  # a crash in a GET greenlet must count as an error, not vanish
            RECORD.error(f"GET {name}: {type(exc).__name__}: {str(exc)[:60]}")

    def _get(self, coord: Coord, headers: dict[str, str], name: str, etag: str | None) -> None:
        path = mesh_path(self.walker.world, coord)
        # stream=True: the body is read and decoded here (locust would only decode gzip, deflate, br).
        with self.client.get(path, headers=headers, name=name, catch_response=True, stream=True) as r:
            read_body(r)
            if r.status_code == 200 or (etag and r.status_code == 304):
                tag = r.headers.get("etag")
                if tag:
                    self.etags[coord] = tag
                self.loaded.add(coord)
                r.success()
            elif r.status_code == 503:
                # Shed by the server: the chunk stays missing and is asked for again next step.
                r.failure(Overloaded503(f"503 Retry-After {r.headers.get('retry-after')}"))
            else:
                r.failure(f"HTTP {r.status_code}: {(r.text or '')[:80]}")


class WsPlayer(User):
    """One WebSocket that follows the player; acks every frame; sometimes quits mid-plan."""

    weight = 1
    wait_time = between(0, 0)

    def on_start(self) -> None:
        self.walker = Walker.spawn()
        split = urlsplit(self.host or "http://127.0.0.1:8000")
        self.endpoint = (split.hostname or "127.0.0.1", split.port or 80)
        self.url = f"ws://{split.hostname}:{self.endpoint[1]}/v1/worlds/{self.walker.world}/ws"
        self.address = next_source_address(split.hostname or "")
        self.ws: websocket.WebSocket | None = None
        self.seq = 0
        self.sent_at: dict[int, float] = {}
        self.plan_t = time.perf_counter()

    def on_stop(self) -> None:
        self.disconnect()

    def connect(self) -> None:
        t0 = time.perf_counter()
        try:
            src = (self.address, 0) if self.address else None
            sock = socket.create_connection(self.endpoint, timeout=30, source_address=src)
            self.ws = websocket.create_connection(self.url, socket=sock, timeout=30)
            _fire(self.environment, "WS", "WS connect", (time.perf_counter() - t0) * 1000)
        except Exception as exc:
            self.ws = None
            _fire(self.environment, "WS", "WS connect", (time.perf_counter() - t0) * 1000, exc=exc)
            gevent.sleep(1.0)

    def disconnect(self) -> None:
        if self.ws is not None:
            with contextlib.suppress(Exception):
                self.ws.sock.close()  # abrupt, as a game closing its window
            self.ws = None

    def send_position(self) -> None:
        assert self.ws is not None
        w = self.walker
        self.seq += 1
        self.sent_at[self.seq] = time.perf_counter()
        cx, cy, cz = w.pos
        msg = {"type": "position", "cx": cx, "cy": cy, "cz": cz, "radius": RADIUS, "vradius": VRADIUS}
        self.ws.send(json.dumps({**msg, "dir": w.direction(), "seq": self.seq}))

    @task
    def play(self) -> None:
        if self.ws is None:
            self.connect()
            if self.ws is None:
                return
        step_start = time.perf_counter()
        quit_after = self.walker.rng.randint(1, 6) if self.walker.rng.random() < WS_QUIT else None
        try:
            self.send_position()
            frames = 0
            while True:
                left = STEP_SECONDS - (time.perf_counter() - step_start)
                if left <= 0:
                    break
                msg = self.receive(left)
                if msg is None:
                    continue
                if isinstance(msg, bytes):
                    frames += 1
                    if quit_after is not None and frames >= quit_after:
                        self.disconnect()
                        _fire(self.environment, "WS", "WS quit mid-plan", 0.0)
                        gevent.sleep(max(0.0, STEP_SECONDS - (time.perf_counter() - step_start)))
                        break
        except (websocket.WebSocketException, OSError) as exc:
            _fire(self.environment, "WS", "WS session", (time.perf_counter() - step_start) * 1000, exc=exc)
            self.disconnect()
        self.walker.move()

    def receive(self, timeout: float) -> bytes | None:
        """One message (handling text messages here), or None when nothing came within ``timeout``."""
        assert self.ws is not None
        ready = gevent.select.select([self.ws.sock], [], [], timeout)[0]
        if not ready:
            return None
        opcode, data = self.ws.recv_data()
        now = time.perf_counter()
        if opcode == websocket.ABNF.OPCODE_BINARY:
            cx, cy, cz = (int.from_bytes(data[o : o + 4], "little", signed=True) for o in (8, 12, 16))
            name = "WS chunk [warm]" if self.walker.is_warm((cx, cy, cz)) else "WS chunk"
            _fire(self.environment, "WS", name, (now - self.plan_t) * 1000, len(data))
            self.ws.send('{"type":"ack","n":1}')
            return bytes(data)
        if opcode == websocket.ABNF.OPCODE_CLOSE:
            raise websocket.WebSocketConnectionClosedException("closed by the server")
        msg = json.loads(data)
        kind = msg.get("type")
        if kind == "plan":
            self.plan_t = self.sent_at.pop(msg.get("seq"), now)
            for old in [s for s in self.sent_at if s < msg.get("seq", 0)]:
                del self.sent_at[old]
        elif kind == "complete":
            _fire(self.environment, "WS", "WS region complete", (now - self.plan_t) * 1000)
        elif kind == "chunk_error":
            detail = str(msg.get("detail"))
            exc: Exception = Overloaded503(detail) if "503" in detail else RuntimeError(detail)
            _fire(self.environment, "WS", "WS chunk", (now - self.plan_t) * 1000, exc=exc)
        elif kind == "error":
            raise websocket.WebSocketException(f"server error {msg.get('code')}: {msg.get('detail')}")
        return None


if __name__ == "__main__":  # python loadtest/locustfile.py --warm HOST: warm the shared worlds, then exit
    import sys

    if len(sys.argv) == 3 and sys.argv[1] == "--warm":
        warm_up(sys.argv[2])
    else:
        sys.exit("usage: python loadtest/locustfile.py --warm http://127.0.0.1:PORT")
