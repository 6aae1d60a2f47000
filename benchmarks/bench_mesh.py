"""Mesher and wire-format benchmark: microseconds per 32^3 chunk, one core, warm.

    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_mesh.py [--runs 9] [--reps 20] [--stat median|min]
        [--json out.json]

Chunks: the fixed set of ``chunk_set.py`` (World("hello")) plus the 3D checkerboard worst case. Each
time is the median over ``--runs`` runs of the mean of ``--reps`` back-to-back calls, after a warm-up
that compiles (or loads) every kernel. Columns:

* ``quads``: culled quads (all passes); ``mesh``: ``mesh_chunk`` culled, ao=4;
  ``mesh+enc``: ``encode_mesh(mesh_chunk(p), c)`` compact (the figure the issue's target is about);
* ``greedy`` / ``g.quads``: ``mesh_chunk(mesher="greedy")`` time and quad count;
* ``std enc``: ``encode_mesh(..., layout="standard")`` of a ready mesh;
* bytes per chunk per layout, raw / gzip -6 / zstd -3, and of the voxel payload (padding 1);
* pipeline: ``World.chunk_voxels`` + mesh + compact encode, as chunks per second on one core.

Targets (issue 3): culled compact <= 50 us for a ~2.5k-face surface chunk; checkerboard <= 1.5 ms;
fill + mesh + encode >= 2,000 surface chunks/s per core.
"""

from __future__ import annotations

import argparse
import gzip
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
import zstandard
from chunk_set import CHUNKS, SEED, SURFACE

from worldgen import World
from worldgen.meshing import mesh_chunk
from worldgen.wire import encode_mesh, encode_voxels

CHECKER = "checkerboard (synthetic)"


def checkerboard() -> np.ndarray:
    i, j, k = np.indices((34, 34, 34))
    return np.where((i + j + k) % 2 == 0, 1, 0).astype(np.uint8)


STAT: Callable[[list[float]], float] = statistics.median


def timed(fn: Callable[[], object], runs: int, reps: int) -> float:
    samples = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        samples.append((time.perf_counter() - t0) / reps * 1e6)
    return STAT(samples)


def sizes(data: bytes, zc: zstandard.ZstdCompressor) -> tuple[int, int, int]:
    return len(data), len(gzip.compress(data, 6, mtime=0)), len(zc.compress(data))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--stat", choices=("median", "min"), default="median")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    runs, reps = args.runs, args.reps
    global STAT
    STAT = statistics.median if args.stat == "median" else min
    world = World(SEED)
    zc = zstandard.ZstdCompressor(level=3)
    chunks: dict[str, tuple[tuple[int, int, int], np.ndarray]] = {
        name: (c, world.chunk_voxels(*c)) for name, c in CHUNKS.items()
    }
    chunks[CHECKER] = ((0, 0, 0), checkerboard())
    for _, padded in chunks.values():  # warm every kernel and option
        for mesher in ("culled", "greedy"):
            m = mesh_chunk(padded, mesher=mesher)
            encode_mesh(m, (0, 0, 0))
            encode_mesh(m, (0, 0, 0), layout="standard")
        encode_voxels(padded, (0, 0, 0), padding=1)

    rows: dict[str, dict[str, float]] = {}
    for name, (c, p) in chunks.items():
        slow = name == CHECKER
        r, n = (max(3, runs // 3), max(2, reps // 10)) if slow else (runs, reps)
        mesh = mesh_chunk(p)
        greedy = mesh_chunk(p, mesher="greedy")
        compact = encode_mesh(mesh, c)
        standard = encode_mesh(mesh, c, layout="standard")
        row: dict[str, float] = {
            "quads": mesh.quad_count,
            "mesh_us": timed(lambda p=p: mesh_chunk(p), r, n),
            "mesh_encode_us": timed(lambda p=p, c=c: encode_mesh(mesh_chunk(p), c), r, n),
            "greedy_us": timed(lambda p=p: mesh_chunk(p, mesher="greedy"), r, n),
            "greedy_quads": greedy.quad_count,
            "standard_encode_us": timed(lambda m=mesh, c=c: encode_mesh(m, c, layout="standard"), r, n),
        }
        for label, data in (
            ("compact", compact),
            ("standard", standard),
            ("greedy_compact", encode_mesh(greedy, c)),
            ("voxels", encode_voxels(p, c, padding=1)),
        ):
            row[f"{label}_raw"], row[f"{label}_gzip"], row[f"{label}_zstd"] = sizes(data, zc)
        if not slow:
            row["pipeline_us"] = timed(lambda c=c: encode_mesh(mesh_chunk(world.chunk_voxels(*c)), c), r, n)
        rows[name] = row

    print(f"{'chunk':26} {'quads':>6} {'mesh':>7} {'mesh+enc':>8} {'greedy':>7} {'g.quads':>7} {'std enc':>7}")
    for name, row in rows.items():
        print(
            f"{name:26} {row['quads']:6.0f} {row['mesh_us']:7.1f} {row['mesh_encode_us']:8.1f} "
            f"{row['greedy_us']:7.1f} {row['greedy_quads']:7.0f} {row['standard_encode_us']:7.1f}"
        )
    print("\nbytes per chunk: raw / gzip -6 / zstd -3")
    print(f"{'chunk':26} {'compact':>22} {'standard':>22} {'greedy compact':>22} {'voxels (34^3)':>20}")
    for name, row in rows.items():
        cells = [
            f"{row[f'{k}_raw']:.0f}/{row[f'{k}_gzip']:.0f}/{row[f'{k}_zstd']:.0f}"
            for k in ("compact", "standard", "greedy_compact", "voxels")
        ]
        print(f"{name:26} {cells[0]:>22} {cells[1]:>22} {cells[2]:>22} {cells[3]:>20}")

    surf = [rows[k] for k in SURFACE]
    per_face = statistics.median(r["mesh_encode_us"] / max(r["quads"], 1) for r in surf)
    pipeline = statistics.median(r["pipeline_us"] for r in surf)
    summary = {
        "surface_mesh_us_median": statistics.median(r["mesh_us"] for r in surf),
        "surface_mesh_encode_us_median": statistics.median(r["mesh_encode_us"] for r in surf),
        "surface_mesh_encode_us_per_1k_quads": per_face * 1000,
        "mesh_encode_us_at_2500_quads": per_face * 2500,
        "checkerboard_mesh_encode_us": rows[CHECKER]["mesh_encode_us"],
        "surface_pipeline_us_median": pipeline,
        "surface_pipeline_chunks_per_s": 1e6 / pipeline,
        "all_pipeline_chunks_per_s": 1e6 / statistics.median(r["pipeline_us"] for n, r in rows.items() if n != CHECKER),
    }
    print()
    for k, v in summary.items():
        print(f"{k:40} {v:10.1f}")
    print("targets: ~2.5k-face surface chunk mesh+enc <= 50 us; checkerboard <= 1500 us; pipeline >= 2000/s")
    print(f"({args.stat} of {runs} runs x {reps} reps; load average {os.getloadavg()[0]:.2f} at the end)")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "summary": summary, "stat": args.stat}, indent=2))


if __name__ == "__main__":
    main()
