"""HTTP service benchmark, all figures from one run on this machine.

1. raw pool build rate: distinct surface chunks (compact mesh) built by a WorkerPool directly;
2. cold HTTP rate: other distinct surface chunks of the same area over HTTP (target >= 80% of 1.);
   1. and 2. alternate in short rounds (the machine is shared: load drifts between phases);
3. cached hits/s of one compact mesh on one uvicorn process (target >= 5,000 req/s), with wrk;
4. time to the last frame of a radius-6 HTTP stream, cold (nothing cached) and warm (all cached).

The server is the real one (``python -m server.cli serve``, uvloop + httptools) in its own process,
on 127.0.0.1, with the same number of pool workers as the raw measurement.

Run: ``NUMBA_CACHE_DIR=$(scripts/numba-cache-dir) .venv/bin/python benchmarks/bench_server.py``
(``--json FILE`` writes the figures; ``--quick`` for a short smoke run).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

SEED = "hello"
WRK = shutil.which("wrk")

_LUA = """
local paths = {}
for line in io.lines(os.getenv("BENCH_PATHS")) do paths[#paths + 1] = line end
local i = 0
request = function()
  i = i + 1
  return wrk.format("GET", paths[((i - 1) % #paths) + 1])
end
"""


def surface_coords(parity: int, n: int, x0: int = 0) -> list[tuple[int, int, int]]:
    """Distinct chunks at cy=0 (the surface layer over most of the world) from x0 on, x of one parity."""
    out = []
    x = x0 + parity
    while len(out) < n:
        for z in range(-50, 50):
            out.append((x, 0, z))
        x += 2
    return out[:n]


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


# -- 1. raw pool -------------------------------------------------------------------------------
class RawPool:
    """A WorkerPool in its own event loop, kept open across the interleaved rounds."""

    def __init__(self, workers: int) -> None:
        from server.pool import WorkerPool
        from worldgen.seeds import seed_to_int

        self.seed = seed_to_int(SEED)
        self.loop = asyncio.new_event_loop()
        self.pool = WorkerPool(workers, queue_limit=1_000_000, job_timeout=300.0)
        self.loop.run_until_complete(self._start())

    async def _start(self) -> None:
        await self.pool.start()
        deadline = time.monotonic() + 180
        while not self.pool.ready:
            if time.monotonic() > deadline:
                raise RuntimeError("the pool workers did not warm up (see their errors)")
            await asyncio.sleep(0.05)

    def burst(self, coords: list[tuple[int, int, int]]) -> dict[str, float]:
        return self.loop.run_until_complete(self._burst(coords))

    async def _burst(self, coords: list[tuple[int, int, int]]) -> dict[str, float]:
        from server import worker

        t0 = time.perf_counter()
        results = await asyncio.gather(
            *(self.pool.run(c, worker.build_mesh, self.seed, c, "compact", 4, "culled") for c in coords)
        )
        dt = time.perf_counter() - t0
        total = sum(len(data) for data, _ in results)
        return {
            "chunks": len(coords),
            "seconds": dt,
            "chunks_per_s": len(coords) / dt,
            "mean_bytes": total / len(coords),
        }

    def close(self) -> None:
        self.loop.run_until_complete(self.pool.close())
        self.loop.close()


# -- the server --------------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(workers: int) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    env = {
        **os.environ,
        "WORLDGEN_WORKERS": str(workers),
        "WORLDGEN_QUEUE_LIMIT": "100000",
        "WORLDGEN_LOG_LEVEL": "warning",
        "WORLDGEN_CACHE_BYTES": str(1024 * 1024 * 1024),
        "WORLDGEN_MAX_RADIUS": "8",
    }
    cmd = [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1", "--port", str(port)]
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        try:
            if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError("server did not become ready")


def wrk(
    url: str,
    *,
    duration: float,
    connections: int,
    script: str | None = None,
    env: dict[str, str] | None = None,
    headers: tuple[str, ...] = (),
) -> dict[str, float]:
    assert WRK is not None
    cmd = [WRK, "-t1", f"-c{connections}", f"-d{max(1, round(duration))}s", "--latency"]
    for h in headers:
        cmd += ["-H", h]
    if script:
        cmd += ["-s", script]
    out = subprocess.run(
        [*cmd, url], capture_output=True, text=True, env={**os.environ, **(env or {})}, check=True
    ).stdout
    rate = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))  # type: ignore[union-attr]
    total = int(re.search(r"(\d+) requests in", out).group(1))  # type: ignore[union-attr]
    non2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    lat = {m.group(1): m.group(2) for m in re.finditer(r"\s+(50|99)%\s+(\S+)", out)}
    return {
        "req_per_s": rate,
        "requests": total,
        "non_2xx": int(non2xx.group(1)) if non2xx else 0,
        "p50": lat.get("50", "?"),
        "p99": lat.get("99", "?"),
    }  # type: ignore[dict-item]


# -- 2. cold HTTP ------------------------------------------------------------------------------
def cold_http_rate(url: str, coords: list[tuple[int, int, int]], duration: float, connections: int) -> dict[str, float]:
    paths = [f"/v1/worlds/{SEED}/chunks/{x}/{y}/{z}/mesh" for x, y, z in coords]
    n_paths = len(paths)
    with tempfile.TemporaryDirectory() as tmp:
        plist = Path(tmp) / "paths.txt"
        plist.write_text("\n".join(paths) + "\n")
        lua = Path(tmp) / "paths.lua"
        lua.write_text(_LUA)
        if WRK:
            r = wrk(url, duration=duration, connections=connections, script=str(lua), env={"BENCH_PATHS": str(plist)})
            if r["requests"] >= n_paths:
                raise RuntimeError("the cold path list was exhausted: raise --cold-paths")
            return {
                "chunks_per_s": r["req_per_s"],
                "chunks": r["requests"],
                "non_2xx": r["non_2xx"],
                "connections": connections,
                "tool": "wrk",
            }  # type: ignore[dict-item]
    return asyncio.run(_cold_httpx(url, paths, duration, connections))


async def _cold_httpx(url: str, paths: list[str], duration: float, connections: int) -> dict[str, Any]:
    it = iter(paths)
    done = 0
    deadline = time.perf_counter() + duration
    async with httpx.AsyncClient(base_url=url, timeout=60) as c:

        async def loop() -> None:
            nonlocal done
            while time.perf_counter() < deadline:
                (await c.get(next(it))).raise_for_status()
                done += 1

        t0 = time.perf_counter()
        await asyncio.gather(*(loop() for _ in range(connections)))
        dt = time.perf_counter() - t0
    return {"chunks_per_s": done / dt, "chunks": done, "connections": connections, "tool": "httpx"}


# -- 3. cached hits ----------------------------------------------------------------------------
def median_surface_chunk(url: str) -> tuple[str, int]:
    sizes = []
    with httpx.Client(base_url=url, timeout=60) as c:
        for x, y, z in surface_coords(1, 400)[::20]:
            path = f"/v1/worlds/{SEED}/chunks/{x}/{y}/{z}/mesh"
            sizes.append((len(c.get(path, headers={"accept-encoding": "identity"}).content), path))
    sizes.sort()
    size, path = sizes[len(sizes) // 2]
    return path, size


def cached_hits(url: str, path: str, duration: float, connections: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    with httpx.Client(base_url=url) as c:
        for enc in ("identity", "zstd"):
            c.get(path, headers={"accept-encoding": enc})  # compute and cache the variant
    if WRK:
        out["identity"] = wrk(url + path, duration=duration, connections=connections)
        out["zstd"] = wrk(url + path, duration=duration, connections=connections, headers=("Accept-Encoding: zstd",))
    return out


# -- 4. streams --------------------------------------------------------------------------------
async def stream_once(c: httpx.AsyncClient, seed: str, cx: int, cz: int, radius: int) -> tuple[float, int, int]:
    from worldgen.wire import decode_frames

    t0 = time.perf_counter()
    buf = bytearray()
    async with c.stream(
        "GET", f"/v1/worlds/{seed}/stream", params={"cx": cx, "cy": 0, "cz": cz, "radius": radius}
    ) as r:
        r.raise_for_status()
        async for chunk in r.aiter_raw():
            buf += chunk
    dt = time.perf_counter() - t0
    return dt, sum(1 for _ in decode_frames(bytes(buf))), len(buf)


async def streams(url: str, radius: int, cold: int, warm: int) -> dict[str, Any]:
    async with httpx.AsyncClient(base_url=url, timeout=300) as c:
        cold_t, frames = [], 0
        for i in range(cold):
            dt, frames, _ = await stream_once(c, f"stream-cold-{i}-{time.time_ns()}", 0, 0, radius)
            cold_t.append(dt)
        warm_t = []
        await stream_once(c, SEED, 0, 0, radius)
        for _ in range(warm):
            dt, frames, nbytes = await stream_once(c, SEED, 0, 0, radius)
            warm_t.append(dt)
    return {
        "radius": radius,
        "frames": frames,
        "bytes": nbytes,
        "cold": {"runs": cold, "p50_s": pct(cold_t, 0.5), "p99_s": pct(cold_t, 0.99)},
        "warm": {"runs": warm, "p50_s": pct(warm_t, 0.5), "p99_s": pct(warm_t, 0.99)},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--raw-chunks", type=int, default=1500, help="chunks per raw round")
    ap.add_argument("--cold-seconds", type=float, default=2.0, help="seconds per cold HTTP round")
    ap.add_argument("--cold-paths", type=int, default=6000, help="distinct paths per cold HTTP round")
    ap.add_argument("--cold-connections", type=int, default=8)
    ap.add_argument("--hit-seconds", type=float, default=5.0)
    ap.add_argument("--hit-connections", type=int, default=32)
    ap.add_argument("--radius", type=int, default=6)
    ap.add_argument("--cold-streams", type=int, default=3)
    ap.add_argument("--warm-streams", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="a short smoke run")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if a.quick:
        a.rounds, a.raw_chunks, a.hit_seconds, a.cold_streams, a.warm_streams = 2, 300, 2, 1, 2

    fig: dict[str, Any] = {"workers": a.workers, "cpus": os.cpu_count(), "wrk": bool(WRK)}
    # Raw and cold HTTP alternate in short rounds on fresh chunks of the same area (raw: even x, HTTP:
    # odd x), so that load from other users of the machine hits both alike; the ratio is the median of
    # the per-round ratios.
    span = 2 * max(a.raw_chunks, a.cold_paths) // 100 + 2  # x columns per round (100 chunks each)
    raw = RawPool(a.workers)
    proc, url = start_server(a.workers)
    try:
        rounds = []
        for i in range(a.rounds):
            r = raw.burst(surface_coords(0, a.raw_chunks, i * span))
            h = cold_http_rate(url, surface_coords(1, a.cold_paths, i * span), a.cold_seconds, a.cold_connections)
            rounds.append(
                {"raw": r["chunks_per_s"], "http": h["chunks_per_s"], "ratio": h["chunks_per_s"] / r["chunks_per_s"]}
            )
            print(
                f"round {i + 1}: raw {r['chunks_per_s']:.0f}, cold HTTP {h['chunks_per_s']:.0f} chunks/s "
                f"({rounds[-1]['ratio']:.0%}), mean {r['mean_bytes'] / 1024:.0f} KiB",
                flush=True,
            )
        raw.close()
        fig["rounds"] = rounds
        fig["raw_pool"] = {"chunks_per_s": statistics.median(x["raw"] for x in rounds)}
        fig["cold_http"] = {
            "chunks_per_s": statistics.median(x["http"] for x in rounds),
            "ratio_to_raw": statistics.median(x["ratio"] for x in rounds),
            "connections": a.cold_connections,
        }
        print(
            f"raw pool: {fig['raw_pool']['chunks_per_s']:.0f} chunks/s; cold HTTP: "
            f"{fig['cold_http']['chunks_per_s']:.0f} chunks/s; median ratio {fig['cold_http']['ratio_to_raw']:.0%}",
            flush=True,
        )
        path, size = median_surface_chunk(url)
        fig["hits"] = {"path": path, "bytes": size, **cached_hits(url, path, a.hit_seconds, a.hit_connections)}
        for enc in ("identity", "zstd"):
            if enc in fig["hits"]:
                h = fig["hits"][enc]
                print(
                    f"cached hits ({enc}, {size / 1024:.0f} KiB identity): {h['req_per_s']:.0f} req/s, "
                    f"p50 {h['p50']}, p99 {h['p99']}",
                    flush=True,
                )
        fig["stream"] = asyncio.run(streams(url, a.radius, a.cold_streams, a.warm_streams))
        s = fig["stream"]
        print(
            f"stream radius {a.radius} ({s['frames']} frames, {s['bytes'] / 1e6:.1f} MB): "
            f"cold p50 {s['cold']['p50_s']:.2f} s p99 {s['cold']['p99_s']:.2f} s; "
            f"warm p50 {s['warm']['p50_s'] * 1000:.0f} ms p99 {s['warm']['p99_s'] * 1000:.0f} ms",
            flush=True,
        )
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    if a.json:
        a.json.write_text(json.dumps(fig, indent=2) + "\n")


if __name__ == "__main__":
    main()
