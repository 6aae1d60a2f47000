"""Annotated dependency aliases shared by the routes (HTTP and WebSocket).

``get_chunks`` and ``get_settings`` take a :class:`starlette.requests.HTTPConnection`, the common base
of ``Request`` and ``WebSocket``, so the same aliases work in WebSocket endpoints.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path
from starlette.requests import HTTPConnection

from worldgen.coords import CHUNK_X_RANGE, CHUNK_Y_RANGE, CHUNK_Z_RANGE, ChunkCoord, check_chunk_coord
from worldgen.seeds import MAX_SEED_TEXT, seed_to_int

from .service import ChunkService
from .settings import Settings

__all__ = ["Chunks", "Coord", "Seed", "SettingsDep", "get_chunks", "get_coord", "get_seed", "get_settings"]

SEED_DESCRIPTION = (
    f"World seed: a text of 1..{MAX_SEED_TEXT} characters. A decimal integer in the signed 64-bit range "
    "means that integer; any other text is hashed to 64 bits (see worldgen.seeds)."
)


async def get_chunks(conn: HTTPConnection) -> ChunkService:
    service: ChunkService = conn.app.state.chunks
    return service


async def get_settings(conn: HTTPConnection) -> Settings:
    settings: Settings = conn.app.state.settings
    return settings


async def get_seed(
    seed: Annotated[str, Path(min_length=1, max_length=MAX_SEED_TEXT, description=SEED_DESCRIPTION)],
) -> int:
    return seed_to_int(seed)


async def get_coord(
    cx: Annotated[int, Path(ge=CHUNK_X_RANGE[0], le=CHUNK_X_RANGE[1], description="Chunk x (east)")],
    cy: Annotated[int, Path(ge=CHUNK_Y_RANGE[0], le=CHUNK_Y_RANGE[1], description="Chunk y (up)")],
    cz: Annotated[int, Path(ge=CHUNK_Z_RANGE[0], le=CHUNK_Z_RANGE[1], description="Chunk z (south)")],
) -> ChunkCoord:
    return check_chunk_coord(cx, cy, cz)


Chunks = Annotated[ChunkService, Depends(get_chunks)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
Seed = Annotated[int, Depends(get_seed)]
Coord = Annotated[ChunkCoord, Depends(get_coord)]
