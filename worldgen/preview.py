"""Preview maps: a picture of a region, for people who would rather look than read.

Each pixel samples one column: land takes its biome's colour, shaded by the slope towards the
north-west light; water is coloured by depth; ground above the snow line is white. The samples use
the very same column kernel as chunk generation, so the map matches the voxels.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from numba import njit

from .biomes import BIOME_COLORS
from .climate import N_CLIMATE
from .coords import VOXEL_XZ_LIMIT
from .errors import OptionError
from .png import encode_png
from .terrain import SEA_LEVEL, SNOW_LINE, column_grid

__all__ = [
    "MAP_BAND_PIXELS",
    "MAX_MAP_PIXELS",
    "MAX_MAP_SCALE",
    "MAX_MAP_SIDE",
    "check_map_region",
    "encode_map",
    "map_band_rows",
    "map_bands",
    "render_map",
    "render_map_band",
    "sample_columns",
]

MAX_MAP_SIDE = 4096
MAX_MAP_PIXELS = 4096 * 4096
MAX_MAP_SCALE = 256
MAP_BAND_PIXELS = 65536
"""Pixels per band of a map built in parts (:func:`render_map_band`): ~0.2 s of one core."""


@njit(cache=True)
def sample_columns(
    perm: npt.NDArray[np.int64],
    x0: int,
    z0: int,
    width: int,
    rows: int,
    scale: int,
    height: npt.NDArray[np.float64],
    ground: npt.NDArray[np.int64],
    biome: npt.NDArray[np.uint8],
    temperature: npt.NDArray[np.float64],
) -> None:
    """Column fields at (x0 + i*scale, z0 + j*scale) for j < rows, i < width; arrays indexed [j, i]."""
    h1 = np.empty((1, 1))
    g1 = np.empty((1, 1), dtype=np.int64)
    a1 = np.empty((1, 1))
    b1 = np.empty((1, 1), dtype=np.uint8)
    c1 = np.empty((1, 1, N_CLIMATE))
    for j in range(rows):
        for i in range(width):
            column_grid(perm, x0 + i * scale, z0 + j * scale, 1, h1, g1, a1, b1, c1)
            height[j, i] = h1[0, 0]
            ground[j, i] = g1[0, 0]
            biome[j, i] = b1[0, 0]
            temperature[j, i] = c1[0, 0, 0]


def _check_int(field: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise OptionError(field, f"must be an integer in {lo}..{hi}, got {value!r}")
    return value


def _colorize(
    height: npt.NDArray[np.float64],
    ground: npt.NDArray[np.int64],
    biome: npt.NDArray[np.uint8],
    temperature: npt.NDArray[np.float64],
    scale: int,
) -> npt.NDArray[np.uint8]:
    rgb = BIOME_COLORS[biome].astype(np.float64)
    # Hill shading: light from the north-west; slope per voxel so the look does not depend on scale.
    dzdx = np.zeros_like(height)
    dzdx[:, 1:] = height[:, 1:] - height[:, :-1]
    dzdz = np.zeros_like(height)
    dzdz[1:, :] = height[1:, :] - height[:-1, :]
    shade = np.clip(1.0 - 0.5 * (dzdx + dzdz) / scale, 0.55, 1.45)
    snow = (ground - 1 > SNOW_LINE - 40.0 * temperature)[..., None]
    rgb = np.where(snow, 245.0, rgb) * shade[..., None]
    # Height tint on land: brighter higher up.
    rgb *= (0.85 + 0.3 * np.clip(height / 200.0, 0.0, 1.0))[..., None]
    water = ground <= SEA_LEVEL
    depth = np.clip((SEA_LEVEL - height) / 70.0, 0.0, 1.0)[..., None]
    water_rgb = (1.0 - depth) * np.array([70.0, 130.0, 230.0]) + depth * np.array([15.0, 30.0, 100.0])
    rgb = np.where(water[..., None], water_rgb, rgb)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def check_map_region(x0: int, z0: int, width: int, height: int, scale: int) -> None:
    """Raise :class:`OptionError` naming the field unless the map's every sampled column, up to
    (x0 + (width-1)*scale, z0 + (height-1)*scale), lies in the world and the sizes are in range."""
    _check_int("width", width, 1, MAX_MAP_SIDE)
    _check_int("height", height, 1, MAX_MAP_SIDE)
    _check_int("scale", scale, 1, MAX_MAP_SCALE)
    lim = VOXEL_XZ_LIMIT
    _check_int("x", x0, -lim, lim - 1)
    _check_int("z", z0, -lim, lim - 1)
    if x0 + (width - 1) * scale >= lim:
        raise OptionError("width", "the map reaches beyond the supported x range")
    if z0 + (height - 1) * scale >= lim:
        raise OptionError("height", "the map reaches beyond the supported z range")


def render_map(
    perm: npt.NDArray[np.int64],
    x0: int,
    z0: int,
    width: int,
    height: int,
    scale: int = 1,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> bytes:
    """PNG of ``width x height`` pixels; pixel (i, j) shows column (x0 + i*scale, z0 + j*scale) of the
    world whose permutation tables are ``perm`` (:class:`worldgen.noise.NoiseTables`)."""
    check_map_region(x0, z0, width, height, scale)
    hgt = np.empty((height, width))
    gnd = np.empty((height, width), dtype=np.int64)
    bio = np.empty((height, width), dtype=np.uint8)
    tmp = np.empty((height, width))
    band = max(1, 16384 // width)  # rows per progress step
    for j0 in range(0, height, band):
        rows = min(band, height - j0)
        sample_columns(
            perm, x0, z0 + j0 * scale, width, rows, scale, hgt[j0:], gnd[j0:], bio[j0:], tmp[j0:]
        )
        if progress is not None:
            progress(j0 + rows, height)
    return encode_png(_colorize(hgt, gnd, bio, tmp, scale))


# -- a map in bands ---------------------------------------------------------------------------
# A map of many pixels takes seconds; a server builds it as full-width bands of rows, each its own
# short job, and encodes the stitched scanlines once: the same PNG bytes as render_map. A band's
# hill shading needs the heights of the row above it, so a band samples that row too (the slope of
# the map's first row and column is 0, as in render_map); colours are per pixel, so a band's
# pixels equal the whole map's.


def map_band_rows(width: int, band_pixels: int = MAP_BAND_PIXELS) -> int:
    """Rows per band of a map ``width`` pixels wide (at least 1)."""
    return max(1, band_pixels // width)


def map_bands(width: int, height: int, band_pixels: int = MAP_BAND_PIXELS) -> list[tuple[int, int]]:
    """The (first row, rows) of each band of a ``width x height`` map, top to bottom."""
    band = map_band_rows(width, band_pixels)
    return [(j0, min(band, height - j0)) for j0 in range(0, height, band)]


def render_map_band(
    perm: npt.NDArray[np.int64], x0: int, z0: int, width: int, height: int, scale: int, j0: int, rows: int
) -> bytes:
    """The PNG scanlines (filter byte 0, then RGB) of rows ``j0 .. j0+rows-1`` of the map
    :func:`render_map` would draw for the same arguments."""
    check_map_region(x0, z0, width, height, scale)
    _check_int("j0", j0, 0, height - 1)
    _check_int("rows", rows, 1, height - j0)
    above = 1 if j0 > 0 else 0  # the row above: its heights shade this band's first row
    n = rows + above
    hgt = np.empty((n, width))
    gnd = np.empty((n, width), dtype=np.int64)
    bio = np.empty((n, width), dtype=np.uint8)
    tmp = np.empty((n, width))
    sample_columns(perm, x0, z0 + (j0 - above) * scale, width, n, scale, hgt, gnd, bio, tmp)
    rgb = _colorize(hgt, gnd, bio, tmp, scale)[above:]
    lines = np.zeros((rows, 1 + 3 * width), dtype=np.uint8)  # filter type None on every row
    lines[:, 1:] = rgb.reshape(rows, 3 * width)
    return lines.tobytes()


def encode_map(width: int, height: int, scanlines: bytes) -> bytes:
    """The PNG of a map from all its bands' scanlines, in order: byte-identical to :func:`render_map`."""
    if len(scanlines) != height * (1 + 3 * width):
        raise ValueError(f"expected {height} scanlines of {1 + 3 * width} bytes, got {len(scanlines)} bytes")
    rgb = np.frombuffer(scanlines, dtype=np.uint8).reshape(height, 1 + 3 * width)[:, 1:]
    return encode_png(rgb.reshape(height, width, 3))
