"""Graceful shutdown of the long-lived connections: WebSocket sessions and HTTP streams.

uvicorn's own shutdown (on SIGTERM or SIGINT) stops accepting, gives HTTP requests
``timeout_graceful_shutdown`` to finish, then cancels them; but it closes every WebSocket at once
with 1012, before the application can say anything. So the service puts a :class:`Drain` in front:

1. ``Drain.install`` (called in the app's lifespan, in the main thread) chains a handler in front of
   the SIGTERM and SIGINT handlers uvicorn installed (``signal.getsignal``/``signal.signal``, public
   API; nothing of uvicorn's is touched). The first signal starts the drain instead of the server's
   shutdown; a second one passes straight through (uvicorn then shuts down at once, as before).
2. While draining, every WebSocket session gets a ``shutdown`` message, sends the frames it has in
   flight, then an ``error`` message and the close 1012 (docs/streaming.md); new WebSockets are
   refused with 1012. HTTP streams go on until the deadline, then end at a frame boundary.
3. Once no WebSocket session is left (at once if there was none), or at the deadline, the signal is
   handed to uvicorn's handler, which shuts down as it always does: its grace period starts then,
   and every stream has ended by the deadline, which is within it.

The deadline is ``grace - margin`` after the signal, ``margin = min(1 s, grace / 4)``: the whole
shutdown still takes at most about one ``graceful_timeout`` (the margin leaves time to send a last
close). Without the handler (a server not run in the main thread), WebSockets get uvicorn's 1012.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

__all__ = ["Drain"]

log = logging.getLogger("server.shutdown")

_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class Drain:
    """The shutdown phase of the long-lived connections (see the module's docstring)."""

    def __init__(self, grace: float) -> None:
        self.grace = float(grace)
        self.margin = min(1.0, self.grace / 4)
        self.started = False
        self.deadline = float("inf")  # loop.time() by which every stream and session has ended
        self.sessions = 0
        self._started = asyncio.Event()
        self._idle = asyncio.Event()
        self._idle.set()
        self._handover: Callable[[], None] | None = None
        self._watcher: asyncio.Task[None] | None = None

    # -- the signal ---------------------------------------------------------------------------
    def install(self) -> Callable[[], None]:
        """Chain the handler in front of the current SIGTERM/SIGINT handlers (main thread only, and
        only in front of a Python handler: uvicorn's). Returns the function that restores them."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None
        loop = asyncio.get_running_loop()
        previous: dict[int, Callable[[int, FrameType | None], Any]] = {}

        def handler(sig: int, frame: FrameType | None) -> None:
            prev = previous[sig]
            if self.started or self._handover is not None:
                self._handover = None  # the server gets this signal now, not the first one later too
                prev(sig, frame)  # a second signal: shut down now
                return
            self._handover = lambda: prev(sig, frame)
            loop.call_soon_threadsafe(self.begin)

        for sig in _SIGNALS:
            prev = signal.getsignal(sig)
            if callable(prev):
                previous[sig] = prev
                signal.signal(sig, handler)

        def restore() -> None:
            for sig, prev in previous.items():
                if signal.getsignal(sig) is handler:
                    signal.signal(sig, prev)

        return restore

    def begin(self) -> None:
        """Start draining (idempotent): tell sessions and streams, then hand over to the server."""
        if self.started:
            return
        loop = asyncio.get_running_loop()
        self.started = True
        self.deadline = loop.time() + self.grace - self.margin
        self._started.set()
        log.info(
            "shutting down: %d WebSocket session(s) told to reconnect; streams end within %.1f s",
            self.sessions,
            self.grace - self.margin,
        )
        self._watcher = loop.create_task(self._hand_over())

    async def _hand_over(self) -> None:
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(self.remaining()):
                await self._idle.wait()
        handover, self._handover = self._handover, None
        if handover is not None:
            handover()

    # -- for sessions and streams -------------------------------------------------------------
    def remaining(self) -> float:
        """Seconds left until the deadline (``inf`` before the drain started)."""
        if not self.started:
            return float("inf")
        return max(0.0, self.deadline - asyncio.get_running_loop().time())

    async def wait_started(self) -> None:
        await self._started.wait()

    async def wait_deadline(self) -> None:
        """Return at the deadline (never before the drain started)."""
        await self._started.wait()
        await asyncio.sleep(self.remaining())

    @contextlib.contextmanager
    def session(self) -> Iterator[None]:
        """Count a WebSocket session: the server's shutdown waits for it (until the deadline)."""
        self.sessions += 1
        self._idle.clear()
        try:
            yield
        finally:
            self.sessions -= 1
            if self.sessions == 0:
                self._idle.set()
