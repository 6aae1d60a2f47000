"""Terrain: per-column fields (height, biome, overhang strength) and the voxel fill of a padded chunk.

Everything here is a pure function of world coordinates: lattices are aligned to world multiples of
their spacing, so the apron of a padded chunk is computed exactly as its neighbours' interiors.

Pipeline for one padded chunk (34^3, origin ``32c - 1``):

1. :func:`column_grid` on the 40x40 footprint (the 34x34 columns plus ``FEATURE_MARGIN`` for trees):
   climate on a 4-voxel lattice, bilinear per column; height, overhang strength, biome.
2. :func:`fill_terrain`: 3D noise (overhangs, cheese caves, spaghetti caves) on an 8^3 lattice,
   evaluated only where some voxel needs it, interpolated per voxel; then surface blocks by biome,
   water below sea level, ice on frozen seas. Caves keep a solid crust below the surface (thicker
   under water) and, below sea level, under the lowest surface of the four neighbouring columns,
   so the sea never drains into a cave.
3. ores and trees (:mod:`worldgen.features`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from .biomes import (
    AXIS_WEIGHTS,
    BIOME_FILLER,
    BIOME_FILLER_DEPTH,
    BIOME_FROZEN,
    BIOME_POINTS,
    BIOME_SUBSOIL,
    BIOME_TOP,
    Biome,
    nearest_biome,
)
from .blocks import Block
from .climate import CLIMATE_STEP, N_CLIMATE, climate_at_lattice, peaks_valleys
from .hashing import hash3
from .noise import Field, noise2, noise3
from .shape import DETAIL_AMPLITUDE, hilliness, overhang_amplitude, surface_height

__all__ = [
    "CAVE_FLOOR",
    "FEATURE_MARGIN",
    "SEA_LEVEL",
    "column_grid",
    "fill_terrain",
]

SEA_LEVEL = 0
"""Water fills air below this y (the top water voxel is y = -1)."""
CAVE_FLOOR = -384
"""No caves at or below this y: solid rock with ores."""
CRUST_LAND = 6
CRUST_SEA = 10
FEATURE_MARGIN = 3
"""Largest horizontal reach of a feature (tree crown) from its anchor column."""
LATTICE_XZ = 8
LATTICE_Y = 8
DETAIL_FREQ = 1.0 / 24.0
SNOW_LINE = 175.0  # exposed rock above ``SNOW_LINE - 40 * temperature`` gets snow
GRASS_LINE = 120.0  # exposed mountain rock below this gets the biome's top block

CHEESE_FREQ = (1.0 / 90.0, 1.0 / 50.0)
CHEESE_THRESHOLD = 0.5
SPAGHETTI_FREQ = (1.0 / 64.0, 1.0 / 40.0)
SPAGHETTI_WIDTH = 0.07
OVERHANG_FREQ = (1.0 / 48.0, 1.0 / 32.0)

_OCEAN_FLOOR = np.zeros(32, dtype=np.uint8)
for _b in (Biome.DEEP_OCEAN, Biome.OCEAN, Biome.FROZEN_OCEAN, Biome.BEACH):
    _OCEAN_FLOOR[_b] = 1
_SWAMP = int(Biome.SWAMP)


@njit(cache=True)
def _floor_to(v: int, step: int) -> int:
    return (v // step) * step


@njit(cache=True)
def column_grid(
    perm: npt.NDArray[np.int64],
    x0: int,
    z0: int,
    n: int,
    height: npt.NDArray[np.float64],
    ground: npt.NDArray[np.int64],
    amp: npt.NDArray[np.float64],
    biome: npt.NDArray[np.uint8],
    climate: npt.NDArray[np.float64],
) -> None:
    """Fill the ``n x n`` column fields of world columns ``[x0, x0+n) x [z0, z0+n)`` (index [x, z]).

    ``height`` is the continuous surface height, ``ground`` the number of solid voxels below it where
    there are no overhangs (the top solid voxel is ``ground - 1``), ``amp`` the overhang strength,
    ``biome`` the biome id, ``climate[x, z, :]`` the 5 interpolated climate values.
    """
    step = CLIMATE_STEP
    lx0 = _floor_to(x0, step)
    lz0 = _floor_to(z0, step)
    nlx = (_floor_to(x0 + n - 1, step) - lx0) // step + 2
    nlz = (_floor_to(z0 + n - 1, step) - lz0) // step + 2
    lat = np.empty((nlx, nlz, N_CLIMATE))
    lbio = np.empty((nlx, nlz), dtype=np.int64)
    p = np.empty(N_CLIMATE)
    for i in range(nlx):
        for j in range(nlz):
            climate_at_lattice(perm, float(lx0 + step * i), float(lz0 + step * j), lat[i, j])
            for k in range(N_CLIMATE):
                p[k] = lat[i, j, k]
            p[4] = peaks_valleys(p[4])
            lbio[i, j] = nearest_biome(BIOME_POINTS, AXIS_WEIGHTS, p)
    inv = 1.0 / step
    for x in range(n):
        wx = x0 + x
        i = (wx - lx0) // step
        fx = ((wx - lx0) - i * step) * inv
        for z in range(n):
            wz = z0 + z
            j = (wz - lz0) // step
            fz = ((wz - lz0) - j * step) * inv
            for k in range(N_CLIMATE):
                a = lat[i, j, k] + fx * (lat[i + 1, j, k] - lat[i, j, k])
                b = lat[i, j + 1, k] + fx * (lat[i + 1, j + 1, k] - lat[i, j + 1, k])
                p[k] = a + fz * (b - a)
                climate[x, z, k] = p[k]
            c = p[2]
            e = p[3]
            pv = peaks_valleys(p[4])
            detail = DETAIL_AMPLITUDE * (1.0 + 3.0 * hilliness(e))
            h = surface_height(c, e, pv) + detail * noise2(perm, Field.DETAIL, wx * DETAIL_FREQ, wz * DETAIL_FREQ)
            height[x, z] = h
            ground[x, z] = int(np.ceil(h - 0.5))
            amp[x, z] = overhang_amplitude(c, e, pv)
            b0 = lbio[i, j]
            if b0 == lbio[i + 1, j] and b0 == lbio[i, j + 1] and b0 == lbio[i + 1, j + 1]:
                biome[x, z] = b0
            else:
                p[4] = pv
                biome[x, z] = nearest_biome(BIOME_POINTS, AXIS_WEIGHTS, p)


@njit(cache=True)
def _surface_block(
    seed: np.uint64, wx: int, wy: int, wz: int, ground: int, b: int, temperature: float
) -> np.uint8:
    """Block of a solid voxel in a column without overhangs, by depth below the top solid voxel."""
    depth = ground - 1 - wy
    if ground <= SEA_LEVEL:  # sea floor
        if depth < 3:
            if ground > -14 and hash3(seed, wx >> 2, 0x636C6179, wz >> 2) % np.uint64(11) == 0:
                return np.uint8(Block.CLAY)
            if _OCEAN_FLOOR[b]:
                return BIOME_TOP[b]
            if b == _SWAMP:
                return np.uint8(Block.MUD)
            return np.uint8(Block.SAND)
        if depth < 6:
            return BIOME_FILLER[b] if _OCEAN_FLOOR[b] else np.uint8(Block.SAND)
        return np.uint8(Block.STONE)
    if depth == 0:
        if BIOME_TOP[b] == Block.GRASS and wy > SNOW_LINE - 40.0 * temperature:
            return np.uint8(Block.SNOW)
        return BIOME_TOP[b]
    fd = BIOME_FILLER_DEPTH[b]
    if depth <= fd:
        return BIOME_FILLER[b]
    if depth <= fd + 3 and BIOME_SUBSOIL[b] != Block.STONE:
        return BIOME_SUBSOIL[b]
    return np.uint8(Block.STONE)


@njit(cache=True)
def _lerp_col(col: npt.NDArray[np.float64], k: int, ly0: int, wy: int) -> float:
    iy = (wy - ly0) // LATTICE_Y
    fy = ((wy - ly0) - iy * LATTICE_Y) * (1.0 / LATTICE_Y)
    return float(col[k, iy] + fy * (col[k, iy + 1] - col[k, iy]))


@njit(cache=True)
def fill_terrain(
    perm: npt.NDArray[np.int64],
    grad3: npt.NDArray[np.int64],
    seed: np.uint64,
    ox: int,
    oy: int,
    oz: int,
    height: npt.NDArray[np.float64],
    ground: npt.NDArray[np.int64],
    amp: npt.NDArray[np.float64],
    biome: npt.NDArray[np.uint8],
    climate: npt.NDArray[np.float64],
    margin: int,
    out: npt.NDArray[np.uint8],
) -> int:
    """Fill ``out`` (n^3, index [x, y, z], world origin (ox, oy, oz)) with terrain, water and caves.

    Column fields are those of :func:`column_grid` on a footprint that starts ``margin`` columns before
    ``ox`` / ``oz``. Returns the number of 3D lattice points evaluated (for benchmarks and tests).
    """
    n = out.shape[0]
    ny = out.shape[1]
    hmax = -1e9
    hmin = 1e9
    amax = 0.0
    for x in range(n):
        for z in range(n):
            h = height[x + margin, z + margin]
            hmax = max(hmax, h)
            hmin = min(hmin, h)
            amax = max(amax, amp[x + margin, z + margin])
    lx0 = _floor_to(ox, LATTICE_XZ)
    lz0 = _floor_to(oz, LATTICE_XZ)
    ly0 = _floor_to(oy, LATTICE_Y)
    # The lattice spans every voxel (plus the row above, for exposure). A last lattice line that sits
    # exactly on the last voxel only ever gets weight 0, so it is allocated (as zeros) but not evaluated.
    nlx = (_floor_to(ox + n - 1, LATTICE_XZ) - lx0) // LATTICE_XZ + 2
    nlz = (_floor_to(oz + n - 1, LATTICE_XZ) - lz0) // LATTICE_XZ + 2
    nly = (_floor_to(oy + ny, LATTICE_Y) - ly0) // LATTICE_Y + 2
    ex = nlx - 1 if (ox + n - 1) % LATTICE_XZ == 0 else nlx
    ez = nlz - 1 if (oz + n - 1) % LATTICE_XZ == 0 else nlz
    # lattice fields: 0 cheese, 1 spaghetti a, 2 spaghetti b, 3 overhang
    lat = np.zeros((4, nlx, nly, nlz))
    evaluated = 0
    for iy in range(nly):
        ly = ly0 + LATTICE_Y * iy
        need_cave = ly - LATTICE_Y < hmax - CRUST_LAND and ly + LATTICE_Y > CAVE_FLOOR
        need_over = amax > 0.0 and ly + LATTICE_Y > hmin - amax - 1.0 and ly - LATTICE_Y < hmax + amax + 1.0
        if not (need_cave or need_over):
            continue
        fy = float(ly)
        for ix in range(ex):
            fx = float(lx0 + LATTICE_XZ * ix)
            for iz in range(ez):
                fz = float(lz0 + LATTICE_XZ * iz)
                if need_cave:
                    lat[0, ix, iy, iz] = noise3(
                        perm, grad3, Field.CHEESE, fx * CHEESE_FREQ[0], fy * CHEESE_FREQ[1], fz * CHEESE_FREQ[0]
                    )
                    sx = fx * SPAGHETTI_FREQ[0]
                    sy = fy * SPAGHETTI_FREQ[1]
                    sz = fz * SPAGHETTI_FREQ[0]
                    lat[1, ix, iy, iz] = noise3(perm, grad3, Field.SPAGHETTI_A, sx, sy, sz)
                    lat[2, ix, iy, iz] = noise3(perm, grad3, Field.SPAGHETTI_B, sx, sy, sz)
                if need_over:
                    lat[3, ix, iy, iz] = noise3(
                        perm, grad3, Field.OVERHANG, fx * OVERHANG_FREQ[0], fy * OVERHANG_FREQ[1], fz * OVERHANG_FREQ[0]
                    )
                evaluated += 1

    col = np.empty((4, nly))
    solid = np.empty(ny + 1, dtype=np.bool_)
    eps = 1e-9  # margin for the segment tests below, far above float rounding of the lerp
    for x in range(n):
        wx = ox + x
        i = (wx - lx0) // LATTICE_XZ
        fx = ((wx - lx0) - i * LATTICE_XZ) * (1.0 / LATTICE_XZ)
        for z in range(n):
            wz = oz + z
            j = (wz - lz0) // LATTICE_XZ
            fz = ((wz - lz0) - j * LATTICE_XZ) * (1.0 / LATTICE_XZ)
            h = height[x + margin, z + margin]
            a = amp[x + margin, z + margin]
            g = ground[x + margin, z + margin]
            b = int(biome[x + margin, z + margin])
            t = climate[x + margin, z + margin, 0]
            crust = CRUST_LAND if g > SEA_LEVEL + 2 else CRUST_SEA
            caves = oy < h - crust and oy + ny > CAVE_FLOOR
            # Below sea level a cave must also stay under the lowest possible surface of the four
            # neighbouring columns, so no cave voxel ever touches sea water sideways.
            low = h - a
            for dx, dz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                q = height[x + margin + dx, z + margin + dz] - amp[x + margin + dx, z + margin + dz]
                low = min(low, q)
            sea_cave_top = low - crust
            for k in range(4):
                if (k < 3 and not caves) or (k == 3 and a == 0.0):
                    continue
                for iy in range(nly):
                    v0 = lat[k, i, iy, j] + fx * (lat[k, i + 1, iy, j] - lat[k, i, iy, j])
                    v1 = lat[k, i, iy, j + 1] + fx * (lat[k, i + 1, iy, j + 1] - lat[k, i, iy, j + 1])
                    col[k, iy] = v0 + fz * (v1 - v0)
            for y in range(ny + 1):
                wy = oy + y
                if a == 0.0:
                    solid[y] = wy < g
                else:
                    base = h - (wy + 0.5)
                    if base > a:
                        solid[y] = True
                    elif base < -a:
                        solid[y] = False
                    else:
                        solid[y] = base + a * _lerp_col(col, 3, ly0, wy) > 0.0
            frozen = BIOME_FROZEN[b]
            for y in range(ny):
                wy = oy + y
                if not solid[y]:
                    if wy < SEA_LEVEL:
                        out[x, y, z] = Block.ICE if (frozen and wy == SEA_LEVEL - 1) else Block.WATER
                    else:
                        out[x, y, z] = Block.AIR
                elif a == 0.0:
                    if g - wy > 16:  # deeper than any surface layer
                        out[x, y, z] = Block.STONE
                    else:
                        out[x, y, z] = _surface_block(seed, wx, wy, wz, g, b, t)
                elif not solid[y + 1]:  # exposed mountain surface
                    if wy > SNOW_LINE - 40.0 * t:
                        out[x, y, z] = Block.SNOW
                    elif wy < GRASS_LINE:
                        out[x, y, z] = BIOME_TOP[b]
                    else:
                        out[x, y, z] = Block.STONE
                else:
                    out[x, y, z] = Block.STONE
            if not caves:
                continue
            # Caves: a voxel is carved when cheese > threshold or both spaghetti fields are near 0.
            # Values are linear in y between lattice rows, so a whole segment is skipped when its end
            # values rule both out; voxels that remain are tested exactly as one by one.
            for iy in range(nly - 1):
                ya = max(ly0 + LATTICE_Y * iy, oy)
                yb = min(ly0 + LATTICE_Y * (iy + 1), oy + ny)
                if ya >= yb:
                    continue
                cheese = max(col[0, iy], col[0, iy + 1]) > CHEESE_THRESHOLD - eps
                sa0 = col[1, iy]
                sa1 = col[1, iy + 1]
                sb0 = col[2, iy]
                sb1 = col[2, iy + 1]
                wlim = SPAGHETTI_WIDTH + eps
                spag = not ((sa0 > wlim and sa1 > wlim) or (sa0 < -wlim and sa1 < -wlim)) and not (
                    (sb0 > wlim and sb1 > wlim) or (sb0 < -wlim and sb1 < -wlim)
                )
                if not (cheese or spag):
                    continue
                for wy in range(ya, yb):
                    y = wy - oy
                    if not solid[y] or not (wy < h - crust and wy > CAVE_FLOOR):
                        continue
                    if wy < SEA_LEVEL and not wy < sea_cave_top:
                        continue
                    if (cheese and _lerp_col(col, 0, ly0, wy) > CHEESE_THRESHOLD) or (
                        spag
                        and abs(_lerp_col(col, 1, ly0, wy)) < SPAGHETTI_WIDTH
                        and abs(_lerp_col(col, 2, ly0, wy)) < SPAGHETTI_WIDTH
                    ):
                        out[x, y, z] = Block.AIR
    return evaluated
