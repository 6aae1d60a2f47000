"""Seeded noise: one opensimplex permutation table per (world, field), and fBm kernels over them.

opensimplex's module-level ``seed()`` is global state; here every world owns its tables, so two worlds
in one process never interfere. The kernels call opensimplex's own numba-compiled ``_noise2`` /
``_noise3`` per sample, from inside worldgen's kernels.

Fields are numbered (see ``Field``); each gets its own sub-seed ``derive_seed(world_seed, salt)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt
from numba import njit

# opensimplex's private kernels, the one use of another package's private names in worldgen: its
# public API has only Python-level calls (one sample, or whole arrays in a parallel kernel of its own),
# none that a numba kernel can call per sample, and none that returns a seed's permutation tables.
# Every world's bytes depend on their exact output, so pyproject.toml pins opensimplex to the one
# version checked (tests/test_worldgen_noise_pin.py).
from opensimplex.internals import _init, _noise2, _noise3

from .seeds import derive_seed

__all__ = ["Field", "NoiseTables", "fbm2", "make_tables", "noise2", "noise3"]


class Field(IntEnum):
    """Noise fields; the value is the salt of the field's sub-seed. Never renumber."""

    TEMPERATURE = 0
    HUMIDITY = 1
    CONTINENTALNESS = 2
    EROSION = 3
    WEIRDNESS = 4
    DETAIL = 5
    OVERHANG = 6
    CHEESE = 7
    SPAGHETTI_A = 8
    SPAGHETTI_B = 9


N_FIELDS = len(Field)


@dataclass(frozen=True)
class NoiseTables:
    """Permutation tables of one world: ``perm[f]`` and ``grad3[f]`` for field ``f``."""

    perm: npt.NDArray[np.int64]
    grad3: npt.NDArray[np.int64]


def make_tables(world_seed: int) -> NoiseTables:
    perm = np.zeros((N_FIELDS, 256), dtype=np.int64)
    grad3 = np.zeros((N_FIELDS, 256), dtype=np.int64)
    for f in Field:
        p, g = _init(derive_seed(world_seed, 0x6E6F697365 + int(f)))
        perm[f], grad3[f] = p, g
    perm.setflags(write=False)
    grad3.setflags(write=False)
    return NoiseTables(perm, grad3)


@njit(cache=True)
def noise2(perm: npt.NDArray[np.int64], field: int, x: float, z: float) -> float:
    return float(_noise2(x, z, perm[field]))


@njit(cache=True)
def noise3(
    perm: npt.NDArray[np.int64], grad3: npt.NDArray[np.int64], field: int, x: float, y: float, z: float
) -> float:
    return float(_noise3(x, y, z, perm[field], grad3[field]))


@njit(cache=True)
def fbm2(perm: npt.NDArray[np.int64], field: int, x: float, z: float, scale: float, octaves: int) -> float:
    """Fractal Brownian motion: ``octaves`` of noise, each at twice the frequency and half the
    amplitude of the one before, normalised so the result stays within about [-1, 1].

    Each octave is shifted by a fixed offset so octaves are not correlated at the origin.
    """
    total = 0.0
    amp = 1.0
    norm = 0.0
    fx = x * scale
    fz = z * scale
    for o in range(octaves):
        total += amp * _noise2(fx + 17.31 * o, fz - 41.73 * o, perm[field])
        norm += amp
        amp *= 0.5
        fx *= 2.0
        fz *= 2.0
    return total / norm
