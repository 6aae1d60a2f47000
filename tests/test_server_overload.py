"""Readiness and back-pressure on a tiny real server: 1 worker, a queue of 1, slow jobs."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator

import httpx
import pytest
from server_fixtures import RunningServer, start_server

BUILD_DELAY = 0.8
Tiny = tuple[RunningServer, list[tuple[float, int, dict[str, object]]]]


@pytest.fixture(scope="module")
def tiny() -> Iterator[Tiny]:
    """The server, and every /readyz answer seen from start-up until it was first ready."""
    running = start_server(wait=False, workers=1, queue_limit=1, build_delay=BUILD_DELAY, job_timeout=10.0)
    seen: list[tuple[float, int, dict[str, object]]] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            r = httpx.get(running.url + "/readyz", timeout=5.0)
            seen.append((time.monotonic(), r.status_code, r.json()))
            if r.status_code == 200:
                break
            time.sleep(0.02)
        yield running, seen
    finally:
        running.stop()


def test_readiness_flips_only_after_warm_up(tiny: Tiny) -> None:
    running, seen = tiny
    statuses = [status for _, status, _ in seen]
    assert statuses[-1] == 200, "never became ready"
    assert statuses[0] == 503, "ready before the worker could have warmed up"
    assert seen[0][2] == {"ready": False, "workers": 1}
    assert set(statuses[:-1]) == {503}
    # Ready means every worker finished warming up (worldgen.warm_up and every job path) and said so.
    pool = running.app.state.pool
    assert pool.ready
    assert [w.ready for w in pool._workers] == [True]
    metrics = httpx.get(running.url + "/metrics").text
    assert "worldgen_pool_ready 1.0" in metrics


def test_full_queue_answers_503_with_retry_after_at_once(tiny: Tiny) -> None:
    running, _ = tiny
    # 1 worker: one job running, one handed to it ahead (prefetch), one queued, the next refused.
    urls = [f"{running.url}/v1/worlds/overload/chunks/{i}/0/0/mesh" for i in range(4)]

    async def go() -> list[tuple[int, float, httpx.Response]]:
        async with httpx.AsyncClient(timeout=30.0) as c:

            async def timed(i: int, url: str) -> tuple[int, float, httpx.Response]:
                await asyncio.sleep(0.1 * i)  # arrive in order: running, prefetched, queued, refused
                t0 = time.monotonic()
                r = await c.get(url)
                return i, time.monotonic() - t0, r

            # A last request identical to the queued one joins it instead of being refused.
            return await asyncio.gather(*(timed(i, u) for i, u in enumerate([*urls, urls[2]])))

    results = asyncio.run(go())
    by_index = {i: (dt, r) for i, dt, r in results}
    for i in (0, 1, 2, 4):
        assert by_index[i][1].status_code == 200, by_index[i][1].text
    dt, refused = by_index[3]
    assert refused.status_code == 503, refused.text
    assert int(refused.headers["retry-after"]) >= 1
    assert refused.json() == {"detail": refused.json()["detail"], "field": None}
    assert "queue" in refused.json()["detail"]
    assert dt < BUILD_DELAY / 2, "the refusal must come at once, not after queueing"
    metrics = httpx.get(running.url + "/metrics").text
    assert "worldgen_overloaded_total 1.0" in metrics
