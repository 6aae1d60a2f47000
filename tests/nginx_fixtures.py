"""The deployment's nginx on loopback for tests: loadtest/proxy.py (shared with the benchmarks)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from loadtest.proxy import NGINX_CONF, UPSTREAMS_FILE, RunningNginx, loopback_conf, start_nginx, write_upstreams

__all__ = ["NGINX_CONF", "UPSTREAMS_FILE", "RunningNginx", "loopback_conf", "start_nginx", "write_upstreams"]
