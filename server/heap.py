"""Give the allocator's free heap pages back to the OS while the response cache churns.

Every build leaves transient buffers behind in the main process (the worker's result as read from
the pipe, a compressor's worst-case output before it is copied to size) and a full cache evicts
bodies of assorted sizes. glibc keeps the freed blocks inside its heap for reuse, so the holes
between live bodies stay resident: at a 1 GiB budget the main process held ~40 MiB of free heap
pages once the cache had filled (benchmarks/LOAD.md). ``malloc_trim(0)`` hands every whole free
page back (madvise), in every arena, without moving anything (5-17 ms for a 1.2 GB heap here).

It runs in a thread, at most every ``interval`` seconds and only once ``every`` bytes have been
stored in the cache since the last trim: an idle or all-hits server costs nothing (nor does one
whose cache stores nothing, e.g. a budget of 0). The thread releases the GIL, but glibc holds each
arena's lock while it trims that arena, so an allocation on the event loop from the same arena
can wait for it. Where the C library has no ``malloc_trim`` (musl, macOS, Windows) nothing runs.
"""

from __future__ import annotations

import asyncio
import ctypes
import logging
import time
from collections.abc import Callable

__all__ = ["available", "malloc_trim", "trim_after_churn"]

log = logging.getLogger(__name__)


def _load() -> Callable[[int], int] | None:
    try:
        fn = ctypes.CDLL(None).malloc_trim  # the C library the interpreter is linked with
    except (OSError, AttributeError, TypeError):  # TypeError: Windows has no CDLL(None)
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


def _timed(trim: Callable[[], bool]) -> float:
    start = time.perf_counter()
    trim()
    return time.perf_counter() - start


async def trim_after_churn(
    stored: Callable[[], int],
    every: int,
    interval: float,
    on_trim: Callable[[float], None] | None = None,
    trim: Callable[[], bool] = malloc_trim,
) -> None:
    """Run until cancelled: trim whenever ``stored()`` (a running total of bytes) has grown by
    ``every`` since the last trim, checking every ``interval`` seconds. ``on_trim`` gets each
    trim's duration in seconds (timed in the thread, not counting a wait for one). A failing
    trim is logged and the loop goes on."""
    last = stored()
    while True:
        await asyncio.sleep(interval)
        now = stored()
        if now - last < every:
            continue
        last = now
        try:
            seconds = await asyncio.to_thread(_timed, trim)
        except Exception:
            log.exception("malloc_trim failed")
            continue
        if on_trim is not None:
            on_trim(seconds)
