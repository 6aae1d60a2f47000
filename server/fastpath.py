"""A small ASGI fast path that serves *cache hits* of chunk payloads without FastAPI's routing and
dependency solving (about 3x less work per request; a hit is the common case behind a viewer).

It answers only when everything is unambiguous: ``GET /v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh``
or ``.../voxels`` with plain integer coordinates, only the documented query parameters each given
once with an accepted value, and the body (and the negotiated content-coding variant) already in the
cache. Anything else (a miss, a malformed or unusual request, a variant not yet compressed) falls
through to the FastAPI routes, which produce the same headers and bytes; a test pins the equality.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from urllib.parse import parse_qsl

from starlette.types import ASGIApp, Receive, Scope, Send

from worldgen.coords import ChunkCoord
from worldgen.errors import WorldgenError
from worldgen.seeds import MAX_SEED_TEXT, seed_to_int

from .cache import ResponseCache
from .http import IMMUTABLE, etag_matches, negotiate_encoding
from .metrics import Metrics
from .routes.chunks import MESH_MEDIA_TYPE, MESH_ROUTE, VOXELS_MEDIA_TYPE, VOXELS_ROUTE
from .service import ChunkService, MeshOptions, variant_etag

__all__ = ["ChunkFastPath"]

_INT = re.compile(r"-?[0-9]{1,7}")
_MESH_VALUES: dict[str, tuple[str, ...]] = {
    "layout": ("compact", "standard"),
    "ao": ("4", "3"),
    "mesher": ("culled", "greedy"),
}
_VOXEL_VALUES: dict[str, tuple[str, ...]] = {"padding": ("0", "1")}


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


class ChunkFastPath:
    def __init__(self, app: ASGIApp, service: Callable[[], ChunkService | None], metrics: Metrics) -> None:
        self.app = app
        self._service = service
        self._metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] == "GET" and scope["path"].startswith("/v1/worlds/"):
            service = self._service()
            if service is not None and await self._serve(service, scope, send):
                return
        await self.app(scope, receive, send)

    async def _serve(self, service: ChunkService, scope: Scope, send: Send) -> bool:
        parts = scope["path"].split("/")
        # ["", "v1", "worlds", seed, "chunks", cx, cy, cz, kind]
        if len(parts) != 9 or parts[4] != "chunks":
            return False
        kind = parts[8]
        if kind not in ("mesh", "voxels"):
            return False
        seed = _seed(parts[3])
        if seed is None or not all(_INT.fullmatch(p) for p in parts[5:8]):
            return False
        coord = ChunkCoord(int(parts[5]), int(parts[6]), int(parts[7]))
        if kind == "mesh":
            q = _query(scope["query_string"], _MESH_VALUES)
            if q is None:
                return False
            opts = MeshOptions(
                layout="standard" if q.get("layout") == "standard" else "compact",
                ao=3 if q.get("ao") == "3" else 4,
                mesher="greedy" if q.get("mesher") == "greedy" else "culled",
            )
            etag = service.mesh_etag(seed, coord, opts)
            media_type, route = MESH_MEDIA_TYPE, MESH_ROUTE
        else:
            q = _query(scope["query_string"], _VOXEL_VALUES)
            if q is None:
                return False
            etag = service.voxels_etag(seed, coord, 0 if q.get("padding") == "0" else 1)
            media_type, route = VOXELS_MEDIA_TYPE, VOXELS_ROUTE
        cache: ResponseCache = service.cache
        body = cache.get(etag)
        if body is None:
            return False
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
            (b"cache-control", IMMUTABLE.encode()),
            (b"vary", b"Accept-Encoding"),
        ]
        if encoding != "identity":
            headers.append((b"content-encoding", encoding.encode()))
        scope["route_template"] = route
        if etag_matches(if_none_match, tag):
            await send({"type": "http.response.start", "status": 304, "headers": headers})
            await send({"type": "http.response.body", "body": b""})
            return True
        data = body.data if encoding == "identity" else cache.get_variant(etag, encoding)
        if data is None:
            return False
        self._metrics.cache_hits.labels(kind).inc()
        self._metrics.fast_hits.inc()
        self._metrics.bytes_served.labels(encoding).inc(len(data))
        headers.append((b"content-length", str(len(data)).encode()))
        headers.append((b"content-type", media_type.encode()))
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": data})
        return True
