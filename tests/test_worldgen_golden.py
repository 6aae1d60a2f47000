"""Determinism: golden hashes of chunks of every kind, the same in any process and any order.

Any change to generated output fails here until ``GOLDEN`` and ``GENERATOR_VERSION`` are updated
together (run this file with ``WORLDGEN_PRINT_GOLDEN=1`` to print the new table).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from worldgen import GENERATOR_VERSION, Block, World

GOLDEN_VERSION = 1
# (seed, (cx, cy, cz), kind) -> sha256 of the padded chunk's bytes ([x, y, z] order, uint8)
CHUNKS: list[tuple[int | str, tuple[int, int, int], str]] = [
    ("hello", (0, 0, 0), "forest surface with trees"),
    ("hello", (-64, 0, -61), "plains"),
    ("hello", (-64, 0, 13), "desert with cacti"),
    ("hello", (-64, 0, 4), "savanna"),
    ("hello", (-64, 0, -43), "taiga"),
    ("hello", (17, 0, -33), "jungle"),
    ("hello", (2, 0, -9), "swamp"),
    ("hello", (-51, 1, -19), "badlands"),
    ("hello", (-64, -1, -49), "snowy tundra / frozen water"),
    ("hello", (3, 9, -54), "mountain peak"),
    ("hello", (3, 7, -54), "mountain side with overhangs"),
    ("hello", (-53, 1, -7), "snowy peaks"),
    ("hello", (-64, -1, -64), "ocean"),
    ("hello", (-64, -2, 36), "deep ocean floor"),
    ("hello", (-64, -1, -36), "frozen ocean"),
    ("hello", (-64, -1, -63), "beach"),
    ("hello", (3, -8, 1), "caves"),
    ("hello", (5, -5, 5), "cavern"),
    ("hello", (2, -11, 1), "deep caves"),
    ("hello", (0, -20, 0), "solid rock with ores"),
    ("hello", (0, 20, 0), "sky"),
    ("hello", (937_499, 0, -937_500), "world edge"),
    ("hello", (-937_500, -32, 937_499), "bottom corner"),
    (42, (0, 0, 0), "another seed"),
    (-(2**63), (10, -2, 10), "extreme seed"),
]
GOLDEN: dict[str, str] = {}


def chunk_hash(seed: int | str, c: tuple[int, int, int]) -> str:
    return hashlib.sha256(World(seed).chunk_voxels(*c).tobytes()).hexdigest()


def key(seed: int | str, c: tuple[int, int, int]) -> str:
    return f"{seed}:{c[0]},{c[1]},{c[2]}"


def test_golden_hashes() -> None:
    got = {key(s, c): chunk_hash(s, c) for s, c, _ in CHUNKS}
    if os.environ.get("WORLDGEN_PRINT_GOLDEN"):
        print(json.dumps(got, indent=4))
    assert GENERATOR_VERSION == GOLDEN_VERSION, "GENERATOR_VERSION changed: refresh GOLDEN and GOLDEN_VERSION"
    changed = [k for k in got if GOLDEN.get(k) != got[k]]
    assert not changed, f"output changed for {changed}: bump GENERATOR_VERSION and refresh GOLDEN"


def test_golden_set_covers_every_kind(world: World) -> None:
    kinds = {name: world.chunk_voxels(*c) for s, c, name in CHUNKS if s == "hello"}
    assert np.all(kinds["sky"] == Block.AIR)
    assert set(np.unique(kinds["solid rock with ores"])) <= {
        Block.STONE, Block.COAL_ORE, Block.IRON_ORE, Block.GOLD_ORE, Block.DIAMOND_ORE,
    }
    assert (kinds["caves"] == Block.AIR).sum() > 200
    assert (kinds["forest surface with trees"] == Block.OAK_LOG).sum() > 10
    assert (kinds["desert with cacti"] == Block.CACTUS).sum() > 0
    assert (kinds["ocean"] == Block.WATER).sum() > 10_000
    assert (kinds["frozen ocean"] == Block.ICE).sum() > 500
    assert (kinds["mountain peak"] == Block.SNOW).sum() > 0


_CHILD = """
import hashlib, json, sys
from worldgen import World
out = {}
for seed, c in json.loads(sys.argv[1]):
    out[f"{seed}:{c}"] = hashlib.sha256(World(seed).chunk_voxels(*c).tobytes()).hexdigest()
print(json.dumps(out))
"""


def test_same_voxels_in_another_process_and_order() -> None:
    sample = [(s, list(c)) for s, c, _ in CHUNKS[::3]]
    env = dict(os.environ, PYTHONHASHSEED="12345")
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(sample[::-1])], capture_output=True, text=True, env=env,
        check=True, timeout=300,
    )
    theirs = json.loads(proc.stdout)
    for s, c in sample:
        assert theirs[f"{s}:{c}"] == chunk_hash(s, tuple(c))  # type: ignore[arg-type]


def test_order_and_world_instances_do_not_matter() -> None:
    a, b = World("order"), World("order")
    coords = [(0, 0, 0), (1, 0, 0), (0, -1, 0), (-3, 0, 7)]
    first = {c: a.chunk_voxels(*c).tobytes() for c in coords}
    other = World("other")
    for c in reversed(coords):
        other.chunk_voxels(*c)  # interleave another world: no shared state
        assert b.chunk_voxels(*c).tobytes() == first[c]


@pytest.mark.parametrize("padding", [0, 1])
def test_padding_zero_is_the_interior(world: World, padding: int) -> None:
    v = world.chunk_voxels(0, 0, 0, padding=padding)
    assert v.dtype == np.uint8 and v.flags.c_contiguous
    assert v.shape == ((32,) * 3 if padding == 0 else (34,) * 3)
    if padding == 0:
        assert np.array_equal(v, world.chunk_voxels(0, 0, 0)[1:-1, 1:-1, 1:-1])
