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
    ("hello", (-64, 0, -60), "plains"),
    ("hello", (-64, 0, 14), "desert with cacti"),
    ("hello", (-64, 0, 5), "savanna"),
    ("hello", (-64, 0, -14), "taiga"),
    ("hello", (-41, 0, 51), "jungle"),
    ("hello", (-64, 0, -42), "swamp"),
    ("hello", (-51, 0, 22), "badlands"),
    ("hello", (-64, -1, -48), "snowy tundra"),
    ("hello", (-6, 8, -49), "mountain peak"),
    ("hello", (-6, 7, -49), "mountain side with overhangs"),
    ("hello", (-53, 1, -6), "snowy peaks"),
    ("hello", (-64, -1, -64), "ocean"),
    ("hello", (-64, -2, 36), "deep ocean floor"),
    ("hello", (-64, -1, -35), "frozen ocean"),
    ("hello", (-64, 0, -62), "beach"),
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
GOLDEN: dict[str, str] = {
    "hello:0,0,0": "e69656ed09ea4f7fab323feb599fadc160fac19ac98946680ab8bae3982a6ea8",
    "hello:-64,0,-60": "0abc9cc0522b0ba8b0dd1713c816d514b79e7ca4b946098ac9508ba7d19b7a50",
    "hello:-64,0,14": "6c4f543c2d2921ed6d8235820bd4d4ebf8565852eb6e1e0ec2a4238c5ec464f1",
    "hello:-64,0,5": "92df1edf17143e0f0ae6047130f4c19a002c4393351d0cf526cc969682bdc530",
    "hello:-64,0,-14": "921aaa3b75e73f8dd463a8159c70b136797e657630633a3dccc88cf817f3c745",
    "hello:-41,0,51": "9ee23fd2fafb1918229a3917a4363b2f7c65e8f247d2ff2b1272f5b85026bed4",
    "hello:-64,0,-42": "693432fb476e18d792e31e7e7652b333ac0c0de0843b04cc6d564ad5d4b1b98a",
    "hello:-51,0,22": "520ffa64f2fd15bd83a9b2f5884a861c105b6868ea9c55fc4217c2af3322831a",
    "hello:-64,-1,-48": "20e4c912e559797829c40dcc38222b595d969a9d9237af5564feb6610c563f77",
    "hello:-6,8,-49": "f82db372f807d5cff413886c422c385aa0a65daff324e5475bd9ca134fff3813",
    "hello:-6,7,-49": "664c5145779bad89d31f4169ff4d846ef04e2030be0b55bafca6e9f080eb55ea",
    "hello:-53,1,-6": "aff6047a2628e274357a203faff6cc1e8861674fcdbcc4567ec4bce1f2908dda",
    "hello:-64,-1,-64": "e944ef39eb317bd20f929f5c1b2cacf99974f90208ae4b707a4be688b694763d",
    "hello:-64,-2,36": "6c641439e83332d1d155479c948997cbd817317719ee2de5ceb3285a9d7725c4",
    "hello:-64,-1,-35": "5ce4b0f48313159e43981e6a7afe4cab493076835b2a8fe559e8ae87928311f7",
    "hello:-64,0,-62": "94f9476649e4ec78f7c452d212b87c41ef885a269ee5bf0d9774a0e4fa03b83a",
    "hello:3,-8,1": "f14379cef0df6aa35b3ba375bf68084cf9be489f092eff97c6ac99d4ca45c25c",
    "hello:5,-5,5": "534b21ca3c7f7d9748354571bdbfa0fd7b0d9e3c6dde756b9de97f9c9208eeb5",
    "hello:2,-11,1": "b1f9a3d6e6ce39100789df802f8e5b05c0af2c241914d4095f1cabe8eb33da4a",
    "hello:0,-20,0": "bd43aaf83f5085261bd55949b9cf250cf9a51586f827a5ae6429ef3cea25ab57",
    "hello:0,20,0": "8f228f19bcdfefeb78d67993b7489359fd0f64baa6dfdcc225510ffb60a97d82",
    "hello:937499,0,-937500": "18ae3c59e2319531dab896e009d97834f61a94620e769e00f4761c748d6c7a49",
    "hello:-937500,-32,937499": "f6eed196920dfb9641bbc16befb495800156669ebf3697f7bc8a521489b885d9",
    "42:0,0,0": "dcbc676c05e352d70fc8ffc725e37c69f6b0dd2ef7e970f6bb1bf7d38fe01c18",
    "-9223372036854775808:10,-2,10": "050dbb2dfcce770dfa8a9ad315d4d60157892475eaf08adb6ebcc0999d3b9a2e",
}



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
