"""Terrain shape: surface height and overhang strength as continuous functions of climate.

Height never depends on the biome id, only on the continuous fields, so biome borders cannot make
cliffs. With ``c`` continentalness, ``e`` erosion and ``r = (pv + 1) / 2`` the ridge value::

    h = base(c) + inland(c) * (hills(e) * (4 + 16 r) + mountains(e) * r^2 * 260)

``base``, ``hills`` and ``mountains`` are piecewise-linear splines (the knots are below). 3D density
``d = h - (y + 0.5) + amp * n3(x, y, z)`` then decides solid (d > 0) vs air, where
``amp = inland * mountains(e) * r * 28`` is exactly 0 outside mountain ranges, so the surface there is
the plain height field (and trees can stand on it), while mountains get overhangs and arches.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["MAX_OVERHANG", "MAX_SURFACE_HEIGHT", "MIN_SURFACE_HEIGHT", "overhang_amplitude", "surface_height"]

_BASE_C = np.array([-1.0, -0.55, -0.3, -0.17, -0.1, -0.04, 0.1, 0.35, 0.7, 1.0])
_BASE_H = np.array([-70.0, -52.0, -24.0, -9.0, -2.0, 2.0, 6.0, 18.0, 32.0, 45.0])
_HILLS_E = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
_HILLS_V = np.array([1.0, 0.8, 0.45, 0.12, 0.0])
_MOUNT_E = np.array([-1.0, -0.7, -0.5, -0.35, 1.0])
_MOUNT_V = np.array([1.0, 0.8, 0.35, 0.0, 0.0])

MOUNTAIN_HEIGHT = 260.0
OVERHANG_STRENGTH = 28.0
DETAIL_AMPLITUDE = 1.5  # x (1 + 3 hills): per-column detail noise, see worldgen.terrain
MAX_SURFACE_HEIGHT = 45.0 + 20.0 + MOUNTAIN_HEIGHT + DETAIL_AMPLITUDE * 4
MIN_SURFACE_HEIGHT = -70.0 - DETAIL_AMPLITUDE * 4
MAX_OVERHANG = OVERHANG_STRENGTH


@njit(cache=True)
def _spline(xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64], x: float) -> float:
    """Piecewise-linear interpolation through knots ``(xs, ys)``, clamped at both ends."""
    if x <= xs[0]:
        return float(ys[0])
    n = xs.shape[0]
    for i in range(1, n):
        if x <= xs[i]:
            t = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
            return float(ys[i - 1] + t * (ys[i] - ys[i - 1]))
    return float(ys[n - 1])


@njit(cache=True)
def _inland(c: float) -> float:
    return min(1.0, max(0.0, (c + 0.1) / 0.45))


@njit(cache=True)
def hilliness(e: float) -> float:
    return _spline(_HILLS_E, _HILLS_V, e)


@njit(cache=True)
def surface_height(c: float, e: float, pv: float) -> float:
    """Height of the surface (before detail noise and overhangs) from continentalness, erosion, pv."""
    r = 0.5 * (pv + 1.0)
    m = _spline(_MOUNT_E, _MOUNT_V, e)
    relief = hilliness(e) * (4.0 + 16.0 * r) + m * r * r * MOUNTAIN_HEIGHT
    return _spline(_BASE_C, _BASE_H, c) + _inland(c) * relief


@njit(cache=True)
def overhang_amplitude(c: float, e: float, pv: float) -> float:
    """Strength of the 3D density noise; exactly 0 outside mountain ranges."""
    m = _spline(_MOUNT_E, _MOUNT_V, e)
    if m <= 0.0 or pv <= -1.0:
        return 0.0
    return _inland(c) * m * 0.5 * (pv + 1.0) * OVERHANG_STRENGTH
