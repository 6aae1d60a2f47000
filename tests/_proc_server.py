"""``worldgen serve`` as a separate OS process, for fault tests that signal the server or its pool
workers (``tests/server_fixtures.py`` runs uvicorn in a thread of the test process instead).

``ProcServer.start(workers=1, build_delay=1.0)`` passes every keyword as ``WORLDGEN_<NAME>``; the
process is killed (with its whole process group) by ``stop()`` or by the finalizer of the
``proc_server`` fixture factory, whatever the test did.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import psutil
import pytest
from _stream_helpers import metric
from server_fixtures import free_port

__all__ = ["ProcServer", "alive", "proc_server"]

ROOT = Path(__file__).resolve().parent.parent


def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie does not count)."""
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


class ProcServer:
    def __init__(self, proc: subprocess.Popen[str], url: str, log: Path) -> None:
        self.proc = proc
        self.url = url
        self.log = log

    @classmethod
    def start(cls, log_dir: Path, *, wait: bool = True, **settings: Any) -> ProcServer:
        port = free_port()
        env = {**os.environ, "WORLDGEN_LOG_LEVEL": "info", "NUMBA_NUM_THREADS": "1"}
        env.update({f"WORLDGEN_{k.upper()}": str(v) for k, v in settings.items()})
        log = log_dir / f"serve-{port}.log"
        out = log.open("w")
        proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1", "--port", str(port)],
            stdout=out,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            cwd=ROOT,
            start_new_session=True,  # its own process group: stop() can kill workers left behind
        )
        out.close()
        server = cls(proc, f"http://127.0.0.1:{port}", log)
        if wait:
            server.wait_ready()
        return server

    # -- state --------------------------------------------------------------------------------
    def ready(self) -> bool:
        with contextlib.suppress(httpx.TransportError):
            return httpx.get(self.url + "/readyz", timeout=2).status_code == 200
        return False

    def wait_ready(self, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the server exited with {self.proc.returncode}:\n{self.output()}")
            if self.ready():
                return
            time.sleep(0.05)
        raise TimeoutError(f"{self.url} was not ready within {timeout} s:\n{self.output()}")

    def metric(self, name: str, labels: str = "") -> float:
        return metric(self.url, name, labels)

    def children(self) -> list[psutil.Process]:
        """Every live descendant process (pool workers, and any helper multiprocessing started)."""
        try:
            return [p for p in psutil.Process(self.proc.pid).children(recursive=True) if alive(p.pid)]
        except psutil.NoSuchProcess:
            return []

    def workers(self) -> list[int]:
        """Pids of the pool's worker processes (multiprocessing ``spawn`` children)."""
        pids = []
        for p in self.children():
            with contextlib.suppress(psutil.NoSuchProcess):
                cmd = " ".join(p.cmdline())
                if "spawn_main" in cmd and "resource_tracker" not in cmd:
                    pids.append(p.pid)
        return sorted(pids)

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    # -- lifecycle ----------------------------------------------------------------------------
    def signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def stop(self) -> None:
        """Kill the server and everything in its process group (idempotent)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=20)
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5)


@pytest.fixture
def proc_server(tmp_path: Path) -> Iterator[Callable[..., ProcServer]]:
    """A factory of :class:`ProcServer`; every server it started is stopped at the end of the test."""
    started: list[ProcServer] = []

    def make(*, wait: bool = True, **settings: Any) -> ProcServer:
        server = ProcServer.start(tmp_path, wait=False, **settings)
        started.append(server)
        if wait:
            server.wait_ready()
        return server

    try:
        yield make
    finally:
        for server in started:
            server.stop()
