"""A small Redis client for the shared cache's two hot commands (MGET, pipelined SET), on asyncio.

The shared cache runs on the event loop that serves every request, so what a round trip costs
there is what it costs the service. redis-py's asyncio client spends 165 us of CPU on a one-key
MGET and 272 us on a one-SET pipeline here (stream reader awaits, a connection pool, command
objects); this client is an :class:`asyncio.Protocol` on one connection: a command is one
``transport.write`` and a future, a reply is parsed from the bytes as they arrive, and commands
sent while others wait are pipelined on the connection (replies come back in order).

It speaks RESP2 and does only what the cache needs: ``AUTH`` and ``SELECT`` on connect, then any
command as a list of arguments. URLs: ``redis://[[user]:password@]host[:port][/db]``, ``rediss://``
(TLS, the system's trust store) and ``unix:///path?db=N&password=P``. Errors: :class:`RedisError`
(an error reply) and :class:`ConnectionError`/:class:`TimeoutError` (the connection is closed and
every command waiting on it fails; the next command connects again).
"""

from __future__ import annotations

import asyncio
import collections
import ssl
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Union, cast
from urllib.parse import parse_qsl, unquote, urlsplit

__all__ = ["Arg", "RedisError", "Reply", "RespClient", "Target", "parse_url"]

Reply = Union[bytes, int, None, list["Reply"], "RedisError"]
Arg = bytes | str | int


class RedisError(Exception):
    """An error reply from Redis (``-ERR ...``)."""


class _Incomplete(Exception):
    """The buffer ends inside a reply: wait for more bytes."""


@dataclass(frozen=True)
class Target:
    """Where and how to connect, from a Redis URL."""

    host: str | None
    port: int
    path: str | None
    tls: bool
    username: str | None
    password: str | None
    db: int


def parse_url(url: str) -> Target:
    """The :class:`Target` of a ``redis://``, ``rediss://`` or ``unix://`` URL (ValueError if not one)."""
    parts = urlsplit(url)
    query = dict(parse_qsl(parts.query))
    if parts.scheme == "unix":
        if not parts.path:
            raise ValueError(f"a unix:// Redis URL needs a socket path: {url!r}")
        return Target(
            None, 0, parts.path, False, query.get("username"), query.get("password"), int(query.get("db", "0"))
        )
    if parts.scheme not in ("redis", "rediss"):
        raise ValueError(f"not a Redis URL (redis://, rediss:// or unix://): {url!r}")
    db = parts.path.strip("/")
    return Target(
        parts.hostname or "localhost",
        parts.port or 6379,
        None,
        parts.scheme == "rediss",
        unquote(parts.username) if parts.username else None,
        unquote(parts.password) if parts.password is not None else query.get("password"),
        int(db or query.get("db", "0")),
    )


def _encode(args: Sequence[Arg]) -> list[bytes]:
    """RESP array of bulk strings; a large value stays its own buffer (written without a copy)."""
    out = [b"*%d\r\n" % len(args)]
    for arg in args:
        data = arg if isinstance(arg, bytes) else str(arg).encode()
        out.append(b"$%d\r\n" % len(data))
        out.append(data)
        out.append(b"\r\n")
    return out


def _parse(buf: bytearray, pos: int) -> tuple[Reply, int]:
    """One reply from ``buf[pos:]`` and the position after it; :class:`_Incomplete` if it has not all arrived."""
    end = buf.find(b"\r\n", pos)
    if end < 0:
        raise _Incomplete
    kind, line = buf[pos], bytes(buf[pos + 1 : end])
    pos = end + 2
    if kind == 0x2B:  # + simple string
        return line, pos
    if kind == 0x2D:  # - error
        return RedisError(line.decode(errors="replace")), pos
    if kind == 0x3A:  # : integer
        return int(line), pos
    if kind == 0x24:  # $ bulk string
        n = int(line)
        if n < 0:
            return None, pos
        if len(buf) < pos + n + 2:
            raise _Incomplete
        return bytes(buf[pos : pos + n]), pos + n + 2
    if kind == 0x2A:  # * array
        n = int(line)
        if n < 0:
            return None, pos
        items: list[Reply] = []
        for _ in range(n):
            item, pos = _parse(buf, pos)
            items.append(item)
        return items, pos
    raise ConnectionError(f"Redis sent a reply of an unknown type {chr(kind)!r}")


class _Protocol(asyncio.Protocol):
    def __init__(self) -> None:
        self.transport: asyncio.Transport | None = None
        self.buffer = bytearray()
        self.waiting: collections.deque[asyncio.Future[Reply]] = collections.deque()
        self.lost: BaseException | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # uvloop's transports are not asyncio.Transport subclasses, but have its methods
        self.transport = cast(asyncio.Transport, transport)

    def data_received(self, data: bytes) -> None:
        buf = self.buffer
        buf += data
        pos = 0
        while self.waiting and pos < len(buf):
            try:
                reply, pos = _parse(buf, pos)
            except _Incomplete:
                break
            except (ConnectionError, ValueError) as exc:  # not RESP: nothing after it can be trusted
                self.close(ConnectionError(f"Redis sent a malformed reply: {exc}"))
                return
            waiter = self.waiting.popleft()
            if not waiter.done():
                waiter.set_result(reply)
        del buf[:pos]

    def connection_lost(self, exc: Exception | None) -> None:
        self.close(ConnectionError(f"the connection to Redis was lost: {exc}" if exc else "Redis closed it"))

    def close(self, exc: BaseException) -> None:
        if self.lost is None:
            self.lost = exc
        while self.waiting:
            waiter = self.waiting.popleft()
            if not waiter.done():
                waiter.set_exception(self.lost)
        if self.transport is not None:
            self.transport.close()


class RespClient:
    """One pipelined connection to Redis, opened on first use and again after it fails."""

    def __init__(self, url: str, *, connect_timeout: float = 1.0) -> None:
        self.target = parse_url(url)
        self.connect_timeout = connect_timeout
        self._protocol: _Protocol | None = None
        self._connecting: asyncio.Task[_Protocol] | None = None

    async def execute(self, *commands: Sequence[Arg]) -> list[Reply]:
        """Send ``commands`` at once (a pipeline) and return their replies in order; an error reply
        is returned as a :class:`RedisError` object. Cancelling this closes the connection (the
        replies still to come could not be matched to their commands otherwise)."""
        protocol = self._protocol
        if protocol is None or protocol.lost is not None:
            protocol = await self._connect()
        return await self._send(protocol, commands)

    async def _send(self, protocol: _Protocol, commands: Sequence[Sequence[Arg]]) -> list[Reply]:
        assert protocol.transport is not None
        loop = asyncio.get_running_loop()
        waiters = [loop.create_future() for _ in commands]
        protocol.waiting.extend(waiters)
        parts = [part for command in commands for part in _encode(command)]
        if sum(map(len, parts)) <= 16384:  # small: one buffer (writelines of many small parts costs more)
            protocol.transport.write(b"".join(parts))
        else:  # large values are written from their own buffers, not copied
            protocol.transport.writelines(parts)
        try:
            return [await waiter for waiter in waiters]
        except asyncio.CancelledError:
            protocol.close(ConnectionError("a command was cancelled (timed out)"))
            raise

    async def _connect(self) -> _Protocol:
        if self._connecting is None:
            self._connecting = asyncio.ensure_future(self._open())
        connecting = self._connecting
        try:
            return await asyncio.shield(connecting)
        finally:
            if connecting.done() and self._connecting is connecting:
                self._connecting = None

    async def _open(self) -> _Protocol:
        t = self.target
        loop = asyncio.get_running_loop()
        async with asyncio.timeout(self.connect_timeout):
            if t.path is not None:
                _, protocol = await loop.create_unix_connection(_Protocol, t.path)
            else:
                context = ssl.create_default_context() if t.tls else None
                _, protocol = await loop.create_connection(_Protocol, t.host or "localhost", t.port, ssl=context)
            setup: list[list[Arg]] = []
            if t.password is not None:
                setup.append(["AUTH", t.username, t.password] if t.username else ["AUTH", t.password])
            if t.db:
                setup.append(["SELECT", t.db])
            if setup:
                for reply in await self._send(protocol, setup):
                    if isinstance(reply, RedisError):
                        protocol.close(ConnectionError(f"Redis refused the connection: {reply}"))
                        raise reply
        self._protocol = protocol
        return protocol

    async def aclose(self) -> None:
        if self._protocol is not None:
            self._protocol.close(ConnectionError("the client was closed"))
            self._protocol = None
