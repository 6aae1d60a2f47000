"""Wire round trips, formats v2 and v1: meshes in both layouts, voxels, frames; header fields and buffer
contents; the face and tile of every v2 standard vertex."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from _mesh_fixtures import checkerboard, random_padded, synthetic_padded

from worldgen.blocks import FACE_TILES, NO_TILE, Block
from worldgen.coords import ChunkCoord
from worldgen.errors import OptionError
from worldgen.meshing import ChunkMesh, SubMesh, mesh_chunk
from worldgen.version import GENERATOR_VERSION
from worldgen.wire import (
    COMPACT_VERTEX,
    FRAME_HEADER_SIZE,
    MESH_HEADER_SIZE,
    STANDARD_VERTEX,
    STANDARD_VERTEX_V1,
    FrameKind,
    decode_frame,
    decode_frames,
    decode_mesh,
    decode_voxels,
    encode_frame,
    encode_mesh,
    encode_voxels,
    unpack_compact,
    voxels_in_format,
)

COORD = ChunkCoord(3, -2, -7)


def quads_mesh(n: int) -> ChunkMesh:
    q = np.zeros((n, 8), np.uint8)
    q[:, 3] = 2
    q[:, 4] = Block.STONE
    q[:, 5:7] = 1
    q[:, 7] = 0xFF
    empty = SubMesh(np.zeros((0, 8), np.uint8))
    return ChunkMesh(SubMesh(q), empty, empty, 4, "culled")


@pytest.mark.parametrize("fmt", [2, 1])
@pytest.mark.parametrize("layout", ["compact", "standard"])
@pytest.mark.parametrize(("ao", "mesher"), [(4, "culled"), (3, "culled"), (4, "greedy"), (3, "greedy")])
def test_mesh_round_trip(layout: str, ao: int, mesher: str, fmt: int) -> None:
    mesh = mesh_chunk(synthetic_padded(0, 0, 0), ao=ao, mesher=mesher)
    data = encode_mesh(mesh, COORD, layout=layout, format=fmt)
    if fmt == 2:
        assert data == encode_mesh(mesh, COORD, layout=layout)  # the default
    dec = decode_mesh(data)
    assert (dec.format_version, dec.generator_version, dec.coord) == (fmt, GENERATOR_VERSION, COORD)
    assert (dec.layout, dec.ao, dec.mesher) == (layout, ao, mesher)
    want_dtype = COMPACT_VERTEX if layout == "compact" else (STANDARD_VERTEX if fmt == 2 else STANDARD_VERTEX_V1)
    for sub, dsub in zip(mesh.passes, dec.passes, strict=True):
        n = len(sub)
        assert len(dsub) == n and dsub.vertices.shape == (4 * n,) and dsub.indices.shape == (6 * n,)
        corners = sub.corners().reshape(-1, 3)
        assert (dsub.positions() == corners).all()
        assert (dsub.ao_packed() == np.repeat(sub.ao_packed, 4)).all()
        assert (dsub.block() == np.repeat(sub.block, 4)).all()
        u = np.tile([0, 1, 1, 0], n) * np.repeat(sub.size[:, 0], 4)
        v = np.tile([0, 0, 1, 1], n) * np.repeat(sub.size[:, 1], 4)
        assert dsub.vertices.dtype == want_dtype
        if layout == "compact":
            f = unpack_compact(dsub.vertices)
            assert (f["face"] == np.repeat(sub.face, 4)).all()
            assert (f["corner"] == np.tile(np.arange(4), n)).all()
            assert (f["ao"] == sub.ao.reshape(-1)).all()
            assert (f["u"] == u).all() and (f["v"] == v).all()
        else:
            uv = dsub.vertices["uv"].astype(np.int64)
            assert (uv[:, 0] == u).all() and (uv[:, 1] == v).all()
        if layout == "standard" and fmt == 1:
            assert dsub.face() is None and dsub.tile() is None  # v1 standard vertices do not carry them
        else:
            face = dsub.face()
            assert face is not None and (face == np.repeat(sub.face, 4)).all()
        if layout == "standard" and fmt == 2:
            tile = dsub.tile()
            assert tile is not None and (tile == FACE_TILES[np.repeat(sub.block, 4), np.repeat(sub.face, 4)]).all()
        assert dsub.indices.dtype == np.uint16


def test_header_layout_and_alignment() -> None:
    mesh = mesh_chunk(synthetic_padded(0, 0, 0))
    for fmt, layout, stride in ((2, "compact", 8), (2, "standard", 24), (1, "compact", 8), (1, "standard", 20)):
        data = encode_mesh(mesh, COORD, layout=layout, format=fmt)
        assert data[:4] == b"VXWM" and struct.unpack_from("<HHI", data, 4) == (fmt, 92, GENERATOR_VERSION)
        assert struct.unpack_from("<iiiBBBBI", data, 12) == (
            3,
            -2,
            -7,
            layout == "standard",
            4,
            0,
            stride,
            len(data),
        )
        cursor = MESH_HEADER_SIZE
        for p, sub in enumerate(mesh.passes):
            vc, ic, voff, ioff, isz = struct.unpack_from("<IIIIB", data, 32 + 20 * p)
            assert (vc, ic, isz) == (4 * len(sub), 6 * len(sub), 2)
            assert voff == cursor and voff % 4 == 0 and ioff % 4 == 0
            assert ioff == voff + vc * stride
            cursor = ioff + ic * isz
        assert cursor == len(data)


def test_empty_mesh_is_just_the_header() -> None:
    data = encode_mesh(mesh_chunk(np.zeros((34, 34, 34), np.uint8)), COORD)
    assert len(data) == MESH_HEADER_SIZE
    assert all(len(s) == 0 for s in decode_mesh(data).passes)


@pytest.mark.parametrize(("quads", "size"), [(16384, 2), (16385, 4)])
def test_index_size_switches_above_65536_vertices(quads: int, size: int) -> None:
    data = encode_mesh(quads_mesh(quads), COORD)
    assert struct.unpack_from("<B", data, 32 + 16)[0] == size
    idx = decode_mesh(data).opaque.indices
    assert idx.dtype == (np.uint16 if size == 2 else np.uint32)
    assert int(idx.max()) == 4 * quads - 1


def test_checkerboard_uses_uint32_indices() -> None:
    dec = decode_mesh(encode_mesh(mesh_chunk(checkerboard()), COORD))
    assert dec.opaque.indices.dtype == np.uint32 and len(dec.opaque) == 98304


def test_mesh_encoding_option_errors() -> None:
    mesh = quads_mesh(1)
    with pytest.raises(OptionError) as e:
        encode_mesh(mesh, COORD, layout="fancy")
    assert e.value.field == "layout"
    with pytest.raises(OptionError) as e:
        encode_mesh("mesh", COORD)  # type: ignore[arg-type]
    assert e.value.field == "mesh"
    with pytest.raises(OptionError) as e:
        encode_mesh(mesh, (1, 2))  # type: ignore[arg-type]
    assert e.value.field == "coord"
    for bad in (0, 3, "2", True, 2.0):
        with pytest.raises(OptionError) as e:
            encode_mesh(mesh, COORD, format=bad)  # type: ignore[arg-type]
        assert e.value.field == "format"


@pytest.mark.parametrize("fmt", [2, 1])
@pytest.mark.parametrize("padding", [0, 1])
def test_voxel_round_trip(padding: int, fmt: int) -> None:
    full = synthetic_padded(0, 0, 0)
    blocks = full if padding else np.ascontiguousarray(full[1:33, 1:33, 1:33])
    data = encode_voxels(blocks, COORD, padding=padding, format=fmt)
    dec = decode_voxels(data)
    assert (dec.coord, dec.padding, dec.generator_version) == (COORD, padding, GENERATOR_VERSION)
    assert dec.format_version == fmt
    # Voxel payloads of the two versions differ in the version field only.
    other = encode_voxels(blocks, COORD, padding=padding, format=3 - fmt)
    assert data[:4] + data[6:] == other[:4] + other[6:] and struct.unpack_from("<H", data, 4) == (fmt,)
    assert voxels_in_format(other, fmt) == data and voxels_in_format(data, fmt) is data
    assert dec.blocks.shape == blocks.shape and (dec.blocks == blocks).all()
    assert dec.palette.tolist() == sorted(set(blocks.reshape(-1).tolist()))
    assert len(data) % 4 == 0
    assert len(data) < blocks.size // 4  # terrain compresses well with runs


def test_voxel_round_trip_random_and_uniform() -> None:
    rng = np.random.default_rng(7)
    v = rng.integers(0, 256, (34, 34, 34), dtype=np.uint8)  # 256-entry palette, runs of ~1
    assert (decode_voxels(encode_voxels(v, COORD, padding=1)).blocks == v).all()
    air = np.zeros((42, 42, 42), np.uint8)  # 74088 voxels: one run longer than 65535 is split
    data = encode_voxels(air, COORD, padding=5)
    assert struct.unpack_from("<HI", data, 26) == (1, 2)
    assert (decode_voxels(data).blocks == 0).all()


def test_voxel_option_errors() -> None:
    v = np.zeros((34, 34, 34), np.uint8)
    for kwargs, field in (
        ({"padding": 0}, "blocks"),
        ({"padding": -1}, "padding"),
        ({"padding": True}, "padding"),
    ):
        with pytest.raises(OptionError) as e:
            encode_voxels(v, COORD, **kwargs)  # type: ignore[arg-type]
        assert e.value.field == field
    with pytest.raises(OptionError):
        encode_voxels(v.astype(np.int16), COORD, padding=1)  # type: ignore[arg-type]
    with pytest.raises(OptionError) as e:
        encode_voxels(v, COORD, padding=1, format=0)
    assert e.value.field == "format"
    for payload, fmt, field in ((encode_voxels(v, COORD, padding=1), 3, "format"), (b"VXWM" + bytes(40), 1, "payload")):
        with pytest.raises(OptionError) as e:
            voxels_in_format(payload, fmt)
        assert e.value.field == field


@pytest.mark.parametrize("fmt", [2, 1])
def test_frames_round_trip(fmt: int) -> None:
    v = random_padded(np.random.default_rng(1), (Block.STONE, Block.WATER), 0.2)
    mesh = encode_mesh(mesh_chunk(v), COORD, layout="standard", format=fmt)
    vox = encode_voxels(v, COORD, padding=1, format=fmt)
    odd = encode_voxels(np.zeros((34, 34, 34), np.uint8), (0, 0, 1), padding=1)
    stream = encode_frame(COORD, mesh, "mesh") + encode_frame(COORD, vox, FrameKind.VOXELS)
    stream += encode_frame((0, 0, 1), odd, "voxels")
    frames = list(decode_frames(stream))
    assert [(f.coord, f.kind) for f in frames] == [
        (COORD, FrameKind.MESH),
        (COORD, FrameKind.VOXELS),
        (ChunkCoord(0, 0, 1), FrameKind.VOXELS),
    ]
    assert [f.payload for f in frames] == [mesh, vox, odd]
    assert decode_mesh(frames[0].payload).format_version == decode_voxels(frames[1].payload).format_version == fmt
    first, nxt = decode_frame(stream)
    assert nxt == FRAME_HEADER_SIZE + len(mesh) and nxt % 4 == 0 and first.payload == mesh
    assert len(stream) % 4 == 0


def test_frame_option_errors() -> None:
    vox = encode_voxels(np.zeros((34, 34, 34), np.uint8), COORD, padding=1)
    for args, field in (
        ((COORD, vox, "mesh"), "payload"),  # kind does not match the payload's magic
        ((COORD, vox, "chunk"), "kind"),
        (((0, 0, 0), vox, "voxels"), "coord"),  # coordinates differ from the payload's
        ((COORD, b"short", "voxels"), "payload"),
    ):
        with pytest.raises(OptionError) as e:
            encode_frame(*args)  # type: ignore[arg-type]
        assert e.value.field == field


def test_fast_and_general_compact_paths_agree() -> None:
    # A "culled" mesh whose quads are not all 1x1 takes the general path and still encodes right.
    greedy = mesh_chunk(synthetic_padded(0, 0, 0), mesher="greedy")
    relabelled = ChunkMesh(greedy.opaque, greedy.cutout, greedy.translucent, 4, "culled")
    a = decode_mesh(encode_mesh(greedy, COORD))
    b = decode_mesh(encode_mesh(relabelled, COORD))
    for sa, sb in zip(a.passes, b.passes, strict=True):
        assert (sa.vertices == sb.vertices).all() and (sa.indices == sb.indices).all()
    # And the 1x1 fast path gives the general path's bytes.
    culled = mesh_chunk(synthetic_padded(0, 0, 0))
    as_greedy = ChunkMesh(culled.opaque, culled.cutout, culled.translucent, 4, "greedy")
    assert encode_mesh(culled, COORD)[92:] == encode_mesh(as_greedy, COORD)[92:]


def test_warm_up_kernels_compiles_the_uint32_index_paths() -> None:
    from worldgen import wire

    wire.warm_up_kernels()
    # The rare specialisations a huge chunk needs are ready: no request pays their JIT.
    assert {str(sig[-1].dtype) for sig in wire._fill_standard.signatures} >= {"uint16", "uint32"}


def test_fast_path_with_uint32_indices_matches_general_path() -> None:
    culled = mesh_chunk(checkerboard())  # 98,304 quads: uint32 indices
    as_greedy = ChunkMesh(culled.opaque, culled.cutout, culled.translucent, 4, "greedy")
    assert encode_mesh(culled, COORD)[92:] == encode_mesh(as_greedy, COORD)[92:]


def test_standard_v2_vertices_say_the_compact_payloads_face_and_tile() -> None:
    """The slow obvious check, on real terrain: vertex by vertex, the standard v2 payload's face and
    tile are the compact payload's face bits and block id looked up in FACE_TILES (the two payloads
    of one mesh list the same quads in the same order)."""
    from worldgen import World

    world = World("tiles")
    for coord in ((0, 0, 0), (3, 1, -2), (-7, -1, 5)):
        padded = world.chunk_voxels(*coord)
        for mesher in ("culled", "greedy"):
            mesh = mesh_chunk(padded, mesher=mesher)
            compact = decode_mesh(encode_mesh(mesh, coord))
            standard = decode_mesh(encode_mesh(mesh, coord, layout="standard"))
            for cp, sp in zip(compact.passes, standard.passes, strict=True):
                assert len(cp) == len(sp)
                for w0, w1, vertex in zip(cp.vertices["w0"], cp.vertices["w1"], sp.vertices, strict=True):
                    face, block = (int(w0) >> 18) & 7, int(w1) & 255
                    assert vertex["face"] == face
                    assert vertex["tile"] == FACE_TILES[block, face] != NO_TILE
                    assert (vertex["uv"][2], vertex["uv"][3]) == (block, (int(w1) >> 8) & 255)


def test_a_block_without_tiles_gets_tile_minus_one() -> None:
    mesh = quads_mesh(2)
    mesh.opaque.quads[1, 4] = 200  # an unregistered id (the mesher never makes one: it is air to it)
    dec = decode_mesh(encode_mesh(mesh, COORD, layout="standard"))
    assert dec.opaque.vertices["tile"].tolist() == [FACE_TILES[Block.STONE, 2]] * 4 + [-1.0] * 4
    tile = dec.opaque.tile()
    assert tile is not None and tile.tolist() == [int(FACE_TILES[Block.STONE, 2])] * 4 + [NO_TILE] * 4
