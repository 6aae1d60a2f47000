"""What the deployment's nginx (docker/nginx.conf) costs per request, in front of one real server on
loopback; ``--conf`` compares configurations (the nginx.conf of before upstream keepalive, say) in
interleaved rounds of one run.

Each round starts, for each configuration, fresh nginx instances (empty proxy caches) in front of
the real server (``python -m server.cli serve``, uvloop + httptools, ``--workers`` pool processes),
with the per-address limits lifted (one client address sends everything here) and nginx's
client-side ``keepalive_requests`` raised (the load client never reconnects); all else is the
configuration as shipped, including ``worker_processes auto`` and ``reuseport``. Three phases,
every request with ``Accept-Encoding: zstd``, by the C client ``coldget`` (benchmarks/cclient.py):

1. cold: distinct surface chunks, a closed loop for ``--cold-seconds`` on ``--connections``: nginx
   misses, and the server builds every chunk. This server keeps no cache (WORLDGEN_CACHE_BYTES=0),
   so every round and configuration asks for the same chunks and the server builds them all again:
   the same work behind each configuration;
2. miss: ``--warm-chunks`` distinct chunks a second server already holds (fetched from it directly
   just before), each once through nginx: nginx misses the server answers from memory, so nginx's own
   cost of a miss (and of its upstream connections) is most of the work;
3. hit: the same chunks again, a closed loop for ``--hit-seconds`` on ``--hit-connections``:
   proxy-cache hits.

The chunks are fixed (world seed ``bench-nginx``, columns of surface chunks: x 0.. for the cold
phase, x 1000.. for the others), so runs are comparable. Per phase: requests/s; the CPU per request
of nginx's workers (every child of its master, from /proc) and of the server's main process; and the
TCP connections nginx opened to the server per request. Connections are counted by the kernel: the
run re-executes itself in a private network namespace (``unshare -n``, root), where TcpPassiveOpens
(/proc/net/snmp) counts every connection accepted, by nginx and by the server, and nginx's
stub_status (on a port of its own, added here) counts nginx's; the difference is the server's.
Without root (or with ``--no-netns``) the count is the whole machine's and is reported as such.
Requests still in flight when a timed phase ends are not counted as requests, but their CPU and
connections are: a bias of at most ``connections / requests``.

Run: ``NUMBA_CACHE_DIR=$(scripts/numba-cache-dir) .venv/bin/python benchmarks/bench_nginx.py
--conf before=/tmp/nginx-before.conf --conf after=docker/nginx.conf`` (``git show
ba0c9d6:docker/nginx.conf > /tmp/nginx-before.conf``: the configuration before upstream keepalive);
``--json FILE`` writes the figures, ``--quick`` is a short smoke run.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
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
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import cclient  # noqa: E402
from bench_server import free_port, start_server  # noqa: E402

from loadtest.proxy import NGINX_CONF, RunningNginx, start_nginx  # noqa: E402

NETNS_ENV = "BENCH_NGINX_IN_NETNS"
HEADERS = ("Accept-Encoding: zstd",)
MESH = "/v1/worlds/{}/chunks/{}/0/{}/mesh"
TICK = os.sysconf("SC_CLK_TCK")
# Lifted for one client address, and the load client never reconnects (nginx closes a client
# connection after keepalive_requests, 1000 by default): the same for every configuration.
OVERRIDES = {"limit_req_zone $wg_client zone=perclient:10m": "rate=1000000r/s",
             "limit_conn perclientconn": "60000"}


def surface_paths(seed: str, n: int, x0: int = 0) -> list[str]:
    """Distinct chunks at cy=0 (the surface layer): columns of 100 (z -50..49) from x0 on."""
    out: list[str] = []
    x = x0
    while len(out) < n:
        out.extend(MESH.format(seed, x, z) for z in range(-50, 50))
        x += 1
    return out[:n]


def proc_cpu(pid: int) -> float:
    """CPU seconds (user + system) of one process, not its children, from /proc."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICK


def children(pid: int) -> list[int]:
    try:
        return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def passive_opens() -> int:
    lines = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines() if line.startswith("Tcp:")]
    return int(lines[1][lines[0].index("PassiveOpens")])


def nginx_accepts(status_url: str) -> int:
    text = httpx.get(status_url, timeout=10).text  # "server accepts handled requests\n A H R"
    return int(text.splitlines()[2].split()[0])


class Measured:
    """One phase's counters: nginx's workers' and the server's CPU, connections accepted."""

    def __init__(self, nginx: RunningNginx, server_pid: int, status_url: str) -> None:
        self.nginx, self.server_pid, self.status_url = nginx, server_pid, status_url
        self.workers = children(nginx.process.pid)

    def snapshot(self) -> tuple[float, float, int, int]:
        accepts = nginx_accepts(self.status_url)  # before PassiveOpens: its own connection is in both
        return (sum(proc_cpu(p) for p in self.workers), proc_cpu(self.server_pid), passive_opens(), accepts)

    def run(self, exe: str, url: str, paths: list[str], **kw: Any) -> dict[str, Any]:
        s0 = self.snapshot()
        r = cclient.run(exe, url, paths, headers=HEADERS, **kw)
        time.sleep(0.3)  # requests still in flight at a timed phase's end finish here
        s1 = self.snapshot()
        n = max(r["requests"], 1)
        upstream = (s1[2] - s0[2]) - (s1[3] - s0[3])
        return {
            "requests": r["requests"],
            "non_2xx": r["non_2xx"],
            "req_per_s": r["req_per_s"],
            "mean_body_bytes": r["bytes"] / n,
            "nginx_cpu_us_per_req": 1e6 * (s1[0] - s0[0]) / n,
            "server_cpu_us_per_req": 1e6 * (s1[1] - s0[1]) / n,
            "client_cpu_us_per_req": 1e6 * r["cpu_s"] / n,
            "upstream_connections_per_req": upstream / n,
            "upstream_connections": upstream,
        }


Server = tuple[subprocess.Popen[bytes], str]


def one_round(
    label: str, conf: Path, exe: str, cold_server: Server, warm_server: Server, cold: list[str],
    warm: list[str], a: argparse.Namespace,
) -> dict[str, Any]:
    out: dict[str, Any] = {}

    def through_nginx(server: Server, tmp: str) -> tuple[RunningNginx, Measured]:
        status_port = free_port()
        extra = (f"keepalive_requests 100000000;\n"
                 f"server {{ listen 127.0.0.1:{status_port}; location / {{ stub_status; }} }}")
        nginx = start_nginx(server[1].removeprefix("http://"), Path(tmp), OVERRIDES, conf=conf, http_extra=extra)
        return nginx, Measured(nginx, server[0].pid, f"http://127.0.0.1:{status_port}/")

    with tempfile.TemporaryDirectory(prefix="bench-nginx-") as tmp:
        nginx, m = through_nginx(cold_server, tmp)
        try:
            out["cold"] = m.run(exe, nginx.url, cold, seconds=a.cold_seconds, connections=a.connections)
        finally:
            nginx.stop()
    with tempfile.TemporaryDirectory(prefix="bench-nginx-") as tmp:
        nginx, m = through_nginx(warm_server, tmp)
        try:
            cclient.run(exe, warm_server[1], warm, headers=HEADERS, connections=a.connections)  # all held
            out["miss"] = m.run(exe, nginx.url, warm, connections=a.connections)
            hits = warm * (a.hit_paths // len(warm) + 1)
            out["hit"] = m.run(exe, nginx.url, hits, seconds=a.hit_seconds, connections=a.hit_connections)
        finally:
            nginx.stop()
    line = "; ".join(
        f"{k} {v['req_per_s']:.0f} req/s, nginx {v['nginx_cpu_us_per_req']:.0f} us/req, server "
        f"{v['server_cpu_us_per_req']:.0f} us/req, {v['upstream_connections_per_req']:.3f} conn/req"
        + (f", {v['non_2xx']} non-2xx" if v["non_2xx"] else "")
        for k, v in out.items()
    )
    print(f"  {label}: {line}", flush=True)
    return out


def summary(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for phase in ("cold", "miss", "hit"):
        out[phase] = {k: statistics.median(r[phase][k] for r in rounds)
                      for k in rounds[0][phase] if isinstance(rounds[0][phase][k], (int, float))}
    return out


def in_netns(argv: list[str]) -> int | None:
    """Re-run this benchmark in a private network namespace (loopback only); None if that cannot be."""
    unshare = shutil.which("unshare")
    if os.geteuid() != 0 or unshare is None or os.environ.get(NETNS_ENV):
        return None
    script = 'ip link set lo up && exec "$@"'
    cmd = [unshare, "-n", "sh", "-c", script, "sh", sys.executable, *argv]
    return subprocess.run(cmd, env={**os.environ, NETNS_ENV: "1"}).returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--conf", action="append", default=[], metavar="[LABEL=]PATH",
                    help="an nginx.conf to measure (repeat to compare; default docker/nginx.conf)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2, help="the server's pool processes")
    ap.add_argument("--connections", type=int, default=8, help="client connections (cold and miss)")
    ap.add_argument("--cold-seconds", type=float, default=3.0)
    ap.add_argument("--cold-paths", type=int, default=20000)
    ap.add_argument("--warm-chunks", type=int, default=3000)
    ap.add_argument("--hit-seconds", type=float, default=3.0)
    ap.add_argument("--hit-connections", type=int, default=32)
    ap.add_argument("--hit-paths", type=int, default=300000)
    ap.add_argument("--no-netns", action="store_true", help="stay in this network namespace")
    ap.add_argument("--quick", action="store_true", help="a short smoke run")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if not a.no_netns:
        rc = in_netns(sys.argv)
        if rc is not None:
            sys.exit(rc)
    if a.quick:
        a.rounds, a.cold_seconds, a.hit_seconds, a.warm_chunks = 1, 1.0, 1.0, 600
    confs: list[tuple[str, Path]] = []
    for spec in a.conf or [str(NGINX_CONF)]:
        label, sep, path = spec.partition("=")
        p = Path(path if sep else spec).resolve()
        confs.append((label if sep else p.stem, p))

    netns = bool(os.environ.get(NETNS_ENV))
    fig: dict[str, Any] = {
        "cpus": os.cpu_count(),
        "server_workers": a.workers,
        "nginx": subprocess.run(["nginx", "-v"], capture_output=True, text=True).stderr.strip(),
        "connections_counted": "in a private network namespace: exact" if netns
        else "in the host's network namespace: every connection accepted on the machine meanwhile",
        "load_average_start": Path("/proc/loadavg").read_text().split()[:3],
        "confs": {label: str(p) for label, p in confs},
    }
    print(f"connections counted {fig['connections_counted']}; load {fig['load_average_start']}", flush=True)
    with tempfile.TemporaryDirectory() as tools:
        exe = cclient.build(Path(tools))
        cold_server = start_server(a.workers, 0)
        warm_server = start_server(a.workers, 3 * 1024**3)
        try:
            cold = surface_paths("bench-nginx", a.cold_paths)
            warm = surface_paths("bench-nginx", a.warm_chunks, x0=1000)
            cclient.run(exe, warm_server[1], warm, headers=HEADERS, connections=a.connections)  # built once
            rounds: dict[str, list[dict[str, Any]]] = {label: [] for label, _ in confs}
            for i in range(a.rounds):
                print(f"round {i + 1} (load {Path('/proc/loadavg').read_text().split()[0]})", flush=True)
                order = confs if i % 2 == 0 else confs[::-1]  # neither always goes first
                for label, p in order:
                    rounds[label].append(one_round(label, p, exe, cold_server, warm_server, cold, warm, a))
        finally:
            for proc, _ in (cold_server, warm_server):
                proc.terminate()
                proc.wait(30)
    fig["rounds"] = rounds
    fig["median"] = {label: summary(r) for label, r in rounds.items()}
    print("\nmedians over rounds:")
    for label, phases in fig["median"].items():
        for phase, v in phases.items():
            print(f"  {label:>8} {phase:>4}: {v['req_per_s']:8.0f} req/s  "
                  f"nginx {v['nginx_cpu_us_per_req']:6.0f} us/req  server {v['server_cpu_us_per_req']:6.0f} us/req  "
                  f"{v['upstream_connections_per_req']:.3f} conn/req  body {v['mean_body_bytes'] / 1024:.1f} KiB")
    if len(confs) == 2:
        (la, _), (lb, _) = confs
        ratios = {}
        for phase in ("cold", "miss", "hit"):
            ra = [x[phase] for x in rounds[la]]
            rb = [x[phase] for x in rounds[lb]]
            ratios[phase] = {  # not of figures under 1 (a server's CPU per proxy-cache hit: ~0)
                k: statistics.median(y[k] / x[k] for x, y in pairs) if all(x[k] >= 1 for x, _ in pairs) else None
                for pairs in [list(zip(ra, rb, strict=True))]
                for k in ("req_per_s", "nginx_cpu_us_per_req", "server_cpu_us_per_req")
            }
        fig["ratio"] = {"of": f"{lb} / {la}", **ratios}
        print(f"\nper-round ratios {lb} / {la} (median):")
        for phase, v in ratios.items():
            print(f"  {phase:>4}: " + ", ".join(f"{k} x{x:.2f}" for k, x in v.items() if x is not None))
    if a.json:
        a.json.write_text(json.dumps(fig, indent=1) + "\n")


if __name__ == "__main__":
    main()
