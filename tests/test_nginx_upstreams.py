"""nginx's connections to the replicas (issue 16, item 3): docker/nginx.conf's `upstream worldgen`
(real nginx on loopback) in front of the real server, reached through counting TCP relays, and the
image's replica watcher (docker/nginx/upstreams.sh) fed addresses from a file instead of Docker's DNS.

- nginx keeps its connections to a replica alive: many requests, few connections;
- the watcher rewrites the upstream's include file and reloads nginx when the addresses change
  (added, removed), and does neither when they do not;
- requests keep succeeding while the set changes, a listed address is dead, and nginx reloads;
  the proxy cache survives the reloads.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
import shlex
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
from nginx_fixtures import RunningNginx, start_nginx
from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

pytestmark = pytest.mark.external

WATCHER = Path(__file__).resolve().parent.parent / "docker" / "nginx" / "upstreams.sh"
INTERVAL = 0.2  # the watcher's lookup interval here (1 s in the image)
# one client address sends all of these tests' requests: lift the per-address rate limit
NO_RATE_LIMIT = {"limit_req_zone $wg_client zone=perclient:10m": "rate=100000r/s"}
MESH = "/v1/worlds/upstreams-{}/chunks/{}/0/{}/mesh"


class CountingRelay:
    """A TCP relay on ``host:port`` to ``target`` that counts the connections it accepts: a replica
    as nginx sees it, with its connection count."""

    def __init__(self, host: str, port: int, target: tuple[str, int]) -> None:
        self.target = target
        self.accepted = 0
        self._lock = threading.Lock()
        self._socks: set[socket.socket] = set()
        self._listener = socket.create_server((host, port))
        self.address = f"{host}:{self._listener.getsockname()[1]}"
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            upstream = socket.create_connection(self.target)
            with self._lock:
                self.accepted += 1
                self._socks |= {client, upstream}
            done: list[int] = []
            for src, dst in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(src, dst, client, upstream, done), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket, a: socket.socket, b: socket.socket,
              done: list[int]) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass
        with contextlib.suppress(OSError):
            dst.shutdown(socket.SHUT_WR)  # pass the half-close on
        with self._lock:
            done.append(1)
            if len(done) == 2:  # both directions ended: the connection is over
                for s in (a, b):
                    s.close()
                    self._socks.discard(s)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._listener.shutdown(socket.SHUT_RDWR)  # wakes accept()
        self._listener.close()
        self._thread.join(timeout=5)
        with self._lock:
            for s in self._socks:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)


def relays_on_one_port(hosts: list[str], target: tuple[str, int]) -> list[CountingRelay]:
    """One relay per loopback address, all on the same port (the watcher gives every address one
    port, as Docker's DNS gives every replica's address with the service's port)."""
    for _ in range(20):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        relays: list[CountingRelay] = []
        try:
            for h in hosts:
                relays.append(CountingRelay(h, port, target))
            return relays
        except OSError:
            for r in relays:
                r.close()
    raise RuntimeError("no port free on every loopback address")


def wait_for(what: str, cond: Callable[[], bool], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"not within {timeout} s: {what}"
        time.sleep(0.02)


def _target(server: RunningServer) -> tuple[str, int]:  # noqa: F811
    host, port = server.url.removeprefix("http://").rsplit(":", 1)
    return host, int(port)


def test_nginx_keeps_its_connections_to_a_replica_alive(
    server: RunningServer, tmp_path: Path  # noqa: F811
) -> None:
    """Requests through nginx, one after another and 8 at a time, new chunks (nginx misses) and
    uncached routes: each one reaches the replica, and they all share a few connections (before
    `keepalive`, nginx opened one per request)."""
    relay = CountingRelay("127.0.0.1", 0, _target(server))
    proxy = start_nginx(relay.address, tmp_path, NO_RATE_LIMIT)
    try:
        sent = 0
        with httpx.Client(base_url=proxy.url, timeout=30) as client:
            for _ in range(120):
                r = client.get("/v1/info")
                assert r.status_code == 200, r.text
                sent += 1
            for i in range(40):
                r = client.get(MESH.format("seq", i, 0), headers={"Accept-Encoding": "zstd"})
                assert r.status_code == 200 and r.headers["x-cache-status"] == "MISS", r.headers
                sent += 1

        def fetch(i: int) -> int:
            with httpx.Client(base_url=proxy.url, timeout=30) as c:
                codes = [c.get(MESH.format("par", i, z)).status_code for z in range(10)]
                codes += [c.get("/v1/info").status_code for _ in range(10)]
                return sum(code == 200 for code in codes)

        with concurrent.futures.ThreadPoolExecutor(8) as pool:
            ok = sum(pool.map(fetch, range(8)))
        assert ok == 160
        sent += 160
        # at most one connection per request in progress at once (8), per nginx worker
        workers = len(proxy.worker_pids())
        assert 1 <= relay.accepted <= 8 * workers, f"{relay.accepted} connections for {sent} requests"
        assert relay.accepted * 10 <= sent, f"{relay.accepted} connections for {sent} requests"
    finally:
        proxy.stop()
        relay.close()


@dataclass
class Watched:
    """nginx, its replica watcher fed from ``dns`` (a file of `getent ahostsv4`-like lines), and a
    relay per address the test may list."""

    proxy: RunningNginx
    dns: Path
    relays: dict[str, CountingRelay]
    port: int
    watcher: subprocess.Popen[bytes]
    log: Path

    def resolve_to(self, *hosts: str) -> None:
        tmp = self.dns.with_suffix(".tmp")
        tmp.write_text("".join(f"{h} STREAM tasks.worldgen\n" for h in hosts))
        tmp.replace(self.dns)

    def lines(self) -> list[str]:
        return [x for x in self.proxy.upstreams_file.read_text().splitlines() if x.startswith("server ")]

    def servers(self) -> list[str]:
        """The servers of the upstream's include file, but the placeholder (marked down)."""
        return sorted(x.split()[1] for x in self.lines() if " down;" not in x)

    def reloads(self) -> int:
        return self.log.read_text().count("servers now")

    def change(self, *hosts: str) -> None:
        """List ``hosts`` in the fake DNS and wait until nginx runs with exactly them: the file
        says so, the watcher has reloaded nginx once, and none of the workers of before is left."""
        before, reloads = set(self.proxy.worker_pids()), self.reloads()
        self.resolve_to(*hosts)
        want = sorted(f"{h}:{self.port}" for h in hosts)
        wait_for(f"servers {want} (file: {self.lines()})", lambda: self.servers() == want)
        wait_for("the watcher's reload", lambda: self.reloads() == reloads + 1)
        wait_for("nginx's new workers", lambda: bool(self.proxy.worker_pids())
                 and not set(self.proxy.worker_pids()) & before)


@pytest.fixture()
def watched(server: RunningServer, tmp_path: Path) -> Iterator[Watched]:  # noqa: F811
    hosts = ["127.0.0.1", "127.0.0.2"]
    relays = relays_on_one_port(hosts, _target(server))
    port = int(relays[0].address.rsplit(":", 1)[1])
    proxy = start_nginx([], tmp_path, NO_RATE_LIMIT)  # no server yet: one marked down
    dns = tmp_path / "dns.txt"
    dns.write_text("")
    log = tmp_path / "watcher.log"
    env = {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "WG_UPSTREAM_FILE": str(proxy.upstreams_file),
        "WG_UPSTREAM_PORT": str(port),
        "WG_UPSTREAM_INTERVAL": str(INTERVAL),
        "WG_UPSTREAM_RESOLVE": f"cat {shlex.quote(str(dns))}",
        "WG_UPSTREAM_RELOAD": shlex.join(proxy.reload_command()),
    }
    # as the image's entrypoint does: one lookup (nothing yet: the placeholder), then the watcher
    subprocess.run(["sh", str(WATCHER), "once"], env=env, check=True, timeout=30)
    subprocess.run(proxy.reload_command(), check=True, timeout=30)
    wait_for("the placeholder loaded", lambda: len(proxy.worker_pids()) > 0)
    with open(log, "wb") as out:
        watcher = subprocess.Popen(["sh", str(WATCHER), "watch"], env=env, stdout=out, stderr=out)
    w = Watched(proxy, dns, {r.address.rsplit(":", 1)[0]: r for r in relays}, port, watcher, log)
    try:
        yield w
    finally:
        watcher.kill()
        watcher.wait(10)
        proxy.stop()
        for r in relays:
            r.close()


def test_the_watcher_follows_added_and_removed_addresses(watched: Watched) -> None:
    w = watched
    a, b = w.relays["127.0.0.1"], w.relays["127.0.0.2"]
    with httpx.Client(base_url=w.proxy.url, timeout=30) as client:
        # nothing resolves: the placeholder stays, nginx answers 502 at once, nothing is reloaded
        time.sleep(5 * INTERVAL)
        assert w.reloads() == 0 and w.servers() == [] and len(w.lines()) == 1, w.lines()
        t = time.monotonic()
        assert client.get("/v1/info").status_code == 502
        assert time.monotonic() - t < 0.5

        w.change("127.0.0.1")
        assert client.get("/v1/info").status_code == 200
        assert a.accepted >= 1 and b.accepted == 0

        w.change("127.0.0.2", "127.0.0.1")  # added (listed in any order)
        for _ in range(20):
            assert client.get("/v1/info").status_code == 200
        assert b.accepted >= 1, "the added address gets requests"

        w.change("127.0.0.2")  # removed
        a_before, b_before = a.accepted, b.accepted
        for _ in range(20):
            assert client.get("/v1/info").status_code == 200
        # the new workers have no kept-alive connections: any request sent to a would open one
        assert a.accepted == a_before, "the removed address still gets requests"
        assert b.accepted > b_before

        # unchanged answers (in another order, with other fields): no rewrite, no reload
        reloads, mtime, workers = w.reloads(), w.proxy.upstreams_file.stat().st_mtime_ns, w.proxy.worker_pids()
        w.dns.write_text("127.0.0.2 DGRAM\n127.0.0.2 STREAM tasks.worldgen\n127.0.0.2 RAW\n")
        time.sleep(6 * INTERVAL)
        assert w.reloads() == reloads
        assert w.proxy.upstreams_file.stat().st_mtime_ns == mtime
        assert w.proxy.worker_pids() == workers

        # a lookup that finds nothing keeps the servers nginx has
        w.resolve_to()
        time.sleep(6 * INTERVAL)
        assert w.servers() == [f"127.0.0.2:{w.port}"] and w.reloads() == reloads
        assert "resolves to nothing" in w.log.read_text()
        assert client.get("/v1/info").status_code == 200
    assert w.reloads() == 3, w.log.read_text()


def test_requests_keep_succeeding_while_the_replica_set_changes(watched: Watched) -> None:
    """A client sends requests without pause (new chunks, uncached routes, and a chunk nginx has
    cached) while the addresses change every ~0.5 s, one listed address at times being dead (nothing
    listens on 127.0.0.3): no request fails, and the cached chunk stays a hit across the reloads."""
    w = watched
    w.change("127.0.0.1")
    cached = MESH.format("cached", 0, 0)
    with httpx.Client(base_url=w.proxy.url, timeout=30) as c:
        assert c.get(cached).headers["x-cache-status"] == "MISS"
    failures: list[str] = []
    statuses: dict[str, int] = {}
    stop = threading.Event()

    def client() -> None:
        # a connection per request: nginx's old workers close idle client connections when they
        # are replaced, and a request racing that close is the client's to retry, not this test's
        limits = httpx.Limits(max_keepalive_connections=0)
        with httpx.Client(base_url=w.proxy.url, timeout=30, limits=limits) as c:
            i = 0
            while not stop.is_set():
                i += 1
                path = [MESH.format("churn", i, 0), "/v1/info", cached][i % 3]
                try:
                    r = c.get(path)
                except httpx.HTTPError as exc:
                    failures.append(f"{path}: {exc!r}")
                    continue
                kind = "cached" if path == cached else "other"
                statuses[kind] = statuses.get(kind, 0) + 1
                if r.status_code != 200:
                    failures.append(f"{path}: {r.status_code} {r.text[:100]}")
                elif path == cached and r.headers["x-cache-status"] != "HIT":
                    failures.append(f"{path}: {r.headers['x-cache-status']} after a reload")

    sets = [
        ("127.0.0.1", "127.0.0.2"),
        ("127.0.0.2",),
        ("127.0.0.2", "127.0.0.3"),  # a dead one listed: refused, retried on the other
        ("127.0.0.1", "127.0.0.3"),
        ("127.0.0.1", "127.0.0.2"),
        ("127.0.0.1",),
    ]
    thread = threading.Thread(target=client, daemon=True)
    thread.start()
    try:
        for hosts in sets:
            w.change(*hosts)
            time.sleep(0.3)
    finally:
        stop.set()
        thread.join(timeout=60)
    assert not failures, failures[:10]
    assert w.reloads() == 1 + len(sets)
    assert sum(statuses.values()) >= 3 * len(sets), statuses  # the client kept going throughout
    assert w.relays["127.0.0.2"].accepted >= 1
