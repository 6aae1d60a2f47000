"""Seams: two adjacent chunks meshed apart give exactly the faces of one mesh of both together."""

from __future__ import annotations

import numpy as np
import pytest
from _mesh_fixtures import keys_from_mesh, keys_from_wire, synthetic_region
from reference_mesher import face_key, mesh_reference

from worldgen.blocks import Block
from worldgen.meshing import mesh_chunk
from worldgen.wire import encode_mesh


def region_pair(axis: int, kind: str) -> np.ndarray:
    shape = [34, 34, 34]
    shape[axis] = 66
    if kind == "synthetic":
        # Chunks (0, 0, 0) and its +axis neighbour of the synthetic world, apron included.
        return synthetic_region(-1, -1, -1, *shape)
    rng = np.random.default_rng(axis)
    blocks = np.array([Block.STONE, Block.OAK_LEAVES, Block.WATER, Block.ICE], np.uint8)
    # Random voxels in a slab around the shared plane (region index 32..33 on ``axis``), air elsewhere.
    solid = rng.random(shape) < 0.3
    keep = np.zeros(shape, bool)
    keep[tuple(slice(28, 38) if d == axis else slice(None) for d in range(3))] = True
    solid &= keep
    return np.where(solid, rng.choice(blocks, size=shape), 0).astype(np.uint8)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("kind", ["synthetic", "random"])
def test_two_chunks_equal_one_mesh_of_both(axis: int, kind: str) -> None:
    region = region_pair(axis, kind)
    a = region[tuple(slice(0, 34) if d == axis else slice(None) for d in range(3))]
    b = region[tuple(slice(32, 66) if d == axis else slice(None) for d in range(3))]
    shift = tuple(32 if d == axis else 0 for d in range(3))
    together = sorted(face_key(f) for f in mesh_reference(region))
    ma, mb = mesh_chunk(np.ascontiguousarray(a)), mesh_chunk(np.ascontiguousarray(b))
    apart = keys_from_mesh(ma) + keys_from_mesh(mb, shift)  # type: ignore[arg-type]
    # No missing and no doubled faces, and the same AO on both sides of the plane.
    assert sorted(apart) == together
    wire = keys_from_wire(encode_mesh(ma, (0, 0, 0))) + keys_from_wire(encode_mesh(mb, (0, 0, 0)), shift)  # type: ignore[arg-type]
    assert sorted(wire) == together
    # The plane itself is populated, so the test is not vacuous.
    on_plane = [k for k in together if k[1][axis] in (31, 32)]  # type: ignore[index]
    assert on_plane
