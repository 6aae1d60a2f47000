"""Give the allocator's free heap pages back to the OS while the response cache churns.

Every build leaves transient buffers behind in the main process (the worker's result as read from
the pipe, a compressor's worst-case output before it is copied to size) and a full cache evicts
bodies of assorted sizes. glibc keeps the freed blocks inside its heap for reuse, so the holes
between live bodies stay resident: at a 1 GiB budget the main process held ~40 MiB of free heap
pages once the cache had filled (benchmarks/LOAD.md). ``malloc_trim(0)`` hands every whole free
page back (madvise), in every arena, without moving anything (~17 ms for a 1.2 GB heap here).

It runs in a thread (ctypes releases the GIL), at most every ``interval`` seconds and only once
``every`` bytes have been stored in the cache since the last trim: an idle or all-hits server
costs nothing. Where the C library has no ``malloc_trim`` (musl, macOS) nothing runs.
"""

from __future__ import annotations

import asyncio
import ctypes
import time
from collections.abc import Callable

__all__ = ["available", "malloc_trim", "trim_after_churn"]


def _load() -> Callable[[int], int] | None:
    try:
        fn = ctypes.CDLL(None).malloc_trim  # the C library the interpreter is linked with
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn  # type: ignore[no-any-return]


_TRIM = _load()


def available() -> bool:
    """The C library has ``malloc_trim`` (glibc)."""
    return _TRIM is not None


def malloc_trim() -> bool:
    """Return free heap pages to the OS now; True if any memory was released."""
    return bool(_TRIM(0)) if _TRIM is not None else False


async def trim_after_churn(
    stored: Callable[[], int],
    every: int,
    interval: float,
    on_trim: Callable[[float], None] | None = None,
    trim: Callable[[], bool] = malloc_trim,
) -> None:
    """Run until cancelled: trim whenever ``stored()`` (a running total of bytes) has grown by
    ``every`` since the last trim, checking every ``interval`` seconds. ``on_trim`` gets each
    trim's duration in seconds."""
    last = stored()
    while True:
        await asyncio.sleep(interval)
        now = stored()
        if now - last < every:
            continue
        last = now
        start = time.perf_counter()
        await asyncio.to_thread(trim)
        if on_trim is not None:
            on_trim(time.perf_counter() - start)
