"""Security settings on a real server: CORS is an allowlist from settings (none by default), static
files cannot escape their folder (encoded variants on top of tests/test_viewer_route.py), no debug or
reload mode, and scripts/audit tells a vulnerability from an unreachable vulnerability service.

The container side (non-root user, read-only root filesystem) is tested against a real Docker engine
in tests/test_docker_deploy.py::test_containers_run_as_non_root_on_a_read_only_root_filesystem and
statically in tests/test_deploy_configs.py::test_dockerfile_properties.
"""

from __future__ import annotations

import http.client
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
from server_fixtures import RunningServer, server, start_server  # noqa: F401  (pytest fixture)

from server.cli import build_parser, uvicorn_config
from server.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = "https://viewer.example"
CHUNK = "/v1/worlds/cors/chunks/0/0/0/mesh"


def _cors_headers(r: httpx.Response) -> dict[str, str]:
    return {k: v for k, v in r.headers.items() if k.lower().startswith("access-control-")}


# -- CORS -------------------------------------------------------------------------------------------


def test_no_cors_headers_by_default(server: RunningServer) -> None:  # noqa: F811
    assert server.settings.cors_origins == []
    with httpx.Client(timeout=30) as client:
        for path in ("/v1/info", CHUNK, CHUNK):  # the second chunk request is a cache hit
            r = client.get(server.url + path, headers={"Origin": ALLOWED})
            assert r.status_code == 200
            assert _cors_headers(r) == {}, path
        pre = client.options(server.url + CHUNK, headers={"Origin": ALLOWED, "Access-Control-Request-Method": "GET"})
        assert pre.status_code == 405 and _cors_headers(pre) == {}


@pytest.fixture(scope="module")
def cors() -> Iterator[RunningServer]:
    with start_server(workers=1, cors_origins=[ALLOWED]) as running:
        yield running


def test_an_allowed_origin_gets_cors_headers_and_others_do_not(cors: RunningServer) -> None:
    with httpx.Client(timeout=30) as client:
        for path in ("/v1/info", CHUNK, CHUNK):
            r = client.get(cors.url + path, headers={"Origin": ALLOWED})
            assert r.status_code == 200
            assert r.headers["access-control-allow-origin"] == ALLOWED, path
            assert "etag" in r.headers["access-control-expose-headers"].lower()
            other = client.get(cors.url + path, headers={"Origin": "https://evil.example"})
            assert other.status_code == 200 and "access-control-allow-origin" not in other.headers
        pre = client.options(cors.url + CHUNK, headers={"Origin": ALLOWED, "Access-Control-Request-Method": "GET"})
        assert pre.status_code == 200
        assert pre.headers["access-control-allow-origin"] == ALLOWED
        assert "GET" in pre.headers["access-control-allow-methods"]
        bad = client.options(
            cors.url + CHUNK, headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "GET"}
        )
        assert bad.status_code == 400 and "access-control-allow-origin" not in bad.headers


def test_cors_origins_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WORLDGEN_CORS_ORIGINS", f"{ALLOWED}, https://b.example")
    assert Settings().cors_origins == [ALLOWED, "https://b.example"]
    monkeypatch.setenv("WORLDGEN_CORS_ORIGINS", '["https://c.example"]')
    assert Settings().cors_origins == ["https://c.example"]
    monkeypatch.delenv("WORLDGEN_CORS_ORIGINS")
    assert Settings().cors_origins == []


# -- static files -----------------------------------------------------------------------------------

ESCAPES = [
    "/viewer/%252e%252e/%252e%252e/app.py",  # double-encoded dots
    "/viewer/..%5c..%5capp.py",  # encoded backslashes
    "/viewer/..\\..\\app.py",
    "/viewer/%c0%ae%c0%ae/%c0%ae%c0%ae/app.py",  # overlong UTF-8 dots
    "/viewer/.%2e/.%2e/app.py",
    "/viewer/%2fetc%2fpasswd",
    "/viewer/%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2fetc%2fpasswd",
    "/viewer/....//....//app.py",
    "/viewer/index.html%00.js",
    "/viewer/vendor/%2e%2e/%2e%2e/%2e%2e/pyproject.toml",
    "/viewer/..;/app.py",
]


def _raw_get(url: str, path: str) -> tuple[int, bytes]:
    parts = urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname or "127.0.0.1", parts.port, timeout=10)
    try:
        conn.putrequest("GET", path, skip_accept_encoding=True)
        conn.endheaders()
        r = conn.getresponse()
        return r.status, r.read()
    finally:
        conn.close()


@pytest.mark.parametrize("path", ESCAPES)
def test_encoded_paths_cannot_escape_the_static_folder(server: RunningServer, path: str) -> None:  # noqa: F811
    status, body = _raw_get(server.url, path)
    assert status in (400, 404), (status, body[:100])
    for secret in (b"root:", b"create_app", b"[project]"):
        assert secret not in body


# -- no debug, no reload ----------------------------------------------------------------------------


def test_production_config_has_no_debug_and_no_reload(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("WORLDGEN_DEBUG", "WORLDGEN_RELOAD", "DEBUG"):
        monkeypatch.setenv(name, "true")  # not settings: ignored
    config = uvicorn_config(Settings(workers=1))
    assert config.reload is False and config.should_reload is False
    assert config.workers == 1  # one uvicorn process; parallelism is the pool
    assert config.server_header is False
    assert config.app.debug is False
    # Only loopback proxies are trusted for X-Forwarded-For unless the deployment says otherwise.
    assert config.proxy_headers is True and config.forwarded_allow_ips == "127.0.0.1"
    behind_nginx = uvicorn_config(Settings(workers=1, forwarded_allow_ips="*"))
    assert behind_nginx.forwarded_allow_ips == "*"
    assert config.log_level != "trace"
    for flag in ("--reload", "--debug"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["serve", flag])


def test_errors_do_not_leak_internals(server: RunningServer) -> None:  # noqa: F811
    r = httpx.get(server.url + "/v1/worlds/x/chunks/0/0/0/mesh?layout=%00%ff", timeout=10)
    assert r.status_code == 422 and "Traceback" not in r.text
    r = httpx.get(server.url + "/healthz", timeout=10)
    assert "server" not in r.headers and "x-powered-by" not in r.headers


# -- scripts/audit ----------------------------------------------------------------------------------

FAKES = {
    "clean": (
        'echo \'{"dependencies": [{"name": "fastapi", "version": "1", "vulns": []}], "fixes": []}\' > "$out"; exit 0'
    ),
    "vulnerable": (
        'echo \'{"dependencies": [{"name": "fastapi", "version": "1", "vulns": '
        '[{"id": "PYSEC-0000-1", "fix_versions": ["2"], "description": "x"}]}], "fixes": []}\' > "$out"; '
        'echo "Found 1 known vulnerability in 1 package" >&2; exit 1'
    ),
    "offline": (
        "echo \"requests.exceptions.ConnectionError: HTTPSConnectionPool(host='pypi.org', port=443): "
        'Max retries exceeded (Caused by NameResolutionError)" >&2; exit 1'
    ),
    "broken": 'echo "error: invalid requirement" >&2; exit 2',
}


@pytest.mark.parametrize(("fake", "rc", "says"), [
    ("clean", 0, "no known vulnerabilities"),
    ("vulnerable", 1, "PYSEC-0000-1"),
    ("offline", 0, "NOT AUDITED"),
    ("broken", 1, "pip-audit failed"),
])  # fmt: skip
def test_audit_script_outcomes(tmp_path: Path, fake: str, rc: int, says: str) -> None:
    script = tmp_path / "pip-audit"
    script.write_text(
        '#!/usr/bin/env bash\nout=""\nwhile [ $# -gt 0 ]; do [ "$1" = --output ] && out=$2; shift; done\n'
        + FAKES[fake]
        + "\n"
    )
    script.chmod(0o755)
    env = {**os.environ, "PIP_AUDIT": str(script)}
    done = subprocess.run([ROOT / "scripts" / "audit"], env=env, capture_output=True, text=True, timeout=30)
    assert done.returncode == rc, done
    assert says in done.stdout + done.stderr
