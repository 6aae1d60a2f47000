"""Biomes: each owns a point in climate space; a column's biome is the nearest point.

The space has five axes: temperature, humidity, continentalness, erosion and peaks-and-valleys
(``pv``, the folded weirdness). Distances are weighted per axis (``AXIS_WEIGHTS``): continentalness
counts most, so oceans follow the coastline that the height function draws. Biomes never decide
height (that is :mod:`worldgen.shape`); they only choose surface blocks, frozen water and features.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt
from numba import njit

from .blocks import Block

__all__ = ["AXIS_WEIGHTS", "BIOMES", "Biome", "BiomeInfo", "TreeKind", "nearest_biome"]


class Biome(IntEnum):
    DEEP_OCEAN = 0
    OCEAN = 1
    FROZEN_OCEAN = 2
    BEACH = 3
    PLAINS = 4
    FOREST = 5
    DESERT = 6
    SAVANNA = 7
    TAIGA = 8
    SNOWY_TUNDRA = 9
    MOUNTAINS = 10
    SNOWY_PEAKS = 11
    SWAMP = 12
    JUNGLE = 13
    BADLANDS = 14
    BIRCH_FOREST = 15


class TreeKind(IntEnum):
    NONE = 0
    OAK = 1
    BIRCH = 2
    SPRUCE = 3
    JUNGLE = 4
    ACACIA = 5
    CACTUS = 6
    SWAMP_OAK = 7


@dataclass(frozen=True)
class BiomeInfo:
    id: int
    name: str
    color: tuple[int, int, int]
    point: tuple[float, float, float, float, float]  # temperature, humidity, continentalness, erosion, pv
    top: Block
    filler: Block
    filler_depth: int
    subsoil: Block  # below the filler, before stone (STONE for most)
    frozen: bool  # water surface freezes to ice
    trees: tuple[tuple[TreeKind, int], ...]  # (kind, chance per tree cell out of 256)


B = Block
T = TreeKind
_Trees = tuple[tuple[TreeKind, int], ...]
_DEFS: list[tuple[Biome, tuple[int, int, int], tuple[float, ...], Block, Block, int, Block, bool, _Trees]] = [
    (Biome.DEEP_OCEAN, (16, 32, 110), (0.0, 0.0, -0.75, 0.0, 0.0), B.GRAVEL, B.GRAVEL, 3, B.STONE, False, ()),
    (Biome.OCEAN, (40, 70, 180), (0.2, 0.0, -0.38, 0.0, 0.0), B.SAND, B.SAND, 3, B.STONE, False, ()),
    (Biome.FROZEN_OCEAN, (130, 150, 210), (-0.8, 0.0, -0.45, 0.0, 0.0), B.GRAVEL, B.GRAVEL, 3, B.STONE, True, ()),
    (Biome.BEACH, (232, 220, 160), (0.3, 0.0, -0.13, 0.3, 0.0), B.SAND, B.SAND, 4, B.SANDSTONE, False, ()),
    (Biome.PLAINS, (140, 190, 90), (0.15, -0.25, 0.15, 0.45, 0.0), B.GRASS, B.DIRT, 3, B.STONE, False,
     ((T.OAK, 10),)),
    (Biome.FOREST, (50, 120, 40), (0.2, 0.3, 0.2, 0.25, 0.0), B.GRASS, B.DIRT, 3, B.STONE, False,
     ((T.OAK, 150), (T.BIRCH, 40))),
    (Biome.BIRCH_FOREST, (90, 150, 70), (0.0, 0.45, 0.25, 0.25, 0.0), B.GRASS, B.DIRT, 3, B.STONE, False,
     ((T.BIRCH, 150), (T.OAK, 20))),
    (Biome.DESERT, (220, 200, 120), (0.85, -0.65, 0.25, 0.35, 0.0), B.SAND, B.SAND, 4, B.SANDSTONE, False,
     ((T.CACTUS, 30),)),
    (Biome.SAVANNA, (170, 165, 80), (0.6, -0.25, 0.2, 0.3, 0.0), B.GRASS, B.DIRT, 3, B.STONE, False,
     ((T.ACACIA, 25),)),
    (Biome.TAIGA, (50, 95, 75), (-0.45, 0.2, 0.25, 0.25, 0.0), B.PODZOL, B.DIRT, 3, B.STONE, False,
     ((T.SPRUCE, 140),)),
    (Biome.SNOWY_TUNDRA, (235, 240, 245), (-0.85, -0.2, 0.2, 0.45, 0.0), B.SNOW, B.DIRT, 3, B.STONE, True,
     ((T.SPRUCE, 8),)),
    (Biome.MOUNTAINS, (120, 120, 110), (0.0, 0.0, 0.45, -0.7, 0.6), B.GRASS, B.DIRT, 2, B.STONE, False,
     ((T.SPRUCE, 20),)),
    (Biome.SNOWY_PEAKS, (250, 250, 255), (-0.55, 0.0, 0.55, -0.8, 0.85), B.SNOW, B.SNOW, 2, B.STONE, True, ()),
    (Biome.SWAMP, (70, 90, 50), (0.3, 0.6, 0.0, 0.7, -0.4), B.GRASS, B.MUD, 3, B.CLAY, False,
     ((T.SWAMP_OAK, 45),)),
    (Biome.JUNGLE, (40, 160, 30), (0.6, 0.5, 0.3, 0.2, 0.0), B.GRASS, B.DIRT, 3, B.STONE, False,
     ((T.JUNGLE, 170), (T.OAK, 40))),
    (Biome.BADLANDS, (200, 100, 50), (0.9, -0.85, 0.4, -0.15, 0.3), B.RED_SAND, B.TERRACOTTA, 6, B.TERRACOTTA,
     False, ((T.CACTUS, 6),)),
]

BIOMES: tuple[BiomeInfo, ...] = tuple(
    BiomeInfo(int(b), b.name.lower(), c, p, top, fil, fd, sub, fr, tr)  # type: ignore[arg-type]
    for b, c, p, top, fil, fd, sub, fr, tr in sorted(_DEFS, key=lambda d: int(d[0]))
)
N_BIOMES = len(BIOMES)
AXIS_WEIGHTS = np.array([1.0, 1.0, 2.5, 1.2, 0.8])
"""Per-axis weights of the climate distance (temperature, humidity, continentalness, erosion, pv)."""

# Tables for the kernels, indexed by biome id.
BIOME_POINTS: npt.NDArray[np.float64] = np.array([b.point for b in BIOMES], dtype=np.float64)
BIOME_TOP = np.array([b.top for b in BIOMES], dtype=np.uint8)
BIOME_FILLER = np.array([b.filler for b in BIOMES], dtype=np.uint8)
BIOME_FILLER_DEPTH = np.array([b.filler_depth for b in BIOMES], dtype=np.int64)
BIOME_SUBSOIL = np.array([b.subsoil for b in BIOMES], dtype=np.uint8)
BIOME_FROZEN = np.array([b.frozen for b in BIOMES], dtype=np.bool_)
BIOME_COLORS = np.array([b.color for b in BIOMES], dtype=np.uint8)
MAX_TREE_KINDS = 2
BIOME_TREE_KIND = np.zeros((N_BIOMES, MAX_TREE_KINDS), dtype=np.int64)
BIOME_TREE_CHANCE = np.zeros((N_BIOMES, MAX_TREE_KINDS), dtype=np.int64)
for _b in BIOMES:
    for _i, (_kind, _chance) in enumerate(_b.trees):
        BIOME_TREE_KIND[_b.id, _i] = _kind
        BIOME_TREE_CHANCE[_b.id, _i] = _chance


@njit(cache=True)
def nearest_biome(
    points: npt.NDArray[np.float64], weights: npt.NDArray[np.float64], p: npt.NDArray[np.float64]
) -> int:
    """Index of the biome whose climate point is nearest to ``p`` (5 values) in weighted distance.

    Ties go to the lower id, so the choice is deterministic.
    """
    best = 0
    best_d = 1e300
    for b in range(points.shape[0]):
        d = 0.0
        for k in range(5):
            t = (p[k] - points[b, k]) * weights[k]
            d += t * t
        if d < best_d:
            best_d = d
            best = b
    return best
