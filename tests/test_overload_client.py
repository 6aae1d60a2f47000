"""benchmarks/bench_overload.py's C open-loop client (overget) counts 200s, 503s and /healthz right.

A tiny real server (1 worker, WORLDGEN_BUILD_DELAY 50 ms, queue_limit 2) is offered 200 req/s of
distinct cold chunks for ~1 s: far over its ~20 builds/s, so most answers must be 503s with
Retry-After, and the client's counts must match the server's own metrics.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from loadtest.harness import distinct_paths, metric, start_server  # noqa: E402

pytestmark = pytest.mark.skipif(
    not (shutil.which("cc") or shutil.which("gcc")),
    reason="no C compiler (cc/gcc): overget cannot be built (scripts/install-system-deps installs gcc)",
)


def test_overget_counts_200_and_503(tmp_path: Path) -> None:
    import bench_overload

    exe = bench_overload.build_overget(tmp_path)
    with start_server({"workers": 1, "queue_limit": 2, "build_delay": 0.05}) as srv:
        before = srv.metrics()
        run = bench_overload.run_overget(exe, srv.port, distinct_paths(300, "ovc"), 200, 1.0, 64)
        after = srv.metrics()
    s = bench_overload.summarise(run, 200, 1.0)
    ok, shed = s["by_status"].get("200", {}).get("count", 0), s["by_status"].get("503", {}).get("count", 0)
    assert s["sent"] == 200 and s["skipped_no_connection"] == 0 and s["unfinished"] == 0
    assert ok + shed == 200 and s["by_status"]["transport_error"]["count"] == 0, s["by_status"]
    assert 5 <= ok <= 60 and shed >= 120, s["by_status"]  # ~1 s of a 20/s server, + the queue
    assert s["retry_after"] and "absent" not in s["retry_after"], s["retry_after"]
    assert s["by_status"]["503"]["p99_ms"] < 500
    assert s["healthz_probes"] >= 20 and s["healthz_non200"] == 0

    # the server's own count of what it shed agrees with the client's
    shed_server = metric(after, "worldgen_overloaded_total") - metric(before, "worldgen_overloaded_total")
    assert shed_server == shed
