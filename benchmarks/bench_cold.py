"""Cold chunks as real clients get them (issue 16): two real servers, one role at a time, side by side.

``--compare coding`` (default): role ``identity`` asks without Accept-Encoding, role ``zstd`` sends
``Accept-Encoding: zstd`` (what the browser viewer and the Python client send). Two identical servers A
and B (``python -m server.cli serve``, the same pool workers) run the whole time; the roles swap servers
every round (round 1: A identity, B zstd; round 2: A zstd, B identity; ...) and the role measured first
alternates every two rounds, so neither a process nor the order favours a role.

``--compare redis``: both roles ask zstd; role ``no_redis`` is a server without a shared cache, role
``redis`` one with ``WORLDGEN_REDIS_URL`` pointing at a real ``redis-server`` started here on a free
loopback port (no persistence; emptied before every round). Each round starts a fresh pair of servers
(so neither process keeps the Redis role: which one is started first and which role is measured first
alternate each round), warms both up, measures, and stops them. A cold chunk is a new seed here, so every
chunk is a Redis miss (GET) followed by a store (SET); Redis's own counters are read to check that each
chunk really did both (a tripped circuit breaker would skip Redis and look cheap).

Each round has a world seed of its own that neither server has seen (nothing of it is cached); both roles
of the round use that seed and the same chunk list, so they fetch the same chunks (each server process has
its own cache). The chunks are distinct surface chunks (cy=0, columns of 100 as bench_server.py's
``surface_coords``), in an order shuffled once per round so that any prefix is a fair sample of the
list: each role is a time-bounded closed loop (``--seconds`` on ``--connections`` keep-alive connections,
the C client benchmarks/coldget.c via cclient.py) and gets through as much of the list as it can.

Per round and role: chunks/s; CPU per chunk (from /proc) of the server's main process (all its threads,
not its children), of its pool workers (its child processes), of the client, and (redis mode) of
redis-server; body bytes per chunk. CPU windows run from just before the client starts to 0.5 s after it
stops (the builds still in flight finish inside the window). Summary: per-role medians over the rounds,
medians of the per-round ratios and differences, the budgets as met / not met, the load average.

``--tree PATH`` runs the servers from another checkout (e.g. ``git worktree add /tmp/wt-before <commit>``)
with this venv's python: cwd and PYTHONPATH are PATH (its own numba cache directory from its
scripts/numba-cache-dir). Progress on stderr, then a summary on stderr and the figures as JSON on stdout
(``--json FILE`` also writes them). Loopback only; it stops by itself.

    NUMBA_CACHE_DIR=$(scripts/numba-cache-dir) .venv/bin/python benchmarks/bench_cold.py
    .venv/bin/python benchmarks/bench_cold.py --compare redis --tree /tmp/wt-before --json before-redis.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import secrets
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

import cclient  # noqa: E402
from bench_server import cpu_split, free_port, load_average, surface_coords  # noqa: E402

ZSTD = "Accept-Encoding: zstd"
EMPTY_MAX = 128
"""A 200 body at most this long is an empty chunk (all air or all solid: a mesh without faces)."""
SETTLE_S = 0.5
"""Seconds the CPU window stays open after the client stops (the builds in flight finish in it)."""
BUDGET_RATE = 0.9
BUDGET_MAIN_CPU = 1.2
BUDGET_REDIS_US = 100.0


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# -- processes ---------------------------------------------------------------------------------
def proc_cpu(pid: int) -> float:
    """User + system CPU seconds of one process (all its threads, not its children), from /proc."""
    return sum(cpu_split(pid))


def child_pids(pid: int) -> list[int]:
    """The process's children, from /proc/PID/task/*/children (a child of any of its threads)."""
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            out.update(int(x) for x in (task / "children").read_text().split())
    return sorted(out)


def children_cpu(pids: Sequence[int]) -> float:
    total = 0.0
    for p in pids:
        with contextlib.suppress(OSError):  # a worker that died: its time is lost (reported as a change)
            total += proc_cpu(p)
    return total


def machine_ticks() -> list[int]:
    """The machine's CPU ticks so far (/proc/stat's first line: user nice system idle iowait irq softirq steal)."""
    with open("/proc/stat") as f:
        return [int(x) for x in f.readline().split()[1:9]]


def machine_cores(t0: Sequence[int], t1: Sequence[int], wall: float) -> dict[str, float]:
    """Cores' worth of busy, idle and stolen time between two :func:`machine_ticks` (the other users'
    share of a shared machine shows in steal, and in busy beyond what the measured processes used)."""
    tick = os.sysconf("SC_CLK_TCK") * wall
    d = [b - a for a, b in zip(t0, t1, strict=True)]
    return {
        "machine_busy_cores": (d[0] + d[1] + d[2] + d[5] + d[6]) / tick,
        "machine_idle_cores": (d[3] + d[4]) / tick,
        "machine_steal_cores": d[7] / tick,
    }


@dataclass
class Server:
    """One ``python -m server.cli serve`` on 127.0.0.1 with its log file."""

    name: str
    proc: subprocess.Popen[bytes]
    url: str
    logfile: Path
    redis: bool = False

    @property
    def pid(self) -> int:
        return self.proc.pid

    def log_lines(self, needle: str) -> list[str]:
        try:
            return [line for line in self.logfile.read_text(errors="replace").splitlines() if needle in line]
        except OSError:
            return []

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@dataclass
class Launcher:
    """Starts servers of one tree with one configuration (``extra``: more WORLDGEN_* settings)."""

    workers: int
    tree: Path
    logdir: Path
    cache_bytes: int | None
    env: dict[str, str] = field(default_factory=dict)

    def start(self, name: str, extra: Mapping[str, str] | None = None) -> Server:
        port = free_port()
        env = {
            **os.environ,
            **self.env,
            "WORLDGEN_WORKERS": str(self.workers),
            "WORLDGEN_LOG_LEVEL": "warning",
            **(extra or {}),
        }
        if self.cache_bytes is not None:
            env["WORLDGEN_CACHE_BYTES"] = str(self.cache_bytes)
        logfile = self.logdir / f"server-{name}-{port}.log"
        cmd = [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1", "--port", str(port)]
        with logfile.open("wb") as err:
            proc = subprocess.Popen(cmd, env=env, cwd=self.tree, stdout=subprocess.DEVNULL, stderr=err)
        return Server(
            name, proc, f"http://127.0.0.1:{port}", logfile, redis=bool(extra and "WORLDGEN_REDIS_URL" in extra)
        )


def wait_ready(servers: Sequence[Server], timeout: float = 300.0) -> None:
    """Wait until every server answers /readyz 200 (its pool workers are warm)."""
    deadline = time.monotonic() + timeout
    todo = list(servers)
    while todo:
        for s in list(todo):
            if s.proc.poll() is not None:
                tail = s.logfile.read_text(errors="replace")[-2000:]
                raise RuntimeError(f"server {s.name} exited ({s.proc.returncode}):\n{tail}")
            with contextlib.suppress(httpx.TransportError):
                if httpx.get(s.url + "/readyz", timeout=2).status_code == 200:
                    todo.remove(s)
        if time.monotonic() > deadline:
            raise RuntimeError(f"servers not ready after {timeout:.0f} s: {[s.name for s in todo]}")
        if todo:
            time.sleep(0.2)


@dataclass
class Redis:
    """A redis-server on 127.0.0.1 started here (daemonized, no persistence), stopped by its pid."""

    port: int
    pid: int
    client: Any

    @classmethod
    def start(cls, directory: Path) -> Redis:
        import redis

        exe = shutil.which("redis-server")
        if exe is None:
            raise RuntimeError("--compare redis needs redis-server on PATH")
        port, pidfile = free_port(), directory / "redis.pid"
        cmd = [exe, "--bind", "127.0.0.1", "--port", str(port), "--save", "", "--appendonly", "no"]
        cmd += ["--daemonize", "yes", "--pidfile", str(pidfile), "--dir", str(directory)]
        cmd += ["--logfile", str(directory / "redis.log")]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        client = redis.Redis(host="127.0.0.1", port=port, socket_timeout=10)
        deadline = time.monotonic() + 20
        while True:
            try:
                if pidfile.exists() and pidfile.read_text().strip() and client.ping():
                    break
            except redis.ConnectionError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("redis-server did not start (see redis.log)")
            time.sleep(0.05)
        return cls(port, int(pidfile.read_text()), client)

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def counters(self) -> dict[str, int]:
        """Keys, misses and the GET / SET calls so far (Redis's INFO)."""
        stats = self.client.info("stats")
        cmds = self.client.info("commandstats")
        return {
            "keys": int(self.client.dbsize()),
            "misses": int(stats["keyspace_misses"]),
            "gets": int(cmds.get("cmdstat_get", {}).get("calls", 0)),
            "sets": int(cmds.get("cmdstat_set", {}).get("calls", 0)),
        }

    def stop(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGTERM)
        deadline = time.monotonic() + 10
        while Path(f"/proc/{self.pid}").exists() and time.monotonic() < deadline:
            time.sleep(0.05)


# -- one role ----------------------------------------------------------------------------------
def chunk_paths(seed: str, coords: Sequence[tuple[int, int, int]]) -> list[str]:
    return [f"/v1/worlds/{seed}/chunks/{x}/{y}/{z}/mesh" for x, y, z in coords]


def measure(
    exe: str,
    server: Server,
    paths: Sequence[str],
    headers: Sequence[str],
    seconds: float,
    connections: int,
    redis: Redis | None,
) -> dict[str, Any]:
    """One role's closed loop on ``server``; CPU per chunk of its main process, workers, the client."""
    workers = child_pids(server.pid)
    r0 = redis.counters() if redis else None
    rcpu0 = proc_cpu(redis.pid) if redis else 0.0
    main0, wcpu0 = cpu_split(server.pid), children_cpu(workers)
    m0, t0 = machine_ticks(), time.monotonic()
    try:
        r = cclient.run(
            exe, server.url, paths, seconds=seconds, connections=connections, headers=headers, empty_max=EMPTY_MAX
        )
    except RuntimeError as exc:
        if "exhausted" in str(exc):
            raise RuntimeError(f"{exc}: raise --paths (now {len(paths)})") from None
        raise
    time.sleep(SETTLE_S)
    main1, wcpu1 = cpu_split(server.pid), children_cpu(workers)
    m1, wall = machine_ticks(), time.monotonic() - t0
    rcpu1 = proc_cpu(redis.pid) if redis else 0.0
    r1 = redis.counters() if redis else None
    if r["non_2xx"]:
        raise RuntimeError(f"{r['non_2xx']} of {r['requests']} requests to {server.name} failed: {r['by_class']}")
    n = r["requests"]
    if n == 0:
        raise RuntimeError(f"no answer from {server.name} in {seconds} s")
    user, system = main1[0] - main0[0], main1[1] - main0[1]
    out: dict[str, Any] = {
        "server": server.name,
        "chunks": n,
        "chunks_per_s": r["req_per_s"],
        "main_cpu_us_per_chunk": 1e6 * (user + system) / n,
        "main_sys_us_per_chunk": 1e6 * system / n,
        "workers_cpu_us_per_chunk": 1e6 * (wcpu1 - wcpu0) / n,
        "client_cpu_us_per_chunk": 1e6 * r["cpu_s"] / n,
        "bytes_per_chunk": r["bytes"] / n,
        "empty_chunks": r["empty"],
        "workers_changed": child_pids(server.pid) != workers,
        **machine_cores(m0, m1, wall),
    }
    measured = user + system + (wcpu1 - wcpu0) + r["cpu_s"] + (rcpu1 - rcpu0)
    out["machine_other_cores"] = out["machine_busy_cores"] - measured / wall  # the machine's other users
    if redis and r0 and r1:
        out["redis_cpu_us_per_chunk"] = 1e6 * (rcpu1 - rcpu0) / n
        out["redis_gets_per_chunk"] = (r1["gets"] - r0["gets"]) / n
        out["redis_misses_per_chunk"] = (r1["misses"] - r0["misses"]) / n
        out["redis_sets_per_chunk"] = (r1["sets"] - r0["sets"]) / n
        out["redis_keys_added"] = r1["keys"] - r0["keys"]
    return out


def warm_up(
    exe: str,
    server: Server,
    tag: str,
    coords: Sequence[tuple[int, int, int]],
    codings: Sequence[str],
    seconds: float,
    connections: int,
) -> None:
    """A short closed loop per coding on fresh seeds: threads, compressors, caches and connections settle."""
    for coding in codings:
        paths = chunk_paths(f"warm-{tag}-{coding}", coords)
        headers = (ZSTD,) if coding == "zstd" else ()
        cclient.run(exe, server.url, paths, seconds=seconds, connections=connections, headers=headers)


def line(role: str, m: Mapping[str, Any]) -> str:
    text = (
        f"{role:>8} on {m['server']}: {m['chunks']:5d} chunks {m['chunks_per_s']:6.0f}/s, "
        f"{m['bytes_per_chunk'] / 1024:5.1f} KiB; us/chunk: main {m['main_cpu_us_per_chunk']:4.0f} "
        f"({m['main_sys_us_per_chunk']:.0f} sys), workers {m['workers_cpu_us_per_chunk']:4.0f}, "
        f"client {m['client_cpu_us_per_chunk']:3.0f}; machine busy {m['machine_busy_cores']:.2f} "
        f"(others {m['machine_other_cores']:.2f}) steal {m['machine_steal_cores']:.2f} cores"
    )
    if "redis_cpu_us_per_chunk" in m:
        text += (
            f", redis-server {m['redis_cpu_us_per_chunk']:3.0f}; redis GET {m['redis_gets_per_chunk']:.2f} "
            f"SET {m['redis_sets_per_chunk']:.2f} per chunk"
        )
    return text


# -- modes -------------------------------------------------------------------------------------
@dataclass
class Run:
    exe: str
    launcher: Launcher
    rounds: int
    seconds: float
    connections: int
    n_paths: int
    warm_seconds: float
    run_id: str = field(default_factory=lambda: f"{time.time_ns():x}")

    def round_coords(self, i: int) -> list[tuple[int, int, int]]:
        coords = surface_coords(0, self.n_paths, step=1)
        random.Random(i).shuffle(coords)  # the same order for both roles of the round
        return coords


def compare_coding(run: Run) -> list[dict[str, Any]]:
    servers = [run.launcher.start("A"), run.launcher.start("B")]
    try:
        wait_ready(servers)
        warm = surface_coords(0, run.n_paths, step=1)
        for s in servers:
            warm_up(run.exe, s, f"{run.run_id}-{s.name}", warm, ("identity", "zstd"), run.warm_seconds, run.connections)
        rounds = []
        for i in range(run.rounds):
            seed = f"cold-{run.run_id}-{i}"
            paths = chunk_paths(seed, run.round_coords(i))
            on = {"identity": servers[i % 2], "zstd": servers[1 - i % 2]}
            order = ("identity", "zstd") if (i // 2) % 2 == 0 else ("zstd", "identity")
            res: dict[str, Any] = {"round": i + 1, "seed": seed, "order": list(order)}
            for role in order:
                headers = (ZSTD,) if role == "zstd" else ()
                res[role] = measure(run.exe, on[role], paths, headers, run.seconds, run.connections, None)
                time.sleep(0.3)
            res["ratio_chunks_per_s"] = res["zstd"]["chunks_per_s"] / res["identity"]["chunks_per_s"]
            res["ratio_main_cpu"] = res["zstd"]["main_cpu_us_per_chunk"] / res["identity"]["main_cpu_us_per_chunk"]
            res["load_average"] = load_average()
            rounds.append(res)
            log(f"round {i + 1}/{run.rounds} (seed {seed}), load {res['load_average']}")
            for role in order:
                log("  " + line(role, res[role]))
            log(f"  zstd/identity: chunks/s {res['ratio_chunks_per_s']:.2f}x, main CPU {res['ratio_main_cpu']:.2f}x")
        return rounds
    finally:
        for s in servers:
            s.stop()
        for s in servers:
            for w in s.log_lines("WARNING") + s.log_lines("ERROR"):
                log(f"  [{s.name}] {w}")


def compare_redis(run: Run, redis: Redis) -> list[dict[str, Any]]:
    mac_key = secrets.token_hex(32)
    rounds = []
    for i in range(run.rounds):
        plain_first = i % 2 == 0  # which server is started first and which role is measured first
        names = ("no_redis", "redis") if plain_first else ("redis", "no_redis")
        started: dict[str, Server] = {}
        try:
            for name in names:
                extra = {"WORLDGEN_REDIS_URL": redis.url, "WORLDGEN_REDIS_MAC_KEY": mac_key} if name == "redis" else {}
                started[name] = run.launcher.start(f"{name}-r{i + 1}", extra)
            wait_ready(list(started.values()))
            warm = surface_coords(0, run.n_paths, step=1)
            for name in names:
                warm_up(
                    run.exe,
                    started[name],
                    f"{run.run_id}-{i}-{name}",
                    warm,
                    ("zstd",),
                    run.warm_seconds,
                    run.connections,
                )
            redis.client.flushall()  # the warm-up's keys: the round starts from an empty Redis
            time.sleep(0.3)
            seed = f"cold-{run.run_id}-{i}"
            paths = chunk_paths(seed, run.round_coords(i))
            res: dict[str, Any] = {"round": i + 1, "seed": seed, "order": list(names)}
            for name in names:
                res[name] = measure(run.exe, started[name], paths, (ZSTD,), run.seconds, run.connections, redis)
                time.sleep(0.3)
            res["redis_minus_plain_main_us"] = (
                res["redis"]["main_cpu_us_per_chunk"] - res["no_redis"]["main_cpu_us_per_chunk"]
            )
            res["ratio_chunks_per_s"] = res["redis"]["chunks_per_s"] / res["no_redis"]["chunks_per_s"]
            res["load_average"] = load_average()
            rounds.append(res)
            log(f"round {i + 1}/{run.rounds} (seed {seed}), load {res['load_average']}")
            for name in names:
                log("  " + line(name, res[name]))
            log(
                f"  with Redis minus without: main CPU {res['redis_minus_plain_main_us']:+.0f} us/chunk; "
                f"chunks/s {res['ratio_chunks_per_s']:.2f}x"
            )
            if res["redis"]["redis_sets_per_chunk"] < 0.95 or res["redis"]["redis_gets_per_chunk"] < 0.95:
                log("  WARNING: fewer Redis GET/SET than chunks: the shared cache skipped some (breaker, timeouts?)")
        finally:
            for s in started.values():
                s.stop()
            for s in started.values():
                for w in s.log_lines("WARNING") + s.log_lines("ERROR"):
                    log(f"  [{s.name}] {w}")
            redis.client.flushall()
    return rounds


# -- summary -----------------------------------------------------------------------------------
METRICS = (
    "chunks_per_s",
    "main_cpu_us_per_chunk",
    "main_sys_us_per_chunk",
    "workers_cpu_us_per_chunk",
    "client_cpu_us_per_chunk",
    "bytes_per_chunk",
    "machine_busy_cores",
    "machine_steal_cores",
    "machine_other_cores",
    "redis_cpu_us_per_chunk",
    "redis_gets_per_chunk",
    "redis_sets_per_chunk",
)


def medians(rounds: Sequence[Mapping[str, Any]], role: str) -> dict[str, float]:
    return {k: statistics.median(r[role][k] for r in rounds) for k in METRICS if all(k in r[role] for r in rounds)}


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT MET"


def summarize(mode: str, rounds: Sequence[Mapping[str, Any]]) -> tuple[dict[str, Any], list[str]]:
    roles = ("identity", "zstd") if mode == "coding" else ("no_redis", "redis")
    s: dict[str, Any] = {role: medians(rounds, role) for role in roles}
    md = [
        "| role | chunks/s | main us/chunk (sys) | workers us/chunk | client us/chunk | KiB/chunk |"
        + (" redis-server us/chunk |" if mode == "redis" else ""),
        "|---|---|---|---|---|---|" + ("---|" if mode == "redis" else ""),
    ]
    for role in roles:
        m = s[role]
        row = (
            f"| {role} | {m['chunks_per_s']:.0f} | {m['main_cpu_us_per_chunk']:.0f} ({m['main_sys_us_per_chunk']:.0f})"
            f" | {m['workers_cpu_us_per_chunk']:.0f} | {m['client_cpu_us_per_chunk']:.0f}"
            f" | {m['bytes_per_chunk'] / 1024:.1f} |"
        )
        if mode == "redis":
            row += f" {m['redis_cpu_us_per_chunk']:.0f} |"
        md.append(row)
    md.append(
        "(medians over the rounds) machine during the windows: "
        + "; ".join(
            f"{role} busy {s[role]['machine_busy_cores']:.2f} cores, others' processes "
            f"{s[role]['machine_other_cores']:.2f}, steal {s[role]['machine_steal_cores']:.2f}"
            for role in roles
        )
    )
    ratios = [r["ratio_chunks_per_s"] for r in rounds]
    s["ratio_chunks_per_s_rounds"] = ratios
    s["ratio_chunks_per_s_median"] = statistics.median(ratios)
    if mode == "coding":
        cpu = [r["ratio_main_cpu"] for r in rounds]
        s["ratio_main_cpu_rounds"] = cpu
        s["ratio_main_cpu_median"] = statistics.median(cpu)
        s["budgets"] = {
            f"zstd chunks/s >= {BUDGET_RATE}x identity": s["ratio_chunks_per_s_median"] >= BUDGET_RATE,
            f"zstd main-process CPU per chunk <= {BUDGET_MAIN_CPU}x identity": s["ratio_main_cpu_median"]
            <= BUDGET_MAIN_CPU,
        }
        md.append(
            f"zstd/identity per round: chunks/s {', '.join(f'{x:.2f}' for x in ratios)} (median "
            f"{s['ratio_chunks_per_s_median']:.2f}x); main-process CPU {', '.join(f'{x:.2f}' for x in cpu)} "
            f"(median {s['ratio_main_cpu_median']:.2f}x)"
        )
    else:
        diff = [r["redis_minus_plain_main_us"] for r in rounds]
        s["redis_minus_plain_main_us_rounds"] = diff
        s["redis_minus_plain_main_us_median"] = statistics.median(diff)
        s["budgets"] = {
            f"Redis look-up and store <= {BUDGET_REDIS_US:.0f} us of main-process CPU per cold chunk": (
                s["redis_minus_plain_main_us_median"] <= BUDGET_REDIS_US
            ),
        }
        md.append(
            f"main-process CPU, with Redis minus without, per round: {', '.join(f'{x:+.0f}' for x in diff)} us/chunk "
            f"(median {s['redis_minus_plain_main_us_median']:+.0f}); chunks/s with/without "
            f"{', '.join(f'{x:.2f}' for x in ratios)} (median {s['ratio_chunks_per_s_median']:.2f}x); "
            f"redis-server {s['redis']['redis_cpu_us_per_chunk']:.0f} us/chunk"
        )
    for name, ok in s["budgets"].items():
        md.append(f"- {name}: **{verdict(ok)}**")
    return s, md


# -- main --------------------------------------------------------------------------------------
def tree_info(tree: Path, env: Mapping[str, str]) -> dict[str, Any]:
    """Where the servers' ``server`` and ``worldgen`` packages come from, and the tree's commit."""
    code = "import server, worldgen; print(server.__file__); print(worldgen.__file__)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env={**os.environ, **env}, capture_output=True, text=True, check=True
    ).stdout.split()
    info: dict[str, Any] = {"tree": str(tree), "server_package": out[0], "worldgen_package": out[1]}
    for p in out:
        if not Path(p).resolve().is_relative_to(tree.resolve()):
            raise RuntimeError(f"the servers would import {p}, outside {tree}")
    with contextlib.suppress(subprocess.CalledProcessError, FileNotFoundError):
        git = ["git", "-C", str(tree)]
        info["commit"] = subprocess.run(
            [*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            [*git, "status", "--porcelain", "--", "server", "worldgen"], capture_output=True, text=True, check=True
        ).stdout.strip()
        info["server_or_worldgen_modified"] = bool(dirty)
    return info


def tree_env(tree: Path | None) -> tuple[Path, dict[str, str]]:
    if tree is None:
        return ROOT, {}
    tree = tree.resolve()
    env = {"PYTHONPATH": str(tree)}
    script = tree / "scripts" / "numba-cache-dir"
    if script.exists():  # the tree's own numba cache (its kernels' sources are its own)
        env["NUMBA_CACHE_DIR"] = subprocess.run(
            [str(script)], capture_output=True, text=True, check=True
        ).stdout.strip()
    return tree, env


@contextlib.contextmanager
def maybe_redis(mode: str, directory: Path) -> Iterator[Redis | None]:
    if mode != "redis":
        yield None
        return
    r = Redis.start(directory)
    try:
        yield r
    finally:
        r.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--compare", choices=("coding", "redis"), default="coding")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=4.0, help="seconds of closed loop per role and round")
    ap.add_argument("--workers", type=int, default=2, help="pool workers of each server")
    ap.add_argument("--connections", type=int, default=16)
    ap.add_argument("--paths", type=int, default=0, help="chunks listed per round (default: seconds x 5000 + 2000)")
    ap.add_argument("--warm-seconds", type=float, default=1.5, help="closed loop per coding to warm a server up")
    ap.add_argument("--cache-mib", type=int, default=None, help="WORLDGEN_CACHE_BYTES in MiB (default: the server's)")
    ap.add_argument("--tree", type=Path, default=None, help="run the servers from this checkout's packages")
    ap.add_argument("--quick", action="store_true", help="a short smoke run")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if a.quick:
        a.rounds, a.seconds, a.warm_seconds = 2, 1.5, 0.5
    if a.rounds < 1 or a.seconds <= 0 or a.connections < 1:
        ap.error("--rounds and --connections must be >= 1, --seconds > 0")
    n_paths = a.paths or int(a.seconds * 5000) + 2000
    tree, env = tree_env(a.tree)
    info = tree_info(tree, env)
    with tempfile.TemporaryDirectory(prefix="bench-cold-") as tmp:
        work = Path(tmp)
        exe = cclient.build(work)
        launcher = Launcher(a.workers, tree, work, None if a.cache_mib is None else a.cache_mib * 1024 * 1024, env)
        run = Run(exe, launcher, a.rounds, a.seconds, a.connections, n_paths, a.warm_seconds)
        fig: dict[str, Any] = {
            "benchmark": "bench_cold",
            "compare": a.compare,
            "command": " ".join(["benchmarks/bench_cold.py", *sys.argv[1:]]),
            "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
            **info,
            "cpus": os.cpu_count(),
            "workers": a.workers,
            "connections": a.connections,
            "seconds": a.seconds,
            "paths_per_round": n_paths,
            "cache_mib": a.cache_mib,
            "load_average_start": load_average(),
        }
        log(
            f"bench_cold --compare {a.compare}: servers from {info['server_package']} "
            f"({info.get('commit', '?')[:10]}); {a.rounds} rounds x {a.seconds:g} s per role, {a.connections} "
            f"connections, {a.workers} workers; load {fig['load_average_start']}"
        )
        with maybe_redis(a.compare, work) as redis:
            if redis is not None:
                fig["redis_server"] = redis.client.info("server").get("redis_version")
                rounds = compare_redis(run, redis)
            else:
                rounds = compare_coding(run)
    fig["rounds"] = rounds
    fig["summary"], md = summarize(a.compare, rounds)
    fig["load_average_end"] = load_average()
    md.append(
        f"load average: {fig['load_average_start']} at the start, {fig['load_average_end']} at the end "
        f"({fig['cpus']} CPUs)"
    )
    fig["summary_md"] = md
    log("")
    for row in md:
        log(row)
    text = json.dumps(fig, indent=2) + "\n"
    if a.json:
        a.json.write_text(text)
    sys.stdout.write(text)


if __name__ == "__main__":
    main()
