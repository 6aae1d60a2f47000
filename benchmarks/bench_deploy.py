"""Sizing figures for docs/deploy.md, measured through a running deployment (nginx in front).

    python benchmarks/bench_deploy.py --url http://127.0.0.1:8080 [--replicas 2] [--concurrency 8]

Phases (each a fresh set of chunk URLs, so nothing is cached beforehand):

1. cold builds: distinct surface chunks, each built once by some replica -> chunks/s, and chunks/s
   per replica core (the compose and stack files give each replica 1 CPU and 1 pool process);
2. nginx hits: the same URLs again -> requests/s served from nginx's proxy_cache;
3. a walk: simulated players move across the world asking for the chunks around them (radius 3,
   3 layers), in the three content codings that clients send -> nginx hit rate. The replicas'
   in-process and Redis hit counts are on their /metrics (docker exec; see docs/deploy.md).

nginx's limit_req throttles one client address: lift it for a benchmark (docs/deploy.md shows how).
Loopback only; bounded in count. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import json
import statistics
import time
from collections.abc import Sequence

import httpx

MESH = "/v1/worlds/{seed}/chunks/{x}/{y}/{z}/mesh"


def _get_all(url: str, paths: Sequence[tuple[str, str]], concurrency: int) -> tuple[float, collections.Counter[str]]:
    """GET every (path, accept-encoding); returns (seconds, X-Cache-Status counts). Fails on non-200."""
    statuses: collections.Counter[str] = collections.Counter()
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    with httpx.Client(base_url=url, timeout=60, limits=limits) as client:

        def one(item: tuple[str, str]) -> str:
            path, enc = item
            r = client.get(path, headers={"Accept-Encoding": enc})
            if r.status_code != 200:
                raise RuntimeError(f"{path}: {r.status_code}")
            return r.headers.get("x-cache-status", "-")

        start = time.perf_counter()
        with concurrent.futures.ThreadPoolExecutor(concurrency) as pool:
            for status in pool.map(one, paths):
                statuses[status] += 1
        return time.perf_counter() - start, statuses


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--seed", default=f"bench{int(time.time())}", help="a new seed: nothing cached yet")
    ap.add_argument("--replicas", type=int, default=2, help="replicas behind nginx (1 CPU each)")
    ap.add_argument("--concurrency", type=int, default=8)
    ap.add_argument("--chunks", type=int, default=160, help="distinct chunks in the cold phase")
    ap.add_argument("--runs", type=int, default=3, help="repeat the hit phase, report the median")
    args = ap.parse_args()
    side = int(args.chunks**0.5) + 1
    cold = [(MESH.format(seed=args.seed, x=x, y=2, z=z), "identity") for x in range(side) for z in range(side)]
    cold = cold[: args.chunks]
    secs, st = _get_all(args.url, cold, args.concurrency)
    out: dict[str, object] = {
        "cold_chunks": len(cold),
        "cold_seconds": round(secs, 2),
        "cold_chunks_per_s": round(len(cold) / secs, 1),
        "cold_chunks_per_s_per_replica_core": round(len(cold) / secs / args.replicas, 1),
        "cold_cache_status": dict(st),
    }
    rates = []
    for _ in range(args.runs):
        secs, st = _get_all(args.url, cold, args.concurrency)
        rates.append(len(cold) / secs)
    out["nginx_hit_requests_per_s_median"] = round(statistics.median(rates), 1)
    out["hit_cache_status"] = dict(st)
    # the walk: 4 players, 12 steps each along x, radius 3 around them, 3 layers (y 1..3), codings mixed
    walk_seed = args.seed + "-walk"
    requests = []
    encodings = ("zstd", "gzip, deflate", "identity")
    for p in range(4):
        for step in range(12):
            cx, cz = step, p * 3  # players 3 chunks apart: their neighbourhoods overlap
            for dx in range(-3, 4):
                for dz in range(-3, 4):
                    for y in (1, 2, 3):
                        requests.append((MESH.format(seed=walk_seed, x=cx + dx, y=y, z=cz + dz), encodings[p % 3]))
    secs, st = _get_all(args.url, requests, args.concurrency)
    total = sum(st.values())
    out["walk_requests"] = total
    out["walk_seconds"] = round(secs, 2)
    out["walk_cache_status"] = dict(st)
    out["walk_nginx_hit_rate"] = round(st.get("HIT", 0) / total, 3)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
