"""A latency probe: one client asking for one cached chunk at a steady rate, beside the load.

Locust's own response times include the waits of its gevent loop, which on a 2-core machine shares
the CPU with every simulated player it runs; the probe is a separate process with one keep-alive
connection, so its figures are the service's latency for a cached chunk as one more player sees it.
It asks at a fixed interval (open loop: a slow answer does not delay the next request's schedule,
so stalls are not hidden) and writes the latencies (ms) as JSON.

    python loadtest/probe.py http://127.0.0.1:8000 /v1/worlds/w/chunks/0/0/0/mesh --seconds 20 --out p.json
"""

from __future__ import annotations

import argparse
import http.client
import json
import time
from pathlib import Path
from urllib.parse import urlsplit


def probe(url: str, path: str, seconds: float, interval: float, encoding: str) -> dict[str, object]:
    parts = urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname or "127.0.0.1", parts.port or 80, timeout=30)
    headers = {"Accept-Encoding": encoding}
    latencies: list[float] = []
    statuses: dict[str, int] = {}
    start = time.perf_counter()
    due = start
    while True:
        now = time.perf_counter()
        if now - start >= seconds:
            break
        if due > now:
            time.sleep(due - now)
        t0 = time.perf_counter()
        try:
            conn.request("GET", path, headers=headers)
            r = conn.getresponse()
            r.read()
            status = str(r.status)
        except (OSError, http.client.HTTPException) as exc:
            status = type(exc).__name__
            conn.close()
        # From the scheduled time, not the send: a request that had to wait for the last one counts its wait.
        latencies.append((time.perf_counter() - min(due, t0)) * 1000)
        statuses[status] = statuses.get(status, 0) + 1
        due += interval
    conn.close()
    return {"path": path, "interval_s": interval, "latencies_ms": latencies, "statuses": statuses}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("url")
    ap.add_argument("path")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--interval", type=float, default=0.05, help="seconds between requests (open loop)")
    ap.add_argument("--encoding", default="zstd", help="Accept-Encoding")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    a.out.write_text(json.dumps(probe(a.url, a.path, a.seconds, a.interval, a.encoding)))


if __name__ == "__main__":
    main()
