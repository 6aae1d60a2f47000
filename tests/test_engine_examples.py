"""docs/engines.md's engine examples run: the Unity one (examples/unity, C#) compiled with ``mcs`` against
stand-ins for the Unity types and run with ``mono``, decoding every golden mesh (and a few more payloads)
to exactly what the Python decoder gives; the Godot one (examples/godot, GDScript) run by Debian's
``godot3`` under Xvfb, rendering a few real chunks to a PNG that must show terrain. The doc's code blocks
are the example files, byte for byte.

``WORLDGEN_UPDATE_DOC_IMAGES=1`` makes the Godot test also copy its render to
docs/images/godot-chunks.png (the picture in docs/engines.md); by default the tree is left as it is.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from worldgen import World
from worldgen.blocks import BLOCKS, Block
from worldgen.meshing import mesh_chunk
from worldgen.wire import (
    COMPACT_VERTEX,
    STANDARD_VERTEX,
    DecodeError,
    decode_mesh,
    encode_mesh,
    unpack_compact,
)

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "golden"
UNITY = ROOT / "examples" / "unity"
GODOT = ROOT / "examples" / "godot"
DOC = ROOT / "docs" / "engines.md"
DOC_IMAGE = ROOT / "docs" / "images" / "godot-chunks.png"
MCS, MONO = shutil.which("mcs"), shutil.which("mono")
GODOT3, XVFB_RUN = shutil.which("godot3"), shutil.which("xvfb-run")
INSTALL = "(scripts/install-system-deps installs it)"

# The attribute line of the Unity mesh, by (format_version, layout).
_LAYOUTS = {
    (2, "standard"): "Position:Float32x3:0 TexCoord0:Float16x4:0 TexCoord1:Float16x2:0",
    (1, "standard"): "Position:Float32x3:0 TexCoord0:Float16x4:0",
    (2, "compact"): "TexCoord0:UInt32x2:0",
    (1, "compact"): "TexCoord0:UInt32x2:0",
}
_FACE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float32)


# -- the canonical dump (examples/unity/DecodeGoldens.cs prints the same from the Unity mesh) ----------
def _nums(values: npt.ArrayLike) -> npt.NDArray[np.str_]:
    """Integers as integers (zero unsigned), anything else as its float32 bits; like DecodeGoldens.Num."""
    f = np.asarray(values, np.float32)
    out = np.empty(f.shape, dtype=object)
    with np.errstate(invalid="ignore"):
        integral = np.isfinite(f) & (f == np.floor(f)) & (np.abs(f) < 2.0**24)
    out[integral] = [str(int(x)) for x in f[integral]]
    bits = f.view(np.uint32)
    out[~integral] = [f"0x{int(b):08x}" for b in bits[~integral]]
    out[np.isnan(f)] = "nan"
    out[np.isposinf(f)] = "inf"
    out[np.isneginf(f)] = "-inf"
    return out.astype(str)


def _normals(sub_vertices: npt.NDArray[np.void], face: npt.NDArray[np.uint8] | None) -> np.ndarray:
    if face is not None:
        return _FACE_NORMALS[face]
    # A format 1 standard vertex has no face id: U x V from corners 0, 1 and 3 of its quad.
    p = np.asarray(sub_vertices["position"], np.float32).reshape(-1, 4, 3)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 3] - p[:, 0])
    n = (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)
    return np.repeat(n, 4, axis=0)


def python_dump(name: str, data: bytes, flip_z: bool = False) -> list[str]:
    """What DecodeGoldens.cs prints for one payload, from worldgen.wire.decode_mesh."""
    m = decode_mesh(data)
    stride = data[27]
    total = sum(len(s.vertices) for s in m.passes)
    n_indices = sum(len(s.indices) for s in m.passes)
    wide = total > 65535 or any(s.indices.dtype == np.uint32 for s in m.passes)
    lines = [
        f"file {name}",
        f"header format={m.format_version} generator={m.generator_version} chunk={m.coord.cx},{m.coord.cy},"
        f"{m.coord.cz} layout={int(m.layout == 'standard')} ao={m.ao} mesher={int(m.mesher == 'greedy')} "
        f"stride={stride}",
        f"mesh vertices={total} indices={n_indices} index_format={'UInt32' if wide else 'UInt16'} submeshes=3 "
        f"attributes {_LAYOUTS[m.format_version, m.layout]} Normal:Float32x3:1",
    ]
    first = start = 0
    for p, sub in enumerate(m.passes):
        vc, ic = len(sub.vertices), len(sub.indices)
        lines.append(
            f"submesh {p} index_start={start} index_count={ic} base_vertex={first} first_vertex={first} "
            f"vertex_count={vc} topology=Triangles"
        )
        v = sub.vertices
        normals = _normals(v, sub.face()).copy()
        if v.dtype == COMPACT_VERTEX:
            fields = unpack_compact(v)
            cols = [fields[k] for k in ("x", "y", "z", "face", "corner", "ao", "block", "ao_packed", "u", "v")]
        else:
            pos = np.asarray(v["position"], np.float32).copy()
            if flip_z:
                pos[:, 2] = -pos[:, 2]
            uv = np.asarray(v["uv"]).astype(np.float32)
            cols = [pos[:, 0], pos[:, 1], pos[:, 2], uv[:, 0], uv[:, 1], uv[:, 2], uv[:, 3]]
            if v.dtype == STANDARD_VERTEX:
                cols += [np.asarray(v["face"]).astype(np.float32), np.asarray(v["tile"]).astype(np.float32)]
        if flip_z:
            normals[:, 2] = -normals[:, 2]
        table = np.stack([_nums(c) for c in cols] + [_nums(normals[:, i]) for i in range(3)], axis=1)
        k = len(cols)
        lines += ["v " + " ".join(row[:k]) + " n " + " ".join(row[k:]) for row in table]
        tri = np.asarray(sub.indices, np.int64).reshape(-1, 3)
        if flip_z:
            tri = tri[:, [0, 2, 1]]
        lines += [f"t {a} {b} {c}" for a, b, c in tri.tolist()]
        first += vc
        start += ic
    return lines


# -- payloads ---------------------------------------------------------------------------------------
def _wide_payload() -> bytes:
    """A checkerboard slab: 98,304 vertices in one sub-mesh, so 32-bit indices."""
    v = np.zeros((34, 34, 34), np.uint8)
    i, j, k = np.indices((32, 32, 8))
    v[1:33, 1:33, 1:9] = np.where((i + j + k) % 2 == 0, Block.STONE, Block.AIR)
    return encode_mesh(mesh_chunk(v), (0, 0, 0), layout="standard")


@pytest.fixture(scope="module")
def payloads(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("payloads")
    world = World("hello")
    extra = {
        "hello_-1_0_0_standard.vxwm": world.chunk_mesh(-1, 0, 0, layout="standard"),
        "hello_-1_0_0_standard_greedy_ao3.vxwm": world.chunk_mesh(-1, 0, 0, layout="standard", mesher="greedy", ao=3),
        "hello_-1_0_0_standard_v1.vxwm": world.chunk_mesh(-1, 0, 0, layout="standard", format=1),
        "hello_-1_0_0_compact.vxwm": world.chunk_mesh(-1, 0, 0),
        "checkerboard_wide.vxwm": _wide_payload(),
    }
    for name, data in extra.items():
        (out / name).write_bytes(data)
    return sorted(GOLDEN.glob("*.vxwm")) + sorted(out.glob("*.vxwm"))


# -- Unity (C#) --------------------------------------------------------------------------------------
needs_mono = pytest.mark.skipif(
    MCS is None or MONO is None, reason=f"mcs or mono is not installed {INSTALL}: mono-mcs, mono-runtime"
)


@pytest.fixture(scope="module")
def decoder_exe(tmp_path_factory: pytest.TempPathFactory) -> Path:
    assert MCS is not None
    exe = tmp_path_factory.mktemp("unity") / "decode.exe"
    sources = [UNITY / n for n in ("ChunkMesh.cs", "ChunkLoader.cs", "UnityStandIns.cs", "DecodeGoldens.cs")]
    proc = subprocess.run(
        [MCS, "-warnaserror", f"-out:{exe}", *map(str, sources)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return exe


def run_mono(exe: Path, *args: str | Path) -> list[str]:
    assert MONO is not None
    proc = subprocess.run([MONO, str(exe), *map(str, args)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.splitlines()


@needs_mono
@pytest.mark.external
@pytest.mark.parametrize("flip_z", [False, True], ids=["as-sent", "flip-z"])
def test_unity_example_decodes_like_python(decoder_exe: Path, payloads: list[Path], flip_z: bool) -> None:
    got = run_mono(decoder_exe, *(["--flipz"] if flip_z else []), *payloads)
    want = [line for p in payloads for line in python_dump(p.name, p.read_bytes(), flip_z)]
    assert len(got) == len(want)
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g == w, f"line {i}: C# {g!r} != Python {w!r}"
    assert "index_format=UInt32" in "\n".join(got)  # the wide payload took the 32-bit path


@needs_mono
@pytest.mark.external
def test_unity_half_decoding_is_exact(decoder_exe: Path) -> None:
    got = run_mono(decoder_exe, "--halves")
    want = _nums(np.arange(65536, dtype=np.uint16).view(np.float16).astype(np.float32))
    assert got == list(want)


def _corrupt(data: bytes, offset: int, fmt: str, value: int) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


@needs_mono
@pytest.mark.external
def test_unity_example_rejects_what_python_rejects(decoder_exe: Path, tmp_path: Path) -> None:
    good = (GOLDEN / "corner_standard_ao3_v2.vxwm").read_bytes()
    cutout_idx = struct.unpack_from("<I", good, 32 + 20 + 12)[0]
    bad = {
        "truncated": good[:60],
        "magic": b"VXWX" + good[4:],
        "version": _corrupt(good, 4, "<H", 3),
        "layout": _corrupt(good, 24, "<B", 2),
        "ao": _corrupt(good, 25, "<B", 5),
        "stride": _corrupt(good, 27, "<B", 20),
        "total": good + b"\0\0\0\0",
        "reserved": _corrupt(good, 32 + 20 + 17, "<B", 1),
        "count": _corrupt(good, 32, "<I", 81),
        "offset": _corrupt(good, 32 + 8, "<I", 90),
        "index": _corrupt(good, cutout_idx, "<H", 48),
    }
    files = []
    for name, data in bad.items():
        (tmp_path / name).write_bytes(data)
        files.append(tmp_path / name)
    got = run_mono(decoder_exe, *files)
    want = []
    for f in files:
        with pytest.raises(DecodeError) as e:
            decode_mesh(f.read_bytes())
        want += [f"file {f.name}", f"error {e.value.field}"]
    assert got == want


# -- the doc shows the files as they are -----------------------------------------------------------------
_DOC_BLOCK = re.compile(r"<!-- file: (\S+) -->\n```(\w*)\n(.*?)```\n", flags=re.S)


def _doc_blocks() -> dict[str, str]:
    """``<!-- file: PATH -->`` followed by a fenced block: PATH's contents."""
    return {m.group(1): m.group(3) for m in _DOC_BLOCK.finditer(DOC.read_text())}


def sync_doc() -> None:
    """Rewrite docs/engines.md's file blocks from the files (``python tests/test_engine_examples.py --sync-doc``)."""

    def block(m: re.Match[str]) -> str:
        return f"<!-- file: {m.group(1)} -->\n```{m.group(2)}\n{(ROOT / m.group(1)).read_text()}```\n"

    DOC.write_text(_DOC_BLOCK.sub(block, DOC.read_text()))


def test_doc_code_blocks_are_the_example_files() -> None:
    blocks = _doc_blocks()
    assert set(blocks) >= {
        "examples/unity/ChunkMesh.cs",
        "examples/unity/ChunkLoader.cs",
        "examples/godot/project.godot",
        "examples/godot/main.gd",
    }
    for path, code in blocks.items():
        assert code == (ROOT / path).read_text(), (
            f"docs/engines.md's copy of {path} differs from the file: python tests/test_engine_examples.py --sync-doc"
        )


# -- Godot (GDScript) ------------------------------------------------------------------------------------
CHUNKS = [(cx, 0, cz) for cx in (-2, -1, 0) for cz in (-1, 0, 1)]  # where main.gd's camera looks
BACKGROUND = np.array([150, 191, 234])  # main.gd's background colour, Color(0.59, 0.75, 0.92)


def _png_rgb(data: bytes) -> npt.NDArray[np.int32]:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(np.int32)


def render_godot(work: Path, payloads: dict[str, bytes]) -> tuple[Path, str, float]:
    """Run examples/godot on these payloads (with blocks.json) under Xvfb; its PNG, output and time."""
    if GODOT3 is None or XVFB_RUN is None:
        pytest.skip(f"godot3 or xvfb-run is not installed {INSTALL}: godot3, xvfb")
    chunks = work / "chunks"
    chunks.mkdir()
    for name, data in payloads.items():
        (chunks / name).write_bytes(data)
    blocks = [{"id": b.id, "name": b.name, "color": list(b.color)} for b in BLOCKS]
    (chunks / "blocks.json").write_text(json.dumps(blocks))
    out = work / "godot-chunks.png"
    env = dict(os.environ, VXW_CHUNKS=str(chunks), VXW_SCREENSHOT=str(out), LIBGL_ALWAYS_SOFTWARE="1")
    command = [XVFB_RUN, "-a", "-s", "-screen 0 1280x720x24", GODOT3, "--path", str(GODOT)]
    t = time.monotonic()
    proc = subprocess.run(
        [*command, "--video-driver", "GLES3", "--audio-driver", "Dummy"],
        capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    elapsed = time.monotonic() - t
    assert proc.returncode == 0 and out.exists(), proc.stdout + proc.stderr
    return out, proc.stdout, elapsed


@pytest.fixture(scope="module")
def godot_render(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, float]:
    world = World("hello")
    payloads = {f"{cx}_{cy}_{cz}.vxwm": world.chunk_mesh(cx, cy, cz, layout="standard") for cx, cy, cz in CHUNKS}
    rendered = render_godot(tmp_path_factory.mktemp("godot"), payloads)
    if os.environ.get("WORLDGEN_UPDATE_DOC_IMAGES"):
        shutil.copyfile(rendered[0], DOC_IMAGE)
    return rendered


@pytest.mark.external
def test_godot_example_decodes_like_python(godot_render: tuple[Path, str, float]) -> None:
    _, stdout, _ = godot_render
    assert "half check ok" in stdout, stdout
    world = World("hello")
    for cx, cy, cz in CHUNKS:
        m = decode_mesh(world.chunk_mesh(cx, cy, cz, layout="standard"))
        counts = " ".join(f"{len(s.vertices)}/{len(s.indices)}" for s in m.passes)
        sums = []
        for s in m.passes:
            face = s.face()
            assert face is not None
            sums.append(sum(int(a.astype(np.int64).sum()) for a in (s.block(), s.ao_packed(), face)))
        line = f"chunk {cx},{cy},{cz} {counts} sums {' '.join(map(str, sums))}"
        assert line in stdout, f"{line!r} not in Godot's output:\n{stdout}"


@pytest.mark.external
def test_godot_example_renders_terrain(godot_render: tuple[Path, str, float]) -> None:
    png, _, _ = godot_render
    img = _png_rgb(png.read_bytes())
    h, w, _ = img.shape
    assert (w, h) == (960, 540)
    assert (np.abs(img[0, 0] - BACKGROUND) <= 3).all()  # the sky at the top left corner
    terrain = np.abs(img - BACKGROUND).sum(axis=2) > 40
    assert terrain.mean() > 0.25, f"only {terrain.mean():.0%} of the pixels are not background"
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    green = terrain & (g > r) & (g > b)  # grass and leaves
    assert green.mean() > 0.15, f"only {green.mean():.1%} green pixels"
    assert (terrain & (r > g) & (r > b)).mean() > 0.002  # the beach's sand and tree trunks


@pytest.mark.external
def test_godot_example_winding_and_handedness(tmp_path: Path) -> None:
    """One slab, grass over stone, where the camera looks: with the triangles reversed as main.gd does,
    the camera sees the grass on top (with the wire format's winding left as is, Godot culls the top and
    shows the inside of the slab's stone bottom), and the pond in its north-west corner is far left."""
    v = np.zeros((34, 34, 34), np.uint8)
    v[1:33, 1:16, 1:33] = Block.STONE
    v[1:33, 16, 1:33] = Block.GRASS
    v[3:9, 16, 3:9] = Block.WATER  # a pond in the far corner: the translucent surface too
    v[24, 17:19, 24] = Block.OAK_LEAVES  # and a cutout one
    payload = encode_mesh(mesh_chunk(v), (-1, 0, 0), layout="standard")
    png, stdout, _ = render_godot(tmp_path, {"-1_0_0.vxwm": payload})
    m = decode_mesh(payload)
    assert all(len(s.vertices) for s in m.passes)
    counts = " ".join(f"{len(s.vertices)}/{len(s.indices)}" for s in m.passes)
    assert f"chunk -1,0,0 {counts} sums" in stdout, stdout
    img = _png_rgb(png.read_bytes())
    centre = img[235:275, 460:500].reshape(-1, 3)
    r, g, b = centre[:, 0], centre[:, 1], centre[:, 2]
    assert ((g > r + 30) & (g > b + 30)).all(), f"the middle of the slab is not grass: {centre.mean(axis=0)}"
    # Not mirrored: the pond (x 2..7, z 2..7, the north-west corner) is at the far left of the slab's top.
    water = (img[..., 0] < 110) & (img[..., 2] > img[..., 1] + 40)
    assert water[200:245, 400:480].sum() > 50 and not water[200:245, 480:560].any() and not water[250:300].any()


if __name__ == "__main__":
    import sys

    if sys.argv[1:] != ["--sync-doc"]:
        sys.exit("usage: python tests/test_engine_examples.py --sync-doc")
    sync_doc()
