"""Load-test machinery shared by benchmarks/bench_load.py and tests/test_load_behaviour.py.

* :func:`start_server` runs the real service (``python -m server.cli serve``: uvicorn with uvloop and
  httptools, the real process pool) as its own process on 127.0.0.1, so the load generator does not
  share its GIL; :class:`ServerProcess` samples the RSS of the server and its pool workers.
* :func:`closed_loop` and :func:`open_loop` drive single-chunk GETs over a minimal HTTP/1.1 client on
  asyncio streams (keep-alive connections; an order of magnitude cheaper per request than httpx,
  so one Python process can offer several times the server's build rate on the same 2 cores).
  ``open_loop`` sends at a fixed rate whatever the answers (the way overload happens), and probes
  ``/healthz`` alongside.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import psutil

ROOT = Path(__file__).resolve().parent.parent

__all__ = [
    "LoadResult",
    "ServerProcess",
    "closed_loop",
    "distinct_paths",
    "drained",
    "health_latencies",
    "metric",
    "open_loop",
    "pct",
    "start_server",
]


def pct(values: list[float], q: float) -> float:
    """The ``q`` quantile (0..1, nearest rank) of ``values``; NaN when empty."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q * len(ordered) + 0.5) - 1))]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class ServerProcess:
    proc: subprocess.Popen[bytes]
    url: str
    port: int
    peak_rss: int = 0
    """Largest sum of the RSS of the server and its pool workers seen by :meth:`sample_rss`."""
    _sampler: threading.Thread | None = field(default=None, repr=False)
    _sampling: bool = False

    def rss(self) -> int:
        """Resident bytes of the server process and all its children (the pool workers) now."""
        try:
            p = psutil.Process(self.proc.pid)
            procs = [p, *p.children(recursive=True)]
        except psutil.NoSuchProcess:
            return 0
        total = 0
        for q in procs:
            with contextlib.suppress(psutil.Error):
                total += q.memory_info().rss
        return total

    def main_rss(self) -> int:
        """Resident bytes of the server process alone (where the response cache lives)."""
        try:
            return int(psutil.Process(self.proc.pid).memory_info().rss)
        except psutil.NoSuchProcess:
            return 0

    def sample_rss(self) -> int:
        now = self.rss()
        self.peak_rss = max(self.peak_rss, now)
        return now

    @contextlib.contextmanager
    def sampling(self, interval: float = 0.25) -> Iterator[None]:
        """Sample RSS in a background thread while the block runs (updates :attr:`peak_rss`)."""
        self._sampling = True

        def loop() -> None:
            while self._sampling:
                self.sample_rss()
                time.sleep(interval)

        self._sampler = threading.Thread(target=loop, daemon=True)
        self._sampler.start()
        try:
            yield
        finally:
            self._sampling = False
            self._sampler.join(timeout=5)
            self.sample_rss()

    def metrics(self) -> str:
        return httpx.get(self.url + "/metrics", timeout=10).text

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)

    def __enter__(self) -> ServerProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start_server(
    settings: dict[str, Any] | None = None, *, ready_timeout: float = 180.0, root: Path | None = None
) -> ServerProcess:
    """Start ``python -m server.cli serve`` on a free 127.0.0.1 port with ``WORLDGEN_*`` settings.

    ``root`` (default: ``$LOADTEST_SERVER_ROOT`` or this checkout) is the source tree the server runs
    from, e.g. a ``git archive`` of another commit to compare two versions under the same load."""
    root = root or Path(os.environ.get("LOADTEST_SERVER_ROOT", ROOT))
    port = free_port()
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "WORLDGEN_LOG_LEVEL": "warning"}
    for key, value in (settings or {}).items():
        env[f"WORLDGEN_{key.upper()}"] = str(value)
    cmd = [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1", "--port", str(port)]
    proc = subprocess.Popen(cmd, env=env, cwd=root, stdout=subprocess.DEVNULL)
    srv = ServerProcess(proc, f"http://127.0.0.1:{port}", port)
    deadline = time.monotonic() + ready_timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the server exited with {proc.returncode} during start-up")
        try:
            if httpx.get(srv.url + "/readyz", timeout=2).status_code == 200:
                return srv
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    srv.stop()
    raise TimeoutError("the server did not become ready")


def metric(text: str, name: str, labels: str = "") -> float:
    """One sample of a Prometheus text exposition (0.0 when absent)."""
    pattern = re.escape(name) + (r"\{" + re.escape(labels) + r"\}" if labels else r"(?:\{\})?") + r" (\S+)"
    m = re.search(r"^" + pattern + r"$", text, re.M)
    return float(m.group(1)) if m else 0.0


_seq = itertools.count()


def distinct_paths(n: int, tag: str = "") -> list[str]:
    """``n`` distinct surface chunk meshes of a fresh world (every one a miss)."""
    world = f"load-{tag}{os.getpid()}-{next(_seq)}-{time.time_ns() % 10**9}"
    side = max(1, int(n**0.5) + 1)
    return [f"/v1/worlds/{world}/chunks/{i % side}/0/{i // side}/mesh" for i in range(n)]


# -- a minimal HTTP/1.1 client ----------------------------------------------------------------------


class _Conn:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader = reader
        self.writer = writer

    @classmethod
    async def open(cls, port: int) -> _Conn:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        return cls(reader, writer)

    async def get(self, path: str, port: int) -> tuple[int, dict[str, str], int]:
        """GET ``path``; returns (status, headers, body length). The body is read and dropped."""
        self.writer.write(
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAccept-Encoding: identity\r\n\r\n".encode()
        )
        head = await self.reader.readuntil(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split(" ", 2)[1])
        headers = {}
        for line in lines[1:]:
            if ":" in line:
                k, v = line.split(":", 1)
                headers[k.strip().lower()] = v.strip()
        length = int(headers.get("content-length", "0"))
        if length:
            await self.reader.readexactly(length)
        return status, headers, length

    def close(self) -> None:
        self.writer.close()


@dataclass
class LoadResult:
    seconds: float
    offered: int = 0
    """Requests sent (open loop: the schedule; closed loop: every request)."""
    skipped: int = 0
    """Open loop: sends the generator could not make on time (no idle connection left)."""
    ok: int = 0
    shed: int = 0
    other: dict[int, int] = field(default_factory=dict)
    """Status (or -1 for a transport error) of every answer that was neither 200 nor 503."""
    ok_ms: list[float] = field(default_factory=list)
    shed_ms: list[float] = field(default_factory=list)
    retry_after: list[float] = field(default_factory=list)
    health_ms: list[float] = field(default_factory=list)
    health_failures: int = 0

    @property
    def ok_rate(self) -> float:
        return self.ok / self.seconds

    def as_dict(self) -> dict[str, Any]:
        return {
            "seconds": self.seconds,
            "offered": self.offered,
            "offered_per_s": self.offered / self.seconds,
            "skipped": self.skipped,
            "served": self.ok,
            "served_per_s": self.ok_rate,
            "shed_503": self.shed,
            "other": {str(k): v for k, v in self.other.items()},
            "served_p50_ms": pct(self.ok_ms, 0.5),
            "served_p99_ms": pct(self.ok_ms, 0.99),
            "shed_p50_ms": pct(self.shed_ms, 0.5),
            "shed_p99_ms": pct(self.shed_ms, 0.99),
            "retry_after_min": min(self.retry_after) if self.retry_after else None,
            "healthz_probes": len(self.health_ms),
            "healthz_p50_ms": pct(self.health_ms, 0.5),
            "healthz_p99_ms": pct(self.health_ms, 0.99),
            "healthz_failures": self.health_failures,
        }


async def _one(conn: _Conn, path: str, port: int, res: LoadResult) -> bool:
    t0 = time.perf_counter()
    try:
        status, headers, _ = await conn.get(path, port)
    except (OSError, asyncio.IncompleteReadError, ValueError):
        res.other[-1] = res.other.get(-1, 0) + 1
        return False
    ms = (time.perf_counter() - t0) * 1000
    if status == 200:
        res.ok += 1
        res.ok_ms.append(ms)
    elif status == 503:
        res.shed += 1
        res.shed_ms.append(ms)
        with contextlib.suppress(KeyError, ValueError):
            res.retry_after.append(float(headers["retry-after"]))
    else:
        res.other[status] = res.other.get(status, 0) + 1
    return headers.get("connection", "") != "close"


async def _health_probe(port: int, res: LoadResult, stop: asyncio.Event, interval: float) -> None:
    conn = await _Conn.open(port)
    try:
        while not stop.is_set():
            t0 = time.perf_counter()
            try:
                status, _, _ = await asyncio.wait_for(conn.get("/healthz", port), 10)
            except (OSError, TimeoutError, asyncio.IncompleteReadError):
                res.health_failures += 1
                conn.close()
                conn = await _Conn.open(port)
                continue
            res.health_ms.append((time.perf_counter() - t0) * 1000)
            if status != 200:
                res.health_failures += 1
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), interval)
    finally:
        conn.close()


async def health_latencies(port: int, n: int, interval: float = 0.01) -> list[float]:
    """``n`` sequential /healthz round trips (ms) on one keep-alive connection."""
    conn = await _Conn.open(port)
    out = []
    try:
        for _ in range(n):
            t0 = time.perf_counter()
            await conn.get("/healthz", port)
            out.append((time.perf_counter() - t0) * 1000)
            await asyncio.sleep(interval)
    finally:
        conn.close()
    return out


async def closed_loop(port: int, paths: list[str], seconds: float, concurrency: int) -> LoadResult:
    """``concurrency`` connections each sending the next path as soon as the last answer came."""
    it = iter(paths)
    res = LoadResult(seconds)
    deadline = time.perf_counter() + seconds

    async def worker() -> None:
        conn = await _Conn.open(port)
        try:
            while time.perf_counter() < deadline:
                path = next(it, None)
                if path is None:
                    raise RuntimeError("closed_loop ran out of paths: pass more")
                res.offered += 1
                if not await _one(conn, path, port, res):
                    conn.close()
                    conn = await _Conn.open(port)
        finally:
            conn.close()

    t0 = time.perf_counter()
    await asyncio.gather(*(worker() for _ in range(concurrency)))
    res.seconds = time.perf_counter() - t0
    return res


async def open_loop(
    port: int,
    paths: list[str],
    seconds: float,
    rate: float,
    *,
    max_connections: int = 256,
    health_interval: float = 0.02,
) -> LoadResult:
    """Send ``rate`` requests per second for ``seconds`` whatever the answers (each on an idle
    keep-alive connection, opening more up to ``max_connections``), and probe ``/healthz`` every
    ``health_interval`` s on a connection of its own."""
    it = iter(paths)
    res = LoadResult(seconds)
    idle: list[_Conn] = []
    open_count = 0
    stop = asyncio.Event()
    probe = asyncio.ensure_future(_health_probe(port, res, stop, health_interval))
    inflight: set[asyncio.Task[None]] = set()

    async def send(path: str, conn: _Conn | None) -> None:
        nonlocal open_count
        keep = False
        try:
            if conn is None:
                conn = await _Conn.open(port)
            keep = await _one(conn, path, port, res)
        except OSError:
            res.other[-1] = res.other.get(-1, 0) + 1
        if keep and conn is not None:
            idle.append(conn)
        else:
            if conn is not None:
                conn.close()
            open_count -= 1

    t0 = time.perf_counter()
    n = int(seconds * rate)
    for i in range(n):
        due = t0 + i / rate
        delay = due - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        path = next(it, None)
        if path is None:
            raise RuntimeError("open_loop ran out of paths: pass more")
        # Decided synchronously, so the number of connections never exceeds max_connections.
        conn = idle.pop() if idle else None
        if conn is None:
            if open_count >= max_connections:
                res.skipped += 1
                continue
            open_count += 1
        res.offered += 1
        task = asyncio.ensure_future(send(path, conn))
        inflight.add(task)
        task.add_done_callback(inflight.discard)
    if inflight:
        await asyncio.wait(inflight, timeout=60)
    res.seconds = time.perf_counter() - t0
    stop.set()
    await probe
    for conn in idle:
        conn.close()
    return res


def drained(srv: ServerProcess, timeout: float = 15.0) -> dict[str, float]:
    """Wait until nothing is queued, running or open; return the state seen last."""
    deadline = time.monotonic() + timeout
    while True:
        text = srv.metrics()
        state = {
            "queue_depth": metric(text, "worldgen_queue_depth"),
            "jobs_in_flight": metric(text, "worldgen_jobs_in_flight"),
            "ws_open": metric(text, "worldgen_streams_open", 'protocol="ws"'),
            "http_streams_open": metric(text, "worldgen_streams_open", 'protocol="http"'),
            "ws_builds_cancelled": metric(text, "worldgen_stream_builds_cancelled_total", 'protocol="ws"'),
            "http_builds_cancelled": metric(text, "worldgen_stream_builds_cancelled_total", 'protocol="http"'),
            "cache_bytes": metric(text, "worldgen_cache_bytes"),
        }
        busy = state["queue_depth"] + state["jobs_in_flight"] + state["ws_open"] + state["http_streams_open"]
        if busy == 0 or time.monotonic() > deadline:
            state["drained"] = float(busy == 0)
            return state
        time.sleep(0.2)
