"""The JavaScript client package (clients/js/, npm name in its package.json): its node tests pass (every
golden payload, the corrupt table, the TypeScript declarations naming every export), the viewer serves
the package's decoder byte for byte (one source: scripts/build-viewer copies it), and the README's usage
example runs against a real server. The node tests are skipped with a message when node is not
installed (scripts/install-system-deps installs it); the rest needs no node."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from server_fixtures import RunningServer, server  # noqa: F401  (pytest fixture)

from server.routes.viewer import VIEWER_DIR

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "clients" / "js"
NODE = shutil.which("node")
needs_node = pytest.mark.skipif(NODE is None, reason="node is not installed (scripts/install-system-deps)")


def package_json() -> dict[str, object]:
    data: dict[str, object] = json.loads((PACKAGE / "package.json").read_text())
    return data


def test_the_viewer_serves_the_packages_decoder() -> None:
    source = (PACKAGE / "src" / "wire.js").read_bytes()
    assert (VIEWER_DIR / "wire.js").read_bytes() == source, (
        "server/static/viewer/wire.js differs from clients/js/src/wire.js: edit the package, then scripts/build-viewer"
    )
    assert 'from "./wire.js"' in (VIEWER_DIR / "decoder.js").read_text()


def test_package_metadata_matches_the_repository() -> None:
    pkg = package_json()
    pyproject = (ROOT / "pyproject.toml").read_text()
    licence = re.search(r'^license = \{ text = "([^"]+)" \}', pyproject, flags=re.M)
    assert licence is not None and pkg["license"] == licence.group(1)
    assert pkg["type"] == "module" and "dependencies" not in pkg
    assert isinstance(pkg["version"], str) and pkg["version"].startswith("0.")


@needs_node
def test_node_tests_pass() -> None:
    assert NODE is not None
    files = sorted(str(p.relative_to(PACKAGE)) for p in (PACKAGE / "test").glob("*.test.js"))
    assert len(files) >= 3
    proc = subprocess.run(
        [NODE, "--test", *files], cwd=PACKAGE, capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    counts = dict(re.findall(r"^# (tests|pass|fail) (\d+)$", proc.stdout, flags=re.M))
    assert counts.get("fail") == "0" and int(counts.get("pass", "0")) >= 30, proc.stdout[-2000:]


@needs_node
def test_readme_usage_example_runs(server: RunningServer) -> None:  # noqa: F811
    assert NODE is not None
    readme = (PACKAGE / "README.md").read_text()
    usage = readme.split("## Usage", 1)[1]
    code = re.search(r"```js\n(.*?)```", usage, flags=re.S)
    assert code is not None
    source = code.group(1).replace("http://127.0.0.1:8000", server.url)
    source = source.replace('from "voxel-worldgen-wire"', f"from {json.dumps((PACKAGE / 'src' / 'wire.js').as_uri())}")
    assert str(package_json()["name"]) == "voxel-worldgen-wire"
    proc = subprocess.run(
        [NODE, "--input-type=module", "-e", source], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert "compact" in proc.stdout and "opaque:" in proc.stdout and "quads" in proc.stdout
