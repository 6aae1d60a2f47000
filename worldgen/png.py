"""A minimal PNG writer (8-bit RGB or RGBA, one IDAT chunk), so previews and textures need no imaging
library."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import numpy.typing as npt

__all__ = ["encode_png"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


# PNG colour types by channel count: 2 = truecolour, 6 = truecolour with alpha (not premultiplied).
_COLOR_TYPES = {3: 2, 4: 6}


def encode_png(image: npt.NDArray[np.uint8], level: int = 6) -> bytes:
    """Encode an (height, width, 3) RGB or (height, width, 4) RGBA ``uint8`` image as PNG bytes."""
    if image.ndim != 3 or image.shape[2] not in _COLOR_TYPES or image.dtype != np.uint8:
        raise ValueError(f"expected an (h, w, 3) or (h, w, 4) uint8 array, got {image.shape} {image.dtype}")
    h, w, channels = image.shape
    rows = np.empty((h, 1 + channels * w), dtype=np.uint8)
    rows[:, 0] = 0  # filter type None on every row
    rows[:, 1:] = image.reshape(h, channels * w)
    ihdr = struct.pack(">IIBBBBB", w, h, 8, _COLOR_TYPES[channels], 0, 0, 0)
    return _SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _chunk(
        b"IEND", b""
    )
