"""The numba mesher against the pure-Python reference: same faces, AO values and triangles sent."""

from __future__ import annotations

import numpy as np
import pytest
from _mesh_fixtures import keys_from_mesh, keys_from_wire, random_padded, synthetic_padded
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_mesher import face_key, mesh_reference

from worldgen.blocks import Block
from worldgen.meshing import mesh_chunk
from worldgen.wire import encode_mesh

# Opaque, cutout and two different translucent blocks, so every culling rule is exercised.
PALETTE = (Block.STONE, Block.DIRT, Block.OAK_LEAVES, Block.WATER, Block.ICE)


def assert_matches_reference(padded: np.ndarray, ao: int, layouts: tuple[str, ...] = ("compact",)) -> None:
    ref = sorted(face_key(f) for f in mesh_reference(padded, ao))
    mesh = mesh_chunk(padded, ao=ao)
    assert sorted(keys_from_mesh(mesh)) == ref
    for layout in layouts:
        assert sorted(keys_from_wire(encode_mesh(mesh, (0, 0, 0), layout=layout))) == ref


voxel = st.tuples(st.integers(0, 6), st.integers(0, 6), st.integers(0, 6), st.sampled_from(PALETTE))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    origin=st.tuples(st.integers(0, 27), st.integers(0, 27), st.integers(0, 27)),
    voxels=st.lists(voxel, min_size=1, max_size=60),
    ao=st.sampled_from([4, 3]),
)
def test_sparse_random_chunks_match_reference(
    origin: tuple[int, int, int], voxels: list[tuple[int, int, int, int]], ao: int
) -> None:
    # A small cluster anywhere in the padded chunk, apron included, so border AO is covered too.
    padded = np.zeros((34, 34, 34), np.uint8)
    for x, y, z, b in voxels:
        padded[origin[0] + x, origin[1] + y, origin[2] + z] = b
    assert_matches_reference(padded, ao)


@settings(max_examples=2, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.05, 0.3), ao=st.sampled_from([4, 3]))
def test_dense_random_chunks_match_reference(seed: int, density: float, ao: int) -> None:
    padded = random_padded(np.random.default_rng(seed), PALETTE, density)
    assert_matches_reference(padded, ao, layouts=("compact", "standard"))


@pytest.mark.parametrize(("coord", "ao"), [((0, 0, 0), 4), ((1, 0, 2), 3), ((0, -1, 0), 4), ((3, 0, -1), 3)])
def test_synthetic_terrain_matches_reference(coord: tuple[int, int, int], ao: int) -> None:
    assert_matches_reference(synthetic_padded(*coord), ao, layouts=("compact", "standard"))
