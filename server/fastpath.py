"""A small ASGI fast path that serves well-formed chunk requests without FastAPI's routing and
dependency solving (a cached hit costs ~35 us instead of ~220 us in-process; a cold build saves the
same ~0.2 ms of event-loop time, which on 2 cores is taken from the pool workers).

It answers only when everything is unambiguous: ``GET /v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh``
or ``.../voxels`` with a valid seed, plain integer coordinates inside the world, and only the
documented query parameters, each given once with an accepted value. It then does what the routes
do through the same ChunkService (cache, single-flight, pool, compressed variants) and answers 503
the same way. Anything else (a malformed or unusual request, an unexpected library error) falls
through to the FastAPI routes; a test pins that both give the same headers and bytes.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable
from urllib.parse import parse_qsl

import httptools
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
from .service import ChunkService, MeshOptions, variant_etag

__all__ = ["ChunkFastPath", "early_shedder"]

_INT = re.compile(r"-?[0-9]{1,7}")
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


def _query(raw: bytes, allowed: dict[str, tuple[str, ...]]) -> dict[str, str] | None:
    if not raw:
        return {}
    try:
        pairs = parse_qsl(raw.decode("latin-1"), keep_blank_values=True, strict_parsing=True)
    except ValueError:
        return None
    out: dict[str, str] = {}
    for key, value in pairs:
        if key in out or value not in allowed.get(key, ()):
            return None
        out[key] = value
    return out


_Target = tuple[str, int, ChunkCoord, MeshOptions, int, str]


def _target(service: ChunkService, path: str, query: bytes) -> _Target | None:
    """(kind, seed, coord, mesh options, padding, etag) of a well-formed chunk request, else None."""
    parts = path.split("/")
    # ["", "v1", "worlds", seed, "chunks", cx, cy, cz, kind]
    if len(parts) != 9 or parts[4] != "chunks":
        return None
    kind = parts[8]
    if kind not in ("mesh", "voxels"):
        return None
    seed = _seed(parts[3])
    if seed is None or not all(_INT.fullmatch(p) for p in parts[5:8]):
        return None
    cx, cy, cz = int(parts[5]), int(parts[6]), int(parts[7])
    if not (_X[0] <= cx <= _X[1] and _Y[0] <= cy <= _Y[1] and _Z[0] <= cz <= _Z[1]):
        return None  # the routes answer 422 naming the coordinate
    coord = ChunkCoord(cx, cy, cz)
    padding = 1
    opts = MeshOptions()
    if kind == "mesh":
        q = _query(query, _MESH_VALUES)
        if q is None:
            return None
        opts = MeshOptions(
            layout="standard" if q.get("layout") == "standard" else "compact",
            ao=3 if q.get("ao") == "3" else 4,
            mesher="greedy" if q.get("mesher") == "greedy" else "culled",
        )
        etag = service.mesh_etag(seed, coord, opts)
    else:
        q = _query(query, _VOXEL_VALUES)
        if q is None:
            return None
        padding = 0 if q.get("padding") == "0" else 1
        etag = service.voxels_etag(seed, coord, padding)
    return kind, seed, coord, opts, padding, etag


def early_shedder(
    service: Callable[[], ChunkService | None], metrics: Metrics
) -> Callable[[bytes, bytes], bytes | int | None]:
    """A hook for the HTTP protocol (:class:`server.limits.HttpLimits`): the whole 503 response for a
    chunk request the full queue would refuse; for one let through, its mark for the scope; or
    ``None`` (not a chunk request: handled as usual, not counted).

    Under overload most requests are refused; through the ASGI stack each refusal cost ~100 us of
    the event loop (a task, eight middleware layers, a JSON response), so at 4x the sustainable rate
    the loop spent its core on 503s and fed the pool too late to keep it busy (benchmarks/LOAD.md).
    Here a refusal is a parse, a cache membership test and one write. The cheap test comes first:
    while the pool is less than half full a request is only counted, not parsed."""
    found: list[ChunkService] = []  # the service, once the lifespan has made it (app.state is slow)

    def shed(method: bytes, url: bytes) -> bytes | int | None:
        svc = found[0] if found else service()
        if svc is not None and not found:
            found.append(svc)
        if svc is None or method != b"GET" or not url.startswith(b"/v1/worlds/"):
            return None
        if 2 * svc.pressure() < svc.capacity:
            return svc.let_through(None)
        parsed = httptools.parse_url(url)
        raw_path = parsed.path
        # Percent-escapes are decoded by the usual path; None there would not be counted, so mark it.
        target = None if b"%" in raw_path else _target(svc, raw_path.decode("ascii"), parsed.query or b"")
        if target is None:
            return svc.let_through(None)
        refusal = svc.refusal(target[5])
        if refusal is None:
            return svc.let_through(target[5])
        metrics.overloaded.inc()
        metrics.child(metrics.shed_early_total, _MEDIA[target[0]][1]).inc()
        return _response_503(refusal.message, max(1, math.ceil(refusal.retry_after)))

    return shed


@functools.lru_cache(maxsize=64)
def _response_503(message: str, retry_after: int) -> bytes:
    """:func:`server.errors.unavailable_response` as the bytes of a whole HTTP/1.1 response (the
    messages and whole-second Retry-After values are few, so each is built once)."""
    app = unavailable_response(Overloaded(message, retry_after))
    head = b"".join(b"%s: %s\r\n" % (name, value) for name, value in app.raw_headers)
    return b"HTTP/1.1 503 Service Unavailable\r\n" + head + b"\r\n" + app.body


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
        headers = [
            (b"etag", tag.encode()),
            (b"cache-control", _IMMUTABLE),
            (b"vary", b"Accept-Encoding"),
        ]
        if encoding != "identity":
            headers.append((b"content-encoding", _CONTENT_ENCODING[encoding]))
        scope["route_template"] = route
        if etag_matches(if_none_match, tag):
            await send({"type": "http.response.start", "status": 304, "headers": headers})
            await send({"type": "http.response.body", "body": b""})
            return True
        try:
            body = await (service.mesh(seed, coord, opts) if kind == "mesh" else service.voxels(seed, coord, padding))
        except ServiceUnavailable as exc:
            if isinstance(exc, Overloaded):
                self._metrics.overloaded.inc()
            await unavailable_response(exc)(scope, receive, send)
            return True
        except WorldgenError as exc:  # answered here: falling through would build the chunk again
            await worldgen_error_response(exc)(scope, receive, send)
            return True
        except BuildFailed as exc:
            await build_failed_response(exc)(scope, receive, send)
            return True
        data = await service.encoded(body, encoding)
        self._metrics.fast_responses.inc()
        self._metrics.child(self._metrics.bytes_served, encoding).inc(len(data))
        headers.append((b"content-length", b"%d" % len(data)))
        headers.append((b"content-type", media_type))
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": data})
        return True
