"""The numba kernels against the slow pure-Python reference (tests/reference_worldgen.py)."""

from __future__ import annotations

import numpy as np
import pytest
import reference_worldgen as ref
from hypothesis import given, settings
from hypothesis import strategies as st

from worldgen import Block, World
from worldgen.climate import climate_at_lattice
from worldgen.noise import Field, fbm2

FEATURE_BLOCKS = {
    Block.OAK_LOG, Block.OAK_LEAVES, Block.BIRCH_LOG, Block.BIRCH_LEAVES, Block.SPRUCE_LOG,
    Block.SPRUCE_LEAVES, Block.JUNGLE_LOG, Block.JUNGLE_LEAVES, Block.ACACIA_LOG, Block.ACACIA_LEAVES,
    Block.CACTUS,
}
ORES = {Block.COAL_ORE, Block.IRON_ORE, Block.GOLD_ORE, Block.DIAMOND_ORE}

coord = st.integers(-30_000_000, 29_999_999)


@settings(max_examples=60, deadline=None)
@given(x=coord, z=coord, octaves=st.integers(1, 5))
def test_fbm_matches_reference(world: World, x: int, z: int, octaves: int) -> None:
    t = world._tables
    got = fbm2(t.perm, Field.EROSION, float(x), float(z), 1 / 900, octaves)
    assert got == pytest.approx(ref.fbm2(t, Field.EROSION, float(x), float(z), 1 / 900, octaves), abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(x=coord, z=coord)
def test_climate_matches_reference(world: World, x: int, z: int) -> None:
    out = np.empty(5)
    climate_at_lattice(world._tables.perm, float(x), float(z), out)
    assert out == pytest.approx(ref.lattice_climate(world._tables, x, z), abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(x=coord, z=coord)
def test_columns_match_reference(world: World, x: int, z: int) -> None:
    got = world.column(x, z)
    want = ref.column(world._tables, x, z)
    assert got.height == pytest.approx(want.height, abs=1e-9)
    assert got.overhang == pytest.approx(want.amp, abs=1e-9)
    assert got.surface_height == want.ground or abs(want.height - 0.5 - round(want.height - 0.5)) < 1e-9
    assert got.biome_id == want.biome
    assert [got.temperature, got.humidity, got.continentalness, got.erosion, got.weirdness] == pytest.approx(
        want.climate, abs=1e-12
    )


def _compare_voxels(world: World, c: tuple[int, int, int], n: int, rng: np.random.Generator) -> int:
    v = world.chunk_voxels(*c)
    ox, oy, oz = (32 * ci - 1 for ci in c)
    checked = 0
    for i, j, k in rng.integers(0, 34, size=(n, 3)):
        got = int(v[i, j, k])
        want, margin = ref.terrain_block(world._tables, world.seed, ox + int(i), oy + int(j), oz + int(k))
        if margin < 1e-9:
            continue  # the decision sits on its threshold: float evaluation order may differ
        if got in ORES:
            got = Block.STONE  # ores replace stone only
        if got in FEATURE_BLOCKS:
            assert want == Block.AIR, f"tree block over terrain {want} at {(i, j, k)} of {c}"
            continue
        assert got == want, f"voxel {(i, j, k)} of chunk {c}: kernel {got}, reference {want}"
        checked += 1
    return checked


@pytest.mark.parametrize(
    "c", [(0, 0, 0), (3, -8, 1), (5, -5, 5), (-6, 8, -49), (-6, 7, -49), (-64, -1, -35), (-64, 0, 14), (-53, 1, -6)]
)
def test_chunk_voxels_match_reference(world: World, c: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(abs(hash(c)) % 2**32)
    assert _compare_voxels(world, c, 120, rng) > 100


def test_surface_voxels_match_reference(world: World) -> None:
    """Dense check of the surface layers of one column of chunks, where the rules are busiest."""
    rng = np.random.default_rng(7)
    for c in [(-41, 0, 51), (-51, 0, 22)]:
        v = world.chunk_voxels(*c)
        ox, oy, oz = (32 * ci - 1 for ci in c)
        for i, k in rng.integers(0, 34, size=(12, 2)):
            for j in range(34):
                got = int(v[i, j, k])
                want, margin = ref.terrain_block(world._tables, world.seed, ox + int(i), oy + j, oz + int(k))
                if margin < 1e-9 or got in FEATURE_BLOCKS:
                    continue
                assert (Block.STONE if got in ORES else got) == want, (c, i, j, k)
