"""Annotated dependency aliases shared by the routes (HTTP and WebSocket).

``get_chunks`` and ``get_settings`` take a :class:`starlette.requests.HTTPConnection`, the common base
of ``Request`` and ``WebSocket``, so the same aliases work in WebSocket endpoints.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Coroutine
from typing import Annotated, Any

from fastapi import Depends, Path
from pydantic import BeforeValidator
from pydantic_core import PydanticCustomError
from starlette.requests import HTTPConnection

from server.chunks.request import parse_plain_integer, parse_seed_segment
from server.core.service import ChunkService
from server.settings import Settings
from worldgen.seeds import MAX_SEED_TEXT, seed_to_int

__all__ = [
    "SEED_DESCRIPTION",
    "Chunks",
    "PlainInt",
    "Seed",
    "SettingsDep",
    "get_chunks",
    "get_seed",
    "get_settings",
    "plain_path_integers",
]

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


def _raw_segments(conn: HTTPConnection) -> list[bytes] | None:
    """The path's segments as the client sent them (Starlette's ``path`` is decoded, invalid UTF-8
    replaced by U+FFFD), or None if the server gave no raw path."""
    raw: bytes | None = conn.scope.get("raw_path")
    return raw.split(b"/") if raw else None


async def get_seed(
    conn: HTTPConnection,
    seed: Annotated[str, Path(min_length=1, max_length=MAX_SEED_TEXT, description=SEED_DESCRIPTION)],
) -> int:
    """The seed of a ``/v1/worlds/{seed}/...`` path, from its raw segment: invalid UTF-8 is a 422
    ``seed`` (as in a chunk URL), not a U+FFFD that would make ``%ff`` and ``%fe`` one world."""
    segments = _raw_segments(conn)
    if segments is None or len(segments) < 4 or segments[1:3] != [b"v1", b"worlds"]:
        return seed_to_int(seed)
    return parse_seed_segment(segments[3])


def plain_path_integers(template: str, *names: str) -> Callable[[HTTPConnection], Coroutine[Any, Any, None]]:
    """A dependency refusing (422 naming the parameter) any of ``names`` in the raw path of a route
    with path ``template`` that is not a plain decimal integer (``0``, ``-12``; not ``+1``, ``01``,
    ``-0``, ``1.0``, ``1_000``, ``%31``): one URL per resource, as for chunk URLs."""
    parts = template.split("/")
    positions = [(name, parts.index("{" + name + "}")) for name in names]

    async def check(conn: HTTPConnection) -> None:
        segments = _raw_segments(conn)
        if segments is None or len(segments) != len(parts):
            return
        for name, i in positions:
            parse_plain_integer(name, segments[i])

    return check


_PLAIN = re.compile(r"0|-?[1-9][0-9]{0,39}")


def _plain(value: object) -> object:
    if isinstance(value, str) and _PLAIN.fullmatch(value) is None:
        raise PydanticCustomError(
            "plain_integer", "must be a plain decimal integer, got {value!r}", {"value": value[:24]}
        )
    return value


# A query integer in its one spelling: pydantic alone would take "1.0", "1_000", "+1", " 1", "01".
PlainInt = BeforeValidator(_plain)


Chunks = Annotated[ChunkService, Depends(get_chunks)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
Seed = Annotated[int, Depends(get_seed)]
