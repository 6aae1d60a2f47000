"""Load benchmark: simulated players (loadtest/locustfile.py) at fixed player counts, overload, fairness.

Starts the real server (``python -m server.cli serve``: uvicorn + uvloop + httptools, the real pool,
on 127.0.0.1, its own process), then

1. players: for each count in ``--players`` (default 10, 50, 100, 200), ``--repeats`` runs of headless
   locust for ``--seconds`` each (fresh worlds per run, so every run starts from the same cache
   state): requests/s, chunks/s, time-to-chunk p50/p95/p99 (every chunk, and the cached chunks of
   the warmed spawn areas), error and 503 rates, peak RSS of the server and its pool workers, the
   load average. Medians over the repeats are reported.
   Beside every run a probe (loadtest/probe.py, its own process) GETs one cached chunk every 50 ms:
   the latency of a cached chunk as one more player sees it, free of locust's own scheduling waits.
2. the player count at which the cached-chunk p99 passes 100 ms (linear interpolation between the
   measured counts; one extra run at the interpolated count of the probe's p99 checks it), for the
   probe, for the players' own cached GETs, and for streamed cached frames.
3. overload: the sustainable cold rate (closed loop, distinct chunks), then 4x that rate open loop:
   503 latency and Retry-After, served chunks/s against the peak, /healthz p99, RSS against the
   cache budget.
4. fairness: a greedy client (4 HTTP streams + 4 WebSockets of the largest region) beside the
   players at ``--fair-players``: the players' figures with and without it.
5. after each phase: open streams, queue depth and jobs in flight back to 0; builds cancelled.

Writes ``--json`` (default benchmarks/load-results.json), ``--md`` (benchmarks/load-results.md) and
``--png`` (benchmarks/load.png). The load generator runs on the same machine (2 cores here): its own
CPU use is part of every figure.

Run: ``NUMBA_CACHE_DIR=$(scripts/numba-cache-dir) .venv/bin/python benchmarks/bench_load.py``
(``--quick``: 10 and 50 players, 8 s, one repeat, for a smoke run).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from loadtest.harness import (  # noqa: E402
    ServerProcess,
    closed_loop,
    distinct_paths,
    drained,
    metric,
    open_loop,
    pct,
    start_server,
)

LOCUST = str(Path(sys.executable).with_name("locust"))
LOCUSTFILE = str(ROOT / "loadtest" / "locustfile.py")
PROBE = ROOT / "loadtest" / "probe.py"
MiB = 2**20


def loadavg() -> float:
    return round(os.getloadavg()[0], 2)


def run_players(
    srv: ServerProcess, players: int, seconds: float, run_id: str, extra_env: dict[str, str] | None = None
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "summary.json"
        env = {
            **os.environ,
            "LOADTEST_SUMMARY": str(summary),
            "LOADTEST_RUN_ID": run_id,
            **(extra_env or {}),
        }
        cmd = [
            LOCUST,
            "-f",
            LOCUSTFILE,
            "--headless",
            "-u",
            str(players),
            "-r",
            str(max(1, players // 2)),
            "-t",
            f"{seconds:g}s",
            "--host",
            srv.url,
            "--csv",
            str(Path(tmp) / "run"),
            "--only-summary",
            "--loglevel",
            "WARNING",
            "--stop-timeout",
            "5",
        ]
        # Warm the shared worlds first (locust's run time would otherwise include the warm-up).
        subprocess.run([sys.executable, LOCUSTFILE, "--warm", srv.url], env=env, check=True, timeout=300)
        env["LOADTEST_WARM"] = "0"
        load_before = loadavg()
        text = srv.metrics()
        hits0 = metric(text, "worldgen_cache_hits_total", 'kind="mesh"')
        miss0 = metric(text, "worldgen_cache_misses_total", 'kind="mesh"')
        srv.peak_rss = 0
        probe_out = Path(tmp) / "probe.json"
        probe_cmd = [sys.executable, str(PROBE), srv.url, f"/v1/worlds/{run_id}shared-0/chunks/1/0/1/mesh",
                     "--seconds", f"{seconds:g}", "--out", str(probe_out)]  # fmt: skip
        with srv.sampling():
            prober = subprocess.Popen(probe_cmd, env=env)
            try:
                proc = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True, timeout=seconds + 180)
            finally:
                prober.wait(timeout=seconds + 60)
        if not summary.exists():
            raise RuntimeError(f"locust wrote no summary (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
        out: dict[str, Any] = json.loads(summary.read_text())
        probed = json.loads(probe_out.read_text())
        lat = sorted(probed["latencies_ms"])
        out["probe_cached_ms"] = {f"p{q}": pct(lat, q / 100) for q in (50, 95, 99)}
        out["probe_statuses"] = probed["statuses"]
        if out["chunks"] == 0:
            print(f"warning: no chunks in a run of {players} players:\n{proc.stderr[-2000:]}", file=sys.stderr)
    text = srv.metrics()
    hits = metric(text, "worldgen_cache_hits_total", 'kind="mesh"') - hits0
    misses = metric(text, "worldgen_cache_misses_total", 'kind="mesh"') - miss0
    out["server_hit_ratio"] = hits / (hits + misses) if hits + misses else None
    out.update(players=players, peak_rss_mib=srv.peak_rss / MiB, loadavg_before=load_before, loadavg_after=loadavg())
    return out


def median_of(runs: list[dict[str, Any]]) -> dict[str, Any]:
    def med(get: Any) -> float | None:
        values = [v for v in (get(r) for r in runs) if v is not None]
        return statistics.median(values) if values else None

    return {
        "players": runs[0]["players"],
        "runs": len(runs),
        "requests_per_s": med(lambda r: r["requests_per_s"]),
        "chunks_per_s": med(lambda r: r["chunks_per_s"]),
        "chunk_mib_per_s": med(lambda r: r["chunk_mib_per_s"]),
        "ttc_p50_ms": med(lambda r: r["ttc_ms"]["p50"]),
        "ttc_p95_ms": med(lambda r: r["ttc_ms"]["p95"]),
        "ttc_p99_ms": med(lambda r: r["ttc_ms"]["p99"]),
        "cached_p50_ms": med(lambda r: r["ttc_cached_ms"]["p50"]),
        "cached_p95_ms": med(lambda r: r["ttc_cached_ms"]["p95"]),
        "cached_p99_ms": med(lambda r: r["ttc_cached_ms"]["p99"]),
        "revisit_p99_ms": med(lambda r: r["revisit_ms"]["p99"]),
        "get_cached_p50_ms": med(lambda r: r.get("get_cached_ms", {}).get("p50")),
        "get_cached_p99_ms": med(lambda r: r.get("get_cached_ms", {}).get("p99")),
        "probe_p50_ms": med(lambda r: r["probe_cached_ms"]["p50"]),
        "probe_p95_ms": med(lambda r: r["probe_cached_ms"]["p95"]),
        "probe_p99_ms": med(lambda r: r["probe_cached_ms"]["p99"]),
        "error_rate": med(lambda r: r["error_rate"]),
        "rate_503": med(lambda r: r["rate_503"]),
        "errors": sum(sum(r["errors"].values()) for r in runs),
        "error_kinds": sorted({k for r in runs for k in r["errors"]})[:5],
        "peak_rss_mib": max(r["peak_rss_mib"] for r in runs),
        "server_hit_ratio": med(lambda r: r["server_hit_ratio"]),
        "loadavg": [r["loadavg_before"] for r in runs],
    }


def crossing(rows: list[dict[str, Any]], key: str, limit: float) -> float | None:
    """The player count where ``key`` passes ``limit`` (linear between the measured counts)."""
    prev = None
    for row in rows:
        v = row[key]
        if v is None:
            continue
        if v > limit:
            if prev is None:
                return float(row["players"])
            (p0, v0) = prev
            return p0 + (limit - v0) * (row["players"] - p0) / (v - v0)
        prev = (row["players"], v)
    return None


def overload(srv: ServerProcess, seconds: float, factor: float, workers: int) -> dict[str, Any]:
    slots = 2 * workers
    peak = asyncio.run(closed_loop(srv.port, distinct_paths(20000, "peak"), min(6.0, seconds), 2 * slots))
    rate = factor * peak.ok_rate
    srv.peak_rss = 0
    with srv.sampling(0.1):
        res = asyncio.run(open_loop(srv.port, distinct_paths(int(rate * seconds) + 10, "over"), seconds, rate))
    out = {
        "peak_chunks_per_s": peak.ok_rate,
        "peak_other": peak.other,
        "factor": factor,
        **res.as_dict(),
        "served_ratio": res.ok_rate / peak.ok_rate if peak.ok_rate else None,
        "peak_rss_mib": srv.peak_rss / MiB,
        "loadavg": loadavg(),
    }
    return out


class Greedy(threading.Thread):
    """4 HTTP streams and 4 WebSockets of the largest region, from one address, until stopped."""

    def __init__(self, url: str, radius: int) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.radius = radius
        self.stop = threading.Event()
        self.frames = 0

    def run(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        import httpx
        import websockets

        async def stream(i: int) -> None:
            transport = httpx.AsyncHTTPTransport(local_address="127.0.0.250")
            async with httpx.AsyncClient(base_url=self.url, timeout=60, transport=transport) as c:
                k = 0
                while not self.stop.is_set():
                    k += 1
                    params = {"cx": 0, "cy": 0, "cz": 0, "radius": self.radius, "vradius": 4}
                    async with c.stream(
                        "GET", f"/v1/worlds/greedy-{i}-{k}-{time.time_ns()}/stream", params=params
                    ) as r:
                        async for _ in r.aiter_raw():
                            if self.stop.is_set():
                                break

        async def socket_(i: int) -> None:
            ws_url = self.url.replace("http://", "ws://") + f"/v1/worlds/greedy-ws-{i}-{time.time_ns()}/ws"
            async with websockets.connect(ws_url, max_size=None, compression=None) as ws:
                await ws.send(
                    json.dumps(
                        {
                            "type": "position",
                            "cx": 0,
                            "cy": 0,
                            "cz": 0,
                            "radius": self.radius,
                            "vradius": 4,
                            "window": 64,
                        }
                    )
                )
                while not self.stop.is_set():
                    try:
                        msg = await asyncio.wait_for(ws.recv(), 0.5)
                    except TimeoutError:
                        continue
                    if isinstance(msg, bytes):
                        self.frames += 1
                        await ws.send('{"type":"ack","n":1}')

        tasks = [asyncio.ensure_future(stream(i)) for i in range(4)]
        tasks += [asyncio.ensure_future(socket_(i)) for i in range(4)]
        while not self.stop.is_set():
            await asyncio.sleep(0.2)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    players = [r["players"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 5.4))
    for key, label, style in (
        ("ttc_p50_ms", "every chunk p50", "C0--"),
        ("ttc_p95_ms", "every chunk p95", "C0-."),
        ("ttc_p99_ms", "every chunk p99", "C0-"),
        ("cached_p99_ms", "streamed cached chunk p99 (from region request)", "C1-"),
        ("get_cached_p99_ms", "cached GET p99 (locust)", "C4-"),
        ("probe_p50_ms", "cached GET p50 (probe)", "C3--"),
        ("probe_p99_ms", "cached GET p99 (probe)", "C3-"),
    ):
        ax1.plot(players, [r[key] for r in rows], style, marker="o", label=label)
    ax1.axhline(100, color="grey", lw=0.8, ls=":")
    ax1.axhline(50, color="grey", lw=0.8, ls="--")
    ax1.set_yscale("log")
    ax1.set_xlabel("simulated players")
    ax1.set_ylabel("time to chunk (ms, log)")
    ax1.set_title("latency")
    ax1.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    ax2.plot(players, [r["chunks_per_s"] for r in rows], "C2-", marker="o", label="chunks/s served")
    ax2.plot(players, [r["requests_per_s"] for r in rows], "C3-", marker="s", label="HTTP requests/s")
    ax2.set_xlabel("simulated players")
    ax2.set_ylabel("per second")
    ax2.set_title("throughput")
    ax2.legend(fontsize=8)
    fig.suptitle("voxel-worldgen under simulated players (2 cores, load generator on the same machine)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f}" if v >= 10 else f"{v:.1f}"


def markdown(fig: dict[str, Any]) -> str:
    lines = [
        "# Load benchmark results",
        "",
        f"`benchmarks/bench_load.py` {fig['args']}; {fig['workers']} pool workers, {fig['cpus']} cores, "
        f"load generator (locust) on the same machine. Medians over {fig['repeats']} runs of {fig['seconds']:g} s.",
        "",
        "| players | requests/s | chunks/s | MiB/s | time-to-chunk p50 / p95 / p99 (ms) "
        "| cached chunk GET, probe p50 / p99 (ms) | cached GET in locust p50 / p99 (ms) "
        "| streamed cached chunks p50 / p99 (ms) | 304 p99 (ms) | server hit ratio | errors | 503 rate "
        "| peak RSS (MiB) | load avg |",
        "|---:|---:|---:|---:|---|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in fig["players"]:
        lines.append(
            f"| {r['players']} | {r['requests_per_s']:.0f} | {r['chunks_per_s']:.0f} | {r['chunk_mib_per_s']:.1f} "
            f"| {_ms(r['ttc_p50_ms'])} / {_ms(r['ttc_p95_ms'])} / {_ms(r['ttc_p99_ms'])} "
            f"| **{_ms(r['probe_p50_ms'])} / {_ms(r['probe_p99_ms'])}** "
            f"| {_ms(r['get_cached_p50_ms'])} / {_ms(r['get_cached_p99_ms'])} "
            f"| {_ms(r['cached_p50_ms'])} / {_ms(r['cached_p99_ms'])} | {_ms(r['revisit_p99_ms'])} "
            f"| {r['server_hit_ratio'] or 0:.0%} "
            f"| {r['errors']} ({r['error_rate']:.2%}) | {r['rate_503']:.1%} | {r['peak_rss_mib']:.0f} "
            f"| {', '.join(f'{x:.1f}' for x in r['loadavg'])} |"
        )
    lines += [
        "",
        "Cached chunk GET (probe): one more client (loadtest/probe.py, its own process, one keep-alive "
        "connection) asking for a chunk of the warmed area every 50 ms, open loop, beside the players. "
        "Cached GET in locust: the players' own single GETs of warmed chunks, which include the waits of "
        "locust's gevent loop. Streamed cached chunks: frames of warmed chunks counted from the request "
        "(or move) that asked for their whole region.",
        "",
    ]
    for key, label in (
        ("probe_p99_ms", "Cached chunk GET p99 (probe)"),
        ("get_cached_p99_ms", "Cached GET p99 as locust sees it"),
        ("cached_p99_ms", "Streamed cached chunk p99"),
    ):
        c = fig.get("crossings", {}).get(key)
        lines.append(
            f"- {label} passes 100 ms at about **{c:.0f} players**."
            if c is not None
            else f"- {label} stayed under 100 ms at every count measured."
        )
    k = fig.get("crossing_check")
    if k:
        lines.append(
            f"- Check run at {k['players']} players: probe p99 {_ms(k['probe_cached_ms']['p99'])} ms, "
            f"cached GET in locust p99 {_ms(k['get_cached_ms']['p99'])} ms."
        )
    o = fig.get("overload")
    if o:
        lines += [
            "",
            f"## Overload: {o['factor']:g}x the sustainable rate for {o['seconds']:.0f} s",
            "",
            f"Sustainable (closed loop, distinct cold chunks): {o['peak_chunks_per_s']:.0f} chunks/s. Offered "
            f"{o['offered_per_s']:.0f} req/s ({o['skipped']} sends skipped: no connection left): "
            f"served {o['served_per_s']:.0f} chunks/s (**{o['served_ratio']:.0%}** "
            f"of the peak), {o['shed_503']} answered 503 (p50 {_ms(o['shed_p50_ms'])} ms, p99 "
            f"{_ms(o['shed_p99_ms'])} ms, Retry-After >= {o['retry_after_min']}), "
            f"other answers {o['other'] or 'none'}; "
            f"served p99 {_ms(o['served_p99_ms'])} ms; /healthz p50 {_ms(o['healthz_p50_ms'])} ms, "
            f"p99 **{_ms(o['healthz_p99_ms'])} ms** ({o['healthz_probes']} probes); peak RSS "
            f"{o['peak_rss_mib']:.0f} MiB (server + workers; cache budget {fig['cache_mib']:.0f} MiB, "
            f"cache held {o['after']['cache_bytes'] / MiB:.0f} MiB). Load average {o['loadavg']}.",
        ]
    f = fig.get("fairness")
    if f:
        a, b = f["alone"], f["with_greedy"]
        lines += [
            "",
            f"## Fairness: {f['players']} players beside a greedy client (4 streams + 4 WebSockets, radius "
            f"{f['radius']}, one address)",
            "",
            "| | chunks/s | time-to-chunk p99 (ms) | cached p99 (ms) | errors |",
            "|---|---:|---:|---:|---:|",
            f"| players alone | {a['chunks_per_s']:.0f} | {_ms(a['ttc_ms']['p99'])} | {_ms(a['ttc_cached_ms']['p99'])} "
            f"| {sum(a['errors'].values())} |",
            f"| with the greedy client | {b['chunks_per_s']:.0f} | {_ms(b['ttc_ms']['p99'])} "
            f"| {_ms(b['ttc_cached_ms']['p99'])} | {sum(b['errors'].values())} |",
            "",
            f"The greedy client received {f['greedy_frames']} WebSocket frames meanwhile.",
        ]
    lines += ["", "State after each phase (queue, jobs in flight, open streams; builds cancelled so far):", ""]
    for name, st in fig["after"].items():
        lines.append(
            f"- {name}: drained={bool(st['drained'])}, queue {st['queue_depth']:.0f}, in flight "
            f"{st['jobs_in_flight']:.0f}, WS open {st['ws_open']:.0f}, "
            f"HTTP streams open {st['http_streams_open']:.0f}, "
            f"cancelled builds WS {st['ws_builds_cancelled']:.0f} / HTTP {st['http_builds_cancelled']:.0f}"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--players", default="10,50,100,200")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument(
        "--cache-mib", type=float, default=1024, help="cache budget (large enough that the warmed areas stay cached)"
    )
    ap.add_argument("--overload-seconds", type=float, default=8.0)
    ap.add_argument("--factor", type=float, default=4.0)
    ap.add_argument("--fair-players", type=int, default=50)
    ap.add_argument("--no-check", action="store_true", help="skip the run at the interpolated crossing")
    ap.add_argument("--no-fairness", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "load-results.json")
    ap.add_argument("--md", type=Path, default=ROOT / "benchmarks" / "load-results.md")
    ap.add_argument("--png", type=Path, default=ROOT / "benchmarks" / "load.png")
    a = ap.parse_args()
    if a.quick:
        a.players, a.seconds, a.repeats, a.overload_seconds, a.fair_players = "10,50", 8.0, 1, 4.0, 10
    counts = [int(x) for x in a.players.split(",") if x]  # --players "": only overload (and fairness)
    t_start = time.monotonic()
    fig: dict[str, Any] = {
        "args": " ".join(sys.argv[1:]) or "(defaults)",
        "workers": a.workers,
        "cpus": os.cpu_count(),
        "seconds": a.seconds,
        "repeats": a.repeats,
        "cache_mib": a.cache_mib,
        "after": {},
    }
    srv = start_server({"workers": a.workers, "cache_bytes": int(a.cache_mib * MiB)})
    try:
        fig["idle_rss_mib"] = srv.rss() / MiB
        runs: dict[int, list[dict[str, Any]]] = {n: [] for n in counts}
        for rep in range(a.repeats):
            for n in counts:
                r = run_players(srv, n, a.seconds, f"r{rep}n{n}-")
                runs[n].append(r)
                print(
                    f"{n:4d} players: {r['requests_per_s']:6.0f} req/s {r['chunks_per_s']:6.0f} chunks/s "
                    f"ttc p99 {_ms(r['ttc_ms']['p99'])} ms, cached p99 {_ms(r['ttc_cached_ms']['p99'])} ms, "
                    f"cached GET p50/p99 {_ms(r['get_cached_ms']['p50'])}/{_ms(r['get_cached_ms']['p99'])} ms, "
                    f"probe p50/p99 {_ms(r['probe_cached_ms']['p50'])}/{_ms(r['probe_cached_ms']['p99'])} ms, "
                    f"errors {sum(r['errors'].values())}, 503 {r['overloaded_503']}, "
                    f"RSS {r['peak_rss_mib']:.0f} MiB, load {r['loadavg_before']}",
                    flush=True,
                )
                fig["after"][f"players {n} run {rep}"] = drained(srv)
        fig["runs"] = runs
        fig["players"] = [median_of(runs[n]) for n in counts]
        fig["crossings"] = {
            key: crossing(fig["players"], key, 100.0) for key in ("probe_p99_ms", "get_cached_p99_ms", "cached_p99_ms")
        }
        x = fig["crossings"]["probe_p99_ms"]
        if x is not None and not a.no_check and round(x) not in counts:
            check = run_players(srv, round(x), a.seconds, "check-")
            fig["crossing_check"] = check
            fig["after"]["crossing check"] = drained(srv)
            print(f"check at {round(x)} players: probe p99 {_ms(check['probe_cached_ms']['p99'])} ms", flush=True)
        fig["overload"] = overload(srv, a.overload_seconds, a.factor, a.workers)
        fig["overload"]["after"] = fig["after"]["overload"] = drained(srv)
        o = fig["overload"]
        print(
            f"overload {a.factor:g}x: peak {o['peak_chunks_per_s']:.0f}/s, served {o['served_per_s']:.0f}/s "
            f"({o['served_ratio']:.0%}), 503 p99 {_ms(o['shed_p99_ms'])} ms, healthz p99 {_ms(o['healthz_p99_ms'])} ms",
            flush=True,
        )
        if not a.no_fairness:
            alone = run_players(srv, a.fair_players, a.seconds, "fair-alone-")
            greedy = Greedy(srv.url, 8)
            greedy.start()
            time.sleep(1.0)
            try:
                with_greedy = run_players(srv, a.fair_players, a.seconds, "fair-greedy-")
            finally:
                greedy.stop.set()
                greedy.join(timeout=30)
            fig["fairness"] = {
                "players": a.fair_players,
                "radius": 8,
                "alone": alone,
                "with_greedy": with_greedy,
                "greedy_frames": greedy.frames,
            }
            fig["after"]["fairness"] = drained(srv)
            print(
                f"fairness: chunks/s {alone['chunks_per_s']:.0f} alone, {with_greedy['chunks_per_s']:.0f} with greedy; "
                f"cached p99 {_ms(alone['ttc_cached_ms']['p99'])} / {_ms(with_greedy['ttc_cached_ms']['p99'])} ms",
                flush=True,
            )
    finally:
        srv.stop()
    fig["wall_seconds"] = time.monotonic() - t_start
    a.json.write_text(json.dumps(fig, indent=1, default=str) + "\n")
    a.md.write_text(markdown(fig))
    if fig["players"]:
        plot(fig["players"], a.png)
    print(f"wrote {a.json}, {a.md}, {a.png} in {fig['wall_seconds']:.0f} s")


if __name__ == "__main__":
    main()
