"""Cached chunk hits of this checkout against another commit, side by side (issue 14's budget).

One uvicorn process each (``worldgen serve``, 1 pool worker: hits never reach it), the same ~50 KB
compact surface mesh cached in both, then ``wrk -t2 -c32`` rounds against each server in turn
(A, B, B, A, ...) so that load from other users of the machine falls on both alike. Reports the
median req/s and p99 per server and content coding.

    .venv/bin/python benchmarks/bench_hits.py                      # this tree vs HEAD
    .venv/bin/python benchmarks/bench_hits.py --before dc49c0b --rounds 6 --seconds 5
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_server import wrk  # noqa: E402

from loadtest.harness import start_server  # noqa: E402

WRK = shutil.which("wrk")
TARGET = 8000  # req/s, zstd (issue 14)


def checkout(ref: str, into: Path) -> Path:
    """A plain copy of commit ``ref``'s tree (``git archive``), to run its server from."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def pick_mesh(url: str, want: int = 50_000) -> tuple[str, int]:
    """A compact surface mesh whose identity body is closest to ``want`` bytes."""
    best: tuple[int, str, int] | None = None
    with httpx.Client(base_url=url, timeout=60) as c:
        for x in range(-8, 8, 2):
            for z in range(-8, 8, 3):
                path = f"/v1/worlds/hits/chunks/{x}/0/{z}/mesh"
                size = len(c.get(path, headers={"accept-encoding": "identity"}).content)
                if best is None or abs(size - want) < best[0]:
                    best = (abs(size - want), path, size)
    assert best is not None
    return best[1], best[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="HEAD", help="the commit to compare with (default HEAD)")
    ap.add_argument("--rounds", type=int, default=6, help="wrk rounds per server and coding")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--connections", type=int, default=32)
    a = ap.parse_args()
    if WRK is None:
        print("wrk is missing (scripts/install-system-deps installs it)", file=sys.stderr)
        return 1
    settings = {"workers": 1}
    with tempfile.TemporaryDirectory() as tmp:
        roots = {"before": checkout(a.before, Path(tmp)), "after": ROOT}
        servers = {name: start_server(settings, root=root) for name, root in roots.items()}
        try:
            path, size = pick_mesh(servers["after"].url)
            for srv in servers.values():
                with httpx.Client(base_url=srv.url, timeout=60) as c:
                    for enc in ("identity", "zstd"):
                        c.get(path, headers={"accept-encoding": enc})  # build and cache each variant
            print(f"mesh {path}: {size} bytes identity; wrk -t2 -c{a.connections}, {a.seconds:g} s rounds")
            results: dict[tuple[str, str], list[dict[str, Any]]] = {}
            order = list(servers)
            for r in range(a.rounds):
                for name in order if r % 2 == 0 else order[::-1]:
                    for enc in ("zstd", "identity"):
                        headers = ("Accept-Encoding: zstd",) if enc == "zstd" else ()
                        fig = wrk(
                            servers[name].url + path, duration=a.seconds, connections=a.connections,
                            headers=headers, threads=2,
                        )
                        results.setdefault((name, enc), []).append(fig)
                        print(f"  round {r + 1} {name:6} {enc:8} {fig['req_per_s']:8.0f} req/s  p99 {fig['p99']}",
                              flush=True)
        finally:
            for srv in servers.values():
                srv.stop()
    print()
    print("| server | coding | median req/s | range | p99 (median round) |")
    print("|---|---|---|---|---|")
    for (name, enc), figs in sorted(results.items()):
        rates = sorted(f["req_per_s"] for f in figs)
        mid = sorted(figs, key=lambda f: f["req_per_s"])[len(figs) // 2]
        print(f"| {name} | {enc} | {statistics.median(rates):,.0f} | {rates[0]:,.0f}-{rates[-1]:,.0f} | {mid['p99']} |")
    after = statistics.median(f["req_per_s"] for f in results[("after", "zstd")])
    verdict = "met" if after >= TARGET else "NOT met"
    print(f"\nafter, zstd: {after:,.0f} req/s against a budget of {TARGET:,}: {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
