"""The mesher on real generated terrain (World("hello")): reference equality, seams, greedy coverage."""

from __future__ import annotations

import numpy as np
import pytest
from _mesh_fixtures import keys_from_mesh, keys_from_wire
from reference_mesher import face_key, mesh_reference
from test_meshing_greedy import assert_same_surface

from worldgen import World
from worldgen.meshing import mesh_chunk
from worldgen.wire import encode_mesh

# A subset of benchmarks/chunk_set.py, chosen for a mix of passes at a modest reference cost.
CHUNKS = {
    "surface/plains": (-64, 0, -60),
    "surface/forest": (0, 0, 0),  # leaves: a large cutout pass
    "mountain/overhangs": (-6, 7, -49),
    "ocean/shallow": (-64, -1, -64),
    "underground/caves": (3, -8, 1),
}


@pytest.mark.parametrize("name", sorted(CHUNKS))
def test_real_terrain_matches_reference(world: World, name: str) -> None:
    c = CHUNKS[name]
    padded = world.chunk_voxels(*c)
    ao = 3 if name.startswith("ocean") else 4
    ref = sorted(face_key(f) for f in mesh_reference(padded, ao))
    mesh = mesh_chunk(padded, ao=ao)
    assert ref, "the chunk has a surface"
    assert sorted(keys_from_mesh(mesh)) == ref
    assert sorted(keys_from_wire(encode_mesh(mesh, c))) == ref
    assert_same_surface(mesh, mesh_chunk(padded, ao=ao, mesher="greedy"))


def test_real_terrain_seam(world: World) -> None:
    c = CHUNKS["surface/plains"]
    a = world.chunk_voxels(*c)
    b = world.chunk_voxels(c[0] + 1, c[1], c[2])
    assert (a[32:34] == b[0:2]).all()  # the generator's apron contract, which the seam relies on
    region = np.concatenate([a[:33], b[1:]], axis=0)  # world x from 32cx - 1 to 32cx + 64
    together = sorted(face_key(f) for f in mesh_reference(region))
    apart = keys_from_mesh(mesh_chunk(a)) + keys_from_mesh(mesh_chunk(b), (32, 0, 0))
    assert sorted(apart) == together
    assert any(k[1][0] in (31, 32) for k in together)  # type: ignore[index]
