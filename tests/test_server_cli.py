"""``worldgen serve`` as a real process: prints where to reach it, becomes ready, stops on SIGINT."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import httpx
from server_fixtures import free_port


def test_serve_prints_urls_becomes_ready_and_stops() -> None:
    port = free_port()
    env = {**os.environ, "WORLDGEN_WORKERS": "1", "WORLDGEN_LOG_LEVEL": "warning"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline() + proc.stdout.readline() + proc.stdout.readline()
        assert f"http://127.0.0.1:{port}" in first
        assert f"http://127.0.0.1:{port}/docs" in first
        assert "/viewer" in first
        deadline = time.monotonic() + 120
        ready = False
        while time.monotonic() < deadline and proc.poll() is None:
            with contextlib.suppress(httpx.TransportError):
                ready = httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=2).status_code == 200
            if ready:
                break
            time.sleep(0.1)
        assert ready
        r = httpx.get(f"http://127.0.0.1:{port}/v1/worlds/cli/chunks/0/0/0/mesh", timeout=30)
        assert r.status_code == 200
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    # uvicorn shuts down gracefully, then re-raises the captured signal.
    assert proc.returncode in (0, -signal.SIGINT)
    assert proc.stdout is not None
    rest = proc.stdout.read()
    assert "Traceback" not in rest, rest


def test_version_names_the_package_generator_and_wire_formats() -> None:
    from importlib.metadata import version

    from worldgen.options import FORMATS
    from worldgen.version import GENERATOR_VERSION

    out = subprocess.run(
        [sys.executable, "-m", "server.cli", "--version"], capture_output=True, text=True, check=True
    ).stdout
    formats = ",".join(map(str, FORMATS))
    assert out == f"worldgen {version('voxel-worldgen')} (generator {GENERATOR_VERSION}, wire formats {formats})\n"


def test_help_lists_both_commands() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "server.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "serve" in out and "map" in out
