"""The deployment's nginx (docker/nginx.conf) run on loopback in front of a server (tests, benchmarks).

The configuration is the shipped one with only what a loopback run needs changed: its listen address,
the paths under /tmp (into ``prefix``), and, where a test says so, shorter timeouts (``overrides``:
directive -> value) or extra ``http`` directives (``http_extra``). The upstream's servers, which the
image's watcher (docker/nginx/upstreams.sh) writes from Docker's DNS, are written here from the
loopback addresses given (``upstream``: one ``host:port`` or several) into the same include file.
A configuration of before that file (``conf``: one that proxies to ``tasks.worldgen:8000`` by name)
gets the first address in place of that name.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import httpx

NGINX_CONF = Path(__file__).resolve().parent.parent / "docker" / "nginx.conf"
UPSTREAMS_FILE = "nginx-upstreams.conf"
"""The upstream's include file (``/tmp/nginx-upstreams.conf`` in the image), under the prefix here."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class RunningNginx:
    url: str
    port: int
    process: subprocess.Popen[bytes]
    error_log: Path
    prefix: Path
    conf: Path

    @property
    def upstreams_file(self) -> Path:
        return self.prefix / UPSTREAMS_FILE

    def reload_command(self) -> list[str]:
        """What the watcher runs to reload this nginx (``nginx -s reload`` for its prefix and conf)."""
        return [_nginx(), "-q", "-p", str(self.prefix), "-c", str(self.conf), "-e", str(self.error_log),
                "-s", "reload"]

    def worker_pids(self) -> list[int]:
        """The master's children now: workers, cache manager and loader (a reload replaces them)."""
        pid = self.process.pid
        with contextlib.suppress(OSError):
            return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        return []

    def cpu_seconds(self) -> float:
        """CPU time of the nginx master and its workers so far."""
        import psutil

        master = psutil.Process(self.process.pid)
        total = 0.0
        for proc in [master, *master.children()]:
            with contextlib.suppress(psutil.NoSuchProcess):
                t = proc.cpu_times()
                total += t.user + t.system
        return total

    def stop(self) -> None:
        self.process.send_signal(signal.SIGQUIT)
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(5)


def _nginx() -> str:
    nginx = shutil.which("nginx") or "/usr/sbin/nginx"
    if not Path(nginx).exists():
        raise FileNotFoundError("nginx is missing (scripts/install-system-deps installs it)")
    return nginx


def upstreams_text(upstreams: Sequence[str]) -> str:
    """The upstream's include file for these ``host:port`` servers (the watcher's format)."""
    lines = [f"server {u} max_fails=0;" for u in upstreams] or ["server 127.0.0.1:9 down;"]
    return "# loadtest/proxy.py\n" + "\n".join(lines) + "\n"


def write_upstreams(path: Path, upstreams: Sequence[str]) -> None:
    """Replace the include file in one rename (nginx may read it at any moment)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(upstreams_text(upstreams))
    tmp.replace(path)


def loopback_conf(
    text: str,
    *,
    port: int,
    upstream: str | Sequence[str],
    prefix: Path,
    overrides: dict[str, str],
    http_extra: str = "",
) -> str:
    first = upstream if isinstance(upstream, str) else next(iter(upstream), "127.0.0.1:9")
    text = text.replace("/tmp/", f"{prefix}/").replace("/dev/stderr", f"{prefix}/error.log")
    # the shipped listen parameters (reuseport) stay: only the address changes
    text, n = re.subn(r"(?m)^(\s*)listen 8080\b", rf"\g<1>listen 127.0.0.1:{port}", text)
    assert n == 1, "listen 8080 not found once in nginx.conf"
    text = text.replace("tasks.worldgen:8000", first)
    for directive, value in overrides.items():  # e.g. {"send_timeout": "2s", "limit_conn inprogress": "260"}
        text, n = re.subn(rf"(?m)^(\s*){re.escape(directive)} [^;]+;", rf"\g<1>{directive} {value};", text)
        assert n == 1, f"{directive} not found once in nginx.conf"
    if http_extra:
        text, n = re.subn(r"(?m)^http \{\n", lambda m: m.group(0) + http_extra.rstrip() + "\n", text)
        assert n == 1, "http { not found once in nginx.conf"
    if os.geteuid() == 0:  # workers would run as nobody, who cannot write the test's temp paths
        text = "user root;\n" + text
    return text


def start_nginx(
    upstream: str | Sequence[str],
    prefix: Path,
    overrides: dict[str, str] | None = None,
    *,
    conf: Path = NGINX_CONF,
    http_extra: str = "",
) -> RunningNginx:
    """Run ``conf`` (the shipped nginx.conf) on a free loopback port, its upstream ``upstream``
    (``host:port``, or several); ``prefix`` holds its temp files, cache, logs and upstream file."""
    nginx = _nginx()
    port = _free_port()
    upstreams = [upstream] if isinstance(upstream, str) else list(upstream)
    write_upstreams(prefix / UPSTREAMS_FILE, upstreams)
    conf_path = prefix / "nginx.conf"
    conf_path.write_text(loopback_conf(conf.read_text(), port=port, upstream=upstreams, prefix=prefix,
                                       overrides=overrides or {}, http_extra=http_extra))
    error_log = prefix / "error.log"
    proc = subprocess.Popen(
        [nginx, "-p", str(prefix), "-c", str(conf_path), "-e", str(error_log), "-g", "daemon off;"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"nginx exited: {proc.stderr.read().decode() if proc.stderr else ''}")
        try:
            if httpx.get(url + "/nginx-health", timeout=1).status_code == 200:
                return RunningNginx(url, port, proc, error_log, prefix, conf_path)
        except httpx.TransportError:
            time.sleep(0.05)
    proc.kill()
    raise RuntimeError("nginx did not start")
