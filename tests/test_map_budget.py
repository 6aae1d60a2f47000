"""map.png has a budget of its own (issue 15, item 2): maps are built in short band jobs in the
pool's low-priority lane, at most ``max_map_builds`` at once and ``maps_per_client`` per client
address (429 + Retry-After), so a flood of maps neither starves chunk builds nor runs a job into
the job timeout; and the map query takes one spelling per value, within bounds the schema states
(issue 15, item 5, the map part)."""

from __future__ import annotations

import asyncio
import re
import time
from collections.abc import Iterator

import httpx
import pool_jobs
import pytest
from server_fixtures import RunningServer, ready_pool, start_server

from server.app import create_app
from server.routes.meta import map_region_limits
from server.settings import Settings
from worldgen import World

_EDGE = map_region_limits(1024, 16)["x0"][1]


@pytest.fixture(scope="module")
def big_maps() -> Iterator[RunningServer]:
    """A server with the default map limits (1024 px, scale 16), 2 workers and the default 30 s
    job timeout, as the tester ran it."""
    running = start_server(workers=2, job_timeout=30.0, max_map_size=1024, max_map_scale=16)
    try:
        yield running
    finally:
        running.stop()


def _restarts(url: str) -> float:
    text = httpx.get(url + "/metrics", timeout=10).text
    match = re.search(r"^worldgen_worker_restarts_total ([0-9.e+]+)$", text, re.M)
    assert match, "no restart counter"
    return float(match.group(1))


async def _flood(url: str, seed: str, clients: list[str | None], chunk_path: str) -> tuple[list[httpx.Response], float]:
    """Twenty 1024x1024 scale-16 maps at once (client i from ``clients[i]``, an X-Forwarded-For
    address or None), then, once they are being built, one uncached chunk GET from another client;
    the maps' responses and the chunk's latency."""
    async with httpx.AsyncClient(timeout=120) as http:

        async def one_map(i: int) -> httpx.Response:
            headers = {"X-Forwarded-For": clients[i]} if clients[i] else {}
            return await http.get(
                f"{url}/v1/worlds/{seed}/map.png",
                params={"x0": i * 16384 + 7, "z0": 0, "width": 1024, "height": 1024, "scale": 16},
                headers=headers,
            )

        maps = [asyncio.create_task(one_map(i)) for i in range(len(clients))]
        await asyncio.sleep(1.5)  # the map builds have the workers now
        t0 = time.perf_counter()
        chunk = await http.get(url + chunk_path, headers={"X-Forwarded-For": "10.99.0.1"})
        latency = time.perf_counter() - t0
        assert chunk.status_code == 200, chunk.text
        return list(await asyncio.gather(*maps)), latency


def _check_maps(responses: list[httpx.Response]) -> dict[int, int]:
    statuses: dict[int, int] = {}
    for r in responses:
        statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
        assert r.status_code in (200, 429, 503), (r.status_code, r.text)
        if r.status_code == 200:
            assert r.headers["content-type"] == "image/png" and r.content[:4] == b"\x89PNG"
        else:
            assert int(r.headers["retry-after"]) >= 1
            assert r.json()["field"] is None
    assert statuses.get(200, 0) >= 1
    return statuses


def test_twenty_maps_from_one_client_do_not_starve_a_chunk(big_maps: RunningServer) -> None:
    """The tester's run: 20 concurrent maps from one client; another client's uncached chunk answers
    in under 1 s, no worker is killed, every map is a PNG or a 429/503 with Retry-After."""
    before = _restarts(big_maps.url)
    responses, latency = asyncio.run(
        _flood(big_maps.url, "flood-one", ["10.7.0.1"] * 20, "/v1/worlds/flood-one/chunks/3/0/-2/mesh")
    )
    assert latency < 1.0, f"the chunk waited {latency:.2f} s behind the maps"
    statuses = _check_maps(responses)
    assert statuses.get(429, 0) >= 20 - big_maps.settings.maps_per_client
    assert _restarts(big_maps.url) == before


def test_twenty_maps_from_twenty_clients_are_bounded_by_the_build_budget(big_maps: RunningServer) -> None:
    """Twenty clients at once: at most max_map_builds maps are built, the rest get 503 at once; the
    chunk is still fast and no worker is killed."""
    before = _restarts(big_maps.url)
    clients: list[str | None] = [f"10.8.0.{i + 1}" for i in range(20)]
    responses, latency = asyncio.run(
        _flood(big_maps.url, "flood-many", clients, "/v1/worlds/flood-many/chunks/-5/0/4/mesh")
    )
    assert latency < 1.0, f"the chunk waited {latency:.2f} s behind the maps"
    statuses = _check_maps(responses)
    assert statuses.get(200, 0) <= big_maps.settings.max_map_builds
    assert statuses.get(503, 0) >= 20 - big_maps.settings.max_map_builds
    assert _restarts(big_maps.url) == before


def test_a_map_built_in_bands_is_the_librarys_map(big_maps: RunningServer) -> None:
    """Through the server (bands in the map lane, stitched, encoded in a worker): the bytes of
    World.render_map; the same map asked twice at once is one build."""
    params = {"x0": -300, "z0": 5000, "width": 333, "height": 250, "scale": 3}

    async def twice() -> list[httpx.Response]:
        async with httpx.AsyncClient(timeout=60) as http:
            url = big_maps.url + "/v1/worlds/bands/map.png"
            return list(await asyncio.gather(http.get(url, params=params), http.get(url, params=params)))

    a, b = asyncio.run(twice())
    assert a.status_code == b.status_code == 200, (a.text, b.text)
    assert a.content == b.content == World("bands").render_map(-300, 5000, 333, 250, scale=3)
    assert a.headers["etag"] == b.headers["etag"]


@pytest.mark.parametrize(
    ("query", "field"),
    [
        ("x0=1.0", "x0"),
        ("z0=1_000", "z0"),
        ("width=%2B1", "width"),
        ("height=%201", "height"),
        ("scale=01", "scale"),
        ("x0=-0", "x0"),
        ("x0=0x10", "x0"),
        ("width=", "width"),
        ("scale=1&scale=1", "scale"),
        (f"z0={_EDGE + 1}", "z0"),
        ("z0=29999998", "z0"),
        ("x0=-30000001", "x0"),
        ("width=1025", "width"),
        ("height=0", "height"),
        ("scale=17", "scale"),
    ],
)
def test_map_query_integers_are_canonical_and_in_range(big_maps: RunningServer, query: str, field: str) -> None:
    r = httpx.get(f"{big_maps.url}/v1/worlds/hello/map.png?{query}", timeout=10)
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field
    assert r.json()["detail"].startswith(field + ":")


def test_the_schema_states_exactly_the_accepted_map_parameters(big_maps: RunningServer) -> None:
    """Every parameter's bounds hold whatever the others are: the largest map at the last x0/z0
    the schema allows is inside the world (the tester's z0=29999998 is outside the schema now)."""
    doc = create_app(Settings(workers=1)).openapi()
    params = {p["name"]: p for p in doc["paths"]["/v1/worlds/{seed}/map.png"]["get"]["parameters"]}
    assert set(params) == {"seed", "x0", "z0", "width", "height", "scale"}
    limits = map_region_limits(1024, 16)
    for name, (lo, hi) in limits.items():
        schema = params[name]["schema"]
        assert (schema["type"], schema["minimum"], schema["maximum"]) == ("integer", lo, hi)
    assert limits["z0"][1] < 29999998
    # Every corner of the schema is accepted (the smallest map costs nothing to build).
    for x0, z0 in ((limits["x0"][0], limits["z0"][0]), (_EDGE, _EDGE)):
        r = httpx.get(
            f"{big_maps.url}/v1/worlds/hello/map.png",
            params={"x0": x0, "z0": z0, "width": 1, "height": 1, "scale": 16},
            timeout=30,
        )
        assert r.status_code == 200, r.text
    # The largest map at the far edge fits (checked by the library's rule, nothing is built).
    from worldgen.preview import check_map_region

    check_map_region(_EDGE, _EDGE, 1024, 1024, 16)


def test_chunk_jobs_never_wait_behind_map_jobs() -> None:
    """The pool's map lane: with map jobs queued and running, a chunk job gets a worker at once;
    map jobs run on at most map_workers workers, one each."""

    async def go() -> tuple[float, int]:
        async with ready_pool(2, queue_limit=8, job_timeout=30.0) as pool:
            assert pool.map_workers == 1
            maps = [pool.submit_map(("map", i), pool_jobs.sleep_job, 0.6) for i in range(6)]
            await asyncio.sleep(0.2)
            most = pool.map_running()
            t0 = time.perf_counter()
            await pool.run("chunk", pool_jobs.sleep_job, 0.05)
            latency = time.perf_counter() - t0
            for job in maps[:3]:
                await pool.wait(job)
                most = max(most, pool.map_running())
            for job in maps[3:]:
                pool.release(job)
            return latency, most

    latency, most = asyncio.run(go())
    assert latency < 0.4
    assert most == 1


def test_with_one_worker_a_chunk_waits_for_one_map_job_at_most() -> None:
    async def go() -> float:
        async with ready_pool(1, queue_limit=8, job_timeout=30.0) as pool:
            maps = [pool.submit_map(("map", i), pool_jobs.sleep_job, 0.5) for i in range(4)]
            await asyncio.sleep(0.1)
            t0 = time.perf_counter()
            await pool.run("chunk", pool_jobs.sleep_job, 0.05)
            latency = time.perf_counter() - t0
            for job in maps:
                await pool.wait(job)
            return latency

    assert asyncio.run(go()) < 0.8


def test_the_schema_can_state_other_map_limits() -> None:
    """describe_map_limits puts an app's own limits in its document (unit test: no server)."""
    from server.routes.meta import describe_map_limits

    settings = Settings(workers=1, max_map_size=128, max_map_scale=8)
    doc = create_app(settings).openapi()
    describe_map_limits(doc, settings)
    params = {p["name"]: p["schema"] for p in doc["paths"]["/v1/worlds/{seed}/map.png"]["get"]["parameters"]}
    assert params["x0"]["maximum"] == params["z0"]["maximum"] == 30_000_000 - 1 - 127 * 8
    assert (params["width"]["maximum"], params["scale"]["maximum"]) == (128, 8)
    assert params["seed"]["type"] == "string"
