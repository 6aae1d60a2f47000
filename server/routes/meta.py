"""Everything that is not a chunk payload: registry, info, columns, map, health, metrics."""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from starlette.responses import JSONResponse, Response

from server.chunks.reply import body_response, etag_matches, not_modified
from server.errors import ErrorBody
from server.routes.deps import Chunks, Seed, SettingsDep
from worldgen.blocks import BLOCKS
from worldgen.coords import (
    CHUNK_SIZE,
    CHUNK_X_RANGE,
    CHUNK_Y_RANGE,
    CHUNK_Z_RANGE,
    PADDED_SIZE,
    VOXEL_XZ_LIMIT,
    VOXEL_Y_RANGE,
    check_column,
)
from worldgen.errors import OptionError
from worldgen.options import AO_LEVELS, LAYOUTS, MESHERS, PADDINGS
from worldgen.preview import check_map_region
from worldgen.seeds import MAX_SEED_TEXT
from worldgen.version import GENERATOR_VERSION
from worldgen.wire import FORMAT_VERSION

__all__ = ["blocks_json", "router"]

router = APIRouter()

_X = Annotated[int, Path(ge=-VOXEL_XZ_LIMIT, le=VOXEL_XZ_LIMIT - 1, description="World voxel x")]
_Z = Annotated[int, Path(ge=-VOXEL_XZ_LIMIT, le=VOXEL_XZ_LIMIT - 1, description="World voxel z")]
_ERRORS: dict[int | str, dict[str, Any]] = {
    422: {"model": ErrorBody, "description": "Invalid parameter (`field` names it)"},
    503: {"model": ErrorBody, "description": "Overloaded or timed out; see Retry-After"},
}
_SHORT_CACHE = "public, max-age=3600"


def blocks_json() -> bytes:
    return json.dumps(
        [
            {"id": b.id, "name": b.name, "color": list(b.color), "render_class": b.render_class.name.lower()}
            for b in BLOCKS
        ],
        separators=(",", ":"),
    ).encode()


@router.get("/v1/blocks", tags=["meta"], summary="The block registry (ids, names, colours, render classes)")
async def get_blocks(request: Request) -> Response:
    data: bytes = request.app.state.blocks_json
    etag = '"' + hashlib.blake2b(data, digest_size=12).hexdigest() + '"'
    headers = {"ETag": etag, "Cache-Control": _SHORT_CACHE}
    if etag_matches(request.headers.get("if-none-match"), etag):
        return Response(status_code=304, headers=headers)
    return Response(data, media_type="application/json", headers=headers)


@router.get("/v1/info", tags=["meta"], summary="Versions, chunk geometry, limits and coordinate ranges")
async def get_info(request: Request, settings: SettingsDep) -> dict[str, Any]:
    from importlib.metadata import PackageNotFoundError, version

    try:
        package = version("voxel-worldgen")
    except PackageNotFoundError:
        package = "unknown"
    return {
        "versions": {
            "api": 1,
            "package": package,
            "generator": GENERATOR_VERSION,
            "wire_format": FORMAT_VERSION,
        },
        "chunk_size": CHUNK_SIZE,
        "padded_size": PADDED_SIZE,
        "coordinates": {
            "chunk_x": list(CHUNK_X_RANGE),
            "chunk_y": list(CHUNK_Y_RANGE),
            "chunk_z": list(CHUNK_Z_RANGE),
            "voxel_xz": [-VOXEL_XZ_LIMIT, VOXEL_XZ_LIMIT - 1],
            "voxel_y": list(VOXEL_Y_RANGE),
        },
        "seeds": {"max_text_length": MAX_SEED_TEXT, "int_range": [-(2**63), 2**63 - 1]},
        "options": {
            "layout": list(LAYOUTS),
            "ao": list(AO_LEVELS),
            "mesher": list(MESHERS),
            "padding": list(PADDINGS),
        },
        "limits": {
            "max_radius": settings.max_radius,
            "max_map_size": settings.max_map_size,
            "max_map_scale": settings.max_map_scale,
            "queue_limit": settings.queue_limit,
            "job_timeout_seconds": settings.job_timeout,
            "workers": settings.workers,
            "cache_bytes": settings.cache_bytes,
            # streams, WebSockets and connections (docs/reliability.md has them all in one table)
            "stream_max_chunks": settings.stream_max_chunks,
            "stream_max_coords": settings.stream_max_coords,
            "stream_max_body_bytes": settings.stream_max_body_bytes,
            "max_streams_per_client": settings.max_streams_per_client,
            "max_ws_per_client": settings.max_ws_per_client,
            "ws_max_message_bytes": settings.ws_max_message_bytes,
            "ws_max_window": settings.ws_max_window,
            "ws_idle_timeout_seconds": settings.ws_idle_timeout,
            "send_timeout_seconds": settings.stream_send_timeout,
            "request_read_timeout_seconds": settings.request_read_timeout,
            "keep_alive_timeout_seconds": settings.keep_alive_timeout,
            "max_header_bytes": settings.max_header_bytes,
            "max_headers": settings.max_headers,
        },
    }


@router.get(
    "/v1/worlds/{seed}/columns/{x}/{z}",
    tags=["worlds"],
    summary="One column: biome, surface height, climate",
    responses={200: {"content": {"application/json": {}}}, **_ERRORS},
)
async def get_column(request: Request, chunks: Chunks, seed: Seed, x: _X, z: _Z) -> Response:
    x, z = check_column(x, z)
    cached = not_modified(request, chunks.column_etag(seed, x, z))
    if cached is not None:
        return cached
    body = await chunks.column(seed, x, z)
    return await body_response(request, chunks, request.app.state.metrics, body, "application/json")


@router.get(
    "/v1/worlds/{seed}/map.png",
    tags=["worlds"],
    summary="A preview map (PNG) of the area starting at voxel column (x0, z0)",
    response_class=Response,
    responses={
        200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}},
        304: {"description": "Not modified"},
        **_ERRORS,
    },
)
async def get_map(
    request: Request,
    chunks: Chunks,
    settings: SettingsDep,
    seed: Seed,
    x0: Annotated[int, Query(ge=-VOXEL_XZ_LIMIT, le=VOXEL_XZ_LIMIT - 1, description="West edge")] = 0,
    z0: Annotated[int, Query(ge=-VOXEL_XZ_LIMIT, le=VOXEL_XZ_LIMIT - 1, description="North edge")] = 0,
    width: Annotated[int, Query(ge=1, description="Pixels (<= max_map_size)")] = 128,
    height: Annotated[int, Query(ge=1, description="Pixels (<= max_map_size)")] = 128,
    scale: Annotated[int, Query(ge=1, description="Voxels per pixel (<= max_map_scale)")] = 1,
) -> Response:
    if width > settings.max_map_size:
        raise OptionError("width", f"{width} is above the limit {settings.max_map_size}")
    if height > settings.max_map_size:
        raise OptionError("height", f"{height} is above the limit {settings.max_map_size}")
    if scale > settings.max_map_scale:
        raise OptionError("scale", f"{scale} is above the limit {settings.max_map_scale}")
    check_map_region(x0, z0, width, height, scale)  # the library's own rule, before any pool job
    cached = not_modified(request, chunks.map_etag(seed, x0, z0, width, height, scale))
    if cached is not None:
        return cached
    body = await chunks.map_png(seed, x0, z0, width, height, scale)
    return await body_response(request, chunks, request.app.state.metrics, body, "image/png")


@router.get("/healthz", tags=["health"], summary="Alive")
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


@router.get(
    "/readyz",
    tags=["health"],
    summary="Ready once every pool worker has compiled its kernels",
    responses={503: {"description": "Still warming up"}},
)
async def readyz(chunks: Chunks) -> JSONResponse:
    ready = chunks.ready
    body = {"ready": ready, "workers": chunks.workers}
    return JSONResponse(body, status_code=200 if ready else 503)


@router.get("/metrics", tags=["health"], summary="Prometheus metrics", response_class=Response)
async def metrics(request: Request) -> Response:
    data = generate_latest(request.app.state.metrics.registry)
    return Response(data, media_type=CONTENT_TYPE_LATEST)
