"""Behaviour under load, against the real server as its own process (loopback only, bounded).

A tiny server (1 worker, a queue of 4, every build sleeping ``BUILD_DELAY`` first, so its sustainable
rate is low and hardly depends on how busy the shared machine is) is driven at 4x the rate it was
just measured to sustain:

* the excess is shed at once with 503 + Retry-After, and nothing else goes wrong;
* /healthz stays responsive;
* the rate of chunks actually served stays >= 80% of the unloaded peak measured in the same test;
* memory stays within the cache budget plus a bounded overhead;
* WebSockets that quit mid-plan under that load leave nothing queued or open behind them.

Then a short headless locust run of the simulated players (loadtest/locustfile.py) completes with
no failures other than 503. All assertions are ratios within one test or generous bounds: the
figures themselves belong to benchmarks/bench_load.py.
"""

from __future__ import annotations

import asyncio
import csv
import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from loadtest.harness import (  # noqa: E402
    ServerProcess,
    closed_loop,
    distinct_paths,
    health_latencies,
    metric,
    open_loop,
    pct,
    start_server,
)

BUILD_DELAY = 0.05
QUEUE_LIMIT = 4
CACHE_BYTES = 2 * 2**20
OVERHEAD = 64 * 2**20  # loadtest/README.md "Memory": allocator slack, socket buffers, bodies in flight
MiB = 2**20


@pytest.fixture(scope="module")
def tiny() -> Iterator[ServerProcess]:
    srv = start_server(
        {
            "workers": 1,
            "queue_limit": QUEUE_LIMIT,
            "build_delay": BUILD_DELAY,
            "job_timeout": 10,
            "cache_bytes": CACHE_BYTES,
        }
    )
    try:
        yield srv
    finally:
        srv.stop()


def test_overload_sheds_quickly_and_keeps_serving(tiny: ServerProcess) -> None:
    baseline_health = asyncio.run(health_latencies(tiny.port, 100))
    rss_before = tiny.main_rss()

    # The unloaded peak: just enough concurrency to keep the one worker (and its prefetch slot) busy.
    peak = asyncio.run(closed_loop(tiny.port, distinct_paths(5000, "peak"), 3.0, 2))
    assert peak.other == {}, peak.other
    assert peak.ok > 10, f"the tiny server served only {peak.ok} chunks in 3 s"

    rate = 4 * peak.ok_rate
    with tiny.sampling(0.1):
        res = asyncio.run(open_loop(tiny.port, distinct_paths(int(rate * 5) + 10, "over"), 4.0, rate))
    info = json.dumps(res.as_dict() | {"peak_per_s": peak.ok_rate}, indent=1)

    # Shedding: a large share of 4x is refused, every refusal is a 503 with Retry-After, nothing else.
    assert res.other == {}, info
    assert res.skipped == 0, info
    assert res.shed >= 0.4 * res.offered, info  # an unbounded queue would answer all of them, late
    assert len(res.retry_after) == res.shed and min(res.retry_after) >= 1, info
    # Quickly: a refusal does not wait for a build; a served chunk waits at most for the bounded queue.
    build_s = 1 / peak.ok_rate
    assert pct(res.shed_ms, 0.5) < 0.5 * build_s * 1000, info
    assert pct(res.shed_ms, 0.99) < max(250.0, 2 * build_s * 1000), info
    assert pct(res.ok_ms, 0.99) < (QUEUE_LIMIT + 2 + 2) * build_s * 1000 * 3, info
    # Chunks served under overload >= 80% of the unloaded peak.
    assert res.ok_rate >= 0.8 * peak.ok_rate, info
    # /healthz stays responsive (p99 < 100 ms, or a few times the idle p99 on a very busy machine).
    assert res.health_failures == 0, info
    assert len(res.health_ms) > 50, info
    assert pct(res.health_ms, 0.99) < max(100.0, 3 * pct(baseline_health, 0.99)), info
    # Memory: the cache holds at most its budget; the process grows by at most budget + overhead.
    text = tiny.metrics()
    assert metric(text, "worldgen_cache_bytes") <= CACHE_BYTES
    assert metric(text, "worldgen_overloaded_total") >= res.shed
    growth = tiny.main_rss() - rss_before
    assert growth <= CACHE_BYTES + OVERHEAD, f"RSS grew by {growth / MiB:.0f} MiB"


def _ws_quit(url: str, address: str, world: str) -> int:
    """Open a WebSocket from ``address``, ask for a region, take one frame, then drop the connection."""
    from websockets.sync.client import connect

    host, port = url.removeprefix("http://").split(":")
    sock = socket.create_connection((host, int(port)), timeout=10, source_address=(address, 0))
    frames = 0
    with connect(f"ws://{host}:{port}/v1/worlds/{world}/ws", sock=sock, max_size=None, compression=None) as ws:
        ws.send(json.dumps({"type": "position", "cx": 0, "cy": 0, "cz": 0, "radius": 4, "vradius": 1}))
        deadline = time.monotonic() + 20
        while frames < 1 and time.monotonic() < deadline:
            msg = ws.recv(timeout=20)
            if isinstance(msg, bytes):
                frames += 1
        ws.socket.shutdown(socket.SHUT_RDWR)  # abrupt: no close handshake
    return frames


def test_websockets_that_quit_under_load_leave_nothing_behind(tiny: ServerProcess) -> None:
    async def load() -> None:
        await open_loop(tiny.port, distinct_paths(200, "bg"), 3.0, 40.0)

    async def main() -> list[int]:
        bg = asyncio.ensure_future(load())
        quits = [
            asyncio.to_thread(_ws_quit, tiny.url, f"127.0.0.{10 + i}", f"quit-{i}-{time.time_ns()}") for i in range(3)
        ]
        frames = await asyncio.gather(*quits)
        await bg
        return list(frames)

    before = metric(tiny.metrics(), "worldgen_stream_builds_cancelled_total", 'protocol="ws"')
    frames = asyncio.run(main())
    assert frames == [1, 1, 1]
    deadline = time.monotonic() + 10
    while True:
        text = tiny.metrics()
        state = (
            metric(text, "worldgen_streams_open", 'protocol="ws"'),
            metric(text, "worldgen_queue_depth"),
            metric(text, "worldgen_jobs_in_flight"),
        )
        if state == (0.0, 0.0, 0.0) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert state == (0.0, 0.0, 0.0), f"open WS, queued, in flight after the clients left: {state}"
    # Each of them had a region of 147 chunks: what was pending was withdrawn, not built.
    cancelled = metric(text, "worldgen_stream_builds_cancelled_total", 'protocol="ws"') - before
    assert cancelled >= 3, cancelled


def test_locust_players_smoke(tmp_path: Path) -> None:
    srv = start_server({"workers": 1, "cache_bytes": 64 * MiB})
    try:
        env = {
            **os.environ,
            "LOADTEST_RADIUS": "2",
            "LOADTEST_SHARED_WORLDS": "1",
            "LOADTEST_SPAWN_SPREAD": "1",
            "LOADTEST_WARM_RADIUS": "2",
            "LOADTEST_STEP_SECONDS": "1",
            "LOADTEST_WS_QUIT": "0.3",
            "LOADTEST_SUMMARY": str(tmp_path / "summary.json"),
        }
        locust = str(Path(sys.executable).with_name("locust"))
        cmd = [locust, "-f", str(ROOT / "loadtest" / "locustfile.py"), "--headless", "-u", "5", "-r", "5",
               "-t", "5s", "--host", srv.url, "--csv", str(tmp_path / "run"), "--only-summary",
               "--loglevel", "WARNING", "--stop-timeout", "3"]  # fmt: skip
        proc = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
        with open(tmp_path / "run_failures.csv") as f:
            failures = [row for row in csv.DictReader(f) if not row["Error"].startswith(("503", "Overloaded503"))]
        assert failures == [], proc.stderr[-3000:]
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["errors"] == {}, summary
        assert summary["chunks"] > 20, summary
        with open(tmp_path / "run_stats.csv") as f:
            names = {row["Name"] for row in csv.DictReader(f)}
        assert {"GET mesh", "WS connect", "STREAM spawn region"} <= names, names
        # The single GETs ask for zstd (LOADTEST_ENCODING's default), as the game client does: locust's
        # own "gzip, deflate, br" default must not slip in (it did, and cost ~2 ms of gzip per chunk).
        text = srv.metrics()
        assert metric(text, "worldgen_bytes_served_total", 'encoding="zstd"') > 0, "no zstd GETs"
        assert metric(text, "worldgen_bytes_served_total", 'encoding="gzip"') == 0, "gzip GETs"
        deadline = time.monotonic() + 10
        while True:
            text = srv.metrics()
            left = sum(metric(text, "worldgen_streams_open", f'protocol="{p}"') for p in ("ws", "http"))
            left += metric(text, "worldgen_queue_depth")
            if left == 0 or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert left == 0, "streams or jobs left over after the players stopped"
    finally:
        srv.stop()


def test_probe_measures_open_loop_and_counts_every_answer(tiny: ServerProcess, tmp_path: Path) -> None:
    """loadtest/probe.py (the benchmark's cached-chunk probe): one request per interval on its
    schedule, every answer counted by status, latencies from the scheduled time."""
    path = "/v1/worlds/probe/chunks/0/0/0/mesh"
    out = tmp_path / "probe.json"
    cmd = [sys.executable, str(ROOT / "loadtest" / "probe.py"), tiny.url, path, "--seconds", "1", "--interval", "0.05",
           "--out", str(out)]  # fmt: skip
    subprocess.run(cmd, check=True, timeout=60)
    res = json.loads(out.read_text())
    n = len(res["latencies_ms"])
    assert 15 <= n <= 21, n  # 1 s / 50 ms, the first one a cold build of BUILD_DELAY
    assert res["statuses"] == {"200": n}
    assert res["latencies_ms"][0] >= BUILD_DELAY * 1000  # the miss, then cache hits
    assert pct(res["latencies_ms"][1:], 0.5) < BUILD_DELAY * 1000
    bad = tmp_path / "bad.json"
    cmd[3] = "/v1/worlds/probe/chunks/0/99/0/mesh"  # cy out of range: a 422 each time, still counted
    cmd[-1] = str(bad)
    subprocess.run(cmd, check=True, timeout=60)
    statuses = json.loads(bad.read_text())["statuses"]
    assert set(statuses) == {"422"} and statuses["422"] >= 15
