"""AO level mapping (both modes, all 8 occluder combinations), packing and the float16 cast."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from worldgen.blocks import Block
from worldgen.meshing import ChunkMesh, Face, SubMesh, ao_level, flip_table, mesh_chunk, pack_ao, unpack_ao
from worldgen.wire import decode_mesh, encode_mesh

# (side1, side2, corner) -> level, written out: domain.md sections 1 and 2.
EXPECTED_4 = {
    (0, 0, 0): 3, (0, 0, 1): 2, (1, 0, 0): 2, (0, 1, 0): 2,
    (1, 0, 1): 1, (0, 1, 1): 1, (1, 1, 0): 0, (1, 1, 1): 0,
}  # fmt: skip
EXPECTED_3 = {
    (0, 0, 0): 3, (0, 0, 1): 2, (1, 0, 0): 1, (0, 1, 0): 1,
    (1, 0, 1): 1, (0, 1, 1): 1, (1, 1, 0): 1, (1, 1, 1): 1,
}  # fmt: skip


@pytest.mark.parametrize(("mode", "expected"), [(4, EXPECTED_4), (3, EXPECTED_3)])
def test_level_function_on_all_combinations(mode: int, expected: dict[tuple[int, int, int], int]) -> None:
    for combo, level in expected.items():
        assert ao_level(*combo, mode=mode) == level, combo


@pytest.mark.parametrize(("mode", "expected"), [(4, EXPECTED_4), (3, EXPECTED_3)])
def test_mesher_on_all_combinations(mode: int, expected: dict[tuple[int, int, int], int]) -> None:
    # Top face of the voxel at padded (5, 5, 5); corner 0 is the lattice point (x0, y1, z1): its sides
    # are the cells west (4, 6, 5) and south (5, 6, 6) of the outward neighbour, its diagonal (4, 6, 6).
    cells = {"side1": (4, 6, 5), "side2": (5, 6, 6), "corner": (4, 6, 6)}
    for s1, s2, c in itertools.product((0, 1), repeat=3):
        v = np.zeros((34, 34, 34), np.uint8)
        v[5, 5, 5] = Block.STONE
        for flag, cell in zip((s1, s2, c), cells.values(), strict=True):
            if flag:
                v[cell] = Block.STONE
        sub = mesh_chunk(v, ao=mode).opaque
        top = sub.ao[(sub.face == Face.POS_Y) & (sub.position == 4).all(axis=1)][0]
        assert top[0] == expected[(s1, s2, c)], (s1, s2, c)


def test_pack_bits_follow_corner_order() -> None:
    assert pack_ao([1, 0, 0, 0]) == 0b00000001
    assert pack_ao([0, 2, 0, 0]) == 0b00001000
    assert pack_ao([0, 0, 3, 0]) == 0b00110000
    assert pack_ao([0, 0, 0, 1]) == 0b01000000
    for b in range(256):
        assert pack_ao(unpack_ao(b).tolist()) == b


def test_flip_table_rule() -> None:
    flips = flip_table()
    for b in range(256):
        a = unpack_ao(b).astype(int)
        assert flips[b] == (not a[0] + a[2] > a[1] + a[3])


def test_float16_cast_is_exact_for_every_byte() -> None:
    values = np.arange(256)
    assert (values.astype(np.float16).astype(np.int64) == values).all()
    # Through the standard layout: one quad per packed byte, read back as the shader does.
    quads = np.zeros((256, 8), np.uint8)
    quads[:, 3] = Face.POS_Y
    quads[:, 4] = Block.STONE
    quads[:, 5:7] = 1
    quads[:, 7] = values
    empty = SubMesh(np.zeros((0, 8), np.uint8))
    mesh = ChunkMesh(SubMesh(quads), empty, empty, 4, "culled")
    dec = decode_mesh(encode_mesh(mesh, (0, 0, 0), layout="standard"))
    w = dec.opaque.vertices["uv"][:, 3]
    assert w.dtype == np.float16
    packed = w.astype(np.int64)
    assert (packed == np.repeat(values, 4)).all()
    levels = (packed[:, None] >> (2 * np.arange(4))) & 3
    assert (levels == np.repeat(unpack_ao(values), 4, axis=0)).all()
