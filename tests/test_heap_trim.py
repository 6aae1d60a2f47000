"""server/heap.py: malloc_trim after cache churn. The trigger logic on a fake counter, and the real
glibc call on a real fragmented heap (a subprocess, so this test process's heap is left alone).
Run on a real server in tests/test_limits.py::test_the_response_cache_stays_within_its_byte_budget."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import pytest

from server import heap


def test_trims_only_after_enough_bytes_were_stored() -> None:
    stored = [0]
    trims: list[int] = []
    durations: list[float] = []

    def trim() -> bool:
        trims.append(stored[0])
        return True

    async def scenario() -> None:
        task = asyncio.create_task(heap.trim_after_churn(lambda: stored[0], 100, 0.01, durations.append, trim))
        await asyncio.sleep(0.05)
        assert trims == []  # nothing stored: nothing to give back
        stored[0] = 99
        await asyncio.sleep(0.05)
        assert trims == []  # under the threshold
        stored[0] = 150
        await asyncio.sleep(0.05)
        assert trims == [150]  # once, not on every check
        stored[0] = 230
        await asyncio.sleep(0.05)
        assert trims == [150]  # 80 since the last trim
        stored[0] = 260
        await asyncio.sleep(0.05)
        assert trims == [150, 260]
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(scenario())
    assert len(durations) == 2 and all(d >= 0 for d in durations)


_FRAGMENT = """
import sys
from server import heap
def rss():
    return int(open("/proc/self/statm").read().split()[1]) * 4096
big, keep = [], []
for i in range(800):
    big.append(bytearray(200_000))   # in the heap: the threshold rises past 200 KB below
    keep.append(bytearray(600))      # live blocks between them: the heap cannot shrink from the top
    if i == 0:
        del big[0]                   # freeing one mmapped block raises glibc's mmap threshold
before_free = rss()
del big
before = rss()
released = heap.malloc_trim()
after = rss()
print(before_free, before, after, int(released))
"""


@pytest.mark.skipif(not heap.available() or not sys.platform.startswith("linux"), reason="needs glibc's malloc_trim")
def test_malloc_trim_gives_a_fragmented_heap_back() -> None:
    out = subprocess.run([sys.executable, "-c", _FRAGMENT], capture_output=True, text=True, timeout=60, check=True)
    before_free, before, after, released = map(int, out.stdout.split())
    freed = 799 * 200_000
    assert before > before_free - freed / 2, "the freed blocks were returned without trimming: nothing tested"
    assert released == 1
    assert before - after > freed * 0.8, (before_free, before, after)
