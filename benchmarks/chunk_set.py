"""The fixed chunk set shared by the fill, mesh and pipeline benchmarks (world seed "hello")."""

from __future__ import annotations

SEED = "hello"
# name -> chunk coordinates; the kinds match the golden set in tests/test_worldgen_golden.py
CHUNKS: dict[str, tuple[int, int, int]] = {
    "surface/forest": (0, 0, 0),
    "surface/plains": (-64, 0, -60),
    "surface/jungle": (-41, 0, 51),
    "surface/desert": (-64, 0, 14),
    "mountain/peak": (-6, 8, -49),
    "mountain/overhangs": (-6, 7, -49),
    "ocean/shallow": (-64, -1, -64),
    "ocean/frozen": (-64, -1, -35),
    "underground/caves": (3, -8, 1),
    "underground/cavern": (5, -5, 5),
    "sky": (0, 20, 0),
    "deep rock": (0, -20, 0),
}
SURFACE = [k for k in CHUNKS if k.startswith("surface/")]
