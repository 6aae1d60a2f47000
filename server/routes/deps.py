"""Annotated dependency aliases shared by the routes (HTTP and WebSocket).

``get_chunks`` and ``get_settings`` take a :class:`starlette.requests.HTTPConnection`, the common base
of ``Request`` and ``WebSocket``, so the same aliases work in WebSocket endpoints.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path
from starlette.requests import HTTPConnection

from server.core.service import ChunkService
from server.settings import Settings
from worldgen.seeds import MAX_SEED_TEXT, seed_to_int

__all__ = ["SEED_DESCRIPTION", "Chunks", "Seed", "SettingsDep", "get_chunks", "get_seed", "get_settings"]

SEED_DESCRIPTION = (
    f"World seed: a text of 1..{MAX_SEED_TEXT} characters (percent-encoded UTF-8). A decimal integer in "
    "the signed 64-bit range means that integer; any other text is hashed to 64 bits (see worldgen.seeds)."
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


Chunks = Annotated[ChunkService, Depends(get_chunks)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
Seed = Annotated[int, Depends(get_seed)]
