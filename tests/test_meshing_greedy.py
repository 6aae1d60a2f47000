"""Greedy mode covers exactly the culled surface, and never merges faces of different AO or block."""

from __future__ import annotations

import numpy as np
import pytest
from _mesh_fixtures import random_padded, synthetic_padded
from hypothesis import given, settings
from hypothesis import strategies as st

from worldgen.blocks import Block
from worldgen.meshing import ChunkMesh, SubMesh, mesh_chunk


def unit_faces(sub: SubMesh) -> list[tuple[int, ...]]:
    """Rasterise quads into unit faces (cell, face, block, packed AO), one per covered cell."""
    out = []
    corners = sub.corners()
    for q in range(len(sub)):
        lo = corners[q].min(axis=0)
        hi = corners[q].max(axis=0)
        f = int(sub.face[q])
        normal_axis = f // 2
        extent = [range(lo[a], hi[a]) if a != normal_axis else [int(sub.position[q, a])] for a in range(3)]
        for x in extent[0]:
            for y in extent[1]:
                for z in extent[2]:
                    out.append((int(x), int(y), int(z), f, int(sub.block[q]), int(sub.ao_packed[q])))
    return out


def assert_same_surface(culled: ChunkMesh, greedy: ChunkMesh) -> None:
    for c, g in zip(culled.passes, greedy.passes, strict=True):
        assert (c.size == 1).all()
        want = sorted(map(tuple, c.quads[:, [0, 1, 2, 3, 4, 7]].tolist()))
        got = unit_faces(g)
        # Equal as lists: every culled face covered exactly once (no gap, no overlap), and each with
        # the block and the AO byte of its quad, i.e. no quad mixes AO or blocks.
        assert sorted(got) == want
        assert (g.size >= 1).all()


@pytest.mark.parametrize("coord", [(0, 0, 0), (2, 0, 3), (0, -1, 0)])
@pytest.mark.parametrize("ao", [4, 3])
def test_greedy_covers_culled_surface_terrain(coord: tuple[int, int, int], ao: int) -> None:
    v = synthetic_padded(*coord)
    culled, greedy = mesh_chunk(v, ao=ao), mesh_chunk(v, ao=ao, mesher="greedy")
    assert_same_surface(culled, greedy)
    assert greedy.quad_count < culled.quad_count


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.02, 0.98))
def test_greedy_covers_culled_surface_random(seed: int, density: float) -> None:
    v = random_padded(
        np.random.default_rng(seed), (Block.STONE, Block.DIRT, Block.WATER, Block.OAK_LEAVES), density
    )
    assert_same_surface(mesh_chunk(v), mesh_chunk(v, mesher="greedy"))


def test_greedy_merges_a_flat_floor_and_splits_at_ao_changes() -> None:
    v = np.zeros((34, 34, 34), np.uint8)
    v[:, :6, :] = Block.STONE  # floor, top face at local y = 4
    g = mesh_chunk(v, mesher="greedy")
    assert len(g.opaque) == 1 and g.opaque.size.tolist() == [[32, 32]]
    v[10, 6, 10] = Block.STONE  # a bump darkens the corners around it: the floor must split there
    g = mesh_chunk(v, mesher="greedy")
    floor = g.opaque.quads[(g.opaque.face == 2) & (g.opaque.position[:, 1] == 4)]
    assert len(floor) > 1
    assert len({int(p) for p in floor[:, 7]}) > 1  # quads of different AO
