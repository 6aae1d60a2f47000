"""server/heap.py: malloc_trim after cache churn. The trigger logic on a fake counter, and the real
glibc call on a real fragmented heap (a subprocess, so this test process's heap is left alone).
Run on a real server in tests/test_limits.py::test_the_response_cache_stays_within_its_byte_budget."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from server import heap

ROOT = Path(__file__).resolve().parent.parent


async def _until(cond: Callable[[], bool], timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.005)


def test_trims_only_after_enough_bytes_were_stored() -> None:
    stored = [0]
    trims: list[int] = []
    durations: list[float] = []
    checks = [0]

    def counter() -> int:
        checks[0] += 1
        return stored[0]

    def trim() -> bool:
        trims.append(stored[0])
        return True

    async def settle() -> None:  # a few more checks than now: every decision so far was taken
        seen = checks[0]
        await _until(lambda: checks[0] >= seen + 3)

    async def scenario() -> None:
        task = asyncio.create_task(heap.trim_after_churn(counter, 100, 0.001, durations.append, trim))
        await settle()
        assert trims == []  # nothing stored: nothing to give back
        stored[0] = 99
        await settle()
        assert trims == []  # under the threshold
        stored[0] = 150
        await settle()
        assert trims == [150]  # once, not on every check
        stored[0] = 230
        await settle()
        assert trims == [150]  # 80 since the last trim
        stored[0] = 260
        await settle()
        assert trims == [150, 260]
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(scenario())
    assert len(durations) == 2 and all(d >= 0 for d in durations)


def test_a_failing_trim_is_logged_and_the_loop_goes_on(caplog: pytest.LogCaptureFixture) -> None:
    stored = [0]
    calls: list[int] = []

    def trim() -> bool:
        calls.append(stored[0])
        if len(calls) == 1:
            raise OSError("boom")
        return True

    async def scenario() -> None:
        task = asyncio.create_task(heap.trim_after_churn(lambda: stored[0], 10, 0.001, trim=trim))
        await asyncio.sleep(0.01)  # the task has read its starting total
        stored[0] = 10
        await _until(lambda: len(calls) == 1)
        stored[0] = 20
        await _until(lambda: len(calls) == 2)
        task.cancel()

    asyncio.run(scenario())
    assert "malloc_trim failed" in caplog.text


_FRAGMENT = """
import os
from server import heap
PAGE = os.sysconf("SC_PAGE_SIZE")
def rss():
    return int(open("/proc/self/statm").read().split()[1]) * PAGE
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
    out = subprocess.run(
        [sys.executable, "-c", _FRAGMENT], capture_output=True, text=True, timeout=60, check=True, cwd=ROOT
    )
    before_free, before, after, released = map(int, out.stdout.split())
    freed = 799 * 200_000
    assert before > before_free - freed / 2, "the freed blocks were returned without trimming: nothing tested"
    assert released == 1
    assert before - after > freed * 0.8, (before_free, before, after)
