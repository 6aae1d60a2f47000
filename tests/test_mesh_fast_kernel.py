"""The word-wide mask build and exact-size output of the culled kernel against the reference mesher.

The kernel reads each row as 8-voxel words and takes a shortcut for words of a single block, so these
chunks are made of runs of one block (words that are uniform, mixed and straddling word and row
boundaries), with block ids past the named ones (air to the mesher) among them.
"""

from __future__ import annotations

import numpy as np
import pytest
from _mesh_fixtures import keys_from_mesh, keys_from_wire
from reference_mesher import face_key, mesh_reference

from worldgen import meshing
from worldgen.blocks import Block
from worldgen.meshing import mesh_chunk
from worldgen.wire import encode_mesh

PALETTE = np.array([Block.AIR, Block.STONE, Block.DIRT, Block.OAK_LEAVES, Block.WATER, Block.ICE, 200], np.uint8)


def runs_padded(rng: np.random.Generator, mean_run: float) -> np.ndarray:
    """A padded chunk of runs of one block along the flattened C order (rows of 34 are not aligned)."""
    flat = np.empty(34**3, np.uint8)
    i = 0
    while i < flat.size:
        n = int(rng.geometric(1 / mean_run))
        flat[i : i + n] = rng.choice(PALETTE)
        i += n
    return flat.reshape(34, 34, 34)


@pytest.mark.parametrize(("seed", "mean_run", "ao"), [(1, 6.0, 4), (2, 20.0, 3), (3, 60.0, 4), (4, 3.0, 3)])
def test_runs_of_blocks_match_reference(seed: int, mean_run: float, ao: int) -> None:
    padded = runs_padded(np.random.default_rng(seed), mean_run)
    ref = sorted(face_key(f) for f in mesh_reference(padded, ao))
    mesh = mesh_chunk(padded, ao=ao)
    assert sorted(keys_from_mesh(mesh)) == ref
    assert sorted(keys_from_wire(encode_mesh(mesh, (0, 0, 0)))) == ref
    # Exact-size passes: every quad is in the pass of its block's render class.
    for cls, sub in zip((1, 2, 3), mesh.passes, strict=True):
        assert (meshing._CLASSES[sub.block] == cls).all()


def test_wrapper_matches_kernel() -> None:
    padded = runs_padded(np.random.default_rng(5), 10.0)
    for mode in (0, 1):
        tables = (meshing._CLASSES, meshing._LANES, meshing._TGROUP, meshing._AO_LUT[mode])
        direct = meshing._culled_kernel(padded, *tables)
        wrapped = meshing._culled(padded, mode)
        for a, b in zip(direct, wrapped, strict=True):
            assert a.shape[1] == 8 and (a == b).all()


@pytest.mark.parametrize("block", [Block.AIR, Block.STONE, Block.WATER, Block.OAK_LEAVES])
def test_uniform_chunks(block: int) -> None:
    """The kernel-side shortcut for a chunk of one block: no face, except for a cutout block, whose
    every interior face shows; and one odd voxel in the last word defeats it."""
    padded = np.full((34, 34, 34), block, np.uint8)
    mesh = mesh_chunk(padded)
    ref = sorted(face_key(f) for f in mesh_reference(padded, 4))
    assert sorted(keys_from_mesh(mesh)) == ref
    assert (mesh.quad_count == 0) == (block != Block.OAK_LEAVES)
    odd = padded.copy()
    odd[33, 33, 33] = Block.DIRT if block != Block.DIRT else Block.AIR
    assert sorted(keys_from_mesh(mesh_chunk(odd))) == sorted(face_key(f) for f in mesh_reference(odd, 4))


def test_fast_and_checked_calls_agree() -> None:
    """The one-expression check of the common call and the full checks (a non-contiguous array, a
    numpy integer ao, an int subclass coordinate) give the same bytes; so do the whole-payload kernel
    of a culled compact mesh and the general encoder (taken for quads that are not the mesher's own
    writable arrays)."""
    from worldgen.meshing import ChunkMesh, SubMesh

    padded = runs_padded(np.random.default_rng(6), 12.0)
    data = encode_mesh(mesh_chunk(padded), (1, -2, 3))
    strided = np.asfortranarray(padded)
    assert not strided.flags.c_contiguous

    class Coord(int):
        pass

    assert encode_mesh(mesh_chunk(strided, ao=np.int64(4)), (Coord(1), -2, 3)) == data  # type: ignore[arg-type]
    mesh = mesh_chunk(padded)
    frozen = []
    for sub in mesh.passes:
        quads = sub.quads.copy()
        quads.setflags(write=False)
        frozen.append(SubMesh(quads))
    general = encode_mesh(ChunkMesh(*frozen, ao=mesh.ao, mesher=mesh.mesher), (1, -2, 3))
    assert type(data) is bytes and general == data
