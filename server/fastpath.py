"""Fast paths for well-formed chunk requests, in two places:

* :class:`DirectChunks`, the hook of the HTTP protocol (server/limits.py): the request is answered
  from its parsed head, with no ASGI request cycle at all (on by default; off with CORS, the access
  log or ``WORLDGEN_DIRECT_REPLIES=false``, which keep only its early 503s; with CORS there is no
  hook at all). Cached hits/s went
  from 10.8k to 15.7-24.8k (benchmarks/SERVER.md).
* :class:`ChunkFastPath`, an ASGI middleware used when direct replies are off (and for requests
  pipelined behind a reply in progress): no FastAPI routing or dependency solving (a cached hit
  ~35 us in-process instead of ~220 us).

Both answer only when everything is unambiguous: ``GET /v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh``
or ``.../voxels`` with a valid seed, plain integer coordinates inside the world, and only the
documented query parameters, each given once with an accepted value. They then do what the routes
do through the same ChunkService (cache, single-flight, pool, compressed variants) and answer 503
the same way. Anything else (a malformed or unusual request, an unexpected library error) goes to
the FastAPI routes; tests pin that all three give the same status, headers and bytes.
"""

from __future__ import annotations

import asyncio
import functools
import math
import re
import time
from collections.abc import Callable
from urllib.parse import parse_qsl

import httptools
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

from worldgen.coords import CHUNK_X_RANGE as _X
from worldgen.coords import CHUNK_Y_RANGE as _Y
from worldgen.coords import CHUNK_Z_RANGE as _Z
from worldgen.coords import ChunkCoord
from worldgen.errors import WorldgenError
from worldgen.seeds import MAX_SEED_TEXT, seed_to_int

from .errors import (
    BuildFailed,
    Overloaded,
    ServiceUnavailable,
    build_failed_response,
    unavailable_response,
    worldgen_error_response,
)
from .http import IMMUTABLE, etag_matches, negotiate_encoding
from .limits import ADMITTED_KEY
from .metrics import Metrics
from .routes.chunks import MESH_MEDIA_TYPE, MESH_ROUTE, VOXELS_MEDIA_TYPE, VOXELS_ROUTE
from .service import Body, Building, ChunkService, Encoding, MeshOptions, variant_etag

__all__ = ["ChunkFastPath", "DirectChunks", "Reply"]

_MESH_VALUES: dict[str, tuple[str, ...]] = {
    "layout": ("compact", "standard"),
    "ao": ("4", "3"),
    "mesher": ("culled", "greedy"),
}
_VOXEL_VALUES: dict[str, tuple[str, ...]] = {"padding": ("0", "1")}
_IMMUTABLE = IMMUTABLE.encode()
_MEDIA = {"mesh": (MESH_MEDIA_TYPE.encode(), MESH_ROUTE), "voxels": (VOXELS_MEDIA_TYPE.encode(), VOXELS_ROUTE)}
_CONTENT_ENCODING: dict[str, bytes] = {"gzip": b"gzip", "zstd": b"zstd"}


@functools.lru_cache(maxsize=4096)
def _seed(text: str) -> int | None:
    if not 1 <= len(text) <= MAX_SEED_TEXT:
        return None
    try:
        return seed_to_int(text)
    except WorldgenError:
        return None


@functools.lru_cache(maxsize=256)
def _query(raw: bytes, kind: str) -> MeshOptions | int | None:
    """The mesh options (``kind`` "mesh") or padding ("voxels") of a query string with only the
    documented parameters, each once with an accepted value; else None. Memoised: the accepted
    query strings are few, and so are the option objects made from them."""
    allowed = _MESH_VALUES if kind == "mesh" else _VOXEL_VALUES
    q: dict[str, str] = {}
    if raw:
        try:
            pairs = parse_qsl(raw.decode("latin-1"), keep_blank_values=True, strict_parsing=True)
        except ValueError:
            return None
        for key, value in pairs:
            if key in q or value not in allowed.get(key, ()):
                return None
            q[key] = value
    if kind == "voxels":
        return 0 if q.get("padding") == "0" else 1
    return MeshOptions(
        layout="standard" if q.get("layout") == "standard" else "compact",
        ao=3 if q.get("ao") == "3" else 4,
        mesher="greedy" if q.get("mesher") == "greedy" else "culled",
    )


_Target = tuple[str, int, ChunkCoord, MeshOptions, int, str]
_PATH = re.compile(r"/v1/worlds/([^/]+)/chunks/(-?[0-9]{1,7})/(-?[0-9]{1,7})/(-?[0-9]{1,7})/(mesh|voxels)")
_DEFAULT_OPTIONS = MeshOptions()


def _target(service: ChunkService, path: str, query: bytes) -> _Target | None:
    """(kind, seed, coord, mesh options, padding, etag) of a well-formed chunk request, else None."""
    m = _PATH.fullmatch(path)
    if m is None:
        return None
    text, x, y, z, kind = m.groups()
    seed = _seed(text)
    if seed is None:
        return None
    cx, cy, cz = int(x), int(y), int(z)
    if not (_X[0] <= cx <= _X[1] and _Y[0] <= cy <= _Y[1] and _Z[0] <= cz <= _Z[1]):
        return None  # the routes answer 422 naming the coordinate
    options = _query(query, kind)
    if options is None:
        return None
    coord = ChunkCoord(cx, cy, cz)
    if isinstance(options, int):
        return kind, seed, coord, _DEFAULT_OPTIONS, options, service.voxels_etag(seed, coord, options)
    return kind, seed, coord, options, 1, service.mesh_etag(seed, coord, options)


Reply = tuple[int, bytes, bytes]
"""A whole response for the HTTP protocol to write: (status, header lines ``b"name: value\\r\\n"...``,
body). The protocol adds its status line, its default headers (``date``) and ``connection: close``
when it closes."""


def _lines(headers: list[tuple[bytes, bytes]]) -> bytes:
    return b"".join(b"%s: %s\r\n" % (name, value) for name, value in headers)


@functools.lru_cache(maxsize=64)
def _reply_503(message: str, retry_after: int) -> Reply:
    """:func:`server.errors.unavailable_response` as a :data:`Reply` (the messages and whole-second
    Retry-After values are few, so each is built once)."""
    return _as_reply(unavailable_response(Overloaded(message, retry_after)))


def _as_reply(response: Response) -> Reply:
    return response.status_code, _lines(response.raw_headers), bytes(response.body)


def _failure_response(exc: Exception, metrics: Metrics) -> Response:
    """The app's answer to a failed chunk request (both fast paths answer these themselves:
    falling through to the routes would build the chunk again)."""
    if isinstance(exc, ServiceUnavailable):
        if isinstance(exc, Overloaded):
            metrics.overloaded.inc()
        return unavailable_response(exc)
    if isinstance(exc, WorldgenError):
        return worldgen_error_response(exc)
    assert isinstance(exc, BuildFailed)
    return build_failed_response(exc)


class DirectChunks:
    """The hook of :class:`server.limits.HttpLimits` (``direct``): chunk GETs answered by the HTTP
    protocol itself, with no ASGI request cycle.

    Called with (method, request target, headers) once a request head is complete, it returns

    * ``None``: not a chunk request, handled as usual and not counted;
    * an ``int``: a chunk request it leaves to the app (malformed or unusual: the routes answer
      it); the protocol puts the mark in ``scope[ADMITTED_KEY]`` (see ChunkService.let_through);
    * a :data:`Reply`: the whole answer now: a cached chunk (200), ``304``, or the early 503 of
      a miss the full queue would refuse;
    * a task whose result is the :data:`Reply`: a miss being built in the pool (its build is
      queued at once), or a compressed variant being made.

    Through the ASGI stack every request paid a request cycle, a scope, eight middleware layers
    and two send events, and on 2 cores the event loop's time is taken from the pool workers
    (benchmarks/bench_server.py: cached hits 10.8k -> 15.7-24.8k req/s). The answers are the
    routes' (tests compare all three paths); the request latency histogram, cache and byte
    counters are kept the same way. Under overload most requests are refused, and that answer
    comes first: a parse, a cache membership test and one write, once the pool is at least half
    full. A miss answered here has its build queued at once (ChunkService.start_mesh; with a
    shared cache it is looked up there first, from the task), so a burst arriving in one loop
    iteration fills the queue as it is parsed and the rest of it is refused here; requests left
    to the app are counted until their tasks reach the service (ChunkService.let_through /
    arrived) for the same reason."""

    def __init__(
        self, service: Callable[[], ChunkService | None], metrics: Metrics, *, replies: bool = True
    ) -> None:
        self._service = service
        self._found: ChunkService | None = None  # once the lifespan has made it (app.state is slow)
        self._metrics = metrics
        self._replies = replies
        """False: only the early 503s, everything else goes on to the app (with the access log on:
        the log still sees every request it answers)."""
        self.replies = 0
        """Chunk requests answered (or being answered) here other than early 503s."""

    def __call__(
        self, method: bytes, url: bytes, headers: list[tuple[bytes, bytes]]
    ) -> Reply | asyncio.Task[Reply] | int | None:
        svc = self._found
        if svc is None:
            svc = self._found = self._service()
        if svc is None or method != b"GET" or not url.startswith(b"/v1/worlds/"):
            return None
        start = time.perf_counter()
        parsed = httptools.parse_url(url)
        raw_path = parsed.path
        # Percent-escapes are decoded by the usual path; None there would not be counted, so mark it.
        target = None if b"%" in raw_path else _target(svc, raw_path.decode("ascii"), parsed.query or b"")
        if target is None:
            return svc.let_through(None)
        kind, etag = target[0], target[5]
        route = _MEDIA[kind][1]
        accept = if_none_match = None
        for name, value in headers:
            if name == b"accept-encoding":
                accept = value.decode("latin-1")
            elif name == b"if-none-match":
                if_none_match = value.decode("latin-1")
        # Under overload most requests are refused: that answer comes first and costs least (a
        # conditional request goes on: it may be a 304, which needs no build).
        if if_none_match is None and 2 * svc.pressure() >= svc.capacity:
            refusal = svc.refusal(etag)  # None for a cached chunk or one being built
            if refusal is not None:
                self._metrics.overloaded.inc()
                self._metrics.child(self._metrics.shed_early_total, route).inc()
                return _reply_503(refusal.message, max(1, math.ceil(refusal.retry_after)))
        if not self._replies:  # refusals only: everything else goes on to the app, counted
            return svc.let_through(etag)
        self.replies += 1
        encoding = negotiate_encoding(accept)
        tag = variant_etag(etag, encoding)
        if etag_matches(if_none_match, tag):
            return self._done(route, start, (304, _variant_lines(tag, encoding), b""))
        body = svc.cached(kind, etag)
        if body is not None:
            data = body.data if encoding == "identity" else svc.cache.get_variant(etag, encoding)
            if data is not None:
                return self._done(route, start, self._ok(kind, tag, encoding, data))
            return svc.loop.create_task(self._encode(svc, kind, tag, encoding, body, start))
        _, seed, coord, opts, padding, _ = target
        try:
            # Queued (or joined) now, not when a task first runs: the pool counts it at once.
            building = (
                svc.start_mesh(seed, coord, opts, etag)
                if kind == "mesh"
                else svc.start_voxels(seed, coord, padding, etag)
            )
        except ServiceUnavailable as exc:
            return self._reply_failure(route, start, exc)
        started: list[bool] = []
        task = svc.loop.create_task(self._build(svc, building, started, target, tag, encoding, start))
        if building is not None:
            task.add_done_callback(functools.partial(_abandon_unstarted, svc, building, started))
        return task

    def _ok(self, kind: str, tag: str, encoding: Encoding, data: bytes) -> Reply:
        m = self._metrics
        m.fast_responses.inc()
        m.child(m.bytes_served, encoding).inc(len(data))
        head = b"%scontent-length: %d\r\ncontent-type: %s\r\n" % (
            _variant_lines(tag, encoding),
            len(data),
            _MEDIA[kind][0],
        )
        return 200, head, data

    def _done(self, route: str, start: float, reply: Reply) -> Reply:
        m = self._metrics
        m.child(m.request_seconds, "GET", route, _STATUS[reply[0]]).observe(time.perf_counter() - start)
        return reply

    async def _encode(
        self, svc: ChunkService, kind: str, tag: str, encoding: Encoding, body: Body, start: float
    ) -> Reply:
        data = await svc.encoded(body, encoding)
        return self._done(_MEDIA[kind][1], start, self._ok(kind, tag, encoding, data))

    def _reply_failure(self, route: str, start: float, exc: Exception) -> Reply:
        return self._done(route, start, _as_reply(_failure_response(exc, self._metrics)))

    async def _build(
        self,
        svc: ChunkService,
        building: Building | None,
        started: list[bool],
        target: _Target,
        tag: str,
        encoding: Encoding,
        start: float,
    ) -> Reply:
        started.append(True)
        kind, seed, coord, opts, padding, _ = target
        route = _MEDIA[kind][1]
        try:
            if building is not None:
                body = await svc.finish(building)
            else:  # a shared cache: looked up there first, by the usual path
                body = await (svc.mesh(seed, coord, opts) if kind == "mesh" else svc.voxels(seed, coord, padding))
        except (ServiceUnavailable, WorldgenError, BuildFailed) as exc:
            return self._reply_failure(route, start, exc)
        data = await svc.encoded(body, encoding)
        return self._done(route, start, self._ok(kind, tag, encoding, data))


def _abandon_unstarted(svc: ChunkService, building: Building, started: list[bool], _: object) -> None:
    """A task cancelled before its first step never reached ChunkService.finish: release its build."""
    if not started:
        svc.abandon(building)


_STATUS = {status: str(status) for status in (200, 304, 422, 500, 503)}


@functools.lru_cache(maxsize=8192)
def _variant_lines(tag: str, encoding: Encoding) -> bytes:
    return _lines(_variant_headers(tag, encoding))


def _variant_headers(tag: str, encoding: Encoding) -> list[tuple[bytes, bytes]]:
    """The headers of every answer for a variant (200 and 304), in the routes' order."""
    headers = [(b"etag", tag.encode()), (b"cache-control", _IMMUTABLE), (b"vary", b"Accept-Encoding")]
    if encoding != "identity":
        headers.append((b"content-encoding", _CONTENT_ENCODING[encoding]))
    return headers


class ChunkFastPath:
    def __init__(self, app: ASGIApp, service: Callable[[], ChunkService | None], metrics: Metrics) -> None:
        self.app = app
        self._service = service
        self._metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] == "GET" and scope["path"].startswith("/v1/worlds/"):
            service = self._service()
            mark = scope.get(ADMITTED_KEY)
            if service is not None and mark:
                service.arrived(mark)
            if service is not None and await self._serve(service, scope, receive, send):
                return
        await self.app(scope, receive, send)

    async def _serve(self, service: ChunkService, scope: Scope, receive: Receive, send: Send) -> bool:
        target = _target(service, scope["path"], scope["query_string"])
        if target is None:
            return False
        kind, seed, coord, opts, padding, etag = target
        media_type, route = _MEDIA[kind]
        accept = if_none_match = None
        for name, value in scope["headers"]:
            if name == b"accept-encoding":
                accept = value.decode("latin-1")
            elif name == b"if-none-match":
                if_none_match = value.decode("latin-1")
        encoding = negotiate_encoding(accept)
        tag = variant_etag(etag, encoding)
        headers = _variant_headers(tag, encoding)
        scope["route_template"] = route
        if etag_matches(if_none_match, tag):
            await send({"type": "http.response.start", "status": 304, "headers": headers})
            await send({"type": "http.response.body", "body": b""})
            return True
        try:
            body = await (service.mesh(seed, coord, opts) if kind == "mesh" else service.voxels(seed, coord, padding))
        except (ServiceUnavailable, WorldgenError, BuildFailed) as exc:
            await _failure_response(exc, self._metrics)(scope, receive, send)
            return True
        data = await service.encoded(body, encoding)
        self._metrics.fast_responses.inc()
        self._metrics.child(self._metrics.bytes_served, encoding).inc(len(data))
        headers.append((b"content-length", b"%d" % len(data)))
        headers.append((b"content-type", media_type))
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": data})
        return True
