"""Stateless features: ore veins and trees (and cacti), placed from integer hashes.

A feature is anchored at a cell chosen by ``hash3(seed, cell)``. To build a chunk, every anchor whose
feature can reach the chunk (or its apron) is enumerated, including anchors in neighbouring chunks,
and only the part of each feature inside the array is written. Order of generation never matters:

* ores replace stone only, and each voxel belongs to at most the veins of the cells around it;
* trees are written in two passes, crowns first (into air only), then trunks (into air or leaves),
  anchors in increasing (cell x, cell z) order, so overlapping crowns resolve the same everywhere.

Tree anchors: one candidate per ``TREE_CELL`` x ``TREE_CELL`` cell of columns, at an offset of 0..3 in
each axis (so trunks are never adjacent); the candidate grows a tree if a hash byte falls below the
biome's chance, the column has no overhangs and stands above the sea.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from .biomes import BIOME_TREE_CHANCE, BIOME_TREE_KIND, MAX_TREE_KINDS, TreeKind
from .blocks import Block
from .hashing import hash3
from .terrain import FEATURE_MARGIN, SEA_LEVEL

__all__ = [
    "ORE_CELL",
    "TREE_CELL",
    "TREE_MAX_HEIGHT",
    "mark_tree_anchors",
    "place_ores",
    "place_trees",
    "tree_anchor",
]

ORE_CELL = 8
ORE_REACH = 1
TREE_CELL = 5
TREE_MAX_HEIGHT = 14
_ORE_SALT = 0x6F7265
_TREE_SALT = 0x74726565

# ore, min y, max y (inclusive, of the vein centre), chance out of 256 per cell
_ORES = np.array(
    [
        (Block.COAL_ORE, -128, 256, 90),
        (Block.IRON_ORE, -320, 64, 60),
        (Block.GOLD_ORE, -1024, -96, 25),
        (Block.DIAMOND_ORE, -1024, -256, 12),
    ],
    dtype=np.int64,
)

_LOG = np.zeros(8, dtype=np.uint8)
_LEAVES = np.zeros(8, dtype=np.uint8)
for _k, _log, _leaf in (
    (TreeKind.OAK, Block.OAK_LOG, Block.OAK_LEAVES),
    (TreeKind.BIRCH, Block.BIRCH_LOG, Block.BIRCH_LEAVES),
    (TreeKind.SPRUCE, Block.SPRUCE_LOG, Block.SPRUCE_LEAVES),
    (TreeKind.JUNGLE, Block.JUNGLE_LOG, Block.JUNGLE_LEAVES),
    (TreeKind.ACACIA, Block.ACACIA_LOG, Block.ACACIA_LEAVES),
    (TreeKind.CACTUS, Block.CACTUS, Block.AIR),
    (TreeKind.SWAMP_OAK, Block.OAK_LOG, Block.OAK_LEAVES),
):
    _LOG[_k] = _log
    _LEAVES[_k] = _leaf


@njit(cache=True)
def _fdiv(a: int, b: int) -> int:
    return a // b


@njit(cache=True)
def place_ores(seed: np.uint64, ox: int, oy: int, oz: int, out: npt.NDArray[np.uint8]) -> int:
    """Write ore veins into the stone of ``out`` (world origin (ox, oy, oz)); returns veins seen."""
    nx, ny, nz = out.shape
    veins = 0
    s = seed ^ np.uint64(_ORE_SALT)
    for ci in range(_fdiv(ox - ORE_REACH, ORE_CELL), _fdiv(ox + nx - 1 + ORE_REACH, ORE_CELL) + 1):
        for cj in range(_fdiv(oy - ORE_REACH, ORE_CELL), _fdiv(oy + ny - 1 + ORE_REACH, ORE_CELL) + 1):
            for ck in range(_fdiv(oz - ORE_REACH, ORE_CELL), _fdiv(oz + nz - 1 + ORE_REACH, ORE_CELL) + 1):
                h = hash3(s, ci, cj, ck)
                vx = ci * ORE_CELL + int((h >> np.uint64(8)) % np.uint64(ORE_CELL))
                vy = cj * ORE_CELL + int((h >> np.uint64(12)) % np.uint64(ORE_CELL))
                vz = ck * ORE_CELL + int((h >> np.uint64(16)) % np.uint64(ORE_CELL))
                r = int(h & np.uint64(255))
                ore = 0
                acc = 0
                for o in range(_ORES.shape[0]):
                    if _ORES[o, 1] <= vy <= _ORES[o, 2]:
                        acc += _ORES[o, 3]
                        if r < acc:
                            ore = _ORES[o, 0]
                            break
                if ore == 0:
                    continue
                veins += 1
                size = 3 + int((h >> np.uint64(20)) % np.uint64(6))
                for m in range(size):
                    hm = hash3(s, vx, vy + 7919 * (m + 1), vz)
                    px = vx + int(hm % np.uint64(3)) - 1
                    py = vy + int((hm >> np.uint64(8)) % np.uint64(3)) - 1
                    pz = vz + int((hm >> np.uint64(16)) % np.uint64(3)) - 1
                    lx = px - ox
                    ly = py - oy
                    lz = pz - oz
                    if 0 <= lx < nx and 0 <= ly < ny and 0 <= lz < nz and out[lx, ly, lz] == Block.STONE:
                        out[lx, ly, lz] = ore
    return veins


@njit(cache=True)
def tree_anchor(seed: np.uint64, ci: int, ck: int) -> tuple[int, int, int, int]:
    """The candidate column of tree cell (ci, ck): (x, z, chance byte, shape variant)."""
    h = hash3(seed ^ np.uint64(_TREE_SALT), ci, 0, ck)
    ax = ci * TREE_CELL + int(h % np.uint64(4))
    az = ck * TREE_CELL + int((h >> np.uint64(8)) % np.uint64(4))
    return ax, az, int((h >> np.uint64(16)) & np.uint64(255)), int(h >> np.uint64(32))


@njit(cache=True)
def _put(out: npt.NDArray[np.uint8], lx: int, ly: int, lz: int, block: np.uint8, logs: bool) -> None:
    if 0 <= lx < out.shape[0] and 0 <= ly < out.shape[1] and 0 <= lz < out.shape[2]:
        cur = out[lx, ly, lz]
        if cur == Block.AIR or (logs and cur != Block.AIR and _is_leaves(cur)):
            out[lx, ly, lz] = block


@njit(cache=True)
def _is_leaves(b: np.uint8) -> bool:
    return bool(
        b == Block.OAK_LEAVES
        or b == Block.SPRUCE_LEAVES
        or b == Block.BIRCH_LEAVES
        or b == Block.JUNGLE_LEAVES
        or b == Block.ACACIA_LEAVES
    )


@njit(cache=True)
def _layer(
    out: npt.NDArray[np.uint8], lx: int, ly: int, lz: int, r: int, manhattan: int, leaf: np.uint8
) -> None:
    """A square crown layer of radius ``r`` around (lx, lz), keeping cells with |dx|+|dz| <= manhattan."""
    for dx in range(-r, r + 1):
        for dz in range(-r, r + 1):
            if abs(dx) + abs(dz) <= manhattan:
                _put(out, lx + dx, ly, lz + dz, leaf, False)


@njit(cache=True)
def stamp_tree(
    out: npt.NDArray[np.uint8], kind: int, lx: int, ly: int, lz: int, variant: int, logs: bool
) -> None:
    """Write the crown (``logs`` False) or the trunk (``logs`` True) of one tree whose trunk starts at
    array position (lx, ly, lz)."""
    leaf = _LEAVES[kind]
    if kind == TreeKind.CACTUS:
        if logs:
            for dy in range(1 + variant % 3):
                _put(out, lx, ly + dy, lz, _LOG[kind], True)
        return
    if kind == TreeKind.OAK or kind == TreeKind.BIRCH:
        t = (4 if kind == TreeKind.OAK else 5) + variant % 3
        if not logs:
            corners = 4 if (variant >> 4) & 1 else 3
            _layer(out, lx, ly + t - 3, lz, 2, corners, leaf)
            _layer(out, lx, ly + t - 2, lz, 2, 3, leaf)
            _layer(out, lx, ly + t - 1, lz, 1, 2, leaf)
            _layer(out, lx, ly + t, lz, 1, 1, leaf)
    elif kind == TreeKind.SWAMP_OAK:
        t = 4 + variant % 2
        if not logs:
            _layer(out, lx, ly + t - 2, lz, 3, 4, leaf)
            _layer(out, lx, ly + t - 1, lz, 2, 3, leaf)
            _layer(out, lx, ly + t, lz, 1, 1, leaf)
    elif kind == TreeKind.SPRUCE:
        t = 6 + variant % 4
        if not logs:
            for y in range(2, t + 2):
                d = t + 1 - y
                r = 0 if d == 0 else (1 if d <= 2 else 1 + (d % 2))
                _layer(out, lx, ly + y, lz, r, r + (1 if r == 2 else 0), leaf)
    elif kind == TreeKind.JUNGLE:
        t = 8 + variant % 5
        if not logs:
            _layer(out, lx, ly + t - 2, lz, 3, 5, leaf)
            _layer(out, lx, ly + t - 1, lz, 3, 4, leaf)
            _layer(out, lx, ly + t, lz, 2, 3, leaf)
            _layer(out, lx, ly + t + 1, lz, 1, 1, leaf)
    else:  # ACACIA
        t = 4 + variant % 3
        if not logs:
            _layer(out, lx, ly + t, lz, 3, 4, leaf)
            _layer(out, lx, ly + t + 1, lz, 2, 2, leaf)
    if logs:
        for dy in range(t):
            _put(out, lx, ly + dy, lz, _LOG[kind], True)


@njit(cache=True)
def tree_kind_at(b: int, chance: int) -> int:
    """Which tree (if any) a candidate with hash byte ``chance`` grows in biome ``b``."""
    acc = 0
    for k in range(MAX_TREE_KINDS):
        acc += BIOME_TREE_CHANCE[b, k]
        if chance < acc:
            return int(BIOME_TREE_KIND[b, k])
    return 0


@njit(cache=True)
def place_trees(
    seed: np.uint64,
    ox: int,
    oy: int,
    oz: int,
    gx0: int,
    gz0: int,
    ground: npt.NDArray[np.int64],
    amp: npt.NDArray[np.float64],
    biome: npt.NDArray[np.uint8],
    out: npt.NDArray[np.uint8],
) -> int:
    """Grow every tree that reaches ``out`` (world origin (ox, oy, oz)); the column fields cover world
    columns from (gx0, gz0) and must extend ``FEATURE_MARGIN`` beyond ``out``. Returns trees seen."""
    nx, ny, nz = out.shape
    r = FEATURE_MARGIN
    trees = 0
    i0 = _fdiv(ox - r, TREE_CELL)
    i1 = _fdiv(ox + nx - 1 + r, TREE_CELL)
    k0 = _fdiv(oz - r, TREE_CELL)
    k1 = _fdiv(oz + nz - 1 + r, TREE_CELL)
    for logs in (False, True):
        for ci in range(i0, i1 + 1):
            for ck in range(k0, k1 + 1):
                ax, az, chance, variant = tree_anchor(seed, ci, ck)
                if not (ox - r <= ax <= ox + nx - 1 + r and oz - r <= az <= oz + nz - 1 + r):
                    continue
                gx = ax - gx0
                gz = az - gz0
                if amp[gx, gz] != 0.0:
                    continue
                g = int(ground[gx, gz])
                if g <= SEA_LEVEL:
                    continue
                base = g - oy
                if base > ny or base + TREE_MAX_HEIGHT < 0:
                    continue
                kind = tree_kind_at(int(biome[gx, gz]), chance)
                if kind == 0:
                    continue
                if not logs:
                    trees += 1
                stamp_tree(out, kind, ax - ox, base, az - oz, variant, logs)
    return trees


@njit(cache=True)
def mark_tree_anchors(
    seed: np.uint64, ox: int, oz: int, nx: int, nz: int, gx0: int, gz0: int, need: npt.NDArray[np.uint8]
) -> int:
    """Set ``need[ax - gx0, az - gz0] = 2`` at every tree candidate column that :func:`place_trees`
    looks at for an ``nx x nz`` array at world (ox, oz): the only margin columns it reads. Returns
    the number of candidates."""
    r = FEATURE_MARGIN
    count = 0
    for ci in range(_fdiv(ox - r, TREE_CELL), _fdiv(ox + nx - 1 + r, TREE_CELL) + 1):
        for ck in range(_fdiv(oz - r, TREE_CELL), _fdiv(oz + nz - 1 + r, TREE_CELL) + 1):
            ax, az, _chance, _variant = tree_anchor(seed, ci, ck)
            if ox - r <= ax <= ox + nx - 1 + r and oz - r <= az <= oz + nz - 1 + r:
                need[ax - gx0, az - gz0] = 2
                count += 1
    return count
