"""Chunk builders for the mesher and wire tests and the mesh benchmark.

``synthetic_region`` is a SYNTHETIC world (not the real terrain generator): a pure function of world
voxel coordinates (sine heightmap, sea, sine caves, hashed trees that cross chunk borders), so any box
of it, and therefore any padded chunk and its apron, is consistent with its neighbours.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from worldgen.blocks import Block

U8 = npt.NDArray[np.uint8]

SEA_LEVEL = 12
TREE_RADIUS = 2


def _height(x: npt.NDArray[np.int64], z: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    h = 16 + 6 * np.sin(x / 7.3) + 5 * np.cos(z / 9.1) + 3 * np.sin((x + z) / 4.7)
    return np.floor(h).astype(np.int64)


def _tree_anchor(x: npt.NDArray[np.int64], z: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
    hsh = (x * 73856093) ^ (z * 19349663)
    return np.asarray((hsh % 61 == 0) & (_height(x, z) > SEA_LEVEL))


def synthetic_region(x0: int, y0: int, z0: int, sx: int, sy: int, sz: int) -> U8:
    """Block ids of the world box ``[x0, x0+sx) x [y0, y0+sy) x [z0, z0+sz)``, indexed [x, y, z]."""
    x = np.arange(x0, x0 + sx, dtype=np.int64)[:, None, None]
    y = np.arange(y0, y0 + sy, dtype=np.int64)[None, :, None]
    z = np.arange(z0, z0 + sz, dtype=np.int64)[None, None, :]
    h = _height(x, z)
    out = np.zeros((sx, sy, sz), np.uint8)
    out[y <= h] = Block.STONE
    out[(y <= h) & (y > h - 3)] = Block.DIRT
    out[(y == h) & (h > SEA_LEVEL)] = Block.GRASS
    out[(y == h) & (h <= SEA_LEVEL)] = Block.SAND
    out[(y > h) & (y <= SEA_LEVEL)] = Block.WATER
    cave = (np.sin(x / 4.1) * np.sin(y / 3.3) * np.sin(z / 5.2) > 0.55) & (y < h - 2)
    out[cave] = Block.AIR
    # Trees: anchors in the box grown by the crown radius, each writes its part inside the box.
    r = TREE_RADIUS
    ax = np.arange(x0 - r, x0 + sx + r, dtype=np.int64)[:, None]
    az = np.arange(z0 - r, z0 + sz + r, dtype=np.int64)[None, :]
    anchors = np.argwhere(_tree_anchor(ax, az))
    for i, k in anchors:
        tx, tz = int(ax[i, 0]), int(az[0, k])
        base = int(_height(np.array(tx), np.array(tz))) + 1
        for dx in range(-r, r + 1):
            for dz in range(-r, r + 1):
                for dy in range(3, 6):
                    if abs(dx) + abs(dz) + abs(dy - 4) <= 3:
                        _put(out, (x0, y0, z0), (tx + dx, base + dy, tz + dz), Block.OAK_LEAVES)
        for dy in range(5):
            _put(out, (x0, y0, z0), (tx, base + dy, tz), Block.OAK_LOG)
    return out


def _put(out: U8, origin: tuple[int, int, int], p: tuple[int, int, int], block: int) -> None:
    i, j, k = p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]
    if 0 <= i < out.shape[0] and 0 <= j < out.shape[1] and 0 <= k < out.shape[2]:
        out[i, j, k] = block


def synthetic_padded(cx: int, cy: int, cz: int) -> U8:
    """The padded chunk (34^3) of the synthetic world at chunk (cx, cy, cz)."""
    return synthetic_region(32 * cx - 1, 32 * cy - 1, 32 * cz - 1, 34, 34, 34)


def checkerboard(a: int = Block.STONE, b: int = Block.AIR) -> U8:
    """The 3D checkerboard worst case, apron included."""
    i, j, k = np.indices((34, 34, 34))
    return np.where((i + j + k) % 2 == 0, a, b).astype(np.uint8)


def random_padded(rng: np.random.Generator, blocks: tuple[int, ...], density: float) -> U8:
    """Uniform random blocks (apron included), ``density`` the chance of a non-air voxel."""
    solid = rng.random((34, 34, 34)) < density
    ids = rng.choice(np.array(blocks, np.uint8), size=(34, 34, 34))
    return np.where(solid, ids, 0).astype(np.uint8)
