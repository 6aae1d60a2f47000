"""Job functions for the pool's tests. Workers import them by name (the pool pickles a function as
its module and name; a spawned worker has the test run's sys.path, so this module is found)."""

from __future__ import annotations

import os
import time

from server.pool import worker

Result = worker.Result


def sleep_job(seconds: float) -> Result:
    """A job that only takes time."""
    time.sleep(seconds)
    return b"", ()


def bytes_job(n: int, salt: int = 0) -> Result:
    """``n`` bytes of a pattern that depends on ``salt`` (see :func:`pattern`)."""
    return pattern(n, salt), ()


def pattern(n: int, salt: int = 0) -> bytes:
    block = bytes((i * 7 + salt) & 0xFF for i in range(251))  # 251: prime, so frames do not align with it
    return (block * (n // len(block) + 1))[:n]


def crash_job() -> Result:
    """A job that kills its worker process (as a segfault or the OOM killer would)."""
    os._exit(3)


def warm_state() -> tuple[int, bool]:
    """(pid, whether this worker finished warming up before serving)."""
    return os.getpid(), worker.is_warm()
