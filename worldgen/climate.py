"""The five climate parameters of Minecraft 1.18-style multi-noise generation.

Each is a smooth 2D field in [-1, 1] from fBm of opensimplex noise with its own scale and sub-seed:

==================  =======================  ==========================================
parameter           feature size (voxels)    drives
==================  =======================  ==========================================
temperature         ~2,000                   biome (cold .. hot)
humidity            ~1,500                   biome (dry .. wet)
continentalness     ~1,600                   land vs ocean, base height
erosion             ~900                     flat (high) vs mountainous (low)
weirdness           ~600                     peaks and valleys: ``pv = 1 - |3|w| - 2|``
==================  =======================  ==========================================

Climate is sampled on a lattice of every ``CLIMATE_STEP`` (4) world voxels in x and z (as Minecraft
samples biomes at 4x4) and bilinearly interpolated between lattice points; lattice points sit at
world coordinates that are multiples of 4, so every chunk sees the same values at the same place.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from .noise import Field, fbm2

__all__ = ["CLIMATE_NAMES", "CLIMATE_STEP", "N_CLIMATE", "climate_at_lattice", "peaks_valleys"]

CLIMATE_STEP = 4
N_CLIMATE = 5
CLIMATE_NAMES = ("temperature", "humidity", "continentalness", "erosion", "weirdness")

# (field, frequency in 1/voxels, octaves) per climate parameter, in CLIMATE_NAMES order.
_FIELDS = np.array([Field.TEMPERATURE, Field.HUMIDITY, Field.CONTINENTALNESS, Field.EROSION, Field.WEIRDNESS])
_FREQ = np.array([1 / 2000, 1 / 1500, 1 / 1600, 1 / 900, 1 / 600])
_OCTAVES = np.array([3, 3, 4, 3, 3])
_GAIN = 2.0  # fBm of 3-4 octaves has a std of about 0.23; this spreads it over [-1, 1]


@njit(cache=True)
def climate_at_lattice(perm: npt.NDArray[np.int64], x: float, z: float, out: npt.NDArray[np.float64]) -> None:
    """Write the 5 climate parameters at world point (x, z) into ``out[0:5]``."""
    for i in range(N_CLIMATE):
        v = _GAIN * fbm2(perm, _FIELDS[i], x, z, _FREQ[i], _OCTAVES[i])
        out[i] = min(1.0, max(-1.0, v))


@njit(cache=True)
def peaks_valleys(weirdness: float) -> float:
    """Minecraft's peaks-and-valleys fold of weirdness: -1 in valleys, 1 on peaks."""
    return 1.0 - abs(3.0 * abs(weirdness) - 2.0)
