"""The deployment's nginx on loopback for tests: loadtest/proxy.py (shared with the benchmarks)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from loadtest.proxy import NGINX_CONF, RunningNginx, loopback_conf, start_nginx

__all__ = ["NGINX_CONF", "RunningNginx", "loopback_conf", "start_nginx"]
