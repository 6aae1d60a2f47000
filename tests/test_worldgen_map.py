"""Preview maps and the ``worldgen map`` command."""

from __future__ import annotations

import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np

from worldgen import World
from worldgen.biomes import BIOME_COLORS
from worldgen.cli import main


def decode_png(data: bytes) -> np.ndarray:
    """A strict little PNG reader for the writer's own output (8-bit RGB, filter 0)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", (0, 0)
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        (crc,) = struct.unpack(">I", data[pos + 8 + n : pos + 12 + n])
        assert crc == zlib.crc32(kind + body) & 0xFFFFFFFF
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            assert (depth, ctype) == (8, 2)
            size = (h, w)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(size[0], 1 + 3 * size[1])
    assert (raw[:, 0] == 0).all()
    return raw[:, 1:].reshape(size[0], size[1], 3)


def test_map_shows_land_and_sea_in_the_right_places(world: World) -> None:
    img = decode_png(world.render_map(-1024, -1024, 128, 96, 16))
    assert img.shape == (96, 128, 3)
    assert len({tuple(p) for p in img.reshape(-1, 3)}) > 200
    cols = world.columns(-1024, -1024, 2048)
    sea = cols["surface_height"][::16, ::16].T[:96, :128] <= 0  # pixel (j, i) is column (x0+16i, z0+16j)
    blue = (img[..., 2].astype(int) > img[..., 0].astype(int) + 40) & (img[..., 2] > 90)
    assert sea.any() and (~sea).any()
    assert (blue == sea).mean() > 0.9


def test_map_is_deterministic_and_matches_columns(world: World) -> None:
    a = world.render_map(0, 0, 40, 30, 2)
    assert a == World("hello").render_map(0, 0, 40, 30, 2)
    img = decode_png(world.render_map(100, 200, 1, 1, 1))
    col = world.column(100, 200)
    if col.surface_height > 0:
        base = BIOME_COLORS[col.biome_id].astype(int)
        assert np.abs(img[0, 0].astype(int) - base).max() < 120  # shaded, but the biome's hue


def test_cli_map_writes_a_png_and_reports_progress(tmp_path: Path) -> None:
    out = tmp_path / "m.png"
    proc = subprocess.run(
        [sys.executable, "-m", "worldgen.cli", "map", "--seed", "42", "--size", "64", "--scale", "8", "-o", str(out)],
        capture_output=True, text=True, timeout=300, check=True,
    )
    assert "100%" in proc.stderr and "wrote" in proc.stderr
    assert decode_png(out.read_bytes()).shape == (64, 64, 3)


def test_cli_map_rejects_bad_sizes(tmp_path: Path, capsys: object) -> None:
    assert main(["map", "--size", "0", "-o", str(tmp_path / "x.png"), "-q"]) == 2
    assert not (tmp_path / "x.png").exists()
    assert main(["map", "--scale", "100000", "-o", str(tmp_path / "x.png"), "-q"]) == 2


def test_a_map_built_in_bands_is_byte_identical(world: World) -> None:
    """The server builds a map as bands of rows (short jobs) and encodes them once: the same PNG
    bytes as render_map, for any band height (a band shades its first row from the row above)."""
    from worldgen.preview import encode_map, map_bands

    for x0, z0, width, height, scale in ((-100, 50, 37, 23, 3), (5, 5, 300, 7, 2), (0, 0, 1, 1, 1), (7, 0, 64, 64, 16)):
        whole = world.render_map(x0, z0, width, height, scale)
        for band_pixels in (1, 37, 100, 65536):
            lines = b"".join(
                world.render_map_band(x0, z0, width, height, scale, j0, rows)
                for j0, rows in map_bands(width, height, band_pixels)
            )
            assert encode_map(width, height, lines) == whole, (x0, z0, width, height, scale, band_pixels)


def test_a_band_of_the_largest_map_is_a_short_job(world: World) -> None:
    """Each band of a 1024 x 1024 scale-16 map is ~65k pixels: ~0.2 s, far inside the 30 s job
    timeout (a whole map is 16 bands)."""
    import time

    from worldgen.preview import map_bands

    bands = map_bands(1024, 1024)
    assert len(bands) == 16 and all(rows == 64 for _, rows in bands)
    world.render_map_band(7, 0, 1024, 1024, 16, 64, 1)  # compiled / loaded
    t0 = time.perf_counter()
    world.render_map_band(7, 0, 1024, 1024, 16, 64, 64)
    assert time.perf_counter() - t0 < 5.0
