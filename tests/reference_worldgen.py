"""A slow, obvious pure-Python reference of the terrain functions, voxel by voxel.

It shares only the primitive noise (opensimplex's own functions run as plain Python through
``py_func``) and the tables of constants with the library; lattices, interpolation, splines (numpy's
``interp``), biome choice (``argmin``), surface rules and caves are written again, the direct way:
one voxel at a time with no chunk, no skipping and no segment tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from opensimplex.internals import _noise2, _noise3

from worldgen import biomes as B
from worldgen import climate as C
from worldgen import shape as S
from worldgen import terrain as T
from worldgen.blocks import Block
from worldgen.hashing import hash_py
from worldgen.noise import Field, NoiseTables

noise2_py = _noise2.py_func
noise3_py = _noise3.py_func


def fbm2(t: NoiseTables, field: int, x: float, z: float, freq: float, octaves: int) -> float:
    total, amp, norm = 0.0, 1.0, 0.0
    fx, fz = x * freq, z * freq
    for o in range(octaves):
        total += amp * noise2_py(fx + 17.31 * o, fz - 41.73 * o, t.perm[field])
        norm += amp
        amp *= 0.5
        fx *= 2.0
        fz *= 2.0
    return total / norm


def lattice_climate(t: NoiseTables, x: int, z: int) -> list[float]:
    out = []
    for i in range(5):
        v = 2.0 * fbm2(t, int(C._FIELDS[i]), float(x), float(z), float(C._FREQ[i]), int(C._OCTAVES[i]))
        out.append(min(1.0, max(-1.0, v)))
    return out


def pv_of(w: float) -> float:
    return 1.0 - abs(3.0 * abs(w) - 2.0)


def nearest(p: list[float]) -> int:
    d = (((np.array(p) - B.BIOME_POINTS) * B.AXIS_WEIGHTS) ** 2).sum(axis=1)
    return int(np.argmin(d))


def spline(xs: np.ndarray, ys: np.ndarray, x: float) -> float:
    return float(np.interp(x, xs, ys))


def height_of(c: float, e: float, pv: float) -> float:
    r = 0.5 * (pv + 1.0)
    m = spline(S._MOUNT_E, S._MOUNT_V, e)
    inland = min(1.0, max(0.0, (c + 0.1) / 0.45))
    relief = spline(S._HILLS_E, S._HILLS_V, e) * (4.0 + 16.0 * r) + m * r * r * S.MOUNTAIN_HEIGHT
    return spline(S._BASE_C, S._BASE_H, c) + inland * relief


def amp_of(c: float, e: float, pv: float) -> float:
    m = spline(S._MOUNT_E, S._MOUNT_V, e)
    if m <= 0.0 or pv <= -1.0:
        return 0.0
    return min(1.0, max(0.0, (c + 0.1) / 0.45)) * m * 0.5 * (pv + 1.0) * S.OVERHANG_STRENGTH


@dataclass
class Column:
    climate: list[float]
    height: float
    ground: int
    amp: float
    biome: int


def column(t: NoiseTables, x: int, z: int) -> Column:
    s = C.CLIMATE_STEP
    lx, lz = (x // s) * s, (z // s) * s
    fx, fz = (x - lx) / s, (z - lz) / s
    corners = {(i, j): lattice_climate(t, lx + s * i, lz + s * j) for i in (0, 1) for j in (0, 1)}
    clim = []
    for k in range(5):
        a = corners[0, 0][k] + fx * (corners[1, 0][k] - corners[0, 0][k])
        b = corners[0, 1][k] + fx * (corners[1, 1][k] - corners[0, 1][k])
        clim.append(a + fz * (b - a))
    c, e, w = clim[2], clim[3], clim[4]
    pv = pv_of(w)
    hills = spline(S._HILLS_E, S._HILLS_V, e)
    detail = S.DETAIL_AMPLITUDE * (1.0 + 3.0 * hills)
    h = height_of(c, e, pv) + detail * noise2_py(x * T.DETAIL_FREQ, z * T.DETAIL_FREQ, t.perm[Field.DETAIL])
    cb = {k: nearest([*v[:4], pv_of(v[4])]) for k, v in corners.items()}
    biome = cb[0, 0] if len(set(cb.values())) == 1 else nearest([*clim[:4], pv])
    return Column(clim, h, math.ceil(h - 0.5), amp_of(c, e, pv), biome)


def lattice3(t: NoiseTables, field: int, freq: tuple[float, float], x: int, y: int, z: int) -> float:
    """Trilinear interpolation of a 3D field on the world-aligned lattice (x, z first, then y)."""
    sx, sy = T.LATTICE_XZ, T.LATTICE_Y
    lx, ly, lz = (x // sx) * sx, (y // sy) * sy, (z // sx) * sx
    fx, fy, fz = (x - lx) / sx, (y - ly) / sy, (z - lz) / sx

    def n(px: int, py: int, pz: int) -> float:
        return noise3_py(px * freq[0], py * freq[1], pz * freq[0], t.perm[field], t.grad3[field])

    rows = []
    for py in (ly, ly + sy):
        v0 = n(lx, py, lz) + fx * (n(lx + sx, py, lz) - n(lx, py, lz))
        v1 = n(lx, py, lz + sx) + fx * (n(lx + sx, py, lz + sx) - n(lx, py, lz + sx))
        rows.append(v0 + fz * (v1 - v0))
    return rows[0] + fy * (rows[1] - rows[0])


def density_margin(t: NoiseTables, col: Column, x: int, y: int, z: int) -> tuple[bool, float]:
    """(solid, distance of the decision from its threshold) of the terrain density at a voxel."""
    if col.amp == 0.0:
        return y < col.ground, 1.0
    d = col.height - (y + 0.5) + col.amp * lattice3(t, Field.OVERHANG, T.OVERHANG_FREQ, x, y, z)
    return d > 0.0, abs(d)


def terrain_block(t: NoiseTables, seed: int, x: int, y: int, z: int) -> tuple[int, float]:
    """The block at a voxel before ores and trees, and how far the deciding value was from its threshold
    (callers skip voxels whose margin is within float noise of the kernel's evaluation order)."""
    col = column(t, x, z)
    solid, margin = density_margin(t, col, x, y, z)
    if not solid:
        if y < T.SEA_LEVEL:
            frozen = bool(B.BIOME_FROZEN[col.biome])
            return (Block.ICE if frozen and y == T.SEA_LEVEL - 1 else Block.WATER), margin
        return Block.AIR, margin
    crust = T.CRUST_LAND if col.ground > T.SEA_LEVEL + 2 else T.CRUST_SEA
    low = min([col.height - col.amp] + [(n.height - n.amp) for n in
               (column(t, x + 1, z), column(t, x - 1, z), column(t, x, z + 1), column(t, x, z - 1))])
    if y < col.height - crust and y > T.CAVE_FLOOR and (y >= T.SEA_LEVEL or y < low - crust):
        ch = lattice3(t, Field.CHEESE, T.CHEESE_FREQ, x, y, z)
        sa = lattice3(t, Field.SPAGHETTI_A, T.SPAGHETTI_FREQ, x, y, z)
        sb = lattice3(t, Field.SPAGHETTI_B, T.SPAGHETTI_FREQ, x, y, z)
        margin = min(margin, abs(ch - T.CHEESE_THRESHOLD), abs(abs(sa) - T.SPAGHETTI_WIDTH),
                     abs(abs(sb) - T.SPAGHETTI_WIDTH))
        if ch > T.CHEESE_THRESHOLD or (abs(sa) < T.SPAGHETTI_WIDTH and abs(sb) < T.SPAGHETTI_WIDTH):
            return Block.AIR, margin
    temp = col.climate[0]
    if col.amp == 0.0:
        return surface_rule(seed, x, y, z, col.ground, col.biome, temp), margin
    above, m2 = density_margin(t, col, x, y + 1, z)
    margin = min(margin, m2)
    if not above:
        if y > T.SNOW_LINE - 40.0 * temp:
            return Block.SNOW, margin
        if y < T.GRASS_LINE:
            return int(B.BIOME_TOP[col.biome]), margin
    return Block.STONE, margin


def surface_rule(seed: int, x: int, y: int, z: int, ground: int, b: int, temp: float) -> int:
    depth = ground - 1 - y
    ocean_floor = b in (B.Biome.DEEP_OCEAN, B.Biome.OCEAN, B.Biome.FROZEN_OCEAN, B.Biome.BEACH)
    if ground <= T.SEA_LEVEL:
        if depth < 3:
            if ground > -14 and hash_py(seed, x >> 2, 0x636C6179, z >> 2) % 11 == 0:
                return Block.CLAY
            if ocean_floor:
                return int(B.BIOME_TOP[b])
            return Block.MUD if b == B.Biome.SWAMP else Block.SAND
        if depth < 6:
            return int(B.BIOME_FILLER[b]) if ocean_floor else Block.SAND
        return Block.STONE
    if depth == 0:
        if B.BIOME_TOP[b] == Block.GRASS and y > T.SNOW_LINE - 40.0 * temp:
            return Block.SNOW
        return int(B.BIOME_TOP[b])
    fd = int(B.BIOME_FILLER_DEPTH[b])
    if depth <= fd:
        return int(B.BIOME_FILLER[b])
    if depth <= fd + 3 and B.BIOME_SUBSOIL[b] != Block.STONE:
        return int(B.BIOME_SUBSOIL[b])
    return Block.STONE
