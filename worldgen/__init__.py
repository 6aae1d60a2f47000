"""voxel-worldgen's pure generation library: (world seed, chunk coordinate) -> voxels -> meshes.

Data flow: ``World(seed)`` -> climate fields -> height, biome -> padded chunk of block ids (34^3)
-> mesher (culling, ambient occlusion) -> wire-format bytes. This package never imports the web
layer and never reads the environment: configuration arrives as arguments.
"""

from __future__ import annotations

from .biomes import BIOMES, Biome, BiomeInfo
from .blocks import BLOCKS, Block, BlockInfo, RenderClass
from .coords import (
    CHUNK_SIZE,
    CHUNK_X_RANGE,
    CHUNK_Y_RANGE,
    CHUNK_Z_RANGE,
    PADDED_SIZE,
    VOXEL_XZ_LIMIT,
    VOXEL_Y_RANGE,
    ChunkCoord,
    check_chunk_coord,
)
from .errors import CoordinateError, DecodeError, OptionError, SeedError, WorldgenError
from .meshing import ChunkMesh, mesh_chunk
from .seeds import seed_to_int
from .version import GENERATOR_VERSION
from .warmup import warm_up
from .world import ColumnInfo, World

__all__ = [
    "BIOMES",
    "BLOCKS",
    "CHUNK_SIZE",
    "CHUNK_X_RANGE",
    "CHUNK_Y_RANGE",
    "CHUNK_Z_RANGE",
    "GENERATOR_VERSION",
    "PADDED_SIZE",
    "VOXEL_XZ_LIMIT",
    "VOXEL_Y_RANGE",
    "Biome",
    "BiomeInfo",
    "Block",
    "BlockInfo",
    "ChunkCoord",
    "ChunkMesh",
    "ColumnInfo",
    "CoordinateError",
    "DecodeError",
    "OptionError",
    "RenderClass",
    "SeedError",
    "World",
    "WorldgenError",
    "check_chunk_coord",
    "mesh_chunk",
    "seed_to_int",
    "warm_up",
]
