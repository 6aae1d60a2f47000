"""The block registry: stable ids, names, colours, render classes and texture tiles.

Ids are part of the wire format and of every golden hash: never renumber a block, only append.
Block ids fit in one byte (``uint8``); 0 is air.

Texture tiles (drawn by ``worldgen.textures``, served at ``GET /v1/textures.png``): every non-air block
names three tiles, top / side / bottom (:class:`FaceTiles`); air has none. Tile indices are part of
the API like block ids (a tile's index is its layer in the atlas): never renumber a tile, only append.
:data:`FACE_TILES` maps (block id, face id) to a tile, with face ids in the mesher's order
(``POS_X=0 NEG_X=1 POS_Y=2 NEG_Y=3 POS_Z=4 NEG_Z=5``, ``worldgen.meshing.Face``): +y is the top,
-y the bottom, the other four are sides. Rows of air and of unused ids hold :data:`NO_TILE`.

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
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = [
    "BLOCKS",
    "BLOCK_COLORS",
    "BLOCK_IDS",
    "FACE_SLOTS",
    "FACE_TILES",
    "IS_OPAQUE",
    "NO_TILE",
    "RENDER_CLASSES",
    "TILE_NAMES",
    "Block",
    "BlockInfo",
    "FaceTiles",
    "RenderClass",
    "Tile",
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


class Tile(IntEnum):
    """Stable texture tile indices; the name of a tile is its member name in lower case."""

    STONE = 0
    DIRT = 1
    GRASS_TOP = 2
    GRASS_SIDE = 3
    SAND = 4
    SANDSTONE_TOP = 5
    SANDSTONE_SIDE = 6
    GRAVEL = 7
    CLAY = 8
    SNOW = 9
    ICE = 10
    WATER = 11
    OAK_LOG_TOP = 12
    OAK_LOG_SIDE = 13
    OAK_LEAVES = 14
    CACTUS_TOP = 15
    CACTUS_SIDE = 16
    COAL_ORE = 17
    IRON_ORE = 18
    GOLD_ORE = 19
    DIAMOND_ORE = 20
    SPRUCE_LOG_TOP = 21
    SPRUCE_LOG_SIDE = 22
    SPRUCE_LEAVES = 23
    BIRCH_LOG_TOP = 24
    BIRCH_LOG_SIDE = 25
    BIRCH_LEAVES = 26
    JUNGLE_LOG_TOP = 27
    JUNGLE_LOG_SIDE = 28
    JUNGLE_LEAVES = 29
    ACACIA_LOG_TOP = 30
    ACACIA_LOG_SIDE = 31
    ACACIA_LEAVES = 32
    PODZOL_TOP = 33
    PODZOL_SIDE = 34
    MUD = 35
    RED_SAND = 36
    TERRACOTTA = 37
    PACKED_ICE = 38
    COARSE_DIRT = 39


class FaceTiles(NamedTuple):
    """The tiles of a block's top (+y), side (+-x, +-z) and bottom (-y) faces."""

    top: int
    side: int
    bottom: int


@dataclass(frozen=True)
class BlockInfo:
    id: int
    name: str
    color: tuple[int, int, int]
    render_class: RenderClass

    # A property, not a field: the fields are the record that clients mirror (voxel_client's
    # BlockInfo has the same four), and the tiles follow from the id.
    @property
    def tiles(self) -> FaceTiles | None:
        """This block's top / side / bottom tiles; None for air."""
        return _TILES.get(Block(self.id))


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


def _faces(top: Tile, side: Tile | None = None, bottom: Tile | None = None) -> FaceTiles:
    """Tiles for top / side / bottom: the side defaults to the top, the bottom to the top."""
    return FaceTiles(int(top), int(top if side is None else side), int(top if bottom is None else bottom))


_TILES: dict[Block, FaceTiles] = {
    Block.STONE: _faces(Tile.STONE),
    Block.DIRT: _faces(Tile.DIRT),
    Block.GRASS: _faces(Tile.GRASS_TOP, Tile.GRASS_SIDE, Tile.DIRT),
    Block.SAND: _faces(Tile.SAND),
    Block.SANDSTONE: _faces(Tile.SANDSTONE_TOP, Tile.SANDSTONE_SIDE),
    Block.GRAVEL: _faces(Tile.GRAVEL),
    Block.CLAY: _faces(Tile.CLAY),
    Block.SNOW: _faces(Tile.SNOW),
    Block.ICE: _faces(Tile.ICE),
    Block.WATER: _faces(Tile.WATER),
    Block.OAK_LOG: _faces(Tile.OAK_LOG_TOP, Tile.OAK_LOG_SIDE),
    Block.OAK_LEAVES: _faces(Tile.OAK_LEAVES),
    Block.CACTUS: _faces(Tile.CACTUS_TOP, Tile.CACTUS_SIDE),
    Block.COAL_ORE: _faces(Tile.COAL_ORE),
    Block.IRON_ORE: _faces(Tile.IRON_ORE),
    Block.GOLD_ORE: _faces(Tile.GOLD_ORE),
    Block.DIAMOND_ORE: _faces(Tile.DIAMOND_ORE),
    Block.SPRUCE_LOG: _faces(Tile.SPRUCE_LOG_TOP, Tile.SPRUCE_LOG_SIDE),
    Block.SPRUCE_LEAVES: _faces(Tile.SPRUCE_LEAVES),
    Block.BIRCH_LOG: _faces(Tile.BIRCH_LOG_TOP, Tile.BIRCH_LOG_SIDE),
    Block.BIRCH_LEAVES: _faces(Tile.BIRCH_LEAVES),
    Block.JUNGLE_LOG: _faces(Tile.JUNGLE_LOG_TOP, Tile.JUNGLE_LOG_SIDE),
    Block.JUNGLE_LEAVES: _faces(Tile.JUNGLE_LEAVES),
    Block.ACACIA_LOG: _faces(Tile.ACACIA_LOG_TOP, Tile.ACACIA_LOG_SIDE),
    Block.ACACIA_LEAVES: _faces(Tile.ACACIA_LEAVES),
    Block.PODZOL: _faces(Tile.PODZOL_TOP, Tile.PODZOL_SIDE, Tile.DIRT),
    Block.MUD: _faces(Tile.MUD),
    Block.RED_SAND: _faces(Tile.RED_SAND),
    Block.TERRACOTTA: _faces(Tile.TERRACOTTA),
    Block.PACKED_ICE: _faces(Tile.PACKED_ICE),
    Block.COARSE_DIRT: _faces(Tile.COARSE_DIRT),
}
TILE_NAMES: tuple[str, ...] = tuple(t.name.lower() for t in Tile)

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

NO_TILE = 0xFFFF
FACE_SLOTS: tuple[str, ...] = ("side", "side", "top", "bottom", "side", "side")
"""The :class:`FaceTiles` field that each face id takes (POS_X NEG_X POS_Y NEG_Y POS_Z NEG_Z)."""
FACE_TILES: npt.NDArray[np.uint16] = np.full((256, 6), NO_TILE, dtype=np.uint16)
for _block, _tiles in _TILES.items():
    FACE_TILES[_block] = [getattr(_tiles, slot) for slot in FACE_SLOTS]
for _arr in (RENDER_CLASSES, BLOCK_COLORS, IS_OPAQUE, FACE_TILES):
    _arr.setflags(write=False)


def block_by_name(name: str) -> BlockInfo:
    """Look a block up by its registry name (``"stone"``); raise ``KeyError`` if unknown."""
    return BLOCKS[BLOCK_IDS[name]]
