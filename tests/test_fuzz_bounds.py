"""Fuzzing for bounds on top of tests/test_wire_decode_errors.py and tests/test_ws_messages.py:

* decoders fed headers that claim huge counts, offsets and lengths (up to 2^32 - 1) on short
  buffers: a DecodeError, and memory allocated while decoding stays within a small multiple of the
  input (measured with tracemalloc, which sees numpy's buffers) — nothing is sized from a header
  before it has been checked against the real length;
* WebSocket messages nested deeply enough to overflow json's recursion inside the 4 KiB size limit
  (this found a bug: RecursionError escaped ``parse_message`` and the session ended with 1011 and a
  logged traceback; it is now a 1008 refusal), pure and against the real server.
"""

from __future__ import annotations

import contextlib
import json
import struct
import tracemalloc
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

from server.routes.ws import Close, Position, ProtocolError, parse_message
from server.settings import Settings
from worldgen.errors import DecodeError
from worldgen.meshing import mesh_chunk
from worldgen.options import MeshOptions
from worldgen.wire import decode_frame, decode_frames, decode_mesh, decode_voxels, encode_mesh, encode_voxels

_SMALL = np.zeros((34, 34, 34), np.uint8)
_SMALL[5:8, 5:7, 5:9] = 1
MESH = encode_mesh(mesh_chunk(_SMALL), (1, 2, 3), layout="compact")
VOXELS = encode_voxels(_SMALL, (1, 2, 3), padding=1)

U32 = st.integers(0, 2**32 - 1)
HUGE = st.one_of(U32, st.sampled_from([2**32 - 1, 2**32 - 4, 2**31, 0x10000, 0x10004, 2**30]))


def peak_bytes(fn: Callable[[bytes], object], data: bytes) -> int:
    """Peak bytes allocated while ``fn(data)`` runs (a DecodeError is the expected outcome)."""
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        with contextlib.suppress(DecodeError):
            fn(data)
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def bounded(fn: Callable[[bytes], object], data: bytes) -> None:
    # A decoded result is at most a few copies of the input (vertex views, a voxel array of at most
    # 64^3 bytes); 1 MiB of slack covers the interpreter's own allocations.
    limit = 4 * len(data) + (1 << 20)
    assert peak_bytes(fn, data) < limit


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sub=st.integers(0, 2),
    vc=HUGE,
    ic=HUGE,
    voff=HUGE,
    ioff=HUGE,
    isz=st.sampled_from([2, 4, 0, 255]),
    total=st.one_of(st.none(), HUGE),
    cut=st.integers(0, 64),
)
def test_mesh_headers_claiming_huge_sections(
    sub: int, vc: int, ic: int, voff: int, ioff: int, isz: int, total: int | None, cut: int
) -> None:
    b = bytearray(MESH)
    struct.pack_into("<IIIIB", b, 32 + 20 * sub, vc, ic, voff, ioff, isz)
    if total is not None:
        struct.pack_into("<I", b, 28, total)
    data = bytes(b[: len(b) - cut])
    bounded(decode_mesh, data)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    padding=st.integers(0, 255),
    palette=st.integers(0, 65535),
    runs=HUGE,
    extra=st.integers(0, 2048),
)
def test_voxel_headers_claiming_huge_counts(padding: int, palette: int, runs: int, extra: int) -> None:
    b = bytearray(VOXELS)
    struct.pack_into("<BBHI", b, 24, padding, 0, palette, runs)
    data = bytes(b) + bytes(extra)
    bounded(decode_voxels, data)


def test_the_largest_valid_voxel_payload_decodes_within_its_bound() -> None:
    """padding 16 (the wire maximum) with every voxel its own run: 64^3 runs, the worst case."""
    edge = 64
    blocks = (np.arange(edge**3) % 2).astype(np.uint8).reshape(edge, edge, edge)
    data = encode_voxels(blocks, (0, 0, 0), padding=16)
    assert np.array_equal(decode_voxels(data).blocks, blocks)
    assert peak_bytes(decode_voxels, data) < 4 * len(data) + (1 << 20)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(length=HUGE, kind=st.integers(0, 255), body=st.binary(max_size=64), offset=st.integers(0, 40))
def test_frames_claiming_huge_payloads(length: int, kind: int, body: bytes, offset: int) -> None:
    data = b"VXWF" + struct.pack("<IiiiB3x", length, 1, 2, 3, kind) + body
    bounded(lambda d: list(decode_frames(d)), data)
    bounded(lambda d: decode_frame(d, offset), data)


# -- WebSocket messages nested deeply ---------------------------------------------------------------

SETTINGS = Settings(workers=1)


def nested(depth: int, opener: str, inner: str) -> str:
    closer = {"[": "]", "{": "}"}
    if opener == "[":
        return "[" * depth + inner + "]" * depth
    return '{"a":' * depth + inner + closer[opener] * depth


# Not hypothesis: it raises the recursion limit while a test runs, which hides exactly this.
@pytest.mark.parametrize("depth", [10, 500, 999, 1200, 2000])
@pytest.mark.parametrize("opener", ["[", "{"])
@pytest.mark.parametrize("wrap", [False, True])
def test_deeply_nested_ws_messages_are_refused_with_a_close_code(depth: int, opener: str, wrap: bool) -> None:
    body = nested(depth, opener, "1")
    text = '{"type":"position","cx":0,"cy":0,"cz":0,"radius":1,"dir":' + body + "}" if wrap else body
    try:
        msg = parse_message(text, SETTINGS, MeshOptions(), 8)
    except ProtocolError as exc:
        assert exc.code in {Close.INVALID_JSON, Close.POLICY, Close.TOO_BIG}
        return
    assert isinstance(msg, Position | dict)


def test_a_deeply_nested_message_gets_1008_from_the_real_server(server: RunningServer) -> None:  # noqa: F811
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    text = "[" * 2000 + "]" * 2000  # 4000 bytes: under ws_max_message_bytes
    assert len(text) <= server.settings.ws_max_message_bytes
    with connect(server.url.replace("http://", "ws://") + "/v1/worlds/nest/ws", open_timeout=10) as ws:
        ws.send(text)
        error = json.loads(ws.recv(timeout=10))
        assert error == {"type": "error", "code": 1008, "field": None, "detail": "JSON nested too deeply"}
        try:
            ws.recv(timeout=10)
        except ConnectionClosed as closed:
            assert closed.rcvd is not None and closed.rcvd.code == 1008
        else:
            raise AssertionError("the connection stayed open")
