"""The client's own wire decoder (voxel_client.wire, numpy only) against the library's (worldgen.wire).

* the golden payloads (tests/golden/, wire formats v1 and v2) decode to the same arrays and header values;
* many generated payloads (random scenes, synthetic terrain, real terrain, both layouts, both AO
  modes, both meshers, both wire formats, uint16 and uint32 indices, voxels with every padding)
  decode the same;
* malformed payloads (the cases of tests/test_wire_decode_errors.py, and fuzzed edits and cuts of
  valid payloads) are refused by both with the same field and message, or accepted by both alike;
* the memory bound of docs/reliability.md ("payload decoding memory <= 4 x input + 1 MiB") holds for
  the client's decoder too (the cases of tests/test_fuzz_bounds.py).
"""

from __future__ import annotations

import contextlib
import functools
import struct
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _mesh_fixtures import checkerboard, random_padded, synthetic_padded
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import worldgen.errors
import worldgen.wire as wg
from voxel_client import ChunkCoord
from voxel_client import wire as vc
from worldgen import BLOCKS, World
from worldgen.meshing import mesh_chunk

GOLDEN = Path(__file__).parent / "golden"
COORD = (5, -1, -3)  # the goldens' chunk (tests/test_wire_golden.py)
OPTIONS = [(lay, ao, mesher) for lay in ("compact", "standard") for ao in (4, 3) for mesher in ("culled", "greedy")]
FORMATS = (2, 1)
Decoder = Callable[[bytes], Any]


# -- comparing outcomes --------------------------------------------------------------------------


def assert_same_mesh(got: vc.DecodedMesh, want: wg.DecodedMesh) -> None:
    assert isinstance(got, vc.DecodedMesh)
    assert (got.format_version, got.generator_version, tuple(got.coord), got.layout, got.ao, got.mesher) == (
        want.format_version,
        want.generator_version,
        tuple(want.coord),
        want.layout,
        want.ao,
        want.mesher,
    )
    assert type(got.coord) is ChunkCoord
    for g, w in zip(got.passes, want.passes, strict=True):
        assert g.vertices.dtype == w.vertices.dtype
        assert np.array_equal(g.vertices, w.vertices)
        assert g.indices.dtype == w.indices.dtype
        assert np.array_equal(g.indices, w.indices)
        assert len(g) == len(w)
        assert np.array_equal(g.positions(), w.positions())
        assert np.array_equal(g.ao_packed(), w.ao_packed())
        assert np.array_equal(g.block(), w.block())
        for gv, wv in ((g.face(), w.face()), (g.tile(), w.tile())):
            assert (gv is None and wv is None) or (gv is not None and wv is not None and np.array_equal(gv, wv))
        if g.vertices.dtype == vc.COMPACT_VERTEX:
            gf, wf = vc.unpack_compact(g.vertices), wg.unpack_compact(w.vertices)
            assert gf.keys() == wf.keys()
            assert all(np.array_equal(gf[k], wf[k]) for k in gf)


def assert_same_voxels(got: vc.DecodedVoxels, want: wg.DecodedVoxels) -> None:
    assert isinstance(got, vc.DecodedVoxels)
    assert (got.format_version, got.generator_version, tuple(got.coord), got.padding) == (
        want.format_version,
        want.generator_version,
        tuple(want.coord),
        want.padding,
    )
    for g, w in ((got.blocks, want.blocks), (got.palette, want.palette)):
        assert g.dtype == w.dtype and g.shape == w.shape
        assert np.array_equal(g, w)


def assert_same_frames(got: list[vc.Frame], want: list[wg.Frame]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert isinstance(g, vc.Frame) and isinstance(g.kind, vc.FrameKind)
        assert (tuple(g.coord), int(g.kind), g.kind.name, g.payload) == (
            tuple(w.coord),
            int(w.kind),
            w.kind.name,
            w.payload,
        )


PAIRS: dict[str, tuple[Decoder, Decoder, Callable[[Any, Any], None]]] = {
    "mesh": (vc.decode_mesh, wg.decode_mesh, assert_same_mesh),
    "voxels": (vc.decode_voxels, wg.decode_voxels, assert_same_voxels),
    "frames": (lambda d: list(vc.decode_frames(d)), lambda d: list(wg.decode_frames(d)), assert_same_frames),
    "frame": (lambda d: vc.decode_frame(d)[1], lambda d: wg.decode_frame(d)[1], lambda a, b: None),
}


def outcome(fn: Decoder, data: bytes) -> tuple[str, Any]:
    try:
        return "ok", fn(data)
    except vc.DecodeError as exc:
        return "error", (type(exc), exc.field, exc.message)
    except worldgen.errors.DecodeError as exc:
        return "error", (type(exc), exc.field, exc.message)


def assert_same_outcome(kind: str, data: bytes) -> str:
    """Both decoders accept ``data`` with the same result, or refuse it naming the same field with the
    same message (the client with its own DecodeError); returns "ok" or the field."""
    client_fn, library_fn, same = PAIRS[kind]
    (c_status, c_value), (w_status, w_value) = outcome(client_fn, data), outcome(library_fn, data)
    assert c_status == w_status, (kind, c_value, w_value)
    if c_status == "ok":
        same(c_value, w_value)
        if kind == "frame":
            assert c_value == w_value
        return "ok"
    (c_type, c_field, c_message), (w_type, w_field, w_message) = c_value, w_value
    assert c_type is vc.DecodeError and w_type is worldgen.errors.DecodeError
    assert (c_field, c_message) == (w_field, w_message), kind
    return str(c_field)


def with_wide_indices(payload: bytes) -> bytes:
    """The same mesh with uint32 indices in every sub-mesh (valid for any vertex count; the encoder
    only writes them above 65,536 vertices)."""
    mesh = wg.decode_mesh(payload)
    records, body, cursor = [], bytearray(), wg.MESH_HEADER_SIZE
    for sub in mesh.passes:
        verts, idx = sub.vertices.tobytes(), sub.indices.astype("<u4").tobytes()
        records.append(struct.pack("<IIIIB3x", len(sub.vertices), len(sub.indices), cursor, cursor + len(verts), 4))
        body += verts + idx
        cursor += len(verts) + len(idx)
    head = bytearray(payload[:32])
    struct.pack_into("<I", head, 28, cursor)
    return bytes(head) + b"".join(records) + bytes(body)


# -- goldens ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(p.name for p in GOLDEN.iterdir()))
def test_goldens_decode_as_the_library_does(name: str) -> None:
    data = (GOLDEN / name).read_bytes()
    kind = {".vxwm": "mesh", ".vxwv": "voxels", ".vxwf": "frames"}[Path(name).suffix]
    assert assert_same_outcome(kind, data) == "ok"
    if kind == "mesh":
        mesh = vc.decode_mesh(data)
        assert mesh.coord == COORD and mesh.format_version == (2 if "_v2." in name else 1)
        assert mesh.layout == ("standard" if "standard" in name else "compact")
        assert mesh.ao == (3 if "ao3" in name else 4)
        assert mesh.mesher == ("greedy" if "greedy" in name else "culled")
        assert sum(len(p) for p in mesh.passes) > 0
        assert not mesh.opaque.vertices.flags.writeable  # a view of the payload, as the library's
    elif kind == "voxels":
        vox = vc.decode_voxels(data)
        assert vox.coord == COORD and vox.padding == 1 and vox.blocks.shape == (34, 34, 34)
        assert vox.format_version == (2 if "_v2." in name else 1)
    else:
        frames = list(vc.decode_frames(data))
        assert [f.kind for f in frames] == [vc.FrameKind.MESH, vc.FrameKind.VOXELS]
        assert all(f.coord == COORD for f in frames)
        assert vc.decode_mesh(frames[0].payload).coord == COORD
        assert vc.decode_voxels(frames[1].payload).blocks.shape == (32, 32, 32)


def test_single_voxel_golden_by_hand() -> None:
    """Independent of the library: one stone voxel is 6 quads, 24 vertices, 36 uint16 indices."""
    for name, dtype in (
        ("single_compact.vxwm", vc.COMPACT_VERTEX),
        ("single_standard.vxwm", vc.STANDARD_VERTEX_V1),
        ("single_compact_v2.vxwm", vc.COMPACT_VERTEX),
        ("single_standard_v2.vxwm", vc.STANDARD_VERTEX),
    ):
        mesh = vc.decode_mesh((GOLDEN / name).read_bytes())
        assert (len(mesh.opaque), len(mesh.cutout), len(mesh.translucent)) == (6, 0, 0)
        assert mesh.opaque.vertices.dtype == dtype and mesh.opaque.indices.dtype == np.uint16
        assert mesh.opaque.indices.shape == (36,)
        pos = mesh.opaque.positions()
        assert pos.min() == 4 and pos.max() == 5  # local cell (4, 4, 4)
        assert set(mesh.opaque.block().tolist()) == {1}
        assert set(mesh.opaque.ao_packed().tolist()) == {0xFF}
        face = mesh.opaque.face()
        if dtype == vc.STANDARD_VERTEX_V1:
            assert face is None
        else:
            assert face is not None and face.tolist() == [f for f in range(6) for _ in range(4)]
        tile = mesh.opaque.tile()
        # Stone's one tile (0) on every face; only the v2 standard vertex carries it.
        assert (tile is None) if dtype != vc.STANDARD_VERTEX else (tile is not None and set(tile.tolist()) == {0})


# -- generated payloads ----------------------------------------------------------------------------


BLOCK_IDS = tuple(b.id for b in BLOCKS if b.id)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.01, 0.9),
    opt=st.sampled_from(OPTIONS),
    fmt=st.sampled_from(FORMATS),
)
def test_random_scenes_decode_alike(seed: int, density: float, opt: tuple[str, int, str], fmt: int) -> None:
    layout, ao, mesher = opt
    rng = np.random.default_rng(seed)
    padded = random_padded(rng, BLOCK_IDS, density)
    coord = (int(rng.integers(-937_500, 937_500)), int(rng.integers(-32, 32)), int(rng.integers(-937_500, 937_500)))
    payload = wg.encode_mesh(mesh_chunk(padded, ao=ao, mesher=mesher), coord, layout=layout, format=fmt)
    assert assert_same_outcome("mesh", payload) == "ok"
    assert assert_same_outcome("mesh", with_wide_indices(payload)) == "ok"
    assert vc.decode_mesh(with_wide_indices(payload)).opaque.indices.dtype == np.uint32
    frames = wg.encode_frame(coord, payload, "mesh")
    for padding in (0, 1, int(rng.integers(2, 17))):
        edge = 32 + 2 * padding
        blocks = np.where(rng.random((edge,) * 3) < density, rng.choice(np.array(BLOCK_IDS, np.uint8), (edge,) * 3), 0)
        voxels = wg.encode_voxels(blocks.astype(np.uint8), coord, padding=padding, format=fmt)
        assert assert_same_outcome("voxels", voxels) == "ok"
        frames += wg.encode_frame(coord, voxels, "voxels")
    assert assert_same_outcome("frames", frames) == "ok"


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("opt", OPTIONS, ids=lambda o: "-".join(map(str, o)))
def test_synthetic_terrain_decodes_alike(opt: tuple[str, int, str], fmt: int) -> None:
    layout, ao, mesher = opt
    for cx, cy, cz in ((0, 0, 0), (1, 0, -1), (-2, 0, 3)):
        mesh = mesh_chunk(synthetic_padded(cx, cy, cz), ao=ao, mesher=mesher)
        payload = wg.encode_mesh(mesh, (cx, cy, cz), layout=layout, format=fmt)
        assert assert_same_outcome("mesh", payload) == "ok"


def test_real_terrain_decodes_alike(world: World) -> None:
    for coord in ((0, 2, 0), (3, 1, -2), (0, -1, 0)):
        for fmt in FORMATS:
            for layout, ao, mesher in OPTIONS:
                payload = world.chunk_mesh(*coord, layout=layout, ao=ao, mesher=mesher, format=fmt)
                assert assert_same_outcome("mesh", payload) == "ok"
            for padding in (0, 1):
                payload = world.chunk_voxels_encoded(*coord, padding=padding, format=fmt)
                assert assert_same_outcome("voxels", payload) == "ok"


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("layout", ["compact", "standard"])
def test_uint32_indices_decode_alike(layout: str, fmt: int) -> None:
    """The 3D checkerboard: 98,304 quads, more than 65,536 vertices, so the encoder writes uint32."""
    payload = wg.encode_mesh(mesh_chunk(checkerboard()), (0, 0, 0), layout=layout, format=fmt)
    mesh = vc.decode_mesh(payload)
    assert mesh.opaque.indices.dtype == np.uint32 and len(mesh.opaque) == 98_304
    assert assert_same_outcome("mesh", payload) == "ok"


def test_the_largest_voxel_payload_decodes_alike() -> None:
    edge = 64
    blocks = (np.arange(edge**3) % 2).astype(np.uint8).reshape(edge, edge, edge)
    data = wg.encode_voxels(blocks, (0, 0, 0), padding=16)
    assert assert_same_outcome("voxels", data) == "ok"
    assert np.array_equal(vc.decode_voxels(data).blocks, blocks)


def test_inputs_of_every_buffer_type() -> None:
    data = (GOLDEN / "corner_compact.vxwm").read_bytes()
    want = wg.decode_mesh(data)
    words = memoryview(np.frombuffer(data, np.uint32))  # type: ignore[arg-type]  # a 4-byte item buffer
    for buf in (data, bytearray(data), memoryview(data), words):
        assert_same_mesh(vc.decode_mesh(buf), want)
    for bad in ("text", None, 12, [1, 2]):
        assert outcome(vc.decode_mesh, bad)[1][1:] == outcome(wg.decode_mesh, bad)[1][1:]  # type: ignore[arg-type]


# -- malformed payloads -------------------------------------------------------------------------------

_SMALL = np.zeros((34, 34, 34), np.uint8)
_SMALL[5:8, 5:7, 5:9] = 1
_SMALL[6, 7, 6] = 12
_SMALL[9, 5, 5] = 10
MESH = {layout: wg.encode_mesh(mesh_chunk(_SMALL), (1, 2, 3), layout=layout) for layout in ("compact", "standard")}
MESH_V1 = {
    layout: wg.encode_mesh(mesh_chunk(_SMALL), (1, 2, 3), layout=layout, format=1) for layout in ("compact", "standard")
}
VOXELS = wg.encode_voxels(synthetic_padded(0, 0, 0), (1, 2, 3), padding=1)
FRAMES = wg.encode_frame((1, 2, 3), MESH["compact"], "mesh") + wg.encode_frame((1, 2, 3), VOXELS, "voxels")


def patched(data: bytes, offset: int, fmt: str, *values: float) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, *values)
    return bytes(b)


def test_mesh_errors_name_the_same_field() -> None:
    """The cases of tests/test_wire_decode_errors.py, through both decoders."""
    m, s = MESH["compact"], MESH["standard"]
    s1 = MESH_V1["standard"]
    total = len(m)
    voff, ioff = struct.unpack_from("<II", m, 40)
    voff_s = struct.unpack_from("<I", s, 40)[0]
    cases = [
        (m[:50], "header"),
        (b"XXXX" + m[4:], "magic"),
        (patched(m, 4, "<H", 3), "format_version"),
        (patched(m, 4, "<H", 0), "format_version"),
        (patched(s, 4, "<H", 1), "vertex_stride"),  # a v2 standard payload labelled v1
        (patched(s1, 4, "<H", 2), "vertex_stride"),
        (patched(s, 27, "<B", 20), "vertex_stride"),
        (patched(m, 6, "<H", 96), "header_size"),
        (patched(m, 24, "<B", 2), "layout"),
        (patched(m, 25, "<B", 2), "ao"),
        (patched(m, 26, "<B", 7), "mesher"),
        (patched(m, 27, "<B", 20), "vertex_stride"),
        (m[:-4], "total_size"),
        (m + b"\0\0\0\0", "total_size"),
        (patched(m, 32, "<I", 5), "opaque.vertex_count"),
        (patched(m, 36, "<I", 7), "opaque.index_count"),
        (patched(m, 48, "<B", 3), "opaque.index_size"),
        (patched(m, 49, "<B", 1), "opaque.reserved"),
        (patched(m, 40, "<I", 94), "opaque.vertex_offset"),
        (patched(m, 44, "<I", total), "opaque.index_offset"),
        (patched(m, 52, "<I", 4), "cutout.index_count"),
        (patched(m, ioff, "<H", 60000), "opaque.indices"),
        (patched(m, voff, "<I", 33), "opaque.vertices"),  # x = 33
        (patched(m, voff, "<I", 1 << 30), "opaque.vertices"),  # a reserved bit
        (patched(m, voff, "<I", 6 << 18), "opaque.vertices"),  # face 6
        (patched(m, voff + 4, "<I", 1 << 29), "opaque.vertices"),  # a reserved bit of w1
        (patched(s, voff_s, "<f", float("nan")), "opaque.vertices"),
        (patched(s, voff_s, "<f", 40.0), "opaque.vertices"),
        (patched(s, voff_s, "<f", -1.0), "opaque.vertices"),
        (patched(s, voff_s + 12, "<e", float("inf")), "opaque.vertices"),  # a uv half
        (patched(s, voff_s + 20, "<e", 6.0), "opaque.vertices"),  # face 6
        (patched(s, voff_s + 20, "<e", 1.5), "opaque.vertices"),  # face not an integer
        (patched(s, voff_s + 20, "<e", float("nan")), "opaque.vertices"),
        (patched(s, voff_s + 22, "<e", -2.0), "opaque.vertices"),  # tile below -1
        (patched(s, voff_s + 22, "<e", 2048.0), "opaque.vertices"),  # tile above 2047
        (patched(s, voff_s + 22, "<e", float("inf")), "opaque.vertices"),
        (patched(s1, struct.unpack_from("<I", s1, 40)[0], "<f", 40.0), "opaque.vertices"),
    ]
    for data, field in cases:
        assert assert_same_outcome("mesh", data) == field, field


def test_voxel_errors_name_the_same_field() -> None:
    v = VOXELS
    p, r = struct.unpack_from("<HI", v, 26)
    off_v = 32 + (p + 3) // 4 * 4
    off_l = off_v + (r + 3) // 4 * 4
    cases = [
        (v[:10], "header"),
        (b"VXWM" + v[4:], "magic"),
        (patched(v, 4, "<H", 9), "format_version"),
        (patched(v, 6, "<H", 40), "header_size"),
        (patched(v, 24, "<B", 17), "padding"),
        (patched(v, 25, "<B", 1), "reserved"),
        (patched(v, 26, "<H", 0), "palette_size"),
        (patched(v, 26, "<H", 257), "palette_size"),
        (patched(v, 28, "<I", 0), "run_count"),
        (v[:-4], "size"),
        (patched(v, 32, "<BB", 3, 3), "palette"),
        (patched(v, off_v, "<B", p), "run_values"),
        (patched(v, off_l, "<H", 0), "run_lengths"),
        (patched(v, off_l, "<H", 65535), "run_lengths"),
    ]
    for data, field in cases:
        assert assert_same_outcome("voxels", data) == field, field


def test_frame_errors_name_the_same_field() -> None:
    f = FRAMES
    cases = [
        (f[:20], "frame.header"),
        (b"VXWX" + f[4:], "frame.magic"),
        (patched(f, 20, "<B", 9), "frame.kind"),
        (patched(f, 20, "<B", 2), "frame.kind"),  # says voxels, carries a mesh
        (patched(f, 21, "<B", 1), "frame.reserved"),
        (patched(f, 4, "<I", len(f)), "frame.payload_length"),
        (patched(f, 8, "<i", 9), "frame.coord"),
    ]
    for data, field in cases:
        assert assert_same_outcome("frames", data) == field, field
    odd = wg.encode_frame((1, 2, 3), VOXELS + b"\x01", "voxels")
    assert assert_same_outcome("frame", odd[:-1] + b"\x07") == "frame.padding"
    # An offset outside the data.
    for offset in (-1, len(f) + 1):
        c = outcome(functools.partial(vc.decode_frame, offset=offset), f)
        w = outcome(functools.partial(wg.decode_frame, offset=offset), f)
        assert c[1][1:] == w[1][1:] and c[1][1] == "offset"


VALID = [MESH["compact"], MESH["standard"], VOXELS, FRAMES]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    which=st.integers(0, len(VALID) - 1),
    edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
    cut=st.one_of(st.none(), st.integers(0, 10**6)),
    header_bias=st.booleans(),
)
def test_fuzzed_payloads_have_the_same_outcome(
    which: int, edits: list[tuple[int, int]], cut: int | None, header_bias: bool
) -> None:
    b = bytearray(VALID[which])
    for pos, val in edits:
        b[pos % (120 if header_bias else len(b))] = val
    data = bytes(b if cut is None else b[: cut % (len(b) + 1)])
    for kind in ("mesh", "voxels", "frames"):
        assert_same_outcome(kind, data)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(max_size=300), prefix=st.sampled_from([b"", b"VXWM", b"VXWV", b"VXWF"]))
def test_random_bytes_have_the_same_outcome(data: bytes, prefix: bytes) -> None:
    for kind in ("mesh", "voxels", "frames"):
        assert_same_outcome(kind, prefix + data)


# -- memory bound -------------------------------------------------------------------------------------


def peak_bytes(fn: Decoder, data: bytes) -> int:
    """Peak bytes allocated while ``fn(data)`` runs (tracemalloc sees numpy's buffers)."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        with contextlib.suppress(vc.DecodeError):
            fn(data)
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def bounded(fn: Decoder, data: bytes) -> None:
    assert peak_bytes(fn, data) < 4 * len(data) + (1 << 20)


U32 = st.integers(0, 2**32 - 1)
HUGE = st.one_of(U32, st.sampled_from([2**32 - 1, 2**32 - 4, 2**31, 0x10000, 0x10004, 2**30]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sub=st.integers(0, 2),
    vcount=HUGE,
    icount=HUGE,
    voff=HUGE,
    ioff=HUGE,
    isz=st.sampled_from([2, 4, 0, 255]),
    total=st.one_of(st.none(), HUGE),
    cut=st.integers(0, 64),
)
def test_mesh_headers_claiming_huge_sections_stay_bounded(
    sub: int, vcount: int, icount: int, voff: int, ioff: int, isz: int, total: int | None, cut: int
) -> None:
    b = bytearray(MESH["compact"])
    struct.pack_into("<IIIIB", b, 32 + 20 * sub, vcount, icount, voff, ioff, isz)
    if total is not None:
        struct.pack_into("<I", b, 28, total)
    bounded(vc.decode_mesh, bytes(b[: len(b) - cut]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(padding=st.integers(0, 255), palette=st.integers(0, 65535), runs=HUGE, extra=st.integers(0, 2048))
def test_voxel_headers_claiming_huge_counts_stay_bounded(padding: int, palette: int, runs: int, extra: int) -> None:
    b = bytearray(VOXELS)
    struct.pack_into("<BBHI", b, 24, padding, 0, palette, runs)
    bounded(vc.decode_voxels, bytes(b) + bytes(extra))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(length=HUGE, kind=st.integers(0, 255), body=st.binary(max_size=64), offset=st.integers(0, 40))
def test_frames_claiming_huge_payloads_stay_bounded(length: int, kind: int, body: bytes, offset: int) -> None:
    data = b"VXWF" + struct.pack("<IiiiB3x", length, 1, 2, 3, kind) + body
    bounded(lambda d: list(vc.decode_frames(d)), data)
    bounded(lambda d: vc.decode_frame(d, offset), data)


def test_the_largest_payloads_decode_within_the_bound() -> None:
    edge = 64
    blocks = (np.arange(edge**3) % 2).astype(np.uint8).reshape(edge, edge, edge)
    bounded(vc.decode_voxels, wg.encode_voxels(blocks, (0, 0, 0), padding=16))
    for layout in ("compact", "standard"):
        bounded(vc.decode_mesh, wg.encode_mesh(mesh_chunk(checkerboard()), (0, 0, 0), layout=layout))
