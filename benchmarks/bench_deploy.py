"""The deployment benchmark behind docs/deploy.md's sizing figures: the compose stack (nginx, replicas,
Redis) against a bare ``worldgen serve`` with as many pool processes, side by side in one run.

    # everything, one command: a private engine, the images, the stack up, the run, down, engine stopped
    python benchmarks/bench_deploy.py --up --markdown benchmarks/deploy-results.md
    # a stack that already runs (DOCKER_HOST names its engine, for the per-process CPU)
    python benchmarks/bench_deploy.py --url http://127.0.0.1:18090

What it measures, in alternating rounds (stack, bare, stack, bare, ...; each pair of rounds on a new
seed, so nothing is cached anywhere; the same chunk coordinates every round; only one of the two
under load at a time):

1. cold zstd: every chunk of the set once (``Accept-Encoding: zstd``), a closed loop on
   ``--concurrency`` connections -> chunks/s. The chunks are surface chunks: for each chunk column
   (cx, cz) of a ``--side`` x ``--side`` grid the layer cy holding the ground at the column's centre,
   ``(World(seed).column(32 cx + 16, 32 cz + 16).surface_height - 1) // 32``, computed per seed
   (surface_height ignores overhangs, so in mountains that chunk is now and then all air).
2. hits: the first ``--hit-chunks`` of those URLs again, ``--hit-requests`` requests in all on
   ``--hit-connections`` (the stack: nginx proxy-cache hits; the bare server: its in-process cache,
   which holds that many). A count, not a time, in runs of 300 requests per connection: nginx
   closes a keep-alive connection after 1000 requests (keepalive_requests), which coldget takes for
   an error, and coldget's connections do not share the requests evenly.
3. cold identity: a second seed's chunk set, uncompressed (another world: its bodies are no
   measure of the compression ratio).

Before each pair of rounds the machine's CPU is sampled with nothing under load (``--idle-seconds``):
the background other work on this shared machine adds to every phase.

After the rounds, unless ``--no-walk``: players walk across a new world through the stack (radius 3
around them, the surface layer and the ones above and below, zstd / gzip / identity by player) ->
nginx's hit rate, and what the replicas did with its misses (their /metrics, through docker exec).

The client is ``coldget`` (benchmarks/coldget.c via benchmarks/cclient.py): it discards bodies in
the kernel, so it costs a few per cent of what it measures. Around every phase the CPU (user +
system) of every process involved is read from /proc: each replica's main process and pool
processes (the container's init and its descendants) and its container's cgroup (health checks
included), nginx, Redis, the host-side docker-proxy of the published port, the Docker engine
(dockerd, containerd, shims), the bare server's main process and workers, the client, and the whole
machine (/proc/stat). Reported per cold chunk (ms) and per hit (us).

Empty bodies: an empty mesh is the 92-byte header alone (docs/wire-format.md; checked against
``World.chunk_mesh`` of a sky chunk); in zstd and gzip it is 45-55 bytes (the sky probe fetches
three sky chunks per coding from each target and records their sizes), and the service sends
identity whenever compressing does not shrink a body, so an empty body is at most 92 bytes in every
coding. A mesh with a single quad is already 136 bytes uncompressed and surface meshes are tens of
KB, so a 200 body of at most 92 bytes counts as empty: exact in identity, and in zstd a non-empty
body that small would need a chunk of one or two faces.

nginx's per-client limits (limit_req, limit_conn) throttle one benchmarking address: ``--up``
lifts them in a copy of docker/nginx.conf mounted over the stack's; for ``--url`` do it yourself
(docs/deploy.md). ``--up`` takes the Docker tests' lock ($WORLDGEN_DOCKER_CACHE/lock, default
~/.cache/voxel-worldgen/docker) for as long as it uses an engine, and reuses their layer cache.

Loopback only; bounded in count (the chunk set, the hit phases' seconds) and time (``--max-seconds``
for the rounds, timeouts on every command). Progress on stderr, one JSON object on stdout, a
markdown summary in ``--markdown`` (else on stderr).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import fcntl
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT  # the tree the images and the bare server come from (--rev: an export of a revision)
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
if not os.environ.get("NUMBA_CACHE_DIR"):  # World.column runs numba kernels; share the tests' cache
    os.environ["NUMBA_CACHE_DIR"] = subprocess.run(
        [str(ROOT / "scripts/numba-cache-dir")], capture_output=True, text=True, check=True
    ).stdout.strip()
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import cclient  # noqa: E402
from bench_server import free_port  # noqa: E402

from worldgen import CHUNK_SIZE, World  # noqa: E402

MESH = "/v1/worlds/{seed}/chunks/{x}/{y}/{z}/mesh"
EMPTY_MESH_BYTES = 92  # the mesh header alone (docs/wire-format.md, "Header (92 bytes)"); checked at run time
SKY_CY = 20  # a layer of pure air in every world (benchmarks/chunk_set.py's "sky")
CODINGS = ("zstd", "identity")
DOCKER = "/usr/bin/docker"  # Debian's client, as scripts/docker-build and the Docker tests use
BASE_IMAGE = "localhost/debian:bookworm"
CACHE = Path(os.environ.get("WORLDGEN_DOCKER_CACHE", Path.home() / ".cache/voxel-worldgen/docker"))
CLK = os.sysconf("SC_CLK_TCK")
T0 = time.monotonic()


def log(msg: str) -> None:
    print(f"[bench_deploy {time.monotonic() - T0:7.1f}s] {msg}", file=sys.stderr, flush=True)


def run_cmd(
    args: Sequence[str], *, env: dict[str, str] | None = None, timeout: float = 120, check: bool = True
) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(list(args), env=env, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} exited {proc.returncode}:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return proc


# -- the chunk set ---------------------------------------------------------------------------------
def surface_paths(seed: str, side: int, x0: int = 0, z0: int = 0) -> list[str]:
    """One mesh URL per chunk column of the side x side grid at (x0, z0): the layer holding the ground
    (the top solid voxel, surface_height - 1) at the column's centre, in World(seed)."""
    world = World(seed)
    half = CHUNK_SIZE // 2
    out = []
    for cx in range(x0, x0 + side):
        for cz in range(z0, z0 + side):
            ground = world.column(cx * CHUNK_SIZE + half, cz * CHUNK_SIZE + half).surface_height
            out.append(MESH.format(seed=seed, x=cx, y=(ground - 1) // CHUNK_SIZE, z=cz))
    return out


def layer_histogram(paths: Sequence[str]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for p in paths:
        cy = p.split("/")[-3]
        counts[cy] = counts.get(cy, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: int(kv[0])))


# -- CPU accounting from /proc -----------------------------------------------------------------------
def proc_stat(pid: int) -> tuple[float, int] | None:
    """(user + system CPU seconds of all its threads, start time in clock ticks), or None if gone."""
    try:
        data = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    rest = data[data.rindex(")") + 2 :].split()  # fields from 3 (state) on
    return (int(rest[11]) + int(rest[12])) / CLK, int(rest[19])


def cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return []


def comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


def descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for t in tasks:
            with contextlib.suppress(OSError):
                for c in Path(f"/proc/{p}/task/{t}/children").read_text().split():
                    out.append(int(c))
                    todo.append(int(c))
    return out


def all_pids() -> list[int]:
    return [int(d) for d in os.listdir("/proc") if d.isdigit()]


def cgroup_cpu_file(pid: int) -> Path | None:
    """The file holding the CPU usage of ``pid``'s cgroup: v1 cpuacct.usage (ns) or v2 cpu.stat."""
    try:
        lines = Path(f"/proc/{pid}/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        _, controllers, path = line.split(":", 2)
        if "cpuacct" in controllers.split(","):
            for mount in ("cpuacct", "cpu,cpuacct", "cpuacct,cpu"):
                f = Path("/sys/fs/cgroup") / mount / path.lstrip("/") / "cpuacct.usage"
                if f.exists():
                    return f
    for line in lines:
        if line.startswith("0::"):
            f = Path("/sys/fs/cgroup") / line[3:].lstrip("/") / "cpu.stat"
            if f.exists() and Path("/sys/fs/cgroup/cgroup.controllers").exists():
                return f
    return None


def cgroup_throttle_file(pid: int) -> Path | None:
    """The cpu.stat of ``pid``'s cgroup that counts the time its CPU limit held it back."""
    try:
        lines = Path(f"/proc/{pid}/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        _, controllers, path = line.split(":", 2)
        if "cpu" in controllers.split(","):
            for mount in ("cpu", "cpu,cpuacct", "cpuacct,cpu"):
                f = Path("/sys/fs/cgroup") / mount / path.lstrip("/") / "cpu.stat"
                if f.exists():
                    return f
    v2 = cgroup_cpu_file(pid)
    return v2 if v2 is not None and v2.name == "cpu.stat" else None


def read_throttled(f: Path) -> float | None:
    try:
        text = f.read_text()
    except OSError:
        return None
    m = re.search(r"^throttled_(time|usec) (\d+)", text, re.M)
    return None if m is None else int(m.group(2)) / (1e9 if m.group(1) == "time" else 1e6)


def read_cgroup(f: Path) -> float | None:
    try:
        text = f.read_text()
    except OSError:
        return None
    if f.name == "cpuacct.usage":
        return int(text) / 1e9
    m = re.search(r"^usage_usec (\d+)", text, re.M)
    return int(m.group(1)) / 1e6 if m else None


def machine_cpu() -> dict[str, float]:
    """CPU seconds of the whole machine (all cores) from /proc/stat: busy (everything but idle and
    iowait), and of it user (with nice), system, softirq (mostly the kernel's network work)."""
    f = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    v = [int(x) / CLK for x in f[:8]]  # user nice system idle iowait irq softirq steal
    return {"busy": v[0] + v[1] + v[2] + v[5] + v[6] + v[7], "user": v[0] + v[1], "system": v[2], "softirq": v[6]}


def worldgen_role(root: int, pid: int) -> str:
    if pid == root:
        return "main"
    if any("resource_tracker" in a for a in cmdline(pid)):
        return "other"
    return "pool"


@dataclass
class Group:
    """Processes measured together: ``members()`` lists (pid, role) now (so processes started during a
    phase are found at its end); ``cgroup`` an optional cgroup CPU file."""

    name: str
    members: Callable[[], list[tuple[int, str]]]
    cgroup: Path | None = None
    throttle: Path | None = None


def tree(root: int, role: Callable[[int, int], str]) -> Callable[[], list[tuple[int, str]]]:
    return lambda: [(p, role(root, p)) for p in [root, *descendants(root)]]


Snapshot = dict[str, Any]


def snapshot(groups: Sequence[Group]) -> Snapshot:
    procs: dict[str, dict[tuple[int, int], tuple[str, float]]] = {}
    cg: dict[str, float | None] = {}
    th: dict[str, float | None] = {}
    for g in groups:
        seen: dict[tuple[int, int], tuple[str, float]] = {}
        for pid, role in g.members():
            st = proc_stat(pid)
            if st is not None:
                seen[(pid, st[1])] = (role, st[0])
        procs[g.name] = seen
        cg[g.name] = read_cgroup(g.cgroup) if g.cgroup else None
        if g.throttle:
            th[g.name] = read_throttled(g.throttle)
    return {"procs": procs, "cgroup": cg, "throttled": th, "machine": machine_cpu(), "t": time.monotonic()}


def cpu_delta(before: Snapshot, after: Snapshot) -> dict[str, Any]:
    """CPU seconds per group and role between two snapshots (a process that started in between counts
    whole; one that exited in between is lost and counted in ``exited``), cgroups', the machine's."""
    out: dict[str, Any] = {"groups": {}, "cgroup": {}, "throttled": {}, "exited": {}}
    for name, now in after["procs"].items():
        then = before["procs"].get(name, {})
        roles: dict[str, float] = {}
        for key, (role, cpu) in now.items():
            roles[role] = roles.get(role, 0.0) + cpu - (then[key][1] if key in then else 0.0)
        out["groups"][name] = {r: round(v, 3) for r, v in roles.items()}
        gone = sum(1 for key in then if key not in now)
        if gone:
            out["exited"][name] = gone
        a, b = after["cgroup"].get(name), before["cgroup"].get(name)
        if a is not None and b is not None:
            out["cgroup"][name] = round(a - b, 3)
        a, b = after["throttled"].get(name), before["throttled"].get(name)
        if a is not None and b is not None:
            out["throttled"][name] = round(a - b, 3)
    out["machine"] = round(after["machine"]["busy"] - before["machine"]["busy"], 3)
    out["machine_split"] = {k: round(after["machine"][k] - v, 3) for k, v in before["machine"].items()}
    out["wall"] = round(after["t"] - before["t"], 3)
    return out


# -- the two targets ---------------------------------------------------------------------------------
@dataclass
class Target:
    name: str
    url: str
    groups: list[Group] = field(default_factory=list)


def http_get(url: str, coding: str, timeout: float = 30) -> tuple[int, bytes, dict[str, str]]:
    req = urllib.request.Request(url, headers={"Accept-Encoding": coding})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read(), {k.lower(): v for k, v in r.headers.items()}
    except urllib.error.HTTPError as e:
        return e.code, e.read(), {k.lower(): v for k, v in e.headers.items()}


def wait_ready(url: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    last: object = None
    while time.monotonic() < deadline:
        try:
            status, _, _ = http_get(url + "/readyz", "identity", timeout=5)
            if status == 200:
                return
            last = status
        except OSError as exc:
            last = exc
        time.sleep(0.3)
    raise TimeoutError(f"{url}/readyz not 200 within {timeout:.0f} s (last: {last!r})")


class BareServer:
    """``python -m server.cli serve`` on a loopback port, in its own session (stopped by its id)."""

    def __init__(self, workers: int, env_extra: dict[str, str], logdir: Path) -> None:
        self.port = free_port()
        self.workers = workers
        env = {**os.environ, **env_extra}
        env.update(
            WORLDGEN_HOST="127.0.0.1",
            WORLDGEN_PORT=str(self.port),
            WORLDGEN_WORKERS=str(workers),
            NUMBA_NUM_THREADS="1",
        )
        env.setdefault("WORLDGEN_LOG_LEVEL", "warning")
        if SRC != ROOT:  # the exported tree's kernels: its own numba cache (compiled at the first start)
            env["NUMBA_CACHE_DIR"] = run_cmd([str(SRC / "scripts/numba-cache-dir")]).stdout.strip()
        self.env = {k: v for k, v in env.items() if not k.startswith("WORLDGEN_REDIS")}
        self.log_path = logdir / "bare-server.log"
        self._log = open(self.log_path, "wb")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve"],
            cwd=SRC,
            env=self.env,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.url = f"http://127.0.0.1:{self.port}"

    def wait(self, timeout: float = 300) -> None:
        try:
            wait_ready(self.url, timeout)
        except TimeoutError:
            raise TimeoutError(f"the bare server is not ready; its log:\n{self.log_path.read_text()[-3000:]}") from None

    def stop(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self._log.close()

    def target(self) -> Target:
        return Target("bare", self.url, [Group("bare", tree(self.proc.pid, worldgen_role))])


# -- Docker ----------------------------------------------------------------------------------------
class Docker:
    """The engine a stack runs on (DOCKER_HOST in ``env``)."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env

    def __call__(self, *args: str, timeout: float = 120, check: bool = True) -> str:
        return run_cmd([DOCKER, *args], env=self.env, timeout=timeout, check=check).stdout.strip()

    def compose(self, project: str, files: Sequence[Path], *args: str, timeout: float = 300) -> str:
        fs = [a for f in files for a in ("-f", str(f))]
        return run_cmd(["docker-compose", "-p", project, *fs, *args], env=self.env, timeout=timeout).stdout.strip()

    def containers(self, project: str) -> dict[str, list[str]]:
        """service -> container ids of the running containers of compose project ``project``."""
        out: dict[str, list[str]] = {}
        fmt = '{{.ID}} {{.Label "com.docker.compose.service"}}'
        for line in self("ps", "--filter", f"label=com.docker.compose.project={project}", "--format", fmt).splitlines():
            cid, service = line.split()
            out.setdefault(service, []).append(cid)
        return {k: sorted(v) for k, v in out.items()}

    def project_on_port(self, port: int) -> str | None:
        fmt = '{{.Label "com.docker.compose.project"}}'
        names = self("ps", "--filter", f"publish={port}", "--format", fmt, check=False).split()
        return names[0] if names else None

    def pid(self, cid: str) -> int:
        return int(self("inspect", "-f", "{{.State.Pid}}", cid))

    def env_of(self, cid: str) -> dict[str, str]:
        lines = self("inspect", "-f", "{{range .Config.Env}}{{println .}}{{end}}", cid).splitlines()
        return dict(line.split("=", 1) for line in lines if "=" in line)

    def replica_metrics(self, cid: str) -> dict[str, float]:
        code = (
            "import urllib.request as u; print(u.urlopen('http://127.0.0.1:8000/metrics', timeout=10).read().decode())"
        )
        text = self("exec", cid, "python3", "-c", code, timeout=60)
        out: dict[str, float] = {}
        for line in text.splitlines():
            if line.startswith("#") or " " not in line:
                continue
            name, value = line.rsplit(" ", 1)
            with contextlib.suppress(ValueError):
                out[name] = float(value)
        return out


def engine_pids(engine_dir: str) -> list[tuple[int, str]]:
    """dockerd, containerd and the shims of the engine whose sockets are under ``engine_dir`` (each names
    it on its command line: --exec-root, --config, -address)."""
    out = []
    for pid in all_pids():
        c = comm(pid)
        if c.startswith(("dockerd", "containerd")) and any(engine_dir in a for a in cmdline(pid)):
            out.append((pid, "containerd-shim" if c.startswith("containerd-shim") else c))
    return out


def proxy_pids(port: int) -> list[tuple[int, str]]:
    """The host-side docker-proxy processes of published port ``port``."""
    out = []
    for pid in all_pids():
        if comm(pid) == "docker-proxy":
            args = cmdline(pid)
            for i, a in enumerate(args[:-1]):
                if a == "-host-port" and args[i + 1] == str(port):
                    out.append((pid, "docker-proxy"))
    return out


@dataclass
class StackInfo:
    target: Target
    replicas: list[str]
    pool_processes: int
    replica_env: dict[str, str]
    docker: Docker | None
    notes: list[str]
    project: str | None = None


def describe_stack(url: str, docker: Docker | None, project: str | None, engine_dir: str | None) -> StackInfo:
    """The stack behind ``url``: its replicas, their pool processes and the CPU groups to watch."""
    port = int(url.rsplit(":", 1)[1].rstrip("/"))
    notes: list[str] = []
    target = Target("stack", url)
    if docker is None:
        notes.append("no Docker access (DOCKER_HOST unset or unreachable): no per-process CPU for the stack")
        return StackInfo(target, [], 0, {}, None, notes)
    project = project or docker.project_on_port(port)
    if not project:
        notes.append(f"no compose project publishes port {port}: no per-process CPU for the stack")
        return StackInfo(target, [], 0, {}, docker, notes)
    services = docker.containers(project)
    replicas = services.get("worldgen", [])
    if not replicas:
        raise RuntimeError(f"compose project {project} has no running worldgen container: {services}")
    env = docker.env_of(replicas[0])
    pool = 0
    for i, cid in enumerate(replicas, 1):
        pid = docker.pid(cid)
        workers = int(docker.env_of(cid).get("WORLDGEN_WORKERS", "1"))
        pool += workers
        target.groups.append(
            Group(f"replica {i}", tree(pid, worldgen_role), cgroup_cpu_file(pid), cgroup_throttle_file(pid))
        )
    for service, label in (("nginx", "nginx"), ("redis", "Redis")):
        for cid in services.get(service, []):
            pid = docker.pid(cid)
            target.groups.append(Group(label, tree(pid, lambda _r, p: comm(p) or "?"), cgroup_cpu_file(pid)))
    if proxy_pids(port):
        target.groups.append(Group("docker-proxy", lambda: proxy_pids(port)))
    else:
        notes.append("no docker-proxy process for the port (the engine runs without the userland proxy)")
    if engine_dir is None:
        host = docker.env.get("DOCKER_HOST", "")
        if host.startswith("unix://"):
            engine_dir = str(Path(host.removeprefix("unix://")).parent)
    if engine_dir and engine_pids(engine_dir):
        target.groups.append(Group("Docker engine", lambda: engine_pids(str(engine_dir))))
    return StackInfo(target, replicas, pool, env, docker, notes, project)


# -- bring-up (--up) ---------------------------------------------------------------------------------
@contextlib.contextmanager
def engine_lock(wait: float) -> Iterator[None]:
    """The Docker tests' lock (tests/test_docker_deploy.py, engine_lock): one engine user at a time."""
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / "lock", "w") as lock:
        deadline = time.monotonic() + wait
        said = 0.0
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{CACHE / 'lock'} held by another Docker user for {wait:.0f} s") from None
                if time.monotonic() - said > 60:
                    log(f"waiting for {CACHE / 'lock'} (another Docker test or benchmark holds it)")
                    said = time.monotonic()
                time.sleep(2)
        log(f"holding {CACHE / 'lock'}")
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def lifted_nginx_conf(text: str) -> tuple[str, list[str]]:
    """docker/nginx.conf without its limit_req / limit_conn directives (the zones stay, unused)."""
    kept, dropped = [], []
    for line in text.splitlines(keepends=True):
        if re.match(r"\s*limit_(req|conn)\s", line):
            dropped.append(line.strip())
        else:
            kept.append(line)
    return "".join(kept), dropped


@contextlib.contextmanager
def stack_up(
    args: argparse.Namespace, timings: dict[str, float], notes: list[str]
) -> Iterator[tuple[str, Docker, str, str]]:
    """Lock, private engine, base image, images, compose up (limits lifted); yields (url, docker,
    project, engine dir); tears all of it down afterwards, whatever happened."""
    with engine_lock(args.lock_wait):
        state = Path(tempfile.mkdtemp(prefix="wgdock.", dir="/tmp"))  # short: a unix socket lives there
        env = {**os.environ, "WORLDGEN_DOCKER_DATA": str(CACHE / "data-root"), "WORLDGEN_DOCKER_CACHE": str(CACHE)}
        env["PATH"] = "/usr/bin:" + env.get("PATH", "")
        engine = str(SRC / "scripts/docker-engine")
        project, files = f"wgbench{os.getpid()}", [SRC / "docker/compose.yaml", state / "override.yaml"]
        docker: Docker | None = None
        up = False
        try:
            t = time.monotonic()
            out = run_cmd([engine, "start", str(state)], env=env, timeout=120).stdout
            m = re.search(r"DOCKER_HOST=(\S+)", out)
            if not m:
                raise RuntimeError(f"scripts/docker-engine start printed no DOCKER_HOST: {out}")
            env["DOCKER_HOST"] = m.group(1)
            docker = Docker(env)
            timings["engine start"] = round(time.monotonic() - t, 1)
            log(f"engine up ({env['DOCKER_HOST']})")
            # Under the lock nothing else uses this data root: whatever runs in it is a crashed run's
            # leftover (restart: unless-stopped brings it back with the engine). As the Docker tests do.
            docker("swarm", "leave", "--force", check=False)
            ids = docker("ps", "-aq").split()
            if ids:
                log(f"removing {len(ids)} leftover containers")
                docker("rm", "-f", *ids, timeout=180)
            docker("network", "prune", "-f", check=False)
            t = time.monotonic()
            run_cmd([str(SRC / "scripts/docker-base-image")], env=env, timeout=600)
            run_cmd([str(SRC / "scripts/docker-build"), "--base", BASE_IMAGE], env=env, timeout=1200)
            docker("image", "prune", "-f", check=False)
            docker("builder", "prune", "-f", "--filter", "until=168h", check=False, timeout=300)
            timings["images"] = round(time.monotonic() - t, 1)
            log(f"images built in {timings['images']} s")
            conf, dropped = lifted_nginx_conf((SRC / "docker/nginx.conf").read_text())
            if not dropped:
                notes.append("docker/nginx.conf has no limit_req/limit_conn lines to lift")
            notes.append("nginx limits lifted for the run: " + "; ".join(dropped))
            (state / "nginx-nolimit.conf").write_text(conf)
            (state / "nginx-nolimit.conf").chmod(0o644)
            (state / "override.yaml").write_text(
                'version: "2.4"\nservices:\n  nginx:\n    volumes:\n'
                f"      - {state / 'nginx-nolimit.conf'}:/etc/nginx/nginx.conf:ro\n"
            )
            port = free_port()
            env["WORLDGEN_HTTP_PORT"] = str(port)
            env["WORLDGEN_BIND"] = "127.0.0.1"
            t = time.monotonic()
            up = True
            docker.compose(project, files, "up", "-d", "--no-build")
            url = f"http://127.0.0.1:{port}"
            wait_ready(url, 120)
            code = "import urllib.request as u; print(u.urlopen('http://127.0.0.1:8000/readyz', timeout=5).status)"
            for cid in docker.containers(project).get("worldgen", []):
                deadline = time.monotonic() + 120
                while docker("exec", cid, "python3", "-c", code, check=False, timeout=30) != "200":
                    if time.monotonic() > deadline:
                        raise TimeoutError(f"replica {cid} not ready")
                    time.sleep(0.5)
            timings["compose up to ready"] = round(time.monotonic() - t, 1)
            log(f"stack {project} ready on {url}")
            yield url, docker, project, str(state)
        finally:
            if docker is not None and up:
                log("compose down")
                with contextlib.suppress(Exception):
                    run_cmd(
                        [
                            "docker-compose",
                            "-p",
                            project,
                            *[a for f in files for a in ("-f", str(f))],
                            "down",
                            "-v",
                            "--remove-orphans",
                            "-t",
                            "5",
                        ],
                        env=env,
                        timeout=180,
                        check=False,
                    )
            log("stopping the engine")
            run_cmd([engine, "stop", str(state)], env=env, timeout=180, check=False)
            shutil.rmtree(state, ignore_errors=True)


# -- phases ------------------------------------------------------------------------------------------
def measure(
    exe: str,
    target: Target,
    groups: Sequence[Group],
    paths: Sequence[str],
    coding: str,
    *,
    connections: int,
    per_connection: int = 0,
    empty_max: int = EMPTY_MESH_BYTES,
) -> dict[str, Any]:
    """GET every path once, on ``connections`` connections; with ``per_connection`` in runs of at most
    that many requests per connection (one coldget each, new connections), summed. The CPU of every
    group is read before the first run and after the last."""
    step = connections * per_connection if per_connection else len(paths)
    before = snapshot(groups)
    runs = [
        cclient.run(
            exe,
            target.url,
            paths[i : i + step],
            connections=connections,
            headers=(f"Accept-Encoding: {coding}",),
            empty_max=empty_max,
        )
        for i in range(0, len(paths), step)
    ]
    after = snapshot(groups)
    r: dict[str, Any] = {
        k: sum(x[k] for x in runs) for k in ("requests", "non_2xx", "bytes", "seconds", "empty", "cpu_s")
    }
    r["runs"] = len(runs)
    r["req_per_s"] = r["requests"] / r["seconds"] if r["seconds"] else 0.0
    r["cpu"] = cpu_delta(before, after)
    r["req_per_s"] = round(r["req_per_s"], 1)
    r["cpu_s"] = round(r["cpu_s"], 3)
    r["mean_body_bytes"] = round(r["bytes"] / r["requests"]) if r["requests"] else 0
    return r


def phase(
    exe: str, t: Target, groups: Sequence[Group], kind: str, chunk_set: dict[str, list[str]], args: argparse.Namespace
) -> dict[str, Any]:
    """One phase of a round. Hits run right after the cold zstd phase, over its first --hit-chunks URLs
    (few enough for the bare server's in-process cache to hold them; nginx's holds them all)."""
    if kind == "hits-zstd":
        subset = chunk_set["zstd"][: args.hit_chunks]
        hits = (subset * (args.hit_requests // len(subset) + 1))[: args.hit_requests]
        return measure(
            exe, t, groups, hits, "zstd", connections=args.hit_connections, per_connection=300, empty_max=args.empty_max
        )
    coding = kind.split("-")[1]
    return measure(exe, t, groups, chunk_set[coding], coding, connections=args.concurrency, empty_max=args.empty_max)


def sky_probe(target: Target, seed: str) -> dict[str, Any]:
    """A known-empty (sky) chunk in each coding: its body size and coding, vs the library's bytes."""
    out: dict[str, Any] = {}
    for coding in ("zstd", "gzip", "identity"):
        sizes = []
        for cx, cz in ((0, 0), (5, -3), (40, 17)):
            status, body, headers = http_get(target.url + MESH.format(seed=seed, x=cx, y=SKY_CY, z=cz), coding)
            if status != 200:
                raise RuntimeError(f"{target.name}: sky chunk {status}")
            sizes.append((len(body), headers.get("content-encoding", "identity")))
        out[coding] = {"bytes": [s for s, _ in sizes], "content_encoding": sorted({e for _, e in sizes})}
    return out


def walk(exe: str, stack: StackInfo, seed: str, connections: int) -> dict[str, Any]:
    """4 players, 12 steps each along x, radius 3 around them, the surface layer and the ones above and
    below; player p asks in zstd / gzip / identity (p % 3). -> nginx hit rate, replicas' view."""
    world = World(seed)
    half = CHUNK_SIZE // 2
    layer: dict[tuple[int, int], int] = {}

    def cy(x: int, z: int) -> int:
        if (x, z) not in layer:
            layer[(x, z)] = (
                world.column(x * CHUNK_SIZE + half, z * CHUNK_SIZE + half).surface_height - 1
            ) // CHUNK_SIZE
        return layer[(x, z)]

    codings = ("zstd", "gzip, deflate", "identity")
    steps: list[tuple[str, list[str]]] = []
    for p in range(4):
        for step in range(12):
            px, pz = step, p * 3  # players 3 chunks apart: their neighbourhoods overlap
            paths = []
            for dx in range(-3, 4):
                for dz in range(-3, 4):
                    c = cy(px + dx, pz + dz)
                    paths += [MESH.format(seed=seed, x=px + dx, y=c + dy, z=pz + dz) for dy in (-1, 0, 1)]
            steps.append((codings[p % 3], paths))
    names = (
        "worldgen_cache_hits_total",
        "worldgen_shared_cache_hits_total",
        "worldgen_shared_cache_misses_total",
        "worldgen_chunk_build_seconds_count",
        "worldgen_http_request_duration_seconds_count",
    )

    def totals() -> dict[str, float]:
        out = dict.fromkeys(names, 0.0)
        if stack.docker is None:
            return out
        for cid in stack.replicas:
            for key, v in stack.docker.replica_metrics(cid).items():
                base = key.split("{", 1)[0]
                if base == "worldgen_cache_hits_total" and 'kind="mesh"' not in key:
                    continue
                if base == "worldgen_chunk_build_seconds_count" and 'stage="fill"' not in key:
                    continue
                if base == "worldgen_http_request_duration_seconds_count" and "/mesh" not in key:
                    continue
                if base in out:
                    out[base] += v
        return out

    before = totals()
    requests = non_2xx = 0
    start = time.monotonic()
    for coding, paths in steps:
        r = cclient.run(exe, stack.target.url, paths, connections=connections, headers=(f"Accept-Encoding: {coding}",))
        requests += r["requests"]
        non_2xx += r["non_2xx"]
    secs = time.monotonic() - start
    after = totals()
    d = {k.removeprefix("worldgen_"): after[k] - before[k] for k in names}
    reached = d["http_request_duration_seconds_count"]
    distinct = len({(c.split(",")[0], p) for c, ps in steps for p in ps})
    out: dict[str, Any] = {
        "requests": requests,
        "non_2xx": non_2xx,
        "seconds": round(secs, 2),
        "distinct_url_codings": distinct,
        "replica_counters": d,
    }
    if stack.docker is not None and reached:
        out["reached_replicas"] = int(reached)
        out["nginx_hit_rate"] = round(1 - reached / requests, 3)
        out["replica_in_process_hits"] = round(d["cache_hits_total"] / reached, 3)
        out["replica_redis_hits"] = round(d["shared_cache_hits_total"] / reached, 3)
        out["replica_built"] = round(d["chunk_build_seconds_count"] / reached, 3)
    return out


# -- summary ------------------------------------------------------------------------------------------
def per_unit(
    phases: Sequence[dict[str, Any]], getter: Callable[[dict[str, Any]], float | None], scale: float
) -> float | None:
    """Median over rounds of getter(phase) / requests * scale."""
    vals = []
    for ph in phases:
        v = getter(ph)
        if v is not None and ph["requests"]:
            vals.append(v / ph["requests"] * scale)
    return round(statistics.median(vals), 3 if scale < 1e4 else 1) if vals else None


def role_sum(prefix: str, role: str | None) -> Callable[[dict[str, Any]], float | None]:
    def get(ph: dict[str, Any]) -> float | None:
        gs = [v for k, v in ph["cpu"]["groups"].items() if k.startswith(prefix)]
        if not gs:
            return None
        return sum(sum(g.values()) if role is None else g.get(role, 0.0) for g in gs)

    return get


def cgroup_sum(prefix: str) -> Callable[[dict[str, Any]], float | None]:
    def get(ph: dict[str, Any]) -> float | None:
        vs = [v for k, v in ph["cpu"]["cgroup"].items() if k.startswith(prefix)]
        return sum(vs) if vs else None

    return get


def nginx_others(ph: dict[str, Any]) -> float | None:
    g = ph["cpu"]["groups"].get("nginx")
    return None if g is None else sum(v for role, v in g.items() if role != "nginx")


def stack_total(ph: dict[str, Any]) -> float | None:
    groups, cg = ph["cpu"]["groups"], ph["cpu"]["cgroup"]
    if not any(k.startswith("replica") for k in groups):
        return None
    total = sum(cg.get(k, sum(v.values())) for k, v in groups.items() if k.startswith("replica"))
    return float(total + sum(sum(v.values()) for k, v in groups.items() if not k.startswith(("replica", "bare"))))


def others_per_s(ph: dict[str, Any]) -> float:
    """CPU-s/s others spent during the phase: the machine's busy time outside every watched process,
    the client and the kernel's softirq (network) work."""
    cpu = ph["cpu"]
    rest = unaccounted(ph) - float(cpu.get("machine_split", {}).get("softirq", 0.0))
    return max(0.0, rest) / float(cpu["wall"]) if cpu["wall"] else 0.0


def cost_ratio(stack: dict[str, Any], bare: dict[str, Any]) -> float | None:
    """bare CPU per chunk / stack CPU per chunk (all their processes, the client, softirq)."""
    st, bt = stack_total(stack), role_sum("bare", None)(bare)
    if st is None or bt is None or not stack["requests"] or not bare["requests"]:
        return None

    def per(total: float, ph: dict[str, Any]) -> float:
        soft = float(ph["cpu"].get("machine_split", {}).get("softirq", 0.0))
        return (total + float(ph["cpu_s"]) + soft) / int(ph["requests"])

    return per(bt, bare) / per(st, stack)


def unaccounted(ph: dict[str, Any]) -> float:
    listed = sum(sum(g.values()) for g in ph["cpu"]["groups"].values())
    return float(ph["cpu"]["machine"]) - listed - float(ph["cpu_s"])


def cpu_rows(stack_names: Sequence[str]) -> list[tuple[str, Callable[[dict[str, Any]], float | None]]]:
    rows: list[tuple[str, Callable[[dict[str, Any]], float | None]]] = [
        ("replicas: main processes (event loop, compression threads)", role_sum("replica", "main")),
        ("replicas: pool processes (builds)", role_sum("replica", "pool")),
        ("replicas: other processes (resource tracker)", role_sum("replica", "other")),
        ("replicas: their containers' cgroups (all processes, health checks)", cgroup_sum("replica")),
    ]
    rows += [(f"  {n}: main", role_sum(n, "main")) for n in stack_names]
    rows += [(f"  {n}: pool", role_sum(n, "pool")) for n in stack_names]
    rows += [
        ("nginx (master + workers)", role_sum("nginx", "nginx")),
        ("nginx container: other processes", nginx_others),
        ("Redis", role_sum("Redis", None)),
        ("docker-proxy (host side of the published port)", role_sum("docker-proxy", None)),
        ("Docker engine (dockerd, containerd, shims)", role_sum("Docker engine", None)),
        ("bare server: main process", role_sum("bare", "main")),
        ("bare server: pool processes", role_sum("bare", "pool")),
        ("bare server: other processes", role_sum("bare", "other")),
        ("stack: all its processes (replicas' cgroups, nginx, Redis, docker-proxy, engine)", stack_total),
        ("bare server: all its processes", role_sum("bare", None)),
        ("client (coldget)", lambda ph: float(ph["cpu_s"])),
        ("whole machine (/proc/stat, all processes)", lambda ph: float(ph["cpu"]["machine"])),
        ("  of it kernel: system", lambda ph: float(ph["cpu"]["machine_split"]["system"])),
        ("  of it kernel: softirq (network)", lambda ph: float(ph["cpu"]["machine_split"]["softirq"])),
        ("  of it in none of the process rows (kernel network work, other load)", unaccounted),
    ]
    return rows


def rx(v: float | None) -> str:
    return "-" if v is None else f"{v}x"


def fmt(v: float | None) -> str:
    return "-" if v is None else (f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}")


def summarize(result: dict[str, Any]) -> tuple[dict[str, Any], str]:
    phases = result["phases"]

    def sel(target: str, kind: str) -> list[dict[str, Any]]:
        return [p for p in phases if p["target"] == target and p["kind"] == kind]

    summary: dict[str, Any] = {}
    ratios: dict[str, list[float]] = {}
    for kind in ("cold-zstd", "cold-identity", "hits-zstd"):
        s, b = sel("stack", kind), sel("bare", kind)
        summary[kind] = {
            "stack_per_s": [p["req_per_s"] for p in s],
            "bare_per_s": [p["req_per_s"] for p in b],
        }
        pairs = [(x, y) for x in s for y in b if x["round"] == y["round"]]
        ratios[kind] = [round(x["req_per_s"] / y["req_per_s"], 3) for x, y in pairs if y["req_per_s"]]
        summary[kind]["ratio_per_round"] = ratios[kind]
        if ratios[kind]:
            summary[kind]["ratio_median"] = round(statistics.median(ratios[kind]), 3)
        for who, ps in (("stack", s), ("bare", b)):
            if ps:
                summary[kind][f"{who}_median_per_s"] = round(statistics.median(p["req_per_s"] for p in ps), 1)
                req = sum(p["requests"] for p in ps)
                summary[kind][f"{who}_empty_share"] = round(sum(p["empty"] for p in ps) / req, 4) if req else None
                summary[kind][f"{who}_non_2xx"] = sum(p["non_2xx"] for p in ps)
                summary[kind][f"{who}_mean_body_bytes"] = round(statistics.median(p["mean_body_bytes"] for p in ps))
        # Noise: the CPU others on this shared machine used during the phase. Under contention the
        # stack (more processes) gets a larger share of the machine than the bare server, so the
        # throughput ratio is fair only in quiet rounds; the CPU-cost ratio (what a chunk costs each,
        # client included) is the noise-robust estimate of it for a CPU-bound machine.
        quiet_max = result["args"].get("quiet_max", 0.2)
        noise = {(p["target"], p["round"]): others_per_s(p) for p in s + b}
        summary[kind]["others_cpu_per_s"] = {f"{t} {r}": round(v, 2) for (t, r), v in noise.items()}
        quiet = [
            x["round"] for x, y in pairs if max(noise[("stack", x["round"])], noise[("bare", y["round"])]) <= quiet_max
        ]
        summary[kind]["quiet_rounds"] = quiet
        qr = [x["req_per_s"] / y["req_per_s"] for x, y in pairs if x["round"] in quiet and y["req_per_s"]]
        summary[kind]["ratio_median_quiet"] = round(statistics.median(qr), 3) if qr else None
        if not kind.startswith("hits"):
            cost = [c for c in (cost_ratio(x, y) for x, y in pairs) if c is not None]
            summary[kind]["cpu_cost_ratio_per_round"] = [round(c, 3) for c in cost]
            summary[kind]["cpu_cost_ratio_median"] = round(statistics.median(cost), 3) if cost else None
    target = result["args"]["target_ratio"]
    z = summary["cold-zstd"]
    if len(z.get("quiet_rounds", [])) >= 2:
        basis, median = f"the {len(z['quiet_rounds'])} quiet rounds", z["ratio_median_quiet"]
    else:
        basis, median = "all rounds (too few quiet ones: noisy, see the CPU-cost ratio)", z.get("ratio_median")
    summary["target"] = {
        "ratio": target,
        "basis": basis,
        "median": median,
        "met": None if median is None else median >= target,
    }
    result["summary"] = summary

    # markdown
    a = result["args"]
    git = result["git"]
    if git.get("rev"):
        code = f"git revision {git['rev'][:10]} (`--rev {a['rev']}`, exported: no uncommitted changes)"
    else:
        code = f"the work tree at {git['head'][:10]}{' + uncommitted changes' if git['dirty'] else ''}"
    md = [f"## bench_deploy.py, {result['date']} (load average before: {result['loadavg_before']})", ""]
    md.append(
        f"Chunks: {a['side']}x{a['side']} = {result['chunks_per_round']} surface chunks per round (layers "
        f"{result['layers_round0']} in round 0), closed loop on {a['concurrency']} connections, coldget client; "
        f"stack: {len(result['stack']['replicas'])} replicas, {result['stack']['pool_processes']} pool processes in "
        f"all; bare: `worldgen serve` with WORLDGEN_WORKERS={result['bare_workers']}. Code: {code}."
    )
    md += [
        "",
        "| round | seed | stack zstd chunks/s | bare zstd chunks/s | ratio | stack identity | bare identity "
        "| ratio | nginx hits req/s | bare hits req/s | others' CPU-s/s (stack / bare zstd) | CPU-cost ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in range(result["rounds_done"]):

        def rate(target: str, kind: str, r: int = r) -> float | None:
            ps = [p for p in phases if p["target"] == target and p["kind"] == kind and p["round"] == r]
            return ps[0]["req_per_s"] if ps else None

        cells = [str(r), f"`{result['seeds'][r]['zstd']}`"]
        for kind in ("cold-zstd", "cold-identity"):
            rs, rb = rate("stack", kind), rate("bare", kind)
            cells += [fmt(rs), fmt(rb), f"{rs / rb:.2f}x" if rs and rb else "-"]
        cells += [fmt(rate("stack", "hits-zstd")), fmt(rate("bare", "hits-zstd"))]
        noise = summary["cold-zstd"]["others_cpu_per_s"]
        cells.append(f"{noise.get(f'stack {r}', '-')} / {noise.get(f'bare {r}', '-')}")
        zs = [p for p in phases if p["kind"] == "cold-zstd" and p["round"] == r]
        pair = [p for p in zs if p["target"] == "stack"], [p for p in zs if p["target"] == "bare"]
        c = cost_ratio(pair[0][0], pair[1][0]) if pair[0] and pair[1] else None
        cells.append("-" if c is None else f"{c:.2f}x")
        md.append("| " + " | ".join(cells) + " |")
    z = summary["cold-zstd"]
    md += [
        "",
        f"**Cold zstd surface chunks: stack {fmt(z.get('stack_median_per_s'))}/s, bare "
        f"{fmt(z.get('bare_median_per_s'))}/s (medians), ratio per round {z.get('ratio_per_round')}, median "
        f"{z.get('ratio_median')}x; on {summary['target']['basis']}: {summary['target']['median']}x, target >= "
        f"{target}x {'met' if summary['target']['met'] else 'NOT met'}.** Identity: median ratio "
        f"{summary['cold-identity'].get('ratio_median')}x.",
        "",
        f"Quiet rounds (others used at most {a.get('quiet_max', 0.2)} CPU-s/s in both zstd phases): "
        f"{z.get('quiet_rounds')}, their median ratio {rx(z.get('ratio_median_quiet'))}. CPU-cost ratio (bare CPU "
        f"per cold zstd chunk / the stack's, all processes, client and softirq included; what the throughput "
        f"ratio comes to on a quiet CPU-bound machine): median {rx(z.get('cpu_cost_ratio_median'))} (identity "
        f"{rx(summary['cold-identity'].get('cpu_cost_ratio_median'))}). On a busy machine the stack's many processes "
        "get a larger share of the CPU than the bare server's few, which flatters the stack's throughput.",
    ]
    md.append("")
    md.append(
        f"Empty bodies (200, at most {result.get('empty_max_bytes', EMPTY_MESH_BYTES)} bytes: an empty mesh): "
        + ", ".join(
            f"{kind} {who} {summary[kind].get(f'{who}_empty_share')}"
            for kind in ("cold-zstd", "cold-identity")
            for who in ("stack", "bare")
        )
        + f". Mean body: zstd {summary['cold-zstd'].get('stack_mean_body_bytes')} B, identity "
        f"{summary['cold-identity'].get('stack_mean_body_bytes')} B. Sky probe (empty chunk) sizes: "
        + "; ".join(f"{c} {v['bytes']} as {v['content_encoding']}" for c, v in result["sky_probe"]["stack"].items())
        + "."
    )
    non2xx = sum(p["non_2xx"] for p in phases)
    if non2xx:
        md.append(f"\n**{non2xx} non-2xx responses** (see the JSON).")
    md += [
        "",
        "CPU per request, median over rounds (ms per cold chunk; us per hit):",
        "",
        "| process | stack zstd | stack identity | bare zstd | bare identity | nginx hit (us) | bare hit (us) |",
        "|---|---|---|---|---|---|---|",
    ]
    names = sorted({g for p in phases if p["target"] == "stack" for g in p["cpu"]["groups"] if g.startswith("replica")})
    cols = [
        ("stack", "cold-zstd", 1e3),
        ("stack", "cold-identity", 1e3),
        ("bare", "cold-zstd", 1e3),
        ("bare", "cold-identity", 1e3),
        ("stack", "hits-zstd", 1e6),
        ("bare", "hits-zstd", 1e6),
    ]
    cpu_table: dict[str, dict[str, float | None]] = {}
    for label, get in cpu_rows(names):
        vals = [per_unit(sel(t, k), get, sc) for t, k, sc in cols]
        if all(v is None or v == 0 for v in vals):
            continue
        cpu_table[label.strip()] = {f"{t} {k}": v for (t, k, _), v in zip(cols, vals, strict=True)}
        md.append(f"| {label} | " + " | ".join(fmt(v) for v in vals) + " |")
    summary["cpu_per_request"] = cpu_table
    if result["background"]:
        bgs = [b["machine_cpu_per_s"] for b in result["background"]]
        summary["background_cpu_per_s"] = bgs
        md += [
            "",
            f"Background, nothing under load ({a['idle_seconds']} s before each round): {bgs} CPU-s/s busy "
            f"of the machine's {result['cpus']} (other work on the machine, health checks).",
        ]
    throttled = []
    for kind in ("cold-zstd", "cold-identity"):
        for ph in sel("stack", kind):
            th = ph["cpu"]["throttled"]
            if th and ph["cpu"]["wall"]:
                throttled.append((kind, max(th.values()) / ph["cpu"]["wall"]))
    if throttled:
        summary["replica_throttled_share"] = throttled
        md += [
            "",
            "Replicas held back by their CPU limit (cgroup throttled time / phase time, the most throttled "
            f"replica in the most throttled cold phase): {max(v for _, v in throttled):.3f}.",
        ]
    if result.get("walk"):
        w = result["walk"]
        md += [
            "",
            f"Walk (4 players x 12 steps, radius 3, 3 layers around the surface, zstd/gzip/identity): "
            f"{w['requests']} requests, nginx hit rate {w.get('nginx_hit_rate')}; of the "
            f"{w.get('reached_replicas')} that reached the replicas: in-process hits "
            f"{w.get('replica_in_process_hits')}, Redis hits {w.get('replica_redis_hits')}, built "
            f"{w.get('replica_built')}.",
        ]
    ends = result.get("replica_counters_end")
    if ends:

        def total(prefix: str) -> int:
            return int(sum(v for k, v in ends.items() if k.startswith(prefix)))

        md += [
            "",
            f"The replicas over the whole run (their /metrics, summed): Redis lookups "
            f"{total('worldgen_shared_cache_hits_total') + total('worldgen_shared_cache_misses_total')}, errors "
            f"{total('worldgen_shared_cache_errors_total')}, served without Redis (degraded) "
            f"{total('worldgen_shared_cache_degraded_total')}, breaker trips "
            f"{total('worldgen_shared_cache_breaker_trips_total')}, refused as overloaded "
            f"{total('worldgen_overloaded_total')}, worker restarts {total('worldgen_worker_restarts_total')}.",
        ]
    if result.get("nginx_tmpfs_used_mb"):
        md += [
            "",
            f"nginx's /tmp (proxy cache, tmpfs of 2200 MB) after each stack round, MB: "
            f"{result['nginx_tmpfs_used_mb']}"
            + (" (nginx restarted before each round)." if a["restart_nginx"] else "."),
        ]
    if result["notes"]:
        md += ["", "Notes: " + " ".join(f"{n}." for n in result["notes"])]
    return summary, "\n".join(md) + "\n"


# -- main ---------------------------------------------------------------------------------------------
def git_info() -> dict[str, Any]:
    head = run_cmd(["git", "rev-parse", "HEAD"], check=False).stdout.strip()
    dirty = run_cmd(["git", "status", "--porcelain", "--untracked-files=no"], check=False).stdout.strip()
    return {"head": head, "dirty": bool(dirty)}


def bench(
    args: argparse.Namespace,
    url: str,
    docker: Docker | None,
    project: str | None,
    engine_dir: str | None,
    result: dict[str, Any],
    workdir: Path,
) -> None:
    exe = cclient.build(workdir)
    stack = describe_stack(url, docker, project, engine_dir)
    result["notes"] += stack.notes
    workers = args.bare_workers or stack.pool_processes
    if not workers:
        workers = 2
        result["notes"].append("the stack's pool processes are unknown: the bare server gets 2 (--bare-workers)")
    result["bare_workers"] = workers
    # the bare server mirrors the replicas' settings, except the ones that make it a replica of a stack
    skip = ("WORLDGEN_HOST", "WORLDGEN_PORT", "WORLDGEN_WORKERS", "WORLDGEN_FORWARDED_ALLOW_IPS", "WORLDGEN_JSON_LOGS")
    env_extra = {
        k: v
        for k, v in stack.replica_env.items()
        if k.startswith("WORLDGEN_") and not k.startswith(skip) and not k.startswith("WORLDGEN_REDIS")
    }
    result["bare_env"] = env_extra
    result["stack"] = {
        "url": url,
        "replicas": stack.replicas,
        "pool_processes": stack.pool_processes,
        "groups": [g.name for g in stack.target.groups],
    }
    bare = BareServer(workers, env_extra, workdir)
    try:
        bare.wait()
        bt = bare.target()
        groups = [*stack.target.groups, *bt.groups]  # every phase watches both: the idle one's cost shows
        result["bare"] = {"url": bare.url, "processes": len(bt.groups[0].members())}
        log(f"bare server ready on {bare.url} ({workers} pool processes); stack groups: {result['stack']['groups']}")
        stamp = f"deploy{int(time.time())}"
        # warm-up: connections, DNS in nginx, the first requests' allocations; then the sky probe
        warm = surface_paths(f"{stamp}-warm", 8)
        for t in (stack.target, bt):
            for coding in CODINGS:
                cclient.run(exe, t.url, warm, connections=args.concurrency, headers=(f"Accept-Encoding: {coding}",))
        result["sky_probe"] = {t.name: sky_probe(t, f"{stamp}-warm") for t in (stack.target, bt)}
        # The empty-body threshold: the empty mesh as served (identity), which must be what the library
        # makes and no smaller than the compressed ones.
        served = {max(p["identity"]["bytes"]) for p in result["sky_probe"].values()}
        local = len(World(f"{stamp}-warm").chunk_mesh(0, SKY_CY, 0))
        if len(served) != 1 or (served != {local} and SRC == ROOT):
            raise RuntimeError(f"empty meshes: served {served} bytes, the library's {local}: different wire formats?")
        local = served.pop()
        args.empty_max = local
        if local != EMPTY_MESH_BYTES:
            result["notes"].append(f"an empty mesh is {local} bytes here, not {EMPTY_MESH_BYTES}")
        for t, probe in result["sky_probe"].items():
            if max(max(v["bytes"]) for v in probe.values()) > local:
                raise RuntimeError(f"{t}: a compressed empty chunk is larger than the {local}-byte identity: {probe}")
        result["empty_max_bytes"] = local
        log(f"sky probe: {result['sky_probe']['stack']}")
        # every round's chunk set, computed before any phase runs (same columns, new seeds)
        seeds, sets = [], []
        for r in range(args.rounds):
            s = {c: f"{stamp}-r{r}-{c[0]}" for c in CODINGS}
            seeds.append(s)
            sets.append({c: surface_paths(s[c], args.side) for c in CODINGS})
        result["seeds"] = seeds
        result["chunks_per_round"] = args.side * args.side
        result["layers_round0"] = layer_histogram(sets[0]["zstd"])
        deadline = time.monotonic() + args.max_seconds
        for r in range(args.rounds):
            if time.monotonic() > deadline:
                result["notes"].append(f"stopped after {r} rounds: --max-seconds {args.max_seconds} reached")
                break
            if args.restart_nginx and stack.docker is not None and stack.project:
                # an empty proxy cache each round: its tmpfs (2200 MB, max_size 2g) overflows under a few
                # rounds of cold bodies and nginx then drops connections (seen here). The container's pids
                # (and the port's docker-proxy) change: find them again.
                for cid in stack.docker.containers(stack.project).get("nginx", []):
                    stack.docker("restart", "-t", "5", cid, timeout=120)
                wait_ready(url, 120)
                stack = describe_stack(url, docker, stack.project, engine_dir)
                groups = [*stack.target.groups, *bt.groups]
            idle = snapshot(groups)  # nothing under load: the machine's background (others' work, health checks)
            time.sleep(args.idle_seconds)
            bg = cpu_delta(idle, snapshot(groups))
            background = round(bg["machine"] / bg["wall"], 3)
            result["background"].append({"round": r, "machine_cpu_per_s": background, "cpu": bg})
            log(f"round {r} background: {background:.2f} CPU-s/s busy with nothing under load")
            for t in (stack.target, bt):
                for kind in ("cold-zstd", "hits-zstd", "cold-identity"):
                    if kind == "hits-zstd" and args.hit_requests <= 0:
                        continue
                    ph = phase(exe, t, groups, kind, sets[r], args)
                    ph.update(target=t.name, kind=kind, round=r, seed=seeds[r][kind.split("-")[1]])
                    ph["background_cpu"] = round(background * ph["cpu"]["wall"], 3)
                    result["phases"].append(ph)
                    unit = "req/s" if kind.startswith("hits") else "chunks/s"
                    log(
                        f"round {r} {t.name:5} {kind:13}: {ph['req_per_s']:8.1f} {unit}, {ph['empty']} empty, "
                        f"{ph['non_2xx']} non-2xx, client {ph['cpu_s']:.2f} s CPU"
                    )
            if stack.docker is not None and stack.project:
                for cid in stack.docker.containers(stack.project).get("nginx", []):
                    df = stack.docker("exec", cid, "df", "-m", "/tmp", check=False, timeout=30).splitlines()
                    if len(df) > 1:
                        result["nginx_tmpfs_used_mb"].append(int(df[-1].split()[2]))
            result["rounds_done"] = r + 1
        if args.walk:
            log("walk")
            result["walk"] = walk(exe, stack, f"{stamp}-walk", args.concurrency)
            log(f"walk: {result['walk']}")
        if stack.docker is not None:  # the replicas' own view of the whole run: Redis trouble, refusals
            counters: dict[str, float] = {}
            for cid in stack.replicas:
                for key, v in stack.docker.replica_metrics(cid).items():
                    if key.startswith(
                        ("worldgen_shared_cache_", "worldgen_overloaded", "worldgen_worker_restarts")
                    ) and ("_total" in key or "breaker_state" in key):
                        counters[key] = counters.get(key, 0.0) + v
            result["replica_counters_end"] = counters
    except Exception:
        if stack.docker is not None and stack.project:  # what nginx saw, before the stack goes away
            for cid in stack.docker.containers(stack.project).get("nginx", []):
                logs = run_cmd([DOCKER, "logs", "--tail", "20", cid], env=stack.docker.env, check=False, timeout=30)
                log(f"nginx's last log lines:\n{logs.stdout}{logs.stderr}")
        raise
    finally:
        bare.stop()


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--url", default="http://127.0.0.1:8080", help="a running stack's nginx (default %(default)s)")
    where.add_argument("--up", action="store_true", help="bring a stack up on a private engine, run, tear it down")
    ap.add_argument("--project", help="the running stack's compose project (default: the one publishing --url's port)")
    ap.add_argument(
        "--bare-workers", type=int, default=0, help="the bare server's pool processes (default: the stack's)"
    )
    ap.add_argument("--rounds", type=int, default=5, help="pairs of rounds (stack, bare), each on new seeds")
    ap.add_argument("--side", type=int, default=48, help="chunk columns per side of the grid (side^2 chunks a round)")
    ap.add_argument("--concurrency", type=int, default=16, help="connections in the cold phases")
    ap.add_argument("--hit-requests", type=int, default=28800, help="requests in a hit phase (0: none)")
    ap.add_argument("--hit-connections", type=int, default=32)
    ap.add_argument("--hit-chunks", type=int, default=256, help="distinct URLs in the hit phases")
    ap.add_argument("--no-walk", dest="walk", action="store_false")
    ap.add_argument(
        "--restart-nginx",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="restart nginx (an empty proxy cache) before each round; default: with --up only",
    )
    ap.add_argument("--quiet-max", type=float, default=0.2, help="others' CPU-s/s for a round to count as quiet")
    ap.add_argument("--idle-seconds", type=float, default=2.0, help="background CPU sample before each round")
    ap.add_argument("--target-ratio", type=float, default=0.6, help="stack / bare cold zstd chunks/s to meet")
    ap.add_argument("--max-seconds", type=float, default=1200, help="no new round starts after this")
    ap.add_argument("--lock-wait", type=float, default=3600, help="--up: seconds to wait for the Docker lock")
    ap.add_argument(
        "--rev", help="build the images (--up) and run the bare server from this git revision (default: the work tree)"
    )
    ap.add_argument("--from-json", type=Path, help="only summarize an earlier run's JSON (markdown, no run)")
    ap.add_argument("--json", type=Path, help="also write the JSON here")
    ap.add_argument("--markdown", type=Path, help="write the markdown summary here (default: stderr)")
    args = ap.parse_args()
    if not args.up and urllib.parse.urlsplit(args.url).hostname not in ("127.0.0.1", "localhost"):
        ap.error("loopback only: --url must be http://127.0.0.1:PORT")
    if args.from_json:
        _, md = summarize(json.loads(args.from_json.read_text()))
        if args.markdown:
            args.markdown.write_text(md)
        else:
            print(md)
        return 0
    if args.restart_nginx is None:
        args.restart_nginx = args.up
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # finally blocks tear everything down

    load = Path("/proc/loadavg").read_text().split()[:3]
    result: dict[str, Any] = {
        "date": datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "loadavg_before": " ".join(load),
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "git": git_info(),
        "cpus": os.cpu_count(),
        "notes": [],
        "phases": [],
        "background": [],
        "nginx_tmpfs_used_mb": [],
        "rounds_done": 0,
        "timings": {},
    }
    with tempfile.TemporaryDirectory(prefix="bench_deploy.") as tmp:
        if args.rev:
            global SRC
            SRC = Path(tmp) / "src"
            SRC.mkdir()
            archive = subprocess.run(
                ["git", "-C", str(ROOT), "archive", "--format=tar", args.rev],
                capture_output=True,
                check=True,
                timeout=120,
            ).stdout
            subprocess.run(["tar", "-x", "-C", str(SRC)], input=archive, check=True, timeout=120)
            result["git"]["rev"] = run_cmd(["git", "rev-parse", args.rev]).stdout.strip()
            result["notes"].append(
                f"images and the bare server from git revision {args.rev} (an export, not the work tree)"
            )
            log(f"exported {args.rev} to {SRC}")
        if args.up:
            with stack_up(args, result["timings"], result["notes"]) as (url, docker, project, engine_dir):
                bench(args, url, docker, project, engine_dir, result, Path(tmp))
        else:
            running: Docker | None = Docker(dict(os.environ)) if os.environ.get("DOCKER_HOST") else None
            if running is not None:
                try:
                    running("version", timeout=20)
                except (RuntimeError, subprocess.TimeoutExpired):
                    running = None
            bench(args, args.url.rstrip("/"), running, args.project, None, result, Path(tmp))
    result["loadavg_after"] = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    _, md = summarize(result)
    if args.markdown:
        args.markdown.write_text(md)
    else:
        print(md, file=sys.stderr)
    text = json.dumps(result, indent=1)
    if args.json:
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
