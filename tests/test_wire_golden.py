"""Byte-exact golden wire files for a few small chunks, both layouts.

A change here is a wire-format change (or a mesher change): bump GENERATOR_VERSION or the format
version as appropriate, then regenerate with ``python tests/test_wire_golden.py --regenerate``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from worldgen.blocks import Block
from worldgen.meshing import mesh_chunk
from worldgen.wire import decode_frames, decode_mesh, decode_voxels, encode_frame, encode_mesh, encode_voxels

GOLDEN = Path(__file__).parent / "golden"


def single_voxel() -> np.ndarray:
    v = np.zeros((34, 34, 34), np.uint8)
    v[5, 5, 5] = Block.STONE  # local cell (4, 4, 4)
    return v


def corner_scene() -> np.ndarray:
    """Stone in an inner corner, water beside it, two leaves: every pass and a range of AO values."""
    v = single_voxel()
    v[4, 6, 5] = v[5, 6, 4] = v[4, 6, 4] = Block.STONE
    v[6, 5, 5] = Block.WATER
    v[5, 7, 6] = v[6, 7, 6] = Block.OAK_LEAVES
    return v


def border_blob() -> np.ndarray:
    """A 4^3 blob of hashed blocks straddling the chunk's low corner, apron included."""
    v = np.zeros((34, 34, 34), np.uint8)
    palette = [Block.AIR, Block.STONE, Block.AIR, Block.OAK_LEAVES, Block.WATER, Block.AIR, Block.GRASS]
    for i in range(4):
        for j in range(4):
            for k in range(4):
                h = (i * 73856093 ^ j * 19349663 ^ k * 83492791) % 7
                v[i, j, k] = palette[h]
    return v


def terrace() -> np.ndarray:
    """A floor with a step and a bump: greedy merges, split where AO changes."""
    v = np.zeros((34, 34, 34), np.uint8)
    v[:, :3, :] = Block.STONE
    v[:17, 3, :] = Block.DIRT
    v[8, 4, 8] = Block.STONE
    return v


COORD = (5, -1, -3)
CASES: dict[str, Callable[[], bytes]] = {
    "single_compact.vxwm": lambda: encode_mesh(mesh_chunk(single_voxel()), COORD),
    "single_standard.vxwm": lambda: encode_mesh(mesh_chunk(single_voxel()), COORD, layout="standard"),
    "corner_compact.vxwm": lambda: encode_mesh(mesh_chunk(corner_scene()), COORD),
    "corner_standard_ao3.vxwm": lambda: encode_mesh(
        mesh_chunk(corner_scene(), ao=3), COORD, layout="standard"
    ),
    "blob_compact.vxwm": lambda: encode_mesh(mesh_chunk(border_blob()), COORD),
    "blob_standard.vxwm": lambda: encode_mesh(mesh_chunk(border_blob()), COORD, layout="standard"),
    "terrace_greedy_compact.vxwm": lambda: encode_mesh(mesh_chunk(terrace(), mesher="greedy"), COORD),
    "blob_voxels.vxwv": lambda: encode_voxels(border_blob(), COORD, padding=1),
    "corner_stream.vxwf": lambda: (
        encode_frame(COORD, encode_mesh(mesh_chunk(corner_scene()), COORD), "mesh")
        + encode_frame(
            COORD, encode_voxels(corner_scene()[1:33, 1:33, 1:33].copy(), COORD, padding=0), "voxels"
        )
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_bytes(name: str) -> None:
    want = (GOLDEN / name).read_bytes()
    got = CASES[name]()
    assert got == want, f"{name}: wire output changed ({len(got)} bytes, golden {len(want)})"
    assert len(want) < 8192  # keep goldens small
    # Every golden decodes.
    if name.endswith(".vxwm"):
        decode_mesh(want)
    elif name.endswith(".vxwv"):
        decode_voxels(want)
    else:
        assert len(list(decode_frames(want))) == 2


if __name__ == "__main__":
    if "--regenerate" in sys.argv:
        GOLDEN.mkdir(exist_ok=True)
        for name, make in CASES.items():
            (GOLDEN / name).write_bytes(make())
            print(name, len(make()))
