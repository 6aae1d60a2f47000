"""Chunk payloads: the encoded mesh and the encoded block ids of one chunk."""

from __future__ import annotations

from enum import IntEnum
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from starlette.responses import Response

from ..deps import Chunks, Coord, Seed
from ..errors import ErrorBody
from ..http import body_response, not_modified
from ..service import MeshOptions

__all__ = ["MESH_MEDIA_TYPE", "MESH_ROUTE", "VOXELS_MEDIA_TYPE", "VOXELS_ROUTE", "router"]

MESH_MEDIA_TYPE = "application/vnd.voxel-worldgen.mesh.v1"
VOXELS_MEDIA_TYPE = "application/vnd.voxel-worldgen.voxels.v1"

PREFIX = "/v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}"
MESH_ROUTE = PREFIX + "/mesh"
VOXELS_ROUTE = PREFIX + "/voxels"

router = APIRouter(prefix=PREFIX, tags=["chunks"])


class AoMode(IntEnum):
    """Ambient occlusion levels: 4 (classic 0fps) or 3 (the seed devlog's variant)."""

    CLASSIC = 4
    THREE = 3


class Padding(IntEnum):
    NONE = 0
    APRON = 1


Layout = Annotated[Literal["compact", "standard"], Query(description="Vertex layout")]
Ao = Annotated[AoMode, Query(description="Ambient occlusion levels: 4 (classic) or 3")]
Mesher = Annotated[Literal["culled", "greedy"], Query(description="Face culling or greedy merging")]
PaddingQuery = Annotated[Padding, Query(description="0: the chunk, 1: with the 1-voxel apron (default)")]


def _binary(media_type: str, description: str) -> dict[int | str, dict[str, Any]]:
    return {
        200: {
            "description": description,
            "content": {media_type: {"schema": {"type": "string", "format": "binary"}}},
        },
        304: {"description": "Not modified: the client's If-None-Match matches"},
        422: {"model": ErrorBody, "description": "Invalid seed, coordinate or option (`field` names it)"},
        503: {"model": ErrorBody, "description": "Overloaded or timed out; see Retry-After"},
    }


@router.get(
    "/mesh",
    response_class=Response,
    summary="The encoded mesh of one chunk (wire format v1)",
    responses=_binary(MESH_MEDIA_TYPE, "The mesh, byte-identical to World(seed).chunk_mesh(cx, cy, cz, ...)"),
)
async def get_mesh(
    request: Request,
    chunks: Chunks,
    seed: Seed,
    coord: Coord,
    layout: Layout = "compact",
    ao: Ao = AoMode.CLASSIC,
    mesher: Mesher = "culled",
) -> Response:
    opts = MeshOptions(layout=layout, ao=4 if ao == AoMode.CLASSIC else 3, mesher=mesher)
    cached = not_modified(request, chunks.mesh_etag(seed, coord, opts))
    if cached is not None:
        return cached
    body = await chunks.mesh(seed, coord, opts)
    return await body_response(request, chunks, request.app.state.metrics, body, MESH_MEDIA_TYPE)


@router.get(
    "/voxels",
    response_class=Response,
    summary="The encoded block ids of one chunk",
    responses=_binary(VOXELS_MEDIA_TYPE, "Block ids, 32^3 (padding=0) or 34^3 with the apron (padding=1)"),
)
async def get_voxels(
    request: Request,
    chunks: Chunks,
    seed: Seed,
    coord: Coord,
    padding: PaddingQuery = Padding.APRON,
) -> Response:
    cached = not_modified(request, chunks.voxels_etag(seed, coord, int(padding)))
    if cached is not None:
        return cached
    body = await chunks.voxels(seed, coord, int(padding))
    return await body_response(request, chunks, request.app.state.metrics, body, VOXELS_MEDIA_TYPE)
