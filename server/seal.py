"""The tagged value format of the shared cache (Redis), shared by the server process, which stores
and verifies values, and the pool workers, which tag the bodies they build (where the CPU is: the
tag is one BLAKE2b pass over the body, ~1 us per KB, that the event loop need not pay).

A value is ``MAGIC || tag || coding || body``: ``coding`` is one byte (``i`` identity, ``z`` zstd)
and ``tag`` a keyed BLAKE2b-256 MAC over the Redis key (length-prefixed), the coding byte and the
body. See :mod:`server.core.shared_cache` and docs/deploy.md ("Securing Redis").
"""

from __future__ import annotations

import hashlib

from server.codings import Encoding

__all__ = ["CODING_BYTES", "HEADER_BYTES", "MAGIC", "TAG_BYTES", "derive_mac_key", "kept", "seal", "tag", "tagged"]

MAGIC = b"wgm2"
TAG_BYTES = 32
CODING_BYTES: dict[Encoding, bytes] = {"identity": b"i", "zstd": b"z"}
"""The codings a value may hold, by their byte in the value."""
HEADER_BYTES = len(MAGIC) + TAG_BYTES + 1
_PERSON = b"worldgen-cache"  # BLAKE2b personalisation: these tags are for nothing else


def kept(data: bytes, zstd: bytes | None) -> tuple[bytes, bytes]:
    """(coding byte, body) of what Redis keeps of a body: its zstd variant when there is one (not
    ``b""``: zstd would not be smaller), else its identity bytes. The worker that tags a body and
    the cache that stores it both ask this, so the tag is always over what is stored."""
    return (CODING_BYTES["zstd"], zstd) if zstd else (CODING_BYTES["identity"], data)


def derive_mac_key(secret: bytes | str) -> bytes:
    """The 32-byte BLAKE2b key made from the shared secret (any length; text is UTF-8 encoded)."""
    raw = secret.encode() if isinstance(secret, str) else bytes(secret)
    return hashlib.blake2b(raw, digest_size=32, person=b"worldgen-mackey").digest()


def tag(mac_key: bytes, key: str, coding: bytes | memoryview, body: bytes | memoryview) -> bytes:
    """The tag of ``body`` in ``coding`` (its byte) under the Redis key ``key`` (``mac_key`` from
    :func:`derive_mac_key`, or ``b""`` for the unkeyed checksum)."""
    name = key.encode()
    h = hashlib.blake2b(key=mac_key, digest_size=TAG_BYTES, person=_PERSON)
    h.update(len(name).to_bytes(4, "big"))
    h.update(name)
    h.update(coding)
    h.update(body)
    return h.digest()


def seal(tag_: bytes, coding: bytes, body: bytes) -> bytes:
    """The value made of a tag computed earlier (by :func:`tag`, perhaps in a worker) and its body."""
    return b"".join((MAGIC, tag_, coding, body))


def tagged(mac_key: bytes, key: str, body: bytes, coding: Encoding = "identity") -> bytes:
    """The value stored in Redis for ``body`` (in ``coding``: identity or zstd) under ``key``."""
    if coding not in CODING_BYTES:
        raise ValueError(f"Redis holds identity or zstd bodies, not {coding!r}")
    byte = CODING_BYTES[coding]
    return seal(tag(mac_key, key, byte, body), byte, body)
