"""WorkerPool: a process pool with a bounded queue, single-flight, per-job timeouts and restarts.

::

    run(key, fn, *args)
      ├─ same key already queued or running -> wait on that job (single-flight)
      ├─ no free worker and queue full      -> Overloaded at once (503 + Retry-After)
      └─ new job -> pending queue (ours, FIFO) -> executor, at most ``slots`` (2 x workers) at a time

The queue is held here, not in ``ProcessPoolExecutor`` (which moves submitted work into its call
queue at once, where it can no longer be cancelled): a job whose last waiter is cancelled before a
worker takes it is simply dropped. A worker that dies breaks the executor
(``BrokenProcessPool``); the pool is then recreated, the restart counted, and each interrupted job
is retried once (a job that kills its worker twice fails with :class:`WorkerCrashed`).

A timed-out job fails for its waiters at once; its worker finishes it in the background and the
slot is freed only then, so the pool never holds more than ``slots`` jobs.
"""

from __future__ import annotations

import asyncio
import collections
import concurrent.futures
import logging
import multiprocessing
import os
import time
from collections.abc import Callable, Hashable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

import worldgen.errors as wg_errors

from . import worker
from .errors import BuildFailed, BuildTimeout, Overloaded, WorkerCrashed

__all__ = ["WorkerPool"]

log = logging.getLogger("server.pool")

_READY_TIMEOUT = 600.0


@dataclass(eq=False)
class _Job:
    key: Hashable
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    future: asyncio.Future[Any]
    waiters: int = 0
    started: bool = False
    attempts: int = 0
    started_at: float = 0.0
    timer: asyncio.TimerHandle | None = field(default=None, repr=False)


def _library_error(exc: worker.RemoteError) -> Exception:
    cls = getattr(wg_errors, exc.kind, None)
    if isinstance(cls, type) and issubclass(cls, wg_errors.WorldgenError) and exc.field:
        return cls(exc.field, exc.message)
    return BuildFailed(f"{exc.kind}: {exc.message}")


class WorkerPool:
    """See the module docstring. Create in the app's lifespan; call :meth:`start` then :meth:`close`."""

    def __init__(
        self,
        workers: int,
        queue_limit: int,
        job_timeout: float,
        *,
        build_delay: float = 0.0,
        numba_cache_dir: str | None = None,
        start_method: str = "spawn",
        on_restart: Callable[[], None] | None = None,
        prefetch: int = 1,
    ) -> None:
        if workers < 1:
            raise ValueError("workers must be >= 1")
        self.workers = workers
        self.slots = workers * (1 + prefetch)
        """Jobs handed to the executor at once: each worker has ``prefetch`` more waiting in its call
        queue, so it starts the next job without a round trip through the busy event loop (such a
        handed-over job can no longer be withdrawn)."""
        self.queue_limit = queue_limit
        self.job_timeout = job_timeout
        self.restarts = 0
        self.submitted = 0
        """Jobs created (a single-flight join or a retry does not count)."""
        self._build_delay = build_delay
        self._cache_dir = numba_cache_dir
        self._ctx = multiprocessing.get_context(start_method)
        self._on_restart = on_restart
        self._jobs: dict[Hashable, _Job] = {}
        self._pending: collections.OrderedDict[Hashable, _Job] = collections.OrderedDict()
        self._running = 0
        self._avg_seconds = 0.05
        self._executor: concurrent.futures.ProcessPoolExecutor | None = None
        self._ready_counter: Any = None
        self._generation = 0
        self._closed = False
        self._loop: asyncio.AbstractEventLoop | None = None

    # -- lifecycle ----------------------------------------------------------------------------
    async def start(self) -> None:
        """Create the executor and start warming every worker (returns at once; see :attr:`ready`)."""
        self._loop = asyncio.get_running_loop()
        # Children inherit the environment: numba must be single-threaded in them even if a main
        # module imports numba before the initializer runs.
        os.environ["NUMBA_NUM_THREADS"] = "1"
        if self._cache_dir:
            os.environ.setdefault("NUMBA_CACHE_DIR", self._cache_dir)
        self._new_executor()

    def _new_executor(self) -> None:
        self._ready_counter = self._ctx.Value("i", 0)
        self._executor = concurrent.futures.ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=self._ctx,
            initializer=worker.init_worker,
            initargs=(self._ready_counter, self._build_delay, self._cache_dir),
        )
        # Processes start on demand: one probe per worker, each blocking until all are initialised,
        # makes the executor start all of them now.
        for _ in range(self.workers):
            probe = self._executor.submit(worker.wait_ready, self.workers, _READY_TIMEOUT)
            probe.add_done_callback(_ignore_result)

    async def close(self) -> None:
        self._closed = True
        for job in list(self._jobs.values()):
            if not job.future.done():
                job.future.cancel()
        self._jobs.clear()
        self._pending.clear()
        executor, self._executor = self._executor, None
        if executor is not None:
            try:
                await asyncio.to_thread(executor.shutdown, wait=True, cancel_futures=True)
            except RuntimeError:  # the interpreter is exiting: no new threads; do not wait
                executor.shutdown(wait=False, cancel_futures=True)

    # -- state --------------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        """True once every worker of the current executor has run its initializer."""
        counter = self._ready_counter
        return counter is not None and not self._closed and int(counter.value) >= self.workers

    @property
    def capacity(self) -> int:
        return self.slots + self.queue_limit

    def queue_depth(self) -> int:
        return len(self._pending)

    def running(self) -> int:
        """Jobs handed to the executor (running, or next in a worker's call queue)."""
        return self._running

    def retry_after(self) -> float:
        """Seconds until the queue has room again, estimated from recent job durations."""
        backlog = len(self._pending) / self.workers + 1
        return min(30.0, max(1.0, backlog * self._avg_seconds))

    # -- jobs ---------------------------------------------------------------------------------
    async def run(self, key: Hashable, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` in a worker; identical ``key`` in flight share one job."""
        if self._closed or self._executor is None:
            raise WorkerCrashed("the worker pool is not running", 1.0)
        job = self._jobs.get(key)
        if job is None:
            if self._running >= self.slots and len(self._pending) >= self.queue_limit:
                raise Overloaded(
                    f"the build queue is full ({self.queue_limit} jobs waiting); retry later",
                    self.retry_after(),
                )
            loop = asyncio.get_running_loop()
            job = _Job(key, fn, args, loop.create_future())
            job.future.add_done_callback(_ignore_result)
            self.submitted += 1
            self._jobs[key] = job
            self._pending[key] = job
            self._pump()
        job.waiters += 1
        try:
            return await asyncio.shield(job.future)
        except asyncio.CancelledError:
            job.waiters -= 1
            if job.waiters == 0 and not job.started and not job.future.done():
                self._pending.pop(key, None)
                self._jobs.pop(key, None)
                job.future.cancel()
            raise

    def _pump(self) -> None:
        while self._pending and self._running < self.slots and self._executor is not None:
            _, job = self._pending.popitem(last=False)
            self._submit(job)

    def _submit(self, job: _Job) -> None:
        assert self._executor is not None and self._loop is not None
        job.started = True
        job.attempts += 1
        job.started_at = time.monotonic()
        self._running += 1
        generation = self._generation
        try:
            cf = self._executor.submit(job.fn, *job.args)
        except BrokenProcessPool:
            self._running -= 1
            self._handle_crash(job, generation)
            return
        if job.timer is None:
            job.timer = self._loop.call_later(self.job_timeout, self._on_timeout, job)
        cf.add_done_callback(
            lambda f: self._loop.call_soon_threadsafe(self._on_done, job, f, generation)  # type: ignore[union-attr]
        )

    def _on_timeout(self, job: _Job) -> None:
        if job.future.done():
            return
        log.warning("job %r timed out after %.1f s", job.key, self.job_timeout)
        if self._jobs.get(job.key) is job:
            del self._jobs[job.key]
        self._pending.pop(job.key, None)
        job.future.set_exception(
            BuildTimeout(f"the chunk build took longer than {self.job_timeout:g} s", self.retry_after())
        )

    def _on_done(self, job: _Job, cf: concurrent.futures.Future[Any], generation: int) -> None:
        self._running -= 1
        try:
            self._settle(job, cf, generation)
        finally:
            self._pump()

    def _settle(self, job: _Job, cf: concurrent.futures.Future[Any], generation: int) -> None:
        if cf.cancelled():
            self._finish(job, exc=WorkerCrashed("the worker pool was shut down", 1.0))
            return
        exc = cf.exception()
        if isinstance(exc, BrokenProcessPool):
            self._handle_crash(job, generation)
            return
        seconds = time.monotonic() - job.started_at
        self._avg_seconds = 0.9 * self._avg_seconds + 0.1 * seconds
        if exc is None:
            self._finish(job, result=cf.result())
        elif isinstance(exc, worker.RemoteError):
            self._finish(job, exc=_library_error(exc))
        else:
            self._finish(job, exc=BuildFailed(repr(exc)))

    def _finish(self, job: _Job, *, result: Any = None, exc: BaseException | None = None) -> None:
        if job.timer is not None:
            job.timer.cancel()
        if self._jobs.get(job.key) is job:
            del self._jobs[job.key]
        if job.future.done():
            return
        if exc is not None:
            job.future.set_exception(exc)
        else:
            job.future.set_result(result)

    def _handle_crash(self, job: _Job, generation: int) -> None:
        if self._closed:
            self._finish(job, exc=WorkerCrashed("the worker pool was shut down", 1.0))
            return
        if generation == self._generation:
            self._restart()
        if job.attempts >= 2 or job.future.done():
            self._finish(job, exc=WorkerCrashed("a worker process died while building this chunk", 1.0))
            return
        # Retry once, ahead of the queue.
        job.started = False
        self._pending[job.key] = job
        self._pending.move_to_end(job.key, last=False)

    def _restart(self) -> None:
        self.restarts += 1
        self._generation += 1
        log.error("a pool worker died; recreating the pool (restart %d)", self.restarts)
        old = self._executor
        self._new_executor()
        if old is not None:
            old.shutdown(wait=False, cancel_futures=True)
        if self._on_restart is not None:
            self._on_restart()


def _ignore_result(fut: concurrent.futures.Future[Any] | asyncio.Future[Any]) -> None:
    """Mark a result as retrieved so an unawaited failure is not logged as 'never retrieved'."""
    if not fut.cancelled():
        fut.exception()
