"""HTTP content codings of response bodies: their names and how a body is compressed.

Cold chunks are compressed in the pool workers (:mod:`server.pool.worker`), beside the build, with
the coding the request needs and the one the shared cache keeps; a cached body asked for in a
coding it was not built with is compressed by a pool job too. So the server's event loop never
compresses a large body: it only sends bytes. Each process keeps one compressor per level.
"""

from __future__ import annotations

import functools
import gzip
from collections.abc import Iterable
from typing import Literal

__all__ = ["CODINGS", "Encoding", "Plan", "Variants", "compress", "compress_plan"]

Encoding = Literal["identity", "gzip", "zstd"]
CODINGS: tuple[Encoding, ...] = ("zstd", "gzip")
"""The content codings the service offers, in its order of preference."""

Plan = tuple[tuple[Encoding, int], ...]
"""Content codings to make of one body, each with its compression level."""

Variants = tuple[tuple[Encoding, bytes], ...]
"""A body's coded variants: ``b""`` for a coding that would not make it smaller (then identity is
sent; a coded body is never empty)."""


@functools.lru_cache(maxsize=8)
def _zstd(level: int):  # type: ignore[no-untyped-def]  # zstandard has no type hints
    import zstandard

    # One per level and process: a new compressor allocates its context (MBs) each time.
    return zstandard.ZstdCompressor(level=level)


def compress(data: bytes, encoding: Encoding, level: int) -> bytes:
    """``data`` in ``encoding`` (gzip without a timestamp, so the bytes are deterministic), as a
    ``bytes`` of exactly its size."""
    if encoding == "gzip":
        return gzip.compress(data, compresslevel=level, mtime=0)
    if encoding != "zstd":
        raise ValueError(f"not a content coding: {encoding!r}")
    out = _zstd(level).compress(data)
    # zstandard allocates its output for the worst case (about the input's size) and only marks it
    # shorter: kept as is, a 30 KB variant of a 200 KB mesh would hold ~200 KB while a cache counts
    # 30 KB. A copy of the exact size (~3 us) keeps the caches' byte budgets true.
    return bytes(memoryview(out))


def compress_plan(data: bytes, plan: Iterable[tuple[Encoding, int]]) -> Variants:
    """Each coding of ``plan`` made of ``data``: ``b""`` where it would not be smaller."""
    out: list[tuple[Encoding, bytes]] = []
    for encoding, level in plan:
        coded = compress(data, encoding, level)
        out.append((encoding, coded if len(coded) < len(data) else b""))
    return tuple(out)
