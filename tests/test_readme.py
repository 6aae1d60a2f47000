"""The README's code examples run as written (the client one against a real server)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()
BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


def _block(marker: str) -> str:
    found = [b for b in BLOCKS if marker in b]
    assert len(found) == 1, f"README should hold one python example with {marker!r}"
    return found[0]


def test_library_example_runs(tmp_path: Path) -> None:
    code = _block("from worldgen import World")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "biome=" in proc.stdout
    assert (tmp_path / "map.png").read_bytes()[:4] == b"\x89PNG"


def test_client_example_runs(server: RunningServer) -> None:  # noqa: F811
    code = _block("from voxel_client import Client").replace("http://127.0.0.1:8000", server.url)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("opaque triangles") > 20
