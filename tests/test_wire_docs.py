"""docs/wire-format.md's hex examples are the real output of the code (wire format v2, the default)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from worldgen.meshing import mesh_chunk
from worldgen.wire import encode_frame, encode_mesh, encode_voxels

DOC = (Path(__file__).resolve().parent.parent / "docs" / "wire-format.md").read_text()


def hex_blocks() -> list[bytes]:
    blocks = []
    for block in re.findall(r"```\n((?:[0-9a-f]{4}  [0-9a-f ]+\n)+)```", DOC):
        data = bytearray()
        for line in block.splitlines():
            data += bytes.fromhex(line[6:])
        blocks.append(bytes(data))
    return blocks


def test_worked_examples_match_the_code() -> None:
    v = np.zeros((34, 34, 34), np.uint8)
    v[5, 5, 5] = 1
    mesh_example, standard_example, voxel_example = hex_blocks()
    assert mesh_example == encode_mesh(mesh_chunk(v), (1, 0, -2))
    grass = np.where(v == 1, 3, 0).astype(np.uint8)
    standard = encode_mesh(mesh_chunk(grass), (1, 0, -2), layout="standard")
    assert len(standard) == 740 and standard_example == standard[0x5C : 0x5C + 48]
    vox = encode_voxels(np.ascontiguousarray(v[1:33, 1:33, 1:33]), (1, 0, -2), padding=0)
    assert voxel_example == vox
    frame_head = re.search(r"voxel example above: `([0-9a-f ]+)`", DOC)
    assert frame_head is not None
    assert bytes.fromhex(frame_head.group(1)) == encode_frame((1, 0, -2), vox, "voxels")[:24]
