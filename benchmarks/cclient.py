"""The benchmarks' shared C load client ``coldget`` (source: benchmarks/coldget.c), built and run from Python.

``coldget`` keeps N keep-alive HTTP/1.1 connections to an IPv4 address, one GET at a time on each, over a
list of paths in order; it discards response bodies inside the kernel (MSG_TRUNC), so its CPU per response
stays small beside the server under test. Responses must carry Content-Length (the service always does).

    exe = cclient.build(Path(tmpdir))
    r = cclient.run(exe, "http://127.0.0.1:8000", paths, seconds=4, connections=16,
                    headers=("Accept-Encoding: zstd",), empty_max=0)
    r["req_per_s"], r["cpu_s"], r["bytes"] / r["requests"]

``seconds=0`` fetches every path exactly once; ``seconds > 0`` is a closed loop for that long (the list must
be long enough: running out is an error).
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["SOURCE", "build", "run"]

SOURCE = Path(__file__).resolve().with_name("coldget.c")
"""The C source of the client."""


def build(directory: Path) -> str:
    """Compile coldget.c with ``cc`` (else ``gcc``) at -O2 into ``directory``; return the executable's path.

    Raises RuntimeError when neither compiler is on PATH or the compilation fails.
    """
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("coldget needs a C compiler: neither cc nor gcc is on PATH")
    exe = Path(directory) / "coldget"
    out = subprocess.run([cc, "-O2", "-o", str(exe), str(SOURCE)], capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"{cc} could not compile {SOURCE} ({out.returncode}): {out.stderr.strip()}")
    return str(exe)


def run(
    exe: str,
    url: str,
    paths: Sequence[str],
    *,
    seconds: float = 0.0,
    connections: int = 8,
    headers: Sequence[str] = (),
    empty_max: int = -1,
) -> dict[str, Any]:
    """Run coldget ``exe`` against ``url`` (``http://IPv4:port``) over ``paths``, in order.

    ``seconds`` > 0: a closed loop on ``connections`` connections for that long (answers still in flight at
    the end are not counted; RuntimeError if ``paths`` runs out first); 0: every path exactly once.
    ``headers`` are raw request header lines sent with every request (``"Accept-Encoding: zstd"``).
    ``empty_max`` >= 0 counts the 200 responses whose body is at most that many bytes as ``empty``.

    Returns ``requests`` (complete responses), ``non_2xx``, ``bytes`` (their body bytes), ``seconds`` (the
    client's wall time), ``req_per_s``, ``empty``, ``cpu_s`` (the client's own CPU, user + system: the
    change of RUSAGE_CHILDREN across the run, so other children of this process must not be reaped
    meanwhile), ``by_class`` (responses per status class, ``{"2xx": n, ...}``) and ``reconnects`` (new
    connections opened after a response with ``Connection: close``, e.g. nginx's keepalive_requests). RuntimeError if
    coldget fails (connect refused, a connection closed mid-answer, no answer for 60 s, ...).
    """
    host, sep, port = url.removeprefix("http://").rstrip("/").rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"url must be http://IPv4:port, not {url!r}")
    for h in headers:
        if "\r" in h or "\n" in h or ":" not in h:
            raise ValueError(f"not a header line: {h!r}")
    with tempfile.TemporaryDirectory() as tmp:
        plist = Path(tmp) / "paths.txt"
        plist.write_text("".join(p + "\n" for p in paths))
        cmd = [exe, host, port, str(connections), repr(float(seconds)), str(plist), *headers]
        env = {**os.environ, "COLDGET_EMPTY_MAX": str(empty_max)}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run(cmd, capture_output=True, text=True, env=env)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode:
        raise RuntimeError(f"coldget failed ({out.returncode}): {out.stderr.strip()}")
    f = out.stdout.split()
    fields = dict(zip(f[::2], f[1::2], strict=True))
    requests, wall = int(fields["requests"]), float(fields["seconds"])
    return {
        "requests": requests,
        "non_2xx": int(fields["non2xx"]),
        "bytes": int(fields["bytes"]),
        "seconds": wall,
        "req_per_s": requests / wall if wall > 0 else 0.0,
        "empty": int(fields["empty"]),
        "cpu_s": after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime,
        "by_class": {k: int(v) for k, v in fields.items() if k.endswith("xx") and k != "non2xx"},
        "reconnects": int(fields["reconnects"]),
    }
