"""Hand-built chunks with the expected answer written out."""

from __future__ import annotations

import numpy as np
import pytest
from _mesh_fixtures import checkerboard

from worldgen.blocks import Block
from worldgen.meshing import ChunkMesh, Face, SubMesh, mesh_chunk
from worldgen.wire import decode_mesh, encode_mesh

P = 5  # padded index of the test voxel (local cell 4)


def empty() -> np.ndarray:
    return np.zeros((34, 34, 34), np.uint8)


def faces_by_dir(sub: SubMesh) -> dict[int, int]:
    return {int(f): int((sub.face == f).sum()) for f in Face}


def only_face(mesh: ChunkMesh, face: Face, cell: tuple[int, int, int] = (P - 1,) * 3) -> np.ndarray:
    sub = mesh.opaque
    sel = (sub.face == face) & (sub.position == cell).all(axis=1)
    assert sel.sum() == 1
    return sub.quads[sel][0]


def test_single_voxel_has_six_open_faces() -> None:
    v = empty()
    v[P, P, P] = Block.STONE
    for ao in (4, 3):
        m = mesh_chunk(v, ao=ao)
        assert len(m.opaque) == 6 and len(m.cutout) == 0 and len(m.translucent) == 0
        assert faces_by_dir(m.opaque) == dict.fromkeys(range(6), 1)
        assert (m.opaque.ao == 3).all()
        assert (m.opaque.ao_packed == 0xFF).all()
        assert (m.opaque.position == 4).all() and (m.opaque.block == Block.STONE).all()
        assert m.opaque.flipped.all()  # a tie goes to the 1-3 diagonal
    # Corner order of the top face (POS_Y: U = +x, V = -z), counter-clockwise seen from above.
    top = SubMesh(only_face(mesh_chunk(v), Face.POS_Y)[None])
    assert top.corners()[0].tolist() == [[4, 5, 5], [5, 5, 5], [5, 5, 4], [4, 5, 4]]


def test_two_adjacent_voxels_have_ten_faces() -> None:
    v = empty()
    v[P, P, P] = v[P + 1, P, P] = Block.STONE
    m = mesh_chunk(v)
    assert len(m.opaque) == 10
    assert faces_by_dir(m.opaque) == {0: 1, 1: 1, 2: 2, 3: 2, 4: 2, 5: 2}
    assert (m.opaque.ao == 3).all()


def corner_scene(diagonal: bool = True) -> np.ndarray:
    """A voxel in an inner corner: occluders above-west (x-1), above-north (z-1) and their diagonal."""
    v = empty()
    v[P, P, P] = Block.STONE
    v[P - 1, P + 1, P] = Block.STONE
    v[P, P + 1, P - 1] = Block.STONE
    if diagonal:
        v[P - 1, P + 1, P - 1] = Block.STONE
    return v


def test_voxel_in_a_corner_known_ao() -> None:
    # Top face corners: 0 = (x0, z1), 1 = (x1, z1), 2 = (x1, z0), 3 = (x0, z0).
    # 0: one side (west) -> 2 | 1: open -> 3 | 2: one side (north) -> 2 | 3: both sides -> 0.
    top = only_face(mesh_chunk(corner_scene(), ao=4), Face.POS_Y)
    ao = [(int(top[7]) >> (2 * i)) & 3 for i in range(4)]
    assert ao == [2, 3, 2, 0]
    assert top[7] == 2 | 3 << 2 | 2 << 4 | 0 << 6 == 46
    # The seed's 3 levels: any side voxel -> 1.
    top3 = only_face(mesh_chunk(corner_scene(), ao=3), Face.POS_Y)
    assert [(int(top3[7]) >> (2 * i)) & 3 for i in range(4)] == [1, 3, 1, 1]


def test_both_sides_give_zero_whatever_the_corner() -> None:
    for diagonal in (True, False):
        top = only_face(mesh_chunk(corner_scene(diagonal), ao=4), Face.POS_Y)
        assert (int(top[7]) >> 6) & 3 == 0


def indices_of_top(v: np.ndarray, ao: int = 4) -> list[int]:
    m = mesh_chunk(v, ao=ao)
    sel = m.opaque.face == Face.POS_Y
    sel &= (m.opaque.position == P - 1).all(axis=1)
    (q,) = np.flatnonzero(sel)
    dec = decode_mesh(encode_mesh(m, (0, 0, 0)))
    return (dec.opaque.indices[6 * q : 6 * q + 6].astype(int) - 4 * int(q)).tolist()


def test_flip_on_asymmetric_patterns() -> None:
    # Only the diagonal of corner 3 occludes: a = (3, 3, 3, 2); a0 + a2 = 6 > a1 + a3 = 5 -> 0-2 diagonal.
    v = empty()
    v[P, P, P] = Block.STONE
    v[P - 1, P + 1, P - 1] = Block.STONE
    assert indices_of_top(v) == [0, 1, 2, 0, 2, 3]
    # Only the diagonal of corner 2 occludes: a = (3, 3, 2, 3); 5 < 6 -> 1-3 diagonal.
    v = empty()
    v[P, P, P] = Block.STONE
    v[P + 1, P + 1, P - 1] = Block.STONE
    assert indices_of_top(v) == [0, 1, 3, 1, 2, 3]
    # The corner scene: (2, 3, 2, 0) -> 4 > 3 -> 0-2; with 3 levels (1, 3, 1, 1) -> 2 < 4 -> 1-3.
    assert indices_of_top(corner_scene(), ao=4) == [0, 1, 2, 0, 2, 3]
    assert indices_of_top(corner_scene(), ao=3) == [0, 1, 3, 1, 2, 3]


def test_empty_chunk_has_no_quads() -> None:
    for mesher in ("culled", "greedy"):
        assert mesh_chunk(empty(), mesher=mesher).quad_count == 0


def test_fully_solid_chunk_has_no_quads() -> None:
    assert mesh_chunk(np.full((34, 34, 34), Block.STONE, np.uint8)).quad_count == 0


def test_solid_interior_in_an_air_apron() -> None:
    v = empty()
    v[1:33, 1:33, 1:33] = Block.STONE
    m = mesh_chunk(v)
    assert len(m.opaque) == 6 * 32 * 32
    assert (m.opaque.ao == 3).all()  # the outward layer is all air
    g = mesh_chunk(v, mesher="greedy")
    assert len(g.opaque) == 6 and (g.opaque.size == 32).all()


@pytest.mark.parametrize(("ao", "level"), [(4, 0), (3, 1)])
def test_checkerboard(ao: int, level: int) -> None:
    m = mesh_chunk(checkerboard(), ao=ao)
    assert len(m.opaque) == 16 * 32 * 32 * 6  # every stone voxel of the interior shows 6 faces
    # Both side voxels of every corner are stone (same parity), so every corner is fully occluded.
    assert (m.opaque.ao == level).all()
    assert mesh_chunk(checkerboard(), ao=ao, mesher="greedy").quad_count == len(m.opaque)


def test_water_next_to_stone() -> None:
    v = empty()
    v[P, P, P] = Block.STONE
    v[P + 1, P, P] = Block.WATER
    m = mesh_chunk(v)
    assert len(m.opaque) == 6  # the stone face against water is drawn
    assert len(m.translucent) == 5  # the water face against stone is hidden
    assert Face.NEG_X not in m.translucent.face.tolist()
    assert (m.translucent.block == Block.WATER).all()


def test_water_next_to_water_and_ice() -> None:
    v = empty()
    v[P, P, P] = v[P + 1, P, P] = Block.WATER
    assert len(mesh_chunk(v).translucent) == 10  # no wall inside a body of water
    v[P + 1, P, P] = Block.ICE
    assert len(mesh_chunk(v).translucent) == 12  # different translucent blocks show each other


def test_leaves_next_to_leaves() -> None:
    v = empty()
    v[P, P, P] = v[P + 1, P, P] = Block.OAK_LEAVES
    m = mesh_chunk(v)
    assert len(m.cutout) == 12 and len(m.opaque) == 0  # cutout hides nothing
    assert (m.cutout.ao == 3).all()  # and occludes nothing


def test_leaves_do_not_occlude_ao_but_stone_does() -> None:
    v = empty()
    v[P, P, P] = Block.STONE
    v[P - 1, P + 1, P] = Block.OAK_LEAVES
    top = only_face(mesh_chunk(v), Face.POS_Y)
    assert top[7] == 0xFF
    v[P - 1, P + 1, P] = Block.STONE
    assert only_face(mesh_chunk(v), Face.POS_Y)[7] != 0xFF


def test_apron_faces_are_not_meshed_but_apron_hides_and_occludes() -> None:
    v = empty()
    v[0, 5, 5] = Block.STONE  # apron only: no face of it is drawn
    assert mesh_chunk(v).quad_count == 0
    v[1, 5, 5] = Block.STONE  # its interior neighbour: the face towards the apron is hidden
    m = mesh_chunk(v)
    assert len(m.opaque) == 5 and Face.NEG_X not in m.opaque.face.tolist()


@pytest.mark.parametrize("block", [Block.AIR, Block.STONE, Block.WATER, Block.ICE, Block.OAK_LEAVES, 200])
def test_uniform_chunks(block: int) -> None:
    from worldgen import meshing

    v = np.full((34, 34, 34), block, np.uint8)
    m = mesh_chunk(v)
    expected = 6 * 32**3 if block == Block.OAK_LEAVES else 0  # only cutout blocks show faces inside
    assert m.quad_count == expected
    # The uniform shortcut agrees with the kernel itself.
    kernel = meshing._culled_kernel(v, meshing._CLASSES, meshing._LANES, meshing._TGROUP, meshing._AO_LUT[0])
    assert sum(len(q) for q in kernel) == expected
