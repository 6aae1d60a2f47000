"""Integer hashes for discrete choices (where a tree goes, which ore a vein is).

Floats are used only for continuous fields; every yes/no choice comes from these 64-bit hashes of
(seed, integer coordinates), so it is exact on every machine. All arithmetic is on ``uint64`` and
wraps modulo 2^64; ``hash_py`` is the same function in plain Python for references and tests.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["hash3", "hash_py", "seed_u64"]

_M = (1 << 64) - 1
_K1 = np.uint64(0x9E3779B97F4A7C15)
_K2 = np.uint64(0xC2B2AE3D27D4EB4F)
_K3 = np.uint64(0x165667B19E3779F9)
_F1 = np.uint64(0xBF58476D1CE4E5B9)
_F2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)


def seed_u64(seed: int) -> np.uint64:
    """A signed 64-bit seed as the ``uint64`` with the same bits."""
    return np.uint64(seed & _M)


@njit(cache=True)
def hash3(seed: np.uint64, a: int, b: int, c: int) -> np.uint64:
    """Hash of a seed and three signed integers, well mixed in all 64 bits (splitmix64 finaliser)."""
    h = seed ^ (np.uint64(a) * _K1) ^ (np.uint64(b) * _K2) ^ (np.uint64(c) * _K3)
    h = (h ^ (h >> _S30)) * _F1
    h = (h ^ (h >> _S27)) * _F2
    return h ^ (h >> _S31)


def hash_py(seed: int, a: int, b: int, c: int) -> int:
    """Pure-Python twin of :func:`hash3` (for references and tests)."""
    h = (seed & _M) ^ ((a * 0x9E3779B97F4A7C15) & _M) ^ ((b * 0xC2B2AE3D27D4EB4F) & _M)
    h ^= (c * 0x165667B19E3779F9) & _M
    h = ((h ^ (h >> 30)) * 0xBF58476D1CE4E5B9) & _M
    h = ((h ^ (h >> 27)) * 0x94D049BB133111EB) & _M
    return h ^ (h >> 31)
