"""The generator version: bump it whenever any generated output (voxels, meshes, maps) changes.

Every cache key and ETag includes it, so a bump invalidates every cached chunk at once.
The golden hashes in ``tests/test_golden.py`` are pinned to this value.
"""

GENERATOR_VERSION: int = 1
