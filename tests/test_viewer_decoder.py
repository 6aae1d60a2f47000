"""The viewer's JavaScript decoder (server/static/viewer/wire.js, the copy of the npm package's
clients/js/src/wire.js: tests/test_js_client.py; run under node) decodes the golden wire files (formats
v1 and v2) to exactly the values of worldgen.wire's decoders, and refuses the same corrupt payloads
naming the same field. Skipped with a message when node is not installed (scripts/install-system-deps
installs it)."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from worldgen.wire import DecodedMesh, DecodeError, decode_frames, decode_mesh, decode_voxels, unpack_compact

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden"
SCRIPT = ROOT / "viewer" / "test" / "decode-files.js"
NODE = shutil.which("node")

pytestmark = pytest.mark.skipif(NODE is None, reason="node is not installed (scripts/install-system-deps)")


def run_node(files: list[Path]) -> dict[str, Any]:
    assert NODE is not None
    out = subprocess.run([NODE, str(SCRIPT), *map(str, files)], capture_output=True, check=True, timeout=60, text=True)
    result: dict[str, Any] = json.loads(out.stdout)
    return result


def golden_files() -> list[Path]:
    files = sorted(GOLDEN.glob("*.vxw[mvf]"))
    assert len(files) >= 5, "expected the golden wire files of tests/test_wire_golden.py"
    return files


def assert_mesh_equal(js: dict[str, Any], py: DecodedMesh) -> None:
    assert js["format_version"] == py.format_version
    assert js["generator_version"] == py.generator_version
    assert tuple(js["coord"]) == tuple(py.coord)
    assert (js["layout"], js["ao"], js["mesher"]) == (py.layout, py.ao, py.mesher)
    assert len(js["passes"]) == 3
    for jp, pp in zip(js["passes"], py.passes, strict=True):
        n = int(pp.vertices.shape[0])
        assert jp["vertex_count"] == n
        assert jp["index_size"] == pp.indices.dtype.itemsize
        np.testing.assert_array_equal(np.array(jp["indices"], np.int64), pp.indices.astype(np.int64))
        np.testing.assert_array_equal(np.array(jp["positions"], np.float32).reshape(n, 3), pp.positions())
        np.testing.assert_array_equal(np.array(jp["block"], np.uint8), pp.block())
        np.testing.assert_array_equal(np.array(jp["ao_packed"], np.uint8), pp.ao_packed())
        for key, values in (("face", pp.face()), ("tile", pp.tile())):
            if values is None:
                assert jp[key] is None, key
            else:
                np.testing.assert_array_equal(np.array(jp[key], values.dtype), values, err_msg=key)
        if py.layout == "compact":
            fields = unpack_compact(pp.vertices)
            assert set(jp["fields"]) == set(fields)
            for name, values in fields.items():
                np.testing.assert_array_equal(np.array(jp["fields"][name], np.uint8), values, err_msg=name)
            np.testing.assert_array_equal(np.array(jp["u"], np.float32), fields["u"].astype(np.float32))
            np.testing.assert_array_equal(np.array(jp["v"], np.float32), fields["v"].astype(np.float32))
        else:
            uv = pp.vertices["uv"].astype(np.float32)
            np.testing.assert_array_equal(np.array(jp["u"], np.float32), uv[:, 0])
            np.testing.assert_array_equal(np.array(jp["v"], np.float32), uv[:, 1])


def test_js_decoder_matches_python_on_every_golden_file() -> None:
    files = golden_files()
    js = run_node(files)
    kinds = set()
    for path in files:
        got = js[path.name]
        assert "error" not in got, f"{path.name}: {got}"
        data = path.read_bytes()
        if path.suffix == ".vxwm":
            kinds.add(decode_mesh(data).layout)
            kinds.add(f"v{decode_mesh(data).format_version}")
            assert_mesh_equal(got["mesh"], decode_mesh(data))
        elif path.suffix == ".vxwv":
            kinds.add("voxels")
            vox = decode_voxels(data)
            assert tuple(got["voxels"]["coord"]) == tuple(vox.coord)
            assert got["voxels"]["padding"] == vox.padding
            np.testing.assert_array_equal(np.array(got["voxels"]["palette"], np.uint8), vox.palette)
            np.testing.assert_array_equal(np.array(got["voxels"]["blocks"], np.uint8), vox.blocks.reshape(-1))
        else:
            kinds.add("frames")
            frames = list(decode_frames(data))
            assert len(got["frames"]) == len(frames) > 0
            for jf, pf in zip(got["frames"], frames, strict=True):
                assert tuple(jf["coord"]) == tuple(pf.coord)
                assert jf["kind"] == pf.kind.name.lower()
                if jf["mesh"] is not None:
                    assert_mesh_equal(jf["mesh"], decode_mesh(pf.payload))
    assert {"compact", "standard", "voxels", "frames", "v1", "v2"} <= kinds


def _corrupt(data: bytes, offset: int, fmt: str, value: int) -> bytes:
    buf = bytearray(data)
    struct.pack_into(fmt, buf, offset, value)
    return bytes(buf)


def test_js_decoder_refuses_what_python_refuses_naming_the_same_field(tmp_path: Path) -> None:
    compact = (GOLDEN / "corner_compact_v2.vxwm").read_bytes()
    standard = (GOLDEN / "corner_standard_ao3_v2.vxwm").read_bytes()
    standard_v1 = (GOLDEN / "corner_standard_ao3.vxwm").read_bytes()
    cases: dict[str, bytes] = {
        "truncated.vxwm": compact[:50],
        "magic.vxwm": b"XXXX" + compact[4:],
        "version.vxwm": _corrupt(compact, 4, "<H", 3),
        "version0.vxwm": _corrupt(compact, 4, "<H", 0),
        "stride_v1.vxwm": _corrupt(standard, 4, "<H", 1),
        "stride_v2.vxwm": _corrupt(standard_v1, 4, "<H", 2),
        "header_size.vxwm": _corrupt(compact, 6, "<H", 90),
        "layout.vxwm": _corrupt(compact, 24, "<B", 2),
        "ao.vxwm": _corrupt(compact, 25, "<B", 2),
        "mesher.vxwm": _corrupt(compact, 26, "<B", 5),
        "stride.vxwm": _corrupt(compact, 27, "<B", 20),
        "total.vxwm": compact + b"\0\0\0\0",
        "reserved.vxwm": _corrupt(compact, 32 + 17, "<B", 1),
        "vertex_count.vxwm": _corrupt(compact, 32, "<I", 3),
        "index_size.vxwm": _corrupt(compact, 32 + 16, "<B", 3),
        "vertex_offset.vxwm": _corrupt(compact, 32 + 8, "<I", 96),
        "index_value.vxwm": _corrupt(compact, struct.unpack_from("<I", compact, 32 + 12)[0], "<H", 60000),
        "compact_face.vxwm": _corrupt(compact, 92, "<I", struct.unpack_from("<I", compact, 92)[0] | (7 << 18)),
        "compact_reserved.vxwm": _corrupt(compact, 96, "<I", struct.unpack_from("<I", compact, 96)[0] | (1 << 30)),
        "standard_position.vxwm": _corrupt(standard, 92, "<f", 40.0),
        "standard_half.vxwm": _corrupt(standard, 92 + 18, "<H", 0x7C00),
        "standard_face.vxwm": _corrupt(standard, 92 + 20, "<e", 6.0),
        "standard_face_half.vxwm": _corrupt(standard, 92 + 20, "<e", 2.5),
        "standard_tile.vxwm": _corrupt(standard, 92 + 22, "<e", 2048.0),
        "standard_tile_nan.vxwm": _corrupt(standard, 92 + 22, "<H", 0x7E00),
        "standard_v1_position.vxwm": _corrupt(standard_v1, 92 + 20, "<f", 40.0),  # vertex 1's x in v1
        "frame_kind.vxwf": _corrupt((GOLDEN / "corner_stream.vxwf").read_bytes(), 20, "<B", 7),
        "frame_truncated.vxwf": (GOLDEN / "corner_stream.vxwf").read_bytes()[:40],
    }
    paths = []
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        paths.append(tmp_path / name)
    js = run_node(paths)
    for name, data in cases.items():
        with pytest.raises(DecodeError) as info:
            if name.endswith(".vxwf"):
                for f in decode_frames(data):
                    decode_mesh(f.payload)
            else:
                decode_mesh(data)
        assert "error" in js[name], f"{name}: the JS decoder accepted it"
        py_field = info.value.field
        js_field = js[name]["error"]
        assert js_field == py_field, (name, js_field, py_field)
