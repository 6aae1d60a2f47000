"""Chunk fill time: microseconds per padded 32^3 chunk (34^3 with the apron), one core, warm.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_fill.py [--runs 9] [--reps 20] [--json out.json]

Each figure is the median over ``--runs`` runs of the mean of ``--reps`` back-to-back fills, after a
warm-up that compiles (or loads) every kernel. Targets (issue 2): a surface chunk <= 400 us; sky and
solid-rock chunks <= 30 us.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from chunk_set import CHUNKS, SEED, SURFACE  # noqa: E402

from worldgen import World, warm_up  # noqa: E402

TARGETS = {"surface": 400.0, "sky": 30.0, "deep rock": 30.0}


def time_fill(world: World, c: tuple[int, int, int], runs: int, reps: int) -> float:
    samples = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(reps):
            world.chunk_voxels(*c)
        samples.append((time.perf_counter() - t0) / reps * 1e6)
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    warm_up()
    world = World(SEED)
    rows = {name: time_fill(world, c, args.runs, args.reps) for name, c in CHUNKS.items()}
    print(f"{'chunk':24} {'coord':>18} {'us/chunk':>10}")
    for name, us in rows.items():
        print(f"{name:24} {CHUNKS[name]!s:>18} {us:10.1f}")
    surface = statistics.median(rows[k] for k in SURFACE)
    print(f"\nsurface median: {surface:.1f} us (target <= {TARGETS['surface']:.0f})")
    print(f"sky: {rows['sky']:.1f} us, deep rock: {rows['deep rock']:.1f} us (target <= 30)")
    if args.json:
        args.json.write_text(json.dumps({"us_per_chunk": rows, "surface_median": surface}, indent=2))


if __name__ == "__main__":
    main()
