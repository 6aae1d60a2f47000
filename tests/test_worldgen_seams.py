"""Chunk borders: the apron equals the neighbours' interiors; no tree is cut; the sea never drains."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from worldgen import Block, World
from worldgen.biomes import TreeKind
from worldgen.features import TREE_CELL, TREE_MAX_HEIGHT, stamp_tree, tree_anchor, tree_kind_at
from worldgen.terrain import FEATURE_MARGIN, SEA_LEVEL

# chunks with trees, caves, overhangs, water and ores
SEAM_CHUNKS = [(0, 0, 0), (-41, 0, 51), (3, -8, 1), (-6, 8, -49), (-64, -1, -35), (-64, 0, 14)]


@pytest.mark.parametrize("c", SEAM_CHUNKS)
def test_apron_equals_the_26_neighbours(world: World, c: tuple[int, int, int]) -> None:
    padded = world.chunk_voxels(*c)
    for d in itertools.product((-1, 0, 1), repeat=3):
        if d == (0, 0, 0):
            continue
        n = tuple(ci + di for ci, di in zip(c, d, strict=True))
        inner = world.chunk_voxels(*n, padding=0)
        # In padded coordinates the neighbour's interior starts at 1 + 32 d; keep the overlap.
        sl_p, sl_n = [], []
        for di in d:
            if di == -1:
                sl_p.append(slice(0, 1))
                sl_n.append(slice(31, 32))
            elif di == 1:
                sl_p.append(slice(33, 34))
                sl_n.append(slice(0, 1))
            else:
                sl_p.append(slice(1, 33))
                sl_n.append(slice(0, 32))
        assert np.array_equal(padded[tuple(sl_p)], inner[tuple(sl_n)]), f"apron of {c} differs from {n}"


def _block_at(world: World, cache: dict[tuple[int, int, int], np.ndarray], x: int, y: int, z: int) -> int:
    c = (x // 32, y // 32, z // 32)
    if c not in cache:
        cache[c] = world.chunk_voxels(*c, padding=0)
    return int(cache[c][x % 32, y % 32, z % 32])


def _trees_in(world: World, x0: int, z0: int, size: int) -> list[tuple[int, int, int, int, int]]:
    """(kind, x, base y, z, variant) of every tree anchored in the square region."""
    cols = world.columns(x0, z0, size)
    trees = []
    for ci in range(x0 // TREE_CELL, (x0 + size) // TREE_CELL):
        for ck in range(z0 // TREE_CELL, (z0 + size) // TREE_CELL):
            ax, az, chance, variant = tree_anchor(world._seed_u, ci, ck)
            if not (x0 <= ax < x0 + size and z0 <= az < z0 + size):
                continue
            i, k = ax - x0, az - z0
            g = int(cols["surface_height"][i, k])
            if cols["overhang"][i, k] != 0.0 or g <= SEA_LEVEL:
                continue
            kind = tree_kind_at(int(cols["biome"][i, k]), chance)
            if kind:
                trees.append((kind, ax, g, az, variant))
    return trees


@pytest.mark.parametrize("region", [(-8, -8), (-41 * 32 - 8, 51 * 32 - 8), (-64 * 32 - 8, -14 * 32 - 8)])
def test_trees_that_cross_chunk_borders_are_whole(world: World, region: tuple[int, int]) -> None:
    trees = _trees_in(world, region[0], region[1], 48)
    assert trees, "the sample region should hold trees"
    cache: dict[tuple[int, int, int], np.ndarray] = {}
    crossing = 0
    r = FEATURE_MARGIN
    for kind, ax, base, az, variant in trees:
        # The tree alone, stamped into empty air: its full shape.
        alone = np.zeros((2 * r + 1, TREE_MAX_HEIGHT + 2, 2 * r + 1), dtype=np.uint8)
        stamp_tree(alone, kind, r, 0, r, variant, False)
        stamp_tree(alone, kind, r, 0, r, variant, True)
        voxels = np.argwhere(alone != 0)
        world_pts = {(ax - r + int(i), base + int(j), az - r + int(k)) for i, j, k in voxels}
        chunks = {(x // 32, y // 32, z // 32) for x, y, z in world_pts}
        crossing += len(chunks) > 1
        for i, j, k in voxels:
            x, y, z = ax - r + int(i), base + int(j), az - r + int(k)
            got = _block_at(world, cache, x, y, z)
            want = int(alone[i, j, k])
            if kind == TreeKind.CACTUS or want in (Block.OAK_LOG, Block.BIRCH_LOG, Block.SPRUCE_LOG,
                                                   Block.JUNGLE_LOG, Block.ACACIA_LOG):
                assert got == want, f"trunk of tree at {(ax, base, az)} missing at {(x, y, z)}"
            else:
                # A crown voxel is never air: it is this crown, a neighbour's crown or trunk, or terrain.
                assert got != Block.AIR, f"crown of tree at {(ax, base, az)} cut at {(x, y, z)}"
    assert crossing > 0, "the sample should include trees that cross a chunk border"


# Ocean chunks whose caves reach the sea floor: with a crust of 1 voxel these chunks leak.
@pytest.mark.parametrize("c", [(-64, -1, 24), (-64, -2, 24), (-64, -2, 34), (-64, -1, -32), (-64, -1, -35)])
def test_the_sea_never_touches_cave_air(world: World, c: tuple[int, int, int]) -> None:
    v = world.chunk_voxels(*c)
    wet = (v == Block.WATER) | (v == Block.ICE)
    assert wet.any()
    y_world = np.arange(34) + 32 * c[1] - 1
    air = (v == Block.AIR) & (y_world < SEA_LEVEL)[None, :, None]  # air above the sea is fine
    for axis in range(3):
        for shift in (1, -1):
            neighbour_air = np.roll(air, shift, axis=axis)
            edge = [slice(None)] * 3
            edge[axis] = slice(0, 1) if shift == 1 else slice(33, 34)
            neighbour_air[tuple(edge)] = False
            assert not (wet & neighbour_air).any(), f"water next to air below sea level in {c}"


def test_frozen_seas_have_ice_on_top(world: World) -> None:
    v = world.chunk_voxels(-64, -1, -35)  # frozen ocean; y = -1 is padded index 32
    top = v[1:-1, 32, 1:-1]
    below = v[1:-1, 31, 1:-1]
    assert (top == Block.ICE).sum() > 100
    assert not ((top == Block.WATER) & (below == Block.WATER)).all()
