"""World seeds: a signed 64-bit integer, or a text of 1..64 characters mapped to 64 bits.

The mapping is stable and documented so that a text seed names the same world everywhere:

1. A text that is a decimal integer (optional leading ``-``, ASCII digits only) within the signed
   64-bit range means that integer (as in Minecraft): ``"42"`` and ``42`` are the same world.
2. Any other text is encoded as UTF-8 and hashed with SHA-256; the first 8 bytes of the digest, read
   as a little-endian *signed* 64-bit integer, are the seed. ``seed_to_int("hello") ==
   1054880662928880172`` (pinned by a test).

Per-purpose sub-seeds (one per noise field or feature) come from :func:`derive_seed`, a splitmix64
mix of the world seed and a salt, so fields are independent and no global RNG state is used.
"""

from __future__ import annotations

import hashlib
import re

from .errors import SeedError

__all__ = ["INT64_MAX", "INT64_MIN", "MAX_SEED_TEXT", "derive_seed", "seed_to_int", "splitmix64"]

INT64_MIN = -(2**63)
INT64_MAX = 2**63 - 1
MAX_SEED_TEXT = 64
_MASK = 2**64 - 1
_DECIMAL = re.compile(r"-?[0-9]+")


def _to_signed(v: int) -> int:
    v &= _MASK
    return v - 2**64 if v >= 2**63 else v


def seed_to_int(seed: int | str) -> int:
    """Map a seed (int or text) to a signed 64-bit integer; raise :class:`SeedError` if invalid."""
    if isinstance(seed, bool):
        raise SeedError("seed", "must be an integer or a text, got bool")
    if isinstance(seed, int):
        if not INT64_MIN <= seed <= INT64_MAX:
            raise SeedError("seed", f"{seed} is outside the signed 64-bit range")
        return seed
    if isinstance(seed, str):
        if not 1 <= len(seed) <= MAX_SEED_TEXT:
            raise SeedError("seed", f"a text seed must have 1..{MAX_SEED_TEXT} characters, got {len(seed)}")
        if _DECIMAL.fullmatch(seed):
            value = int(seed)
            if INT64_MIN <= value <= INT64_MAX:
                return value
        digest = hashlib.sha256(seed.encode("utf-8")).digest()
        return int.from_bytes(digest[:8], "little", signed=True)
    raise SeedError("seed", f"must be an integer or a text, got {type(seed).__name__}")


def splitmix64(x: int) -> int:
    """One round of splitmix64 on an unsigned 64-bit value (returned unsigned)."""
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


def derive_seed(world_seed: int, salt: int) -> int:
    """A signed 64-bit sub-seed for one purpose (``salt``) of a world."""
    return _to_signed(splitmix64((world_seed & _MASK) ^ splitmix64(salt & _MASK)))
