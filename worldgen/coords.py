"""Chunk geometry, coordinate spaces and the supported world range.

Axes: x east, y up, z south (right-handed, y up). A chunk is a cube of ``CHUNK_SIZE`` (32) voxels keyed
by integer chunk coordinates ``(cx, cy, cz)``; chunk ``c`` covers world voxels ``[32c, 32c + 32)`` on each
axis. Voxel arrays are numpy arrays indexed ``[x, y, z]`` (C order, so z varies fastest in memory).

A *padded* chunk has a 1-voxel apron on every side (34^3): element ``[i, j, k]`` is world voxel
``(32cx - 1 + i, 32cy - 1 + j, 32cz - 1 + k)``. The apron is computed from the world function itself,
so it equals the interior of the 26 neighbours exactly.

Supported range (inclusive on both ends):

=========  ==========================  ==============================
axis       chunk coordinate             world voxels
=========  ==========================  ==============================
x, z       -937,500 .. 937,499          -30,000,000 .. 29,999,999
y          -32 .. 31                    -1,024 .. 1,023
=========  ==========================  ==============================

The vertical range holds the deepest caves (down to y = -384), solid rock with ores below them, and
the highest peaks (the surface stays below y = 332; nothing solid above y = 375) and sky above.
"""

from __future__ import annotations

from typing import NamedTuple

from .errors import CoordinateError

__all__ = [
    "CHUNK_SIZE",
    "CHUNK_X_RANGE",
    "CHUNK_Y_RANGE",
    "CHUNK_Z_RANGE",
    "PADDED_SIZE",
    "VOXEL_XZ_LIMIT",
    "VOXEL_Y_RANGE",
    "ChunkCoord",
    "check_chunk_coord",
    "check_column",
]

CHUNK_SIZE = 32
PADDED_SIZE = CHUNK_SIZE + 2

VOXEL_XZ_LIMIT = 30_000_000
"""World voxel x and z lie in ``[-VOXEL_XZ_LIMIT, VOXEL_XZ_LIMIT)``."""
VOXEL_Y_RANGE = (-1024, 1023)
"""Inclusive world voxel y range."""

CHUNK_X_RANGE = (-VOXEL_XZ_LIMIT // CHUNK_SIZE, VOXEL_XZ_LIMIT // CHUNK_SIZE - 1)
CHUNK_Z_RANGE = CHUNK_X_RANGE
CHUNK_Y_RANGE = (VOXEL_Y_RANGE[0] // CHUNK_SIZE, (VOXEL_Y_RANGE[1] + 1) // CHUNK_SIZE - 1)


class ChunkCoord(NamedTuple):
    """Integer chunk coordinates; chunk ``c`` covers world voxels ``[32c, 32c + 32)`` on each axis."""

    cx: int
    cy: int
    cz: int

    @property
    def origin(self) -> tuple[int, int, int]:
        """World voxel coordinates of the chunk's lowest corner."""
        return (self.cx * CHUNK_SIZE, self.cy * CHUNK_SIZE, self.cz * CHUNK_SIZE)


def _check_int(field: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise CoordinateError(field, f"must be an integer, got {type(value).__name__}")
    if not lo <= value <= hi:
        raise CoordinateError(field, f"{value} is outside the supported range {lo}..{hi}")
    return value


def check_chunk_coord(cx: object, cy: object, cz: object) -> ChunkCoord:
    """Validate chunk coordinates and return them as a :class:`ChunkCoord`."""
    return ChunkCoord(
        _check_int("cx", cx, *CHUNK_X_RANGE),
        _check_int("cy", cy, *CHUNK_Y_RANGE),
        _check_int("cz", cz, *CHUNK_Z_RANGE),
    )


def check_column(x: object, z: object) -> tuple[int, int]:
    """Validate world voxel column coordinates."""
    lim = VOXEL_XZ_LIMIT
    return _check_int("x", x, -lim, lim - 1), _check_int("z", z, -lim, lim - 1)
