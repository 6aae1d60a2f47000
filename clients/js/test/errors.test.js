// Corrupt payloads are refused with a DecodeError naming the wrong field (the field names of
// docs/wire-format.md and worldgen.wire), never a RangeError or a wrong value.
import { test } from "node:test";
import assert from "node:assert/strict";

import { DecodeError, decodeFrame, decodeFrames, decodeMesh, decodeVoxels } from "../src/wire.js";
import { golden } from "./golden.js";

/** A copy of `bytes` with `set(view)` applied to a DataView over it. */
function patched(bytes, set) {
  const copy = bytes.slice();
  set(new DataView(copy.buffer));
  return copy;
}

function assertRefused(decode, field, message) {
  assert.throws(decode, (e) => {
    assert.ok(e instanceof DecodeError && e instanceof Error, String(e));
    assert.equal(e.name, "DecodeError");
    assert.equal(e.field, field);
    assert.ok(e.message.startsWith(`${field}: `), e.message);
    if (message !== undefined) assert.equal(e.message, `${field}: ${message}`);
    return true;
  });
}

const compact = golden("corner_compact_v2.vxwm");
const standard = golden("corner_standard_ao3_v2.vxwm");
const standardV1 = golden("corner_standard_ao3.vxwm");
const voxels = golden("blob_voxels_v2.vxwv");
const stream = golden("corner_stream_v2.vxwf");

test("mesh: truncated", () => {
  assertRefused(() => decodeMesh(compact.slice(0, 50)), "header", "truncated: need at least 92 bytes, got 50");
  assertRefused(() => decodeMesh(new ArrayBuffer(0)), "header");
  // A whole header but not the sections it announces.
  assertRefused(() => decodeMesh(compact.slice(0, 200)), "total_size", `header says ${compact.byteLength} bytes, payload has 200`);
  assertRefused(() => decodeMesh(new Uint8Array([...compact, 0, 0, 0, 0])), "total_size");
});

test("mesh: bad magic", () => {
  assertRefused(() => decodeMesh(patched(compact, (d) => d.setUint32(0, 0x58585858, true))), "magic", "expected b'VXWM'");
  assertRefused(() => decodeMesh(voxels), "magic", "expected b'VXWM'");
  assertRefused(() => decodeMesh(stream), "magic");
});

test("mesh: wrong format version", () => {
  for (const v of [0, 3, 0xffff]) {
    assertRefused(() => decodeMesh(patched(compact, (d) => d.setUint16(4, v, true))), "format_version", `expected 1 or 2, got ${v}`);
  }
  // A v2 standard payload marked v1 (and the reverse): the stride says which it is.
  assertRefused(() => decodeMesh(patched(standard, (d) => d.setUint16(4, 1, true))), "vertex_stride",
    "expected 20 for standard in version 1, got 24");
  assertRefused(() => decodeMesh(patched(standardV1, (d) => d.setUint16(4, 2, true))), "vertex_stride",
    "expected 24 for standard in version 2, got 20");
});

test("mesh: header fields, records and vertices", () => {
  const ic = new DataView(compact.buffer).getUint32(32 + 12, true);
  const cases = [
    [(d) => d.setUint16(6, 90, true), "header_size"],
    [(d) => d.setUint8(24, 2), "layout"],
    [(d) => d.setUint8(25, 2), "ao"],
    [(d) => d.setUint8(26, 5), "mesher"],
    [(d) => d.setUint8(27, 20), "vertex_stride"],
    [(d) => d.setUint8(32 + 17, 1), "opaque.reserved"],
    [(d) => d.setUint32(32, 3, true), "opaque.vertex_count"],
    [(d) => d.setUint32(32 + 20 + 4, 1, true), "cutout.index_count"],
    [(d) => d.setUint8(32 + 16, 3), "opaque.index_size"],
    [(d) => d.setUint32(32 + 8, 94, true), "opaque.vertex_offset"], // unaligned
    [(d) => d.setUint32(32 + 8, 88, true), "opaque.vertex_offset"], // inside the header
    [(d) => d.setUint32(32 + 8, 96, true), "opaque.index_offset"], // the vertices now overlap the indices
    [(d) => d.setUint32(32 + 12, ic + 2, true), "opaque.index_offset"],
    [(d) => d.setUint16(ic, 60000, true), "opaque.indices"],
    [(d) => d.setUint32(92, d.getUint32(92, true) | (7 << 18), true), "opaque.vertices"],
    [(d) => d.setUint32(96, d.getUint32(96, true) | (1 << 30), true), "opaque.vertices"],
  ];
  for (const [set, field] of cases) assertRefused(() => decodeMesh(patched(compact, set)), field);
  const std = [
    [(d) => d.setFloat32(92, 40, true), "a position is not a number in 0..32"],
    [(d) => d.setFloat32(92, NaN, true), "a position is not a number in 0..32"],
    [(d) => d.setUint16(92 + 18, 0x7c00, true), "a uv component is not finite"],
    [(d) => d.setUint16(92 + 20, 0x4600, true), "face is not an integer 0..5"], // 6.0
    [(d) => d.setUint16(92 + 20, 0x4100, true), "face is not an integer 0..5"], // 2.5
    [(d) => d.setUint16(92 + 22, 0x6800, true), "tile is not an integer -1..2047"], // 2048.0
    [(d) => d.setUint16(92 + 22, 0x7e00, true), "tile is not an integer -1..2047"], // NaN
  ];
  for (const [set, message] of std) assertRefused(() => decodeMesh(patched(standard, set)), "opaque.vertices", message);
  // In v1 the vertex is 20 bytes: offset 92 + 20 is vertex 1's x.
  assertRefused(() => decodeMesh(patched(standardV1, (d) => d.setFloat32(92 + 20, 40, true))), "opaque.vertices");
  // -1 is a valid tile (a block the registry does not know).
  decodeMesh(patched(standard, (d) => d.setUint16(92 + 22, 0xbc00, true)));
});

test("voxels: truncated, bad magic, wrong version, bad runs", () => {
  assertRefused(() => decodeVoxels(voxels.slice(0, 20)), "header", "truncated: need at least 32 bytes, got 20");
  assertRefused(() => decodeVoxels(voxels.slice(0, voxels.byteLength - 4)), "run_count");
  assertRefused(() => decodeVoxels(patched(voxels, (d) => d.setUint32(0, 0x4d575856, true))), "magic", "expected b'VXWV'");
  assertRefused(() => decodeVoxels(patched(voxels, (d) => d.setUint16(4, 3, true))), "format_version", "expected 1 or 2, got 3");
  assertRefused(() => decodeVoxels(patched(voxels, (d) => d.setUint8(24, 17))), "padding");
  assertRefused(() => decodeVoxels(patched(voxels, (d) => d.setUint8(25, 1))), "reserved");
  assertRefused(() => decodeVoxels(patched(voxels, (d) => d.setUint16(26, 0, true))), "palette_size");
  assertRefused(() => decodeVoxels(patched(voxels, (d) => d.setUint8(33, 0))), "palette"); // [0, 0, ...]
  const P = new DataView(voxels.buffer).getUint16(26, true);
  assertRefused(() => decodeVoxels(patched(voxels, (d) => d.setUint8(32 + ((P + 3) & ~3), 200))), "runs");
});

test("frames: truncated, bad magic, kind, padding, coordinates", () => {
  assertRefused(() => decodeFrame(stream.slice(0, 10)), "frame.header", "truncated: need at least 24 bytes, got 10");
  assertRefused(() => decodeFrame(stream.slice(0, 40)), "frame.payload_length");
  assertRefused(() => decodeFrames(stream.slice(0, stream.byteLength - 4)), "frame.payload_length");
  assertRefused(() => decodeFrame(patched(stream, (d) => d.setUint32(0, 0x4d575856, true))), "frame.magic", "expected b'VXWF'");
  assertRefused(() => decodeFrame(patched(stream, (d) => d.setUint8(20, 7))), "frame.kind", "expected 1 (mesh) or 2 (voxels), got 7");
  assertRefused(() => decodeFrame(patched(stream, (d) => d.setUint8(20, 2))), "frame.kind", "the payload is not a voxels payload");
  assertRefused(() => decodeFrame(patched(stream, (d) => d.setUint8(22, 1))), "frame.reserved");
  assertRefused(() => decodeFrame(patched(stream, (d) => d.setInt32(8, 6, true))), "frame.coord");
  // A payload length that is not a multiple of 4 leaves padding, which must be zero.
  const length = new DataView(stream.buffer).getUint32(4, true);
  const next = decodeFrame(stream).next;
  const shorter = (d) => { d.setUint32(4, length - 1, true); d.setUint8(24 + length - 1, 1); };
  assertRefused(() => decodeFrame(patched(stream, shorter)), "frame.padding");
  assertRefused(() => decodeFrame(stream, next + 4), "frame.magic");
});

test("not a buffer", () => {
  for (const bad of [null, undefined, "VXWM", 42, [86, 88, 87, 77]]) {
    assertRefused(() => decodeMesh(bad), "data");
    assertRefused(() => decodeVoxels(bad), "data");
    assertRefused(() => decodeFrames(bad), "data");
  }
});
