"""A chunk GET parsed once: the raw path and query of ``/v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}/mesh``
(or ``/voxels``) become a typed :class:`ChunkRequest`, or a :class:`~worldgen.errors.WorldgenError`
naming the first field that is wrong (the service answers it 422).

Each chunk has one URL: coordinates are plain decimal integers (``0``, ``-12``; not ``+1``, ``01``,
``1.0``, ``1_000``), the seed is percent-encoded UTF-8 (invalid UTF-8 is refused, not replaced), and
each documented query parameter may be given once with one of its accepted values
(:mod:`worldgen.options`). Other query parameters are ignored.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import Literal
from urllib.parse import unquote_to_bytes

from worldgen.coords import ChunkCoord, check_chunk_coord
from worldgen.errors import CoordinateError, OptionError, SeedError
from worldgen.options import DEFAULT_PADDING, MeshOptions, WireFormat, parse_format, parse_padding
from worldgen.seeds import MAX_SEED_TEXT, seed_to_int

__all__ = [
    "MESH_MEDIA_TYPE",
    "MESH_ROUTE",
    "VOXELS_MEDIA_TYPE",
    "VOXELS_ROUTE",
    "ChunkRequest",
    "Kind",
    "match_chunk_path",
    "parse_chunk_request",
    "parse_plain_integer",
    "parse_seed_segment",
]

Kind = Literal["mesh", "voxels"]

MESH_MEDIA_TYPE = "application/vnd.voxel-worldgen.mesh.v1"
VOXELS_MEDIA_TYPE = "application/vnd.voxel-worldgen.voxels.v1"
CHUNK_PREFIX = "/v1/worlds/{seed}/chunks/{cx}/{cy}/{cz}"
MESH_ROUTE = CHUNK_PREFIX + "/mesh"
VOXELS_ROUTE = CHUNK_PREFIX + "/voxels"

_PATH = re.compile(rb"/v1/worlds/([^/]+)/chunks/([^/]+)/([^/]+)/([^/]+)/(mesh|voxels)")
_INTEGER = re.compile(rb"0|-?[1-9][0-9]{0,39}")  # longer: not an integer of any range
_AXES = ("cx", "cy", "cz")
_MESH_PARAMS = ("layout", "ao", "mesher", "format")
_VOXEL_PARAMS = ("padding", "format")


@dataclass(frozen=True, slots=True)
class ChunkRequest:
    """What a chunk GET asks for; ``options`` matter for meshes, ``padding`` for voxels, ``format``
    (the wire format version) for both (a mesh's is ``options.format``)."""

    kind: Kind
    seed: int
    coord: ChunkCoord
    options: MeshOptions
    padding: int
    format: WireFormat

    @property
    def route(self) -> str:
        return MESH_ROUTE if self.kind == "mesh" else VOXELS_ROUTE

    @property
    def media_type(self) -> str:
        return MESH_MEDIA_TYPE if self.kind == "mesh" else VOXELS_MEDIA_TYPE


def match_chunk_path(raw_path: bytes) -> re.Match[bytes] | None:
    """The path's match if it has the shape of a chunk URL (its parts may still be invalid)."""
    return _PATH.fullmatch(raw_path)


def parse_chunk_request(match: re.Match[bytes], query: bytes) -> ChunkRequest:
    """The request of a path matched by :func:`match_chunk_path` and its raw query string."""
    seed_text, x, y, z, kind_bytes = match.groups()
    seed = parse_seed_segment(seed_text)
    coord = check_chunk_coord(*(parse_plain_integer(axis, value) for axis, value in zip(_AXES, (x, y, z), strict=True)))
    kind: Kind = "mesh" if kind_bytes == b"mesh" else "voxels"
    options, padding, fmt = _query(query, kind)
    return ChunkRequest(kind, seed, coord, options, padding, fmt)


@functools.lru_cache(maxsize=4096)
def parse_seed_segment(raw: bytes) -> int:
    """A raw (percent-encoded) seed path segment as the world's seed; the other routes use it too."""
    try:
        text = unquote_to_bytes(raw).decode("utf-8")
    except UnicodeDecodeError:
        raise SeedError("seed", "must be percent-encoded UTF-8") from None
    if not 1 <= len(text) <= MAX_SEED_TEXT:
        raise SeedError("seed", f"a text seed must have 1..{MAX_SEED_TEXT} characters, got {len(text)}")
    return seed_to_int(text)


def parse_plain_integer(axis: str, raw: bytes) -> int:
    """A raw path segment that must be a plain decimal integer (CoordinateError naming ``axis``)."""
    if _INTEGER.fullmatch(raw) is None:
        shown = raw[:24].decode("latin-1")
        raise CoordinateError(axis, f"must be a plain decimal integer, got {shown!r}")
    return int(raw)


@functools.lru_cache(maxsize=256)
def _query(raw: bytes, kind: Kind) -> tuple[MeshOptions, int, WireFormat]:
    """The mesh options, padding and format of a query string (memoised: the valid ones are few)."""
    names = _MESH_PARAMS if kind == "mesh" else _VOXEL_PARAMS
    given: dict[str, str] = {}
    # Raw, not percent-decoded: "padding=%31" or "pad%64ing=1" would be other spellings of one URL.
    for pair in raw.decode("latin-1").split("&") if raw else ():
        key, _, value = pair.partition("=")
        if key not in names:
            continue
        if key in given:
            raise OptionError(key, "given more than once")
        given[key] = value
    if kind == "voxels":
        return _DEFAULT_OPTIONS, parse_padding(given.get("padding")), parse_format(given.get("format"))
    options = MeshOptions.parse(given.get("layout"), given.get("ao"), given.get("mesher"), given.get("format"))
    return options, DEFAULT_PADDING, options.format


_DEFAULT_OPTIONS = MeshOptions()
