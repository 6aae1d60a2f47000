"""Connection-level limits uvicorn does not enforce by itself: a bounded time to send a request, a
bounded size of its head, and a bounded time a response write may stay blocked.

uvicorn (0.56, httptools) arms its keep-alive timer only *after* a response, and llhttp has no limit
on the size of a request head. Without this module a client that connects and sends nothing, or
sends its headers one byte a second (slowloris), holds a connection (a file descriptor and a parser)
forever, and a client may send megabytes of headers that are all kept in memory. Measured on this
service before the fix: an idle connection was still open after 8 s, a 1 MiB header and 20,000
headers were both answered 200.

:func:`guarded_httptools` returns a subclass of uvicorn's ``HttpToolsProtocol`` (pass it as
``uvicorn.Config(http=...)``) that adds:

* **request read timeout** (``request_read_timeout``): from the first byte of a request (or the
  connection being opened) to the end of its body, checked by one sweep timer per server (every
  ``min(1 s, timeout / 4)``: a request expires within one interval after the timeout). Expired
  before a response started (in the head, or while the app waits for the body): ``408`` and the
  connection is closed (the app sees a disconnect). Idle time between requests is uvicorn's own
  ``timeout_keep_alive``.
* **request head limits** (``max_header_bytes`` for the request line target plus every header name
  and value, ``max_headers`` for their number): beyond either, ``431`` and the connection is closed.
  A head still arriving is refused once more than the limit (+1 KiB) has been received, so at most
  one read beyond the limit is ever buffered.
* **write stall timeout** (``write_stall_timeout``): a response write that stays blocked (the client
  does not read, its TCP window is full) for longer closes the connection, so a client that never
  reads cannot keep a request task and its buffers alive. Streams and WebSockets have the same
  bound at their own level (``stream_send_timeout``).

A WebSocket upgrade hands the transport to the WebSocket protocol: every timer of the HTTP phase is
cancelled then (the WebSocket has its own idle timeout and ``ws_max_size``).

It also carries **direct replies** (``direct``, :class:`server.fastpath.DirectChunks`): once a
request head is complete, and only when no response is in progress on the connection (none being
built, none queued) and the client reads its responses, the hook may answer it without an ASGI
request cycle: at once (a cached chunk, a 304, an early
503), or from a task (a miss being built). While that task runs, a stand-in for uvicorn's request
cycle keeps requests pipelined behind it waiting, in order; a disconnect cancels the task (its
build is withdrawn if no one else waits for it); a graceful shutdown lets it finish and closes.
Replies get uvicorn's default headers (``date``) and are written head and body in one vectored
write.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from uvicorn.protocols.http.httptools_impl import STATUS_LINE, HttpToolsProtocol

__all__ = ["HttpLimits", "guarded_httptools"]


@dataclass(frozen=True)
class HttpLimits:
    request_read_timeout: float = 10.0
    max_header_bytes: int = 32 * 1024
    max_headers: int = 100
    write_stall_timeout: float = 30.0
    direct: Callable[[bytes, bytes, list[tuple[bytes, bytes]]], Any] | None = None
    """Called with (method, request target, headers) once a head is complete, between requests:
    a reply ``(status, header lines, body)`` to write at once, a task whose result is the reply, an
    int to let the request through to the app with ``scope[ADMITTED_KEY]`` set to it, or None (see
    :class:`server.fastpath.DirectChunks`)."""


ADMITTED_KEY = "worldgen.admitted"
"""Scope key set to the direct hook's mark of a request it let through (the fast path reads it back:
ChunkService.let_through / arrived)."""

_REASONS = {408: b"Request Timeout", 431: b"Request Header Fields Too Large"}


class _NoEvent:
    def set(self) -> None:
        pass


_NO_EVENT = _NoEvent()
_INTERNAL_ERROR = (500, b"content-type: text/plain; charset=utf-8\r\ncontent-length: 21\r\n", b"Internal Server Error")


class _PendingReply:
    """Stands in for uvicorn's ``RequestResponseCycle`` while a direct reply is being built, as the
    connection's current cycle: requests pipelined behind it wait for it (uvicorn queues a request
    while the current cycle is incomplete), and a disconnect or a shutdown is noted on it."""

    response_started = False

    def __init__(self, keep_alive: bool) -> None:
        self.keep_alive = keep_alive
        self.response_complete = False
        self.disconnected = False
        self.message_event = _NO_EVENT
        self.task: asyncio.Task[Any] | None = None


class _Sweeper:
    """One timer per server (not one per request): every ``interval`` it expires the connections
    whose current request has been read for longer than the read timeout. A request costs two
    attribute stores instead of a timer handle created and cancelled (~5% of a cache hit's cost)."""

    def __init__(self, loop: asyncio.AbstractEventLoop, connections: set[Any], timeout: float) -> None:
        self.loop = loop
        self.connections = connections
        self.timeout = timeout
        self.interval = min(1.0, timeout / 4)
        self.handle: asyncio.TimerHandle | None = None

    def ensure(self) -> None:
        if self.handle is None:
            self.handle = self.loop.call_later(self.interval, self.sweep)

    def sweep(self) -> None:
        self.handle = None
        deadline = self.loop.time() - self.timeout
        for conn in list(self.connections):
            since = getattr(conn, "_read_since", None)
            if since is not None and since <= deadline:
                conn._read_expired()
        if self.connections:
            self.ensure()


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """``HttpToolsProtocol`` with the limits of :class:`HttpLimits` (see the module docstring)."""

    limits: HttpLimits = HttpLimits()

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._read_since: float | None = None  # loop time the current request started arriving
        self._stall_timer: asyncio.TimerHandle | None = None
        self._head_raw = 0  # raw bytes received while in a request head (httptools buffers them)
        self._in_head = True
        self._refused = False
        self._direct = False  # the current request is answered by limits.direct (no ASGI cycle)
        self._pending: _PendingReply | None = None
        self._default_headers: tuple[object, bytes] = (None, b"")
        sweeper = getattr(self.server_state, "_worldgen_sweeper", None)
        if sweeper is None or sweeper.loop is not self.loop:
            sweeper = _Sweeper(self.loop, self.connections, self.limits.request_read_timeout)
            self.server_state._worldgen_sweeper = sweeper  # type: ignore[attr-defined]
        self._sweeper: _Sweeper = sweeper

    # -- timers -------------------------------------------------------------------------------
    def _disarm_stall(self) -> None:
        if self._stall_timer is not None:
            self._stall_timer.cancel()
            self._stall_timer = None

    def _read_expired(self) -> None:
        self._read_since = None
        if self.transport is None or self.transport.is_closing():
            return
        cycle = self.cycle
        if self._direct:  # answered already while its body still trickles in: just drop it
            self.transport.close()
        elif cycle is None or cycle.response_complete or not cycle.response_started:
            # Still in the head, or the app is waiting for the rest of the body: answer 408 (the
            # app then sees a disconnect and its own response goes nowhere).
            self._refuse(408, "the request was not received within the read timeout")
        else:  # the app already answers: just drop the connection
            self.transport.close()

    def _stall_expired(self) -> None:
        self._stall_timer = None
        if self.transport is not None and not self.transport.is_closing():
            stall = self.limits.write_stall_timeout
            self.logger.info("closing a connection whose client has not read for %.0f s", stall)
            self.transport.abort()

    def _refuse(self, status: int, message: str) -> None:
        self._refused = True
        self._read_since = None
        body = json.dumps({"detail": message, "field": None}, separators=(",", ":")).encode()
        head = b"HTTP/1.1 %d %s\r\n" % (status, _REASONS[status])
        headers = b"content-type: application/json\r\ncontent-length: %d\r\nconnection: close\r\n\r\n" % len(body)
        self.transport.write(head + headers + body)
        self.transport.close()

    def _too_large(self) -> None:
        self._refuse(
            431,
            f"the request head is larger than {self.limits.max_header_bytes} bytes "
            f"or has more than {self.limits.max_headers} headers",
        )

    # -- protocol events ----------------------------------------------------------------------
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._read_since = self.loop.time()
        self._sweeper.ensure()

    def connection_lost(self, exc: Exception | None) -> None:
        self._read_since = None
        self._disarm_stall()
        pending = self._pending
        if pending is not None and pending.task is not None:
            pending.task.cancel()  # withdraws its waiter from the build (ChunkService / WorkerPool)
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        if self._read_since is None:  # the first bytes of a next request
            self._read_since = self.loop.time()
        if self._in_head:
            self._head_raw += len(data)
            super().data_received(data)
            # httptools hands a header to us only once it is complete: a header that never ends is
            # caught here, after at most one read's worth of bytes beyond the limit.
            if self._in_head and not self._refused and self._head_raw > self.limits.max_header_bytes + 1024:
                self._too_large()
        else:
            super().data_received(data)

    def send_400_response(self, msg: str) -> None:
        if self._refused:  # a limit already answered this request
            return
        super().send_400_response(msg)

    def handle_websocket_upgrade(self) -> None:
        self._read_since = None  # the WebSocket has its own idle timeout and size cap
        self._disarm_stall()
        super().handle_websocket_upgrade()

    def pause_writing(self) -> None:
        super().pause_writing()
        if self._stall_timer is None:
            self._stall_timer = self.loop.call_later(self.limits.write_stall_timeout, self._stall_expired)

    def resume_writing(self) -> None:
        self._disarm_stall()
        super().resume_writing()

    # -- parser callbacks ---------------------------------------------------------------------
    def on_headers_complete(self) -> None:
        self._in_head = False
        if self._refused:
            return
        limits = self.limits
        # The raw count is an upper bound of the head (it may include body bytes of the same read):
        # only a large one needs the exact size.
        if len(self.headers) > limits.max_headers or (
            self._head_raw > limits.max_header_bytes
            and len(self.url) + sum(len(n) + len(v) for n, v in self.headers) > limits.max_header_bytes
        ):
            self._too_large()
            return
        # A direct reply just before this request (in the same read) armed the keep-alive timer;
        # uvicorn disarms it only when data arrives, and it must not run during this request.
        self._unset_keepalive_if_required()
        if self.transport.is_closing():
            # A direct reply just before closed the connection (the 500 of a failing hook; llhttp
            # itself stops after connection: close): drop the rest of what was read, as uvicorn
            # never starts a request then.
            self._refused = True
            return
        direct = limits.direct
        # Only between requests (no response in progress, nothing pipelined behind one), so the
        # answer cannot overtake an earlier response on this connection; and only while the
        # client reads: with the write buffer full the request takes the app's cycle, which waits
        # for it to drain and holds back the requests behind it (else a client that pipelines
        # and never reads would make us buffer without bound).
        if (
            direct is not None
            and not self.pipeline
            and (self.cycle is None or self.cycle.response_complete)
            and not self.flow.write_paused
            and not self.parser.should_upgrade()  # a WebSocket never reaches the fast path's count
        ):
            try:
                reply = direct(self.parser.get_method(), self.url, self.headers)
            except Exception:  # a bug: httptools would turn it into a 400 and hide it
                self.logger.exception("Exception in a direct reply")
                self._direct = True
                self._write_reply(_INTERNAL_ERROR, False)
                return
            if reply is None:
                super().on_headers_complete()
            elif isinstance(reply, int):
                super().on_headers_complete()
                self.scope[ADMITTED_KEY] = reply  # type: ignore[literal-required]  # its task has not run yet
            else:
                self._direct = True
                keep_alive = (
                    self.parser.get_http_version() == "1.1"
                    and self.parser.should_keep_alive()
                    and time.monotonic() < self.deadline
                )
                if isinstance(reply, tuple):
                    self._write_reply(reply, keep_alive)
                else:
                    self._start_pending(reply, keep_alive)
            return
        super().on_headers_complete()

    # -- direct replies -------------------------------------------------------------------------
    def _write_reply(self, reply: tuple[int, bytes, bytes], keep_alive: bool) -> None:
        """Write a whole response (head and body in one vectored write) and finish the request as
        uvicorn finishes one (keep-alive timer, pipelined requests, or close)."""
        status, lines, body = reply
        defaults = self.server_state.default_headers
        memo, block = self._default_headers
        if memo is not defaults:  # uvicorn makes a new list each second (the date header)
            block = b"".join(b"%s: %s\r\n" % (name, value) for name, value in defaults)
            self._default_headers = (defaults, block)
        head = STATUS_LINE[status] + block + lines + (b"\r\n" if keep_alive else b"connection: close\r\n\r\n")
        if body:
            self.transport.writelines((head, body))
        else:
            self.transport.write(head)
        if not keep_alive:
            self.transport.close()
        self.on_response_complete()  # counts the request; then the keep-alive timer or the next request

    def _start_pending(self, task: asyncio.Task[Any], keep_alive: bool) -> None:
        pending = _PendingReply(keep_alive)
        self.cycle = pending  # type: ignore[assignment]  # a stand-in: see _PendingReply
        self._pending = pending
        pending.task = task
        self.tasks.add(task)  # a graceful shutdown waits for it, as for the app's requests
        task.add_done_callback(self._pending_done)

    def _pending_done(self, task: asyncio.Task[Any]) -> None:
        self.tasks.discard(task)
        pending = self._pending
        if pending is None or pending.task is not task:
            return
        self._pending = None
        pending.response_complete = True
        exc = None if task.cancelled() else task.exception()  # retrieved in every case
        if exc is not None:  # a bug, logged even when the client has gone
            self.logger.error("Exception in a direct reply", exc_info=exc)
        if pending.disconnected or self.transport.is_closing():
            return
        if task.cancelled() or exc is not None:
            # Cancelled with the client still there (the pool closing, a shutdown timeout), or a
            # bug: answer 500 and close, as uvicorn does for the app.
            self._write_reply(_INTERNAL_ERROR, False)
            return
        self._write_reply(task.result(), pending.keep_alive)

    # After a refusal the rest of the bytes already handed to the parser are parsed, but no request
    # is started from them.
    def on_body(self, body: bytes) -> None:
        if not (self._refused or self._direct):
            super().on_body(body)

    def on_message_complete(self) -> None:
        self._read_since = None
        self._in_head = True
        self._head_raw = 0
        if self._direct:  # answered (or being answered) directly: no request cycle was started
            self._direct = False
        elif not self._refused:
            super().on_message_complete()


def guarded_httptools(limits: HttpLimits) -> type[GuardedHttpToolsProtocol]:
    """A protocol class for ``uvicorn.Config(http=...)`` enforcing ``limits``."""
    return type("GuardedHttpToolsProtocol", (GuardedHttpToolsProtocol,), {"limits": limits})
