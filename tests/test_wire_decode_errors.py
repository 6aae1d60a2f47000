"""Malformed payloads: each decoder raises DecodeError naming the wrong field; fuzzing never crashes."""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Callable

import numpy as np
import pytest
from _mesh_fixtures import synthetic_padded
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from worldgen.errors import DecodeError
from worldgen.meshing import mesh_chunk
from worldgen.wire import (
    decode_frame,
    decode_frames,
    decode_mesh,
    decode_voxels,
    encode_frame,
    encode_mesh,
    encode_voxels,
)

_PADDED = synthetic_padded(0, 0, 0)
_SMALL = np.zeros((34, 34, 34), np.uint8)
_SMALL[5:8, 5:7, 5:9] = 1
_SMALL[6, 7, 6] = 12
_SMALL[9, 5, 5] = 10
MESH = {
    layout: encode_mesh(mesh_chunk(_SMALL), (1, 2, 3), layout=layout) for layout in ("compact", "standard")
}
STANDARD_V1 = encode_mesh(mesh_chunk(_SMALL), (1, 2, 3), layout="standard", format=1)
VOXELS = encode_voxels(_PADDED, (1, 2, 3), padding=1)
FRAMES = encode_frame((1, 2, 3), MESH["compact"], "mesh") + encode_frame((1, 2, 3), VOXELS, "voxels")


def patched(data: bytes, offset: int, fmt: str, *values: int) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, *values)
    return bytes(b)


def field_of(fn: Callable[[bytes], object], data: bytes) -> str:
    with pytest.raises(DecodeError) as e:
        fn(data)
    return e.value.field


def test_mesh_errors_name_the_field() -> None:
    m = MESH["compact"]
    s = MESH["standard"]
    total = len(m)
    cases = [
        (m[:50], "header"),
        (b"XXXX" + m[4:], "magic"),
        (patched(m, 4, "<H", 3), "format_version"),
        (patched(m, 4, "<H", 0), "format_version"),
        (patched(s, 4, "<H", 1), "vertex_stride"),  # v1's standard vertex is 20 bytes, not 24
        (patched(STANDARD_V1, 4, "<H", 2), "vertex_stride"),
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
        (patched(m, 52, "<I", 4), "cutout.index_count"),  # 4 vertices but 0 indices
    ]
    for data, field in cases:
        assert field_of(decode_mesh, data) == field, field
    # An index past the vertex count (an out-of-bounds GPU read on a client) is refused.
    voff, ioff = struct.unpack_from("<II", m, 40)
    assert field_of(decode_mesh, patched(m, ioff, "<H", 60000)) == "opaque.indices"
    # Vertex fields out of range.
    assert field_of(decode_mesh, patched(m, voff, "<I", 33)) == "opaque.vertices"  # x = 33
    assert field_of(decode_mesh, patched(m, voff, "<I", 1 << 30)) == "opaque.vertices"  # reserved bit
    voff_s = struct.unpack_from("<I", s, 40)[0]
    assert field_of(decode_mesh, patched(s, voff_s, "<f", float("nan"))) == "opaque.vertices"
    assert field_of(decode_mesh, patched(s, voff_s, "<f", 40.0)) == "opaque.vertices"
    # v2's face and tile halves: integers 0..5 and -1..2047.
    for offset, value in ((20, 6.0), (20, 0.5), (20, -1.0), (22, -2.0), (22, 2048.0), (22, float("nan"))):
        assert field_of(decode_mesh, patched(s, voff_s + offset, "<e", value)) == "opaque.vertices", (offset, value)
    assert decode_mesh(patched(s, voff_s + 22, "<e", -1.0)).opaque.tile() is not None  # -1: no tile, valid
    assert field_of(decode_mesh, "not bytes") == "data"  # type: ignore[arg-type]


def test_voxel_errors_name_the_field() -> None:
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
        (patched(v, 28, "<I", 0), "run_count"),
        (v[:-4], "size"),
        (patched(v, 32, "<BB", 3, 3), "palette"),
        (patched(v, off_v, "<B", p), "run_values"),
        (patched(v, off_l, "<H", 0), "run_lengths"),
        (patched(v, off_l, "<H", 65535), "run_lengths"),
    ]
    for data, field in cases:
        assert field_of(decode_voxels, data) == field, field


def test_frame_errors_name_the_field() -> None:
    f = FRAMES
    n = struct.unpack_from("<I", f, 4)[0]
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
        with pytest.raises(DecodeError) as e:
            list(decode_frames(data))
        assert e.value.field == field, field
    # A frame whose payload is not a multiple of 4 has zero padding; garbage there is refused.
    odd = encode_frame((1, 2, 3), VOXELS + b"\x01", "voxels")
    assert len(odd) % 4 == 0
    bad = odd[:-1] + b"\x07"
    with pytest.raises(DecodeError) as e:
        decode_frame(bad)
    assert e.value.field == "frame.padding"
    assert n == len(MESH["compact"])


# --------------------------------------------------------------------------------------- fuzzing

DECODERS: list[Callable[[bytes], object]] = [decode_mesh, decode_voxels, lambda d: list(decode_frames(d))]
VALID = [MESH["compact"], MESH["standard"], STANDARD_V1, VOXELS, FRAMES]


def must_not_crash(fn: Callable[[bytes], object], data: bytes) -> None:
    with contextlib.suppress(DecodeError):
        fn(data)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(max_size=300), prefix=st.sampled_from([b"", b"VXWM", b"VXWV", b"VXWF"]))
def test_fuzz_random_bytes(data: bytes, prefix: bytes) -> None:
    for fn in DECODERS:
        must_not_crash(fn, prefix + data)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    which=st.integers(0, len(VALID) - 1),
    edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
    cut=st.one_of(st.none(), st.integers(0, 10**6)),
    header_bias=st.booleans(),
)
def test_fuzz_mutated_payloads(
    which: int, edits: list[tuple[int, int]], cut: int | None, header_bias: bool
) -> None:
    b = bytearray(VALID[which])
    for pos, val in edits:
        # Bias edits towards the headers, where a wrong value changes the most.
        b[pos % (120 if header_bias else len(b))] = val
    data = bytes(b if cut is None else b[: cut % (len(b) + 1)])
    for fn in DECODERS:
        must_not_crash(fn, data)
