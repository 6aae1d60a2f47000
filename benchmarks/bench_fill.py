"""Chunk fill time: microseconds per padded 32^3 chunk (34^3 with the apron), one core, warm.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_fill.py [--runs 9] [--reps 20] [--json out.json]
        [--stages] [--cpu]

Each figure is the median over ``--runs`` runs of the mean of ``--reps`` back-to-back fills, after a
warm-up that compiles (or loads) every kernel. Targets (issue 2): a surface chunk <= 400 us; sky and
solid-rock chunks <= 30 us.

``--cpu`` times with the process CPU clock instead of the wall clock: on a shared, loaded machine
it leaves out the time the process waits for a core (it still includes cache effects of neighbours).
``--stages`` adds a per-stage breakdown of the terrain chunks, each stage timed alone on the inputs
the pipeline gives it: ``columns`` (which columns are read + climate lattice + column fields),
``terrain`` (3D noise lattice + voxel fill + caves), ``ores``, ``trees``. The stages' sum is a little
above ``total``, which is one kernel call (each stage timed alone pays its own call overhead).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from chunk_set import CHUNKS, SEED, SURFACE

from worldgen import PADDED_SIZE, World, warm_up

TARGETS = {"surface": 400.0, "sky": 30.0, "deep rock": 30.0}


CLOCK: Callable[[], float] = time.perf_counter


def _median_us(fn: Callable[[], object], runs: int, reps: int) -> float:
    samples = []
    for _ in range(runs):
        t0 = CLOCK()
        for _ in range(reps):
            fn()
        samples.append((CLOCK() - t0) / reps * 1e6)
    return statistics.median(samples)


def time_fill(world: World, c: tuple[int, int, int], runs: int, reps: int) -> float:
    return _median_us(lambda: world.chunk_voxels(*c), runs, reps)


def time_stages(world: World, c: tuple[int, int, int], runs: int, reps: int) -> dict[str, float]:
    """Each stage of ``World._fill_padded``'s terrain path, timed alone on its real inputs."""
    from worldgen.features import place_ores, place_trees
    from worldgen.terrain import FEATURE_MARGIN, chunk_columns, fill_terrain
    from worldgen.world import _column_need

    t = world._tables
    seed = world._seed_u
    ox, oy, oz = (32 * v - 1 for v in c)
    m = FEATURE_MARGIN
    nn = PADDED_SIZE + 2 * m
    height, amp, temp = np.empty((nn, nn)), np.empty((nn, nn)), np.empty((nn, nn))
    ground, biome = np.empty((nn, nn), np.int64), np.empty((nn, nn), np.uint8)
    out = np.empty((PADDED_SIZE,) * 3, np.uint8)

    def columns() -> None:
        need = _column_need(seed, ox, oz, PADDED_SIZE)
        chunk_columns(t.perm, ox - m, oz - m, need, height, ground, amp, biome, temp)

    def terrain() -> None:
        fill_terrain(t.perm, t.grad3, seed, ox, oy, oz, height, ground, amp, biome, temp, m, out)

    columns()
    terrain()
    filled = out.copy()
    return {
        "total": time_fill(world, c, runs, reps),
        "columns": _median_us(columns, runs, reps),
        "terrain": _median_us(terrain, runs, reps),
        "ores": _median_us(lambda: place_ores(seed, ox, oy, oz, filled), runs, reps),
        "trees": _median_us(
            lambda: place_trees(seed, ox, oy, oz, ox - m, oz - m, ground, amp, biome, filled), runs, reps
        ),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--stages", action="store_true", help="add a per-stage breakdown of the terrain chunks")
    ap.add_argument("--cpu", action="store_true", help="time with this process's CPU clock, not wall time")
    args = ap.parse_args()
    global CLOCK
    if args.cpu:
        CLOCK = time.process_time
    warm_up()
    world = World(SEED)
    rows = {name: time_fill(world, c, args.runs, args.reps) for name, c in CHUNKS.items()}
    print(f"{'chunk':24} {'coord':>18} {'us/chunk':>10}")
    for name, us in rows.items():
        print(f"{name:24} {CHUNKS[name]!s:>18} {us:10.1f}")
    surface = statistics.median(rows[k] for k in SURFACE)
    print(f"\nsurface median: {surface:.1f} us (target <= {TARGETS['surface']:.0f})")
    print(f"sky: {rows['sky']:.1f} us, deep rock: {rows['deep rock']:.1f} us (target <= 30)")
    result: dict[str, object] = {"us_per_chunk": rows, "surface_median": surface}
    if args.stages:
        stages = {name: time_stages(world, c, args.runs, args.reps) for name, c in CHUNKS.items()
                  if name not in ("sky", "deep rock")}
        cols = ["total", "columns", "terrain", "ores", "trees"]
        print(f"\nper stage, us (each timed alone)\n{'chunk':24} " + " ".join(f"{k:>8}" for k in cols))
        for name, st in stages.items():
            print(f"{name:24} " + " ".join(f"{st[k]:8.1f}" for k in cols))
        result["stages_us"] = stages
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
