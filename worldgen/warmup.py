"""Compile (or load from numba's on-disk cache) every kernel before the first real request."""

from __future__ import annotations

from .options import AO_LEVELS, LAYOUTS, MESHERS
from .wire import warm_up_kernels
from .world import World

__all__ = ["warm_up"]


def warm_up() -> None:
    """Run each kernel once on a tiny input so no caller pays the JIT later.

    Call it in every worker process (numba's cache and multiprocessing interact badly, numba#4807:
    each process must load the kernels itself).
    """
    w = World(0)
    w.chunk_voxels(0, 0, 0)  # surface path: columns, terrain, ores, trees
    w.chunk_voxels(0, -20, 0)  # deep path
    w.column(0, 0)
    w.render_map(0, 0, 2, 2, 1)  # preview map kernels
    for layout in LAYOUTS:
        for ao in AO_LEVELS:
            for mesher in MESHERS:
                w.chunk_mesh(0, 0, 0, layout=layout, ao=ao, mesher=mesher)
    w.chunk_voxels_encoded(0, 0, 0)
    warm_up_kernels()  # the encoders' rarer specialisations (uint32 indices for very large meshes)
