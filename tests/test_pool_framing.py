"""The pool's result framing: results of any size (empty, around the 1 MiB pipe and read buffer,
several MiB) arrive whole and in order, from every worker, however the reads split them."""

from __future__ import annotations

import asyncio
import random

import pool_jobs
from server_fixtures import ready_pool

MIB = 1 << 20


def test_results_of_every_size_arrive_intact() -> None:
    sizes = [0, 1, 3, 4, 5, 100_000, MIB - 12, MIB - 4, MIB, MIB + 1, 3 * MIB + 7, 9 * MIB + 3, 200_000, 17]
    rng = random.Random(4)
    sizes += [rng.choice([rng.randrange(0, 300_000), rng.randrange(0, 2 * MIB)]) for _ in range(60)]

    async def go() -> None:
        async with ready_pool(2, queue_limit=1000, job_timeout=120.0) as pool:
            results = await asyncio.gather(
                *(pool.run(("bytes", i), pool_jobs.bytes_job, n, i) for i, n in enumerate(sizes))
            )
            for i, (n, (data, timings)) in enumerate(zip(sizes, results, strict=True)):
                assert len(data) == n, (i, n, len(data))
                assert data == pool_jobs.pattern(n, i), i
                assert timings == ()
            # and the pool still works afterwards (buffers shrunk back, nothing left over)
            data, _ = await pool.run("after", pool_jobs.bytes_job, 1000, 99)
            assert data == pool_jobs.pattern(1000, 99)

    asyncio.run(go())
