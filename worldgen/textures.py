"""Procedural block textures: one 16 x 16 RGBA pixel-art tile per :class:`~worldgen.blocks.Tile`.

Every tile is drawn by a short function from its block's registry colour, tiling value noise and a
few features of its kind (cracks, grass fringe, bark grooves, rings, leaf holes, ore specks). All
randomness is :func:`~worldgen.hashing.hash_py` of fixed keys and the arithmetic is float64 ``+ - * /``,
``sqrt`` and ``floor`` only (all exactly rounded), so the pixels are the same on every machine; the
tests pin their hash. Which block face uses which tile is the registry's (``worldgen.blocks``).

Pixels are straight (not premultiplied) RGBA. Alpha is 255 except: leaves (cutout) have holes of
alpha 0 and otherwise 255; water and ice (translucent) are partly transparent throughout.

Atlas layout (:func:`atlas_rgba`, :func:`atlas_png`): tile ``i`` at column ``i % columns``, row
``i // columns`` of a grid of 16 x 16 cells, so its top-left pixel is ``(16 * (i % columns), 16 *
(i // columns))``. The default, ``columns=1``, is a vertical strip 16 wide and ``16 * len(TILES)`` high:
its bytes are already layer after layer, so it uploads as is as a 2D texture array (WebGL2
``texImage3D`` / three.js ``DataArrayTexture`` with depth ``len(TILES)``), whose mipmaps never bleed
between tiles. Pixel rows run top down: row 0 is the top of a tile, the +y edge of a side face.
"""

from __future__ import annotations

import argparse
import functools
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from .blocks import BLOCK_COLORS, TILE_NAMES, Block, Tile
from .hashing import hash_py
from .png import encode_png

__all__ = ["TILES", "TILE_SIZE", "atlas_png", "atlas_rgba", "main", "tile_names", "tile_position", "tile_rgba"]

TILE_SIZE = 16
TILES: tuple[str, ...] = TILE_NAMES
"""Tile names by index (the same as ``worldgen.blocks.TILE_NAMES``)."""

_N = TILE_SIZE
_SEED = 0x5EED_7E47  # one fixed key: the texture set is a single deterministic drawing
Grey = npt.NDArray[np.float64]  # (16, 16) values, usually in [0, 1)
Rgba = npt.NDArray[np.float64]  # (16, 16, 4) channel values 0..255 before rounding


def tile_names() -> tuple[str, ...]:
    """Tile names by index: ``tile_names()[i]`` is the name of tile ``i``."""
    return TILES


def tile_position(index: int, columns: int = 1) -> tuple[int, int]:
    """The top-left pixel ``(x, y)`` of tile ``index`` in an atlas of ``columns`` columns."""
    return TILE_SIZE * (index % columns), TILE_SIZE * (index // columns)


# -- noise ----------------------------------------------------------------------------------------


def _rand(tile: Tile, layer: int, h: int = _N, w: int = _N) -> Grey:
    """(h, w) uniform values in [0, 1), one hash per (tile, layer, x, y)."""
    key = hash_py(_SEED, int(tile), layer, 0)
    bits = [[hash_py(key, x, y, 0) >> 11 for x in range(w)] for y in range(h)]  # 53 bits: exact in a float
    return np.array(bits, dtype=np.float64) / float(1 << 53)


def _noise(tile: Tile, layer: int, cells_x: int, cells_y: int | None = None) -> Grey:
    """Smooth value noise in [0, 1) on a periodic lattice (cells across, cells down), so it tiles."""
    cy = cells_x if cells_y is None else cells_y
    lattice = _rand(tile, layer, cy, cells_x)
    u = np.arange(_N) * (cells_x / _N)
    v = np.arange(_N) * (cy / _N)
    x0, y0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    tx, ty = u - x0, v - y0
    sx, sy = tx * tx * (3 - 2 * tx), ty * ty * (3 - 2 * ty)  # smoothstep: no creases at lattice lines
    x1, y1 = (x0 + 1) % cells_x, (y0 + 1) % cy
    top = lattice[y0][:, x0] * (1 - sx) + lattice[y0][:, x1] * sx
    bottom = lattice[y1][:, x0] * (1 - sx) + lattice[y1][:, x1] * sx
    out: Grey = top * (1 - sy[:, None]) + bottom * sy[:, None]
    return out


def _levels(v: Grey, n: int) -> Grey:
    """``v`` in [0, 1) snapped to ``n`` evenly spaced levels 0..1: the flat steps of pixel art."""
    out: Grey = np.floor(np.clip(v, 0, 0.999999) * n) / (n - 1)
    return out


# -- painting helpers -----------------------------------------------------------------------------


def _color(block: Block) -> npt.NDArray[np.float64]:
    out: npt.NDArray[np.float64] = BLOCK_COLORS[block].astype(np.float64)
    return out


def _rgba(rgb: npt.NDArray[np.float64], alpha: float | Grey = 255.0) -> Rgba:
    out = np.empty((_N, _N, 4))
    out[..., :3] = rgb
    out[..., 3] = alpha
    return out


def _ground(tile: Tile, color: npt.NDArray[np.float64], amount: float, cells: int = 4) -> Rgba:
    """The common base: the colour times ``1 +- amount`` in 5 steps of blotches plus per-pixel grain."""
    v = 0.55 * _noise(tile, 0, cells) + 0.45 * _rand(tile, 1)
    shade = 1 + amount * (2 * _levels(v, 5) - 1)
    return _rgba(color * shade[..., None])


def _scale(img: Rgba, mask: npt.NDArray[np.bool_], factor: float) -> None:
    img[mask, :3] *= factor


def _paint(
    img: Rgba, mask: npt.NDArray[np.bool_], color: Sequence[float] | npt.NDArray[np.float64], weight: float = 1.0
) -> None:
    img[mask, :3] = img[mask, :3] * (1 - weight) + np.asarray(color, dtype=np.float64) * weight


# -- the tiles ------------------------------------------------------------------------------------


def _stone(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.STONE), 0.12)
    crack = np.abs(_noise(tile, 2, 4) - 0.5) < 0.035  # a contour line of smooth noise reads as a crack
    _scale(img, crack, 0.8)
    return img


def _speckled(block: Block, amount: float, light: float, dark: float, tile: Tile) -> Rgba:
    """Dirt, sand, grass top: grain plus a few lighter and darker single pixels."""
    img = _ground(tile, _color(block), amount)
    r = _rand(tile, 3)
    _scale(img, r > 1 - light, 1.16)
    _scale(img, r < dark, 0.82)
    return img


def _smooth(block: Block, amount: float, tile: Tile) -> Rgba:
    """Clay, terracotta, sandstone top: broad soft blotches, little grain."""
    return _ground(tile, _color(block), amount, cells=2)


def _fringe(top: Tile, depth: int, tile: Tile) -> Rgba:
    """A side face: dirt with the top tile's pixels hanging 1..``depth`` rows down from the top edge."""
    img = _tile(Tile.DIRT).copy()
    hang = 1 + np.floor(_rand(tile, 4, 1, _N)[0] * depth).astype(np.int64)
    hang = np.maximum(hang, depth - 1)  # at least depth - 1 rows: the edge reads as one band
    rows = np.arange(_N)[:, None] < hang[None, :]
    img[rows] = _tile(top)[rows]
    _scale(img, (np.arange(_N)[:, None] == hang[None, :]), 0.8)  # a shadow under the overhang
    return img


def _sandstone_side(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.SANDSTONE), 0.05, cells=2)
    rows = np.arange(_N)[:, None] * np.ones(_N)
    _scale(img, rows < 3, 1.06)  # the weathered top band
    _scale(img, np.isin(rows, (3, 8, 12)), 0.86)  # bedding planes
    _scale(img, np.isin(rows, (4, 9, 13)) & (_rand(tile, 3) < 0.3), 0.93)
    return img


def _gravel(tile: Tile) -> Rgba:
    pebbles = _levels(_noise(tile, 2, 8), 3)  # 0, 0.5, 1: three sizes of stone
    img = _rgba(_color(Block.GRAVEL) * (0.78 + 0.42 * pebbles)[..., None])
    img[..., :3] *= (1 + 0.06 * (2 * _rand(tile, 1) - 1))[..., None]
    _scale(img, _rand(tile, 3) < 0.08, 0.75)
    return img


def _snow(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.SNOW), 0.025)
    _paint(img, _rand(tile, 3) < 0.07, (205, 218, 236), 0.5)  # blue shadows of the crystals
    return img


def _ice(block: Block, alpha: float, tile: Tile) -> Rgba:
    img = _ground(tile, _color(block), 0.05)
    x, y = np.meshgrid(np.arange(_N), np.arange(_N))
    streak = ((x + y) % 8 == 0) & (_rand(tile, 3) > 0.25)  # diagonal glints
    crack = np.abs(_noise(tile, 2, 3) - 0.5) < 0.03
    _paint(img, streak | crack, (255, 255, 255), 0.45)
    img[..., 3] = np.where(streak | crack, min(alpha + 30, 255), alpha)
    return img


def _water(tile: Tile) -> Rgba:
    ripple = _levels(_noise(tile, 2, 2, 8), 4)  # stretched across: horizontal ripples
    img = _rgba(_color(Block.WATER) * (0.9 + 0.2 * ripple)[..., None], 165 + 30 * ripple)
    _paint(img, _rand(tile, 3) > 0.96, (255, 255, 255), 0.3)
    return img


def _bark(block: Block, tile: Tile) -> Rgba:
    streaks = 0.6 * _noise(tile, 0, 8, 2) + 0.4 * _rand(tile, 1)  # fast across, slow down: vertical
    img = _rgba(_color(block) * (1 + 0.14 * (2 * _levels(streaks, 4) - 1))[..., None])
    column = _rand(tile, 4, 1, _N)
    broken = _noise(tile, 5, _N, 4) > 0.3  # one lattice column per pixel column: each breaks alone
    _scale(img, (column < 0.3) & broken, 0.7)  # grooves
    _scale(img, (column > 0.8) & broken, 1.22)  # ridges
    return img


def _birch_bark(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.BIRCH_LOG), 0.04)
    marks = _noise(tile, 2, 4, 16) > 0.74  # slow across, fast down: short horizontal dashes
    _paint(img, marks, (52, 48, 44), 0.85)
    return img


def _rings(bark: Block, wood: tuple[int, int, int], tile: Tile) -> Rgba:
    """A log's cut end: growth rings round the centre inside a 1-pixel rim of bark."""
    x, y = np.meshgrid(np.arange(_N) - 7.5, np.arange(_N) - 7.5)
    d = np.sqrt(x * x + y * y) + 0.9 * (_noise(tile, 2, 4) - 0.5)
    img = _ground(tile, np.asarray(wood, dtype=np.float64), 0.05)
    _scale(img, np.floor(d / 1.8) % 2 == 1, 0.84)
    rim = np.maximum(np.abs(x), np.abs(y)) > 6.5
    img[rim] = _tile(_BARK[bark])[rim]
    return img


def _leaves(block: Block, tile: Tile) -> Rgba:
    img = _ground(tile, _color(block), 0.2)
    r = _rand(tile, 3)
    _scale(img, r > 0.88, 1.2)  # lit leaf edges
    img[..., 3] = np.where(_rand(tile, 5) < 0.2, 0.0, 255.0)  # holes: alpha-tested away
    return img


def _cactus_side(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.CACTUS), 0.06, cells=2)
    col = np.arange(_N)[None, :] * np.ones((_N, 1))
    _scale(img, (col == 0) | (col == _N - 1), 0.72)  # the rim of the next rib
    ribs = np.isin(col, (4, 8, 12))
    _scale(img, ribs, 0.85)
    _scale(img, np.isin(col, (5, 9, 13)), 1.1)
    _paint(img, ribs & (_rand(tile, 3) > 0.78), (226, 222, 160))  # spines
    return img


def _cactus_top(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.CACTUS), 0.05, cells=2)
    x, y = np.meshgrid(np.arange(_N) - 7.5, np.arange(_N) - 7.5)
    ring = np.maximum(np.abs(x), np.abs(y))
    _scale(img, ring > 6.5, 0.72)
    _scale(img, (ring > 3) & (ring < 4), 0.86)
    _scale(img, ring < 2, 1.12)
    return img


def _podzol_top(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.PODZOL), 0.14)
    r = _rand(tile, 3)
    _paint(img, r < 0.12, (146, 96, 42))  # fallen needles
    _paint(img, r > 0.92, (58, 40, 16))
    return img


def _mud(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.MUD), 0.08, cells=2)
    _scale(img, _rand(tile, 3) > 0.94, 1.3)  # wet glints
    return img


def _coarse_dirt(tile: Tile) -> Rgba:
    img = _ground(tile, _color(Block.COARSE_DIRT), 0.16)
    _paint(img, _noise(tile, 2, 8) > 0.7, _color(Block.GRAVEL), 0.6)  # pebbles
    _scale(img, _rand(tile, 3) < 0.06, 0.8)
    return img


def _ore(block: Block, tile: Tile) -> Rgba:
    """Stone with a cluster of the ore's colour in each quadrant, lighter up-left, darker down-right."""
    img = _tile(Tile.STONE).copy()
    ore = _color(block)
    blob = ((0, 0), (1, 0), (0, 1), (1, 1), (-1, 0), (0, -1), (2, 1), (1, 2), (2, 0), (-1, 1))
    for k in range(4):
        h = hash_py(_SEED, int(tile), 100, k)
        cx, cy = 8 * (k % 2) + 2 + h % 4, 8 * (k // 2) + 2 + (h >> 8) % 4
        for j, (dx, dy) in enumerate(blob):
            if j < 4 or (h >> (16 + j)) & 1:  # a 2 x 2 core and a random half of the rest
                shade = 1.18 if dx + dy < 0 else 0.8 if dx + dy > 1 else 1.0
                img[cy + dy, cx + dx, :3] = ore * shade
    return img


_WOOD: dict[Block, tuple[int, int, int]] = {  # the cut wood inside each bark
    Block.OAK_LOG: (176, 142, 86),
    Block.SPRUCE_LOG: (122, 90, 52),
    Block.BIRCH_LOG: (206, 186, 128),
    Block.JUNGLE_LOG: (168, 120, 78),
    Block.ACACIA_LOG: (172, 92, 50),
}
_BARK: dict[Block, Tile] = {
    Block.OAK_LOG: Tile.OAK_LOG_SIDE,
    Block.SPRUCE_LOG: Tile.SPRUCE_LOG_SIDE,
    Block.BIRCH_LOG: Tile.BIRCH_LOG_SIDE,
    Block.JUNGLE_LOG: Tile.JUNGLE_LOG_SIDE,
    Block.ACACIA_LOG: Tile.ACACIA_LOG_SIDE,
}
_p = functools.partial
_DRAW: dict[Tile, Callable[[Tile], Rgba]] = {
    Tile.STONE: _stone,
    Tile.DIRT: _p(_speckled, Block.DIRT, 0.14, 0.06, 0.06),
    Tile.GRASS_TOP: _p(_speckled, Block.GRASS, 0.14, 0.14, 0.1),
    Tile.GRASS_SIDE: _p(_fringe, Tile.GRASS_TOP, 4),
    Tile.SAND: _p(_speckled, Block.SAND, 0.06, 0.0, 0.06),
    Tile.SANDSTONE_TOP: _p(_smooth, Block.SANDSTONE, 0.05),
    Tile.SANDSTONE_SIDE: _sandstone_side,
    Tile.GRAVEL: _gravel,
    Tile.CLAY: _p(_smooth, Block.CLAY, 0.05),
    Tile.SNOW: _snow,
    Tile.ICE: _p(_ice, Block.ICE, 190.0),
    Tile.WATER: _water,
    Tile.OAK_LOG_TOP: _p(_rings, Block.OAK_LOG, _WOOD[Block.OAK_LOG]),
    Tile.OAK_LOG_SIDE: _p(_bark, Block.OAK_LOG),
    Tile.OAK_LEAVES: _p(_leaves, Block.OAK_LEAVES),
    Tile.CACTUS_TOP: _cactus_top,
    Tile.CACTUS_SIDE: _cactus_side,
    Tile.COAL_ORE: _p(_ore, Block.COAL_ORE),
    Tile.IRON_ORE: _p(_ore, Block.IRON_ORE),
    Tile.GOLD_ORE: _p(_ore, Block.GOLD_ORE),
    Tile.DIAMOND_ORE: _p(_ore, Block.DIAMOND_ORE),
    Tile.SPRUCE_LOG_TOP: _p(_rings, Block.SPRUCE_LOG, _WOOD[Block.SPRUCE_LOG]),
    Tile.SPRUCE_LOG_SIDE: _p(_bark, Block.SPRUCE_LOG),
    Tile.SPRUCE_LEAVES: _p(_leaves, Block.SPRUCE_LEAVES),
    Tile.BIRCH_LOG_TOP: _p(_rings, Block.BIRCH_LOG, _WOOD[Block.BIRCH_LOG]),
    Tile.BIRCH_LOG_SIDE: _birch_bark,
    Tile.BIRCH_LEAVES: _p(_leaves, Block.BIRCH_LEAVES),
    Tile.JUNGLE_LOG_TOP: _p(_rings, Block.JUNGLE_LOG, _WOOD[Block.JUNGLE_LOG]),
    Tile.JUNGLE_LOG_SIDE: _p(_bark, Block.JUNGLE_LOG),
    Tile.JUNGLE_LEAVES: _p(_leaves, Block.JUNGLE_LEAVES),
    Tile.ACACIA_LOG_TOP: _p(_rings, Block.ACACIA_LOG, _WOOD[Block.ACACIA_LOG]),
    Tile.ACACIA_LOG_SIDE: _p(_bark, Block.ACACIA_LOG),
    Tile.ACACIA_LEAVES: _p(_leaves, Block.ACACIA_LEAVES),
    Tile.PODZOL_TOP: _podzol_top,
    Tile.PODZOL_SIDE: _p(_fringe, Tile.PODZOL_TOP, 3),
    Tile.MUD: _mud,
    Tile.RED_SAND: _p(_speckled, Block.RED_SAND, 0.06, 0.0, 0.06),
    Tile.TERRACOTTA: _p(_smooth, Block.TERRACOTTA, 0.035),
    Tile.PACKED_ICE: _p(_ice, Block.PACKED_ICE, 255.0),
    Tile.COARSE_DIRT: _coarse_dirt,
}


@functools.cache
def _tile(tile: Tile) -> Rgba:
    img = _DRAW[tile](tile)
    img.setflags(write=False)
    return img


def tile_rgba(tile: int) -> npt.NDArray[np.uint8]:
    """Tile ``tile`` as a (16, 16, 4) ``uint8`` RGBA image (a new array)."""
    return np.clip(np.floor(_tile(Tile(tile)) + 0.5), 0, 255).astype(np.uint8)


def atlas_rgba(columns: int = 1) -> npt.NDArray[np.uint8]:
    """Every tile in a grid of ``columns`` columns (the module docstring's layout), as (h, w, 4) ``uint8``;
    cells past the last tile are transparent black."""
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    rows = -(-len(TILES) // columns)
    out = np.zeros((rows * TILE_SIZE, columns * TILE_SIZE, 4), dtype=np.uint8)
    for i in range(len(TILES)):
        x, y = tile_position(i, columns)
        out[y : y + TILE_SIZE, x : x + TILE_SIZE] = tile_rgba(i)
    return out


def atlas_png(columns: int = 1, scale: int = 1) -> bytes:
    """The atlas as RGBA PNG bytes, each pixel ``scale`` x ``scale`` (nearest: crisp when enlarged)."""
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    image = atlas_rgba(columns)
    if scale > 1:
        image = np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)
    return encode_png(np.ascontiguousarray(image))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m worldgen.textures --png FILE [--scale N] [--columns N]``: write the atlas as a PNG."""
    p = argparse.ArgumentParser(prog="python -m worldgen.textures", description="write the texture atlas as a PNG")
    p.add_argument("--png", type=Path, required=True, help="output file")
    p.add_argument("--scale", type=int, default=1, help="pixels per texel (default 1)")
    p.add_argument("--columns", type=int, default=1, help="tiles per row (default 1: the served vertical strip)")
    args = p.parse_args(argv)
    args.png.write_bytes(atlas_png(args.columns, args.scale))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
