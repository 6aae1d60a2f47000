"""Direct replies from the HTTP protocol (server/limits.py, ``HttpLimits.direct``) on a real uvicorn
(uvloop + httptools) with a scripted hook and a trivial ASGI app: framing, keep-alive and close,
pipelined requests kept in order behind a reply still being built, a disconnect cancelling it, a
failing reply, and a graceful shutdown waiting for it. The chunk hook itself
(server.fastpath.DirectChunks) is compared with the routes in tests/test_server_http.py."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any
from urllib.parse import parse_qs, urlsplit

import httptools
import pytest
import uvicorn
from server_fixtures import free_port

from server.limits import ADMITTED_KEY, HttpLimits, guarded_httptools


class Script:
    """The hook: the request target decides the answer. Records what happened."""

    def __init__(self) -> None:
        self.cancelled: list[str] = []
        self.started: list[str] = []
        self.app_marks: list[object] = []

    def __call__(self, method: bytes, url: bytes, headers: list[tuple[bytes, bytes]]) -> Any:
        parts = urlsplit(url.decode())
        query = {k: v[0] for k, v in parse_qs(parts.query).items()}
        path = parts.path
        if path == "/now":
            body = b"now:" + query.get("n", "").encode()
            return 200, b"content-type: text/plain\r\ncontent-length: %d\r\n" % len(body), body
        if path == "/big":
            return 200, b"content-length: 20000\r\n", b"b" * 20000
        if path == "/empty":
            return 304, b"etag: \"x\"\r\n", b""
        if path == "/later":
            return asyncio.get_running_loop().create_task(self._later(query.get("n", ""), float(query.get("d", "0.2"))))
        if path == "/boom":
            return asyncio.get_running_loop().create_task(self._boom())
        if path == "/mark":
            return 2
        if path == "/raise":
            raise RuntimeError("a bug in the hook")
        return None  # the app

    async def _later(self, n: str, delay: float) -> tuple[int, bytes, bytes]:
        self.started.append(n)
        try:
            await asyncio.sleep(delay)
        except asyncio.CancelledError:
            self.cancelled.append(n)
            raise
        body = b"later:" + n.encode()
        return 200, b"content-type: text/plain\r\ncontent-length: %d\r\n" % len(body), body

    async def _boom(self) -> tuple[int, bytes, bytes]:
        await asyncio.sleep(0)
        raise RuntimeError("a bug in a reply")


@contextlib.contextmanager
def scripted_server(**config: Any) -> Iterator[tuple[Script, int, uvicorn.Server]]:
    """A real uvicorn with the :class:`Script` hook and a trivial app (which answers ``app:<path>``,
    after 1.5 s for ``/slow``) on a free loopback port."""
    script = Script()

    async def app(scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] == "lifespan":
            while (await receive())["type"] != "lifespan.shutdown":
                await send({"type": "lifespan.startup.complete"})
            await send({"type": "lifespan.shutdown.complete"})
            return
        script.app_marks.append(scope.get(ADMITTED_KEY))
        if scope["path"] == "/slow":
            await asyncio.sleep(1.5)
        body = b"app:" + scope["path"].encode()
        await send({"type": "http.response.start", "status": 200, "headers": [(b"content-length", b"%d" % len(body))]})
        await send({"type": "http.response.body", "body": body})

    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(
            app, host="127.0.0.1", port=port, loop="uvloop", http=guarded_httptools(HttpLimits(direct=script)),
            lifespan="on", log_level="critical", access_log=False, server_header=False, **config,
        )
    )  # fmt: skip
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "the server did not start"
        time.sleep(0.01)
    try:
        yield script, port, server
    finally:
        server.should_exit = True
        thread.join(timeout=30)


@pytest.fixture()
def direct() -> Iterator[tuple[Script, int, uvicorn.Server]]:
    with scripted_server(timeout_graceful_shutdown=5) as running:
        yield running


class Response:
    def __init__(self) -> None:
        self.headers: dict[str, str] = {}
        self.body = b""
        self.complete = False

    def on_header(self, name: bytes, value: bytes) -> None:
        self.headers[name.decode().lower()] = value.decode()

    def on_body(self, body: bytes) -> None:
        self.body += body

    def on_message_complete(self) -> None:
        self.complete = True


def read_responses(sock: socket.socket, n: int, timeout: float = 10.0) -> tuple[list[tuple[int, Response]], bool]:
    """``n`` responses parsed with httptools' response parser, and whether the server then closed."""
    sock.settimeout(timeout)
    out: list[tuple[int, Response]] = []
    buf = b""
    closed = False
    while len(out) < n:
        data = sock.recv(65536)
        if not data:
            closed = True
            break
        buf += data
        while buf:
            r = Response()
            parser = httptools.HttpResponseParser(r)
            head_end = buf.find(b"\r\n\r\n")
            if head_end < 0:
                break
            head = buf[: head_end + 4]
            length = 0
            for line in head.split(b"\r\n")[1:]:
                if line.lower().startswith(b"content-length:"):
                    length = int(line.split(b":", 1)[1])
            if len(buf) < len(head) + length:
                break
            parser.feed_data(buf[: len(head) + length])
            assert r.complete
            out.append((parser.get_status_code(), r))
            buf = buf[len(head) + length :]
    if len(out) == n and not closed:
        sock.settimeout(0.3)
        try:
            closed = sock.recv(1) == b""
        except TimeoutError:
            closed = False
    return out, closed


def get(path: str, extra: str = "", version: str = "1.1") -> bytes:
    return f"GET {path} HTTP/{version}\r\nhost: t\r\n{extra}\r\n".encode()


def test_a_direct_reply_is_a_whole_response_and_the_connection_stays_open(direct: Any) -> None:
    _, port, _ = direct
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/now?n=1"))
        ((status, r),), closed = read_responses(s, 1)
        assert (status, r.body, closed) == (200, b"now:1", False)
        assert set(r.headers) == {"date", "content-type", "content-length"}  # uvicorn's date header too
        s.sendall(get("/empty") + get("/app"))  # a reply without a body, then the app, on the same socket
        got, closed = read_responses(s, 2)
        assert [g[0] for g in got] == [304, 200] and got[1][1].body == b"app:/app" and not closed
        assert got[0][1].headers["etag"] == '"x"'


def test_requests_pipelined_behind_a_reply_being_built_keep_their_order(direct: Any) -> None:
    script, port, _ = direct
    with socket.create_connection(("127.0.0.1", port)) as s:
        t0 = time.monotonic()
        s.sendall(get("/later?n=a&d=0.3") + get("/now?n=b") + get("/app") + get("/later?n=c&d=0.05") + get("/mark"))
        got, closed = read_responses(s, 5)
    # Behind a reply in progress the hook is not asked (its answer could overtake it): the app
    # answers those, in order, after it.
    assert [r.body for _, r in got] == [b"later:a", b"app:/now", b"app:/app", b"app:/later", b"app:/mark"]
    assert time.monotonic() - t0 >= 0.3 and not closed
    assert script.app_marks == [None] * 4 and script.started == ["a"]


def test_the_hook_can_let_a_request_through_with_a_mark(direct: Any) -> None:
    script, port, _ = direct
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/mark"))
        ((status, r),), _ = read_responses(s, 1)
    assert (status, r.body, script.app_marks) == (200, b"app:/mark", [2])


@pytest.mark.parametrize(("extra", "version"), [("connection: close\r\n", "1.1"), ("", "1.0")])
def test_connection_close_and_http_1_0_are_closed_after_the_reply(direct: Any, extra: str, version: str) -> None:
    _, port, _ = direct
    for path in ("/now?n=x", "/later?n=y&d=0.01"):
        with socket.create_connection(("127.0.0.1", port)) as s:
            s.sendall(get(path, extra, version))
            ((status, r),), closed = read_responses(s, 1)
            assert status == 200 and r.headers["connection"] == "close" and closed, (path, r.headers)


def test_a_client_that_leaves_cancels_the_reply_being_built(direct: Any) -> None:
    script, port, _ = direct
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(get("/later?n=gone&d=5"))
    deadline = time.monotonic() + 5
    while "gone" not in script.started and time.monotonic() < deadline:
        time.sleep(0.01)
    s.close()
    while "gone" not in script.cancelled and time.monotonic() < deadline:
        time.sleep(0.01)
    assert script.cancelled == ["gone"]


def test_a_failing_reply_is_a_500_and_the_server_goes_on(direct: Any) -> None:
    _, port, _ = direct
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/boom") + get("/now?n=never"))
        ((status, r),), closed = read_responses(s, 1)
        assert (status, r.body, r.headers["connection"], closed) == (500, b"Internal Server Error", "close", True)
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/now?n=after"))
        ((status, r),), _ = read_responses(s, 1)
        assert (status, r.body) == (200, b"now:after")


def test_a_graceful_shutdown_finishes_the_reply_being_built_then_closes(direct: Any) -> None:
    script, port, server = direct
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/later?n=last&d=2"))
        deadline = time.monotonic() + 5
        while "last" not in script.started and time.monotonic() < deadline:
            time.sleep(0.01)
        server.should_exit = True
        ((status, r),), closed = read_responses(s, 1)
    assert (status, r.body, r.headers.get("connection"), closed) == (200, b"later:last", "close", True)


@pytest.fixture()
def short_keep_alive() -> Iterator[tuple[Script, int, list[Any]]]:
    """The scripted server with a 1 s keep-alive timeout; also yields its open connections."""
    with scripted_server(timeout_keep_alive=1) as (script, port, server):
        yield script, port, server.server_state.connections  # type: ignore[misc]


@pytest.mark.parametrize("behind", ["/later?n=slow&d=1.5", "/slow"])
def test_the_keep_alive_timer_does_not_run_during_a_request_behind_a_direct_reply(
    short_keep_alive: Any, behind: str
) -> None:
    """A direct reply finishes its request inside the parser (and arms the keep-alive timer); a
    request in the same read behind it, direct or the app's, taking longer than the keep-alive
    timeout, must still be answered."""
    _, port, _ = short_keep_alive
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/now?n=1") + get(behind))
        got, _ = read_responses(s, 2, timeout=5)
    assert [g[0] for g in got] == [200, 200], got


def test_a_client_that_pipelines_and_never_reads_is_not_buffered_without_bound(short_keep_alive: Any) -> None:
    """Direct replies stop once the connection's write buffer is full: the requests behind take the
    app's cycle, which waits for the client to read (uvicorn's flow control)."""
    _, port, connections = short_keep_alive
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.sendall(get("/big") * 3000)  # 90 KB of requests, each answered with 20 KB
        time.sleep(1.0)
        buffered = max(c.transport.get_write_buffer_size() for c in list(connections))
    assert buffered < 1024 * 1024, f"{buffered} bytes buffered for a client that does not read"


def test_an_exception_in_the_hook_is_a_500_not_a_400(direct: Any) -> None:
    """httptools would turn an exception raised in a parser callback into "Invalid HTTP request"
    (400), hiding a bug in the hook as a client error."""
    _, port, _ = direct
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/raise"))
        ((status, r),), closed = read_responses(s, 1)
    assert (status, r.body, closed) == (500, b"Internal Server Error", True)


def test_requests_read_behind_a_direct_reply_that_closed_are_dropped(direct: Any) -> None:
    """A direct reply that closes the connection (here the 500 of a failing hook on a keep-alive
    request; llhttp itself stops after ``connection: close``) finishes inside the parser; requests
    already read behind it must not start (uvicorn never starts one on a closing connection): they
    would reach the app, and a chunk miss would queue a build for a client that is gone."""
    script, port, _ = direct
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(get("/raise") + get("/app") + get("/later?n=never&d=0.01"))
        ((status, _),), closed = read_responses(s, 1)
    assert (status, closed) == (500, True)
    time.sleep(0.2)
    assert script.app_marks == [] and script.started == []
