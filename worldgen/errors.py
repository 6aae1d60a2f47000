"""Exceptions raised by the worldgen library.

::

    WorldgenError (ValueError)
    ├── SeedError          a seed of the wrong type, out of range, or a text of bad length
    ├── CoordinateError    a chunk or voxel coordinate outside the supported range
    ├── OptionError        an unknown option value (layout, ao mode, mesher, map size, ...)
    └── DecodeError        malformed or truncated wire-format data

Each carries ``field``: the name of the argument (or wire-format field) that is wrong, so that an
adapter such as the HTTP server can report it without parsing the message.
"""

from __future__ import annotations

__all__ = ["CoordinateError", "DecodeError", "OptionError", "SeedError", "WorldgenError"]


class WorldgenError(ValueError):
    """Base class: every error of this library is a ``ValueError`` naming the offending field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class SeedError(WorldgenError):
    """The world seed is not a signed 64-bit integer or a text of 1..64 characters."""


class CoordinateError(WorldgenError):
    """A coordinate lies outside the supported world range."""


class OptionError(WorldgenError):
    """An option has a value that is not one of the accepted ones."""


class DecodeError(WorldgenError):
    """Wire-format data is malformed or truncated; ``field`` names the part that is wrong."""
