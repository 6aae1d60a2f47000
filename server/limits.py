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
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

__all__ = ["HttpLimits", "guarded_httptools"]


@dataclass(frozen=True)
class HttpLimits:
    request_read_timeout: float = 10.0
    max_header_bytes: int = 32 * 1024
    max_headers: int = 100
    write_stall_timeout: float = 30.0
    shed: Callable[[bytes, bytes], bytes | int | None] | None = None
    """Called with (method, request target) once a head is complete: a whole response to answer
    with at once (the early 503 of :func:`server.fastpath.early_shedder`); an int to let the request
    through with ``scope[ADMITTED_KEY]`` set to it; or None."""


ADMITTED_KEY = "worldgen.admitted"
"""Scope key set to the shed hook's mark of a request it let through (the fast path reads it back:
ChunkService.let_through / arrived)."""

_REASONS = {408: b"Request Timeout", 431: b"Request Header Fields Too Large"}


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
        self._shed = False  # the current request was answered by limits.shed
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
        if cycle is None or cycle.response_complete or not cycle.response_started:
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
        shed = limits.shed
        # Only between requests (no response in progress, nothing pipelined behind one), so the
        # answer cannot overtake an earlier response on this connection.
        if (
            shed is not None
            and not self.pipeline
            and (self.cycle is None or self.cycle.response_complete)
            and not self.parser.should_upgrade()  # a WebSocket never reaches the fast path's count
        ):
            response = shed(self.parser.get_method(), self.url)
            if isinstance(response, int):
                super().on_headers_complete()
                self.scope[ADMITTED_KEY] = response  # type: ignore[literal-required]  # its task has not run yet
                return
            if response is not None:
                self._shed = True
                self.transport.write(response)
                if self.parser.should_keep_alive() and self.parser.get_http_version() == "1.1":
                    self.on_response_complete()  # as after any response: keep-alive timer, reads
                else:
                    self.transport.close()
                return
        super().on_headers_complete()

    # After a refusal the rest of the bytes already handed to the parser are parsed, but no request
    # is started from them.
    def on_body(self, body: bytes) -> None:
        if not (self._refused or self._shed):
            super().on_body(body)

    def on_message_complete(self) -> None:
        self._read_since = None
        self._in_head = True
        self._head_raw = 0
        if self._shed:  # answered already; no request cycle was started for it
            self._shed = False
        elif not self._refused:
            super().on_message_complete()


def guarded_httptools(limits: HttpLimits) -> type[GuardedHttpToolsProtocol]:
    """A protocol class for ``uvicorn.Config(http=...)`` enforcing ``limits``."""
    return type("GuardedHttpToolsProtocol", (GuardedHttpToolsProtocol,), {"limits": limits})
