"""The block registry: stable ids, names, colours and render classes.

Ids are part of the wire format and of every golden hash: never renumber a block, only append.
Block ids fit in one byte (``uint8``); 0 is air.

Render classes (see docs/architecture.md):

* ``AIR`` (0): nothing is drawn.
* ``OPAQUE`` (1): stone, dirt, ... Only opaque blocks hide a neighbour's face and occlude AO.
* ``CUTOUT`` (2): leaves; alpha-tested, drawn without sorting.
* ``TRANSLUCENT`` (3): water, ice; blended after the opaque pass. A face between two voxels of the same
  translucent block is hidden.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

__all__ = [
    "BLOCKS",
    "BLOCK_COLORS",
    "BLOCK_IDS",
    "IS_OPAQUE",
    "RENDER_CLASSES",
    "Block",
    "BlockInfo",
    "RenderClass",
    "block_by_name",
]


class RenderClass(IntEnum):
    AIR = 0
    OPAQUE = 1
    CUTOUT = 2
    TRANSLUCENT = 3


class Block(IntEnum):
    """Stable block ids."""

    AIR = 0
    STONE = 1
    DIRT = 2
    GRASS = 3
    SAND = 4
    SANDSTONE = 5
    GRAVEL = 6
    CLAY = 7
    SNOW = 8
    ICE = 9
    WATER = 10
    OAK_LOG = 11
    OAK_LEAVES = 12
    CACTUS = 13
    COAL_ORE = 14
    IRON_ORE = 15
    GOLD_ORE = 16
    DIAMOND_ORE = 17
    SPRUCE_LOG = 18
    SPRUCE_LEAVES = 19
    BIRCH_LOG = 20
    BIRCH_LEAVES = 21
    JUNGLE_LOG = 22
    JUNGLE_LEAVES = 23
    ACACIA_LOG = 24
    ACACIA_LEAVES = 25
    PODZOL = 26
    MUD = 27
    RED_SAND = 28
    TERRACOTTA = 29
    PACKED_ICE = 30
    COARSE_DIRT = 31


@dataclass(frozen=True)
class BlockInfo:
    id: int
    name: str
    color: tuple[int, int, int]
    render_class: RenderClass


_O, _C, _T, _A = RenderClass.OPAQUE, RenderClass.CUTOUT, RenderClass.TRANSLUCENT, RenderClass.AIR
_TABLE: dict[Block, tuple[tuple[int, int, int], RenderClass]] = {
    Block.AIR: ((0, 0, 0), _A),
    Block.STONE: ((125, 125, 125), _O),
    Block.DIRT: ((134, 96, 67), _O),
    Block.GRASS: ((95, 159, 53), _O),
    Block.SAND: ((219, 207, 163), _O),
    Block.SANDSTONE: ((216, 203, 155), _O),
    Block.GRAVEL: ((136, 126, 126), _O),
    Block.CLAY: ((160, 166, 179), _O),
    Block.SNOW: ((249, 254, 254), _O),
    Block.ICE: ((145, 183, 253), _T),
    Block.WATER: ((63, 118, 228), _T),
    Block.OAK_LOG: ((109, 85, 50), _O),
    Block.OAK_LEAVES: ((59, 122, 36), _C),
    Block.CACTUS: ((85, 127, 43), _O),
    Block.COAL_ORE: ((46, 46, 46), _O),
    Block.IRON_ORE: ((216, 175, 147), _O),
    Block.GOLD_ORE: ((252, 238, 75), _O),
    Block.DIAMOND_ORE: ((93, 236, 245), _O),
    Block.SPRUCE_LOG: ((58, 37, 16), _O),
    Block.SPRUCE_LEAVES: ((46, 86, 46), _C),
    Block.BIRCH_LOG: ((216, 215, 210), _O),
    Block.BIRCH_LEAVES: ((98, 140, 62), _C),
    Block.JUNGLE_LOG: ((85, 67, 25), _O),
    Block.JUNGLE_LEAVES: ((48, 150, 20), _C),
    Block.ACACIA_LOG: ((103, 96, 86), _O),
    Block.ACACIA_LEAVES: ((108, 140, 30), _C),
    Block.PODZOL: ((91, 63, 24), _O),
    Block.MUD: ((60, 57, 61), _O),
    Block.RED_SAND: ((190, 102, 33), _O),
    Block.TERRACOTTA: ((152, 94, 67), _O),
    Block.PACKED_ICE: ((141, 180, 250), _O),
    Block.COARSE_DIRT: ((119, 85, 59), _O),
}

BLOCKS: tuple[BlockInfo, ...] = tuple(
    BlockInfo(int(b), b.name.lower(), color, rc) for b, (color, rc) in sorted(_TABLE.items())
)
BLOCK_IDS: dict[str, int] = {info.name: info.id for info in BLOCKS}

# Lookup tables indexed by block id (length 256 so any uint8 is a valid index in a kernel).
RENDER_CLASSES: npt.NDArray[np.uint8] = np.zeros(256, dtype=np.uint8)
BLOCK_COLORS: npt.NDArray[np.uint8] = np.zeros((256, 3), dtype=np.uint8)
for _info in BLOCKS:
    RENDER_CLASSES[_info.id] = _info.render_class
    BLOCK_COLORS[_info.id] = _info.color
IS_OPAQUE: npt.NDArray[np.bool_] = RENDER_CLASSES == RenderClass.OPAQUE
for _arr in (RENDER_CLASSES, BLOCK_COLORS, IS_OPAQUE):
    _arr.setflags(write=False)


def block_by_name(name: str) -> BlockInfo:
    """Look a block up by its registry name (``"stone"``); raise ``KeyError`` if unknown."""
    return BLOCKS[BLOCK_IDS[name]]
