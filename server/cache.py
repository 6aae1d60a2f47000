"""ResponseCache: an in-process LRU of encoded response bodies with a byte budget.

Entries are keyed by the body's strong ETag. Each entry holds the identity bytes and, once computed,
its content-coded variants (gzip, zstd); all of them count against the budget, and the whole entry
is evicted at once (least recently used first). A body larger than the budget is never stored.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

from .service import Body, Encoding

__all__ = ["ResponseCache"]

_OVERHEAD = 200  # bytes of bookkeeping counted per entry and per variant


@dataclass
class _Entry:
    body: Body
    variants: dict[Encoding, bytes] = field(default_factory=dict)
    size: int = 0


class ResponseCache:
    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._entries: collections.OrderedDict[str, _Entry] = collections.OrderedDict()
        self._bytes = 0

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def nbytes(self) -> int:
        """Bytes currently held (bodies, variants and bookkeeping)."""
        return self._bytes

    def get(self, etag: str) -> Body | None:
        entry = self._entries.get(etag)
        if entry is None:
            return None
        self._entries.move_to_end(etag)
        return entry.body

    def put(self, body: Body) -> None:
        if body.etag in self._entries:
            self._entries.move_to_end(body.etag)
            return
        size = len(body.data) + len(body.etag) + _OVERHEAD
        if size > self.max_bytes:
            return
        self._entries[body.etag] = _Entry(body, size=size)
        self._bytes += size
        self._evict()

    def get_variant(self, etag: str, encoding: Encoding) -> bytes | None:
        entry = self._entries.get(etag)
        return None if entry is None else entry.variants.get(encoding)

    def put_variant(self, etag: str, encoding: Encoding, data: bytes) -> None:
        entry = self._entries.get(etag)
        if entry is None or encoding in entry.variants:
            return
        extra = len(data) + _OVERHEAD
        entry.variants[encoding] = data
        entry.size += extra
        self._bytes += extra
        self._entries.move_to_end(etag)
        self._evict()

    def _evict(self) -> None:
        while self._bytes > self.max_bytes and self._entries:
            _, entry = self._entries.popitem(last=False)
            self._bytes -= entry.size
