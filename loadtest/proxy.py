"""The deployment's nginx (docker/nginx.conf) run on loopback in front of a server (tests, benchmarks).

The configuration is the shipped one with only what a loopback run needs changed: its listen port,
the upstream (a loopback address instead of Docker's ``tasks.worldgen``), the paths under /tmp,
and, where a test says so, shorter timeouts (``overrides``: directive -> value).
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
from dataclasses import dataclass
from pathlib import Path

import httpx

NGINX_CONF = Path(__file__).resolve().parent.parent / "docker" / "nginx.conf"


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


def loopback_conf(text: str, *, port: int, upstream: str, prefix: Path, overrides: dict[str, str]) -> str:
    text = text.replace("/tmp/", f"{prefix}/").replace("/dev/stderr", f"{prefix}/error.log")
    text = re.sub(r"listen 8080 reuseport;", f"listen 127.0.0.1:{port};", text)
    text = text.replace("tasks.worldgen:8000", upstream)
    for directive, value in overrides.items():  # e.g. {"send_timeout": "2s", "limit_conn inprogress": "260"}
        text, n = re.subn(rf"(?m)^(\s*){re.escape(directive)} [^;]+;", rf"\g<1>{directive} {value};", text)
        assert n == 1, f"{directive} not found once in nginx.conf"
    if os.geteuid() == 0:  # workers would run as nobody, who cannot write the test's temp paths
        text = "user root;\n" + text
    return text


def start_nginx(upstream: str, prefix: Path, overrides: dict[str, str] | None = None) -> RunningNginx:
    nginx = shutil.which("nginx") or "/usr/sbin/nginx"
    if not Path(nginx).exists():
        raise FileNotFoundError("nginx is missing (scripts/install-system-deps installs it)")
    port = _free_port()
    conf = prefix / "nginx.conf"
    conf.write_text(loopback_conf(NGINX_CONF.read_text(), port=port, upstream=upstream, prefix=prefix,
                                  overrides=overrides or {}))
    error_log = prefix / "error.log"
    proc = subprocess.Popen(
        [nginx, "-p", str(prefix), "-c", str(conf), "-e", str(error_log), "-g", "daemon off;"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"nginx exited: {proc.stderr.read().decode() if proc.stderr else ''}")
        try:
            if httpx.get(url + "/nginx-health", timeout=1).status_code == 200:
                return RunningNginx(url, port, proc, error_log)
        except httpx.TransportError:
            time.sleep(0.05)
    proc.kill()
    raise RuntimeError("nginx did not start")
