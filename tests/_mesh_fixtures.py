"""Chunk builders for the mesher and wire tests and the mesh benchmark.

``synthetic_region`` is a SYNTHETIC world (not the real terrain generator): a pure function of world
voxel coordinates (sine heightmap, sea, sine caves, hashed trees that cross chunk borders), so any box
of it, and therefore any padded chunk and its apron, is consistent with its neighbours.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from worldgen.blocks import Block
from worldgen.meshing import ChunkMesh
from worldgen.wire import decode_mesh

U8 = npt.NDArray[np.uint8]

SEA_LEVEL = 12
TREE_RADIUS = 2


def _height(x: npt.NDArray[np.int64], z: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    h = 16 + 6 * np.sin(x / 7.3) + 5 * np.cos(z / 9.1) + 3 * np.sin((x + z) / 4.7)
    return np.floor(h).astype(np.int64)


def _tree_anchor(x: npt.NDArray[np.int64], z: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
    hsh = (x * 73856093) ^ (z * 19349663)
    return np.asarray((hsh % 61 == 0) & (_height(x, z) > SEA_LEVEL))


def synthetic_region(x0: int, y0: int, z0: int, sx: int, sy: int, sz: int) -> U8:
    """Block ids of the world box ``[x0, x0+sx) x [y0, y0+sy) x [z0, z0+sz)``, indexed [x, y, z]."""
    x = np.arange(x0, x0 + sx, dtype=np.int64)[:, None, None]
    y = np.arange(y0, y0 + sy, dtype=np.int64)[None, :, None]
    z = np.arange(z0, z0 + sz, dtype=np.int64)[None, None, :]
    h = _height(x, z)
    out = np.zeros((sx, sy, sz), np.uint8)
    out[y <= h] = Block.STONE
    out[(y <= h) & (y > h - 3)] = Block.DIRT
    out[(y == h) & (h > SEA_LEVEL)] = Block.GRASS
    out[(y == h) & (h <= SEA_LEVEL)] = Block.SAND
    out[(y > h) & (y <= SEA_LEVEL)] = Block.WATER
    cave = (np.sin(x / 4.1) * np.sin(y / 3.3) * np.sin(z / 5.2) > 0.55) & (y < h - 2)
    out[cave] = Block.AIR
    # Trees: anchors in the box grown by the crown radius, each writes its part inside the box.
    r = TREE_RADIUS
    ax = np.arange(x0 - r, x0 + sx + r, dtype=np.int64)[:, None]
    az = np.arange(z0 - r, z0 + sz + r, dtype=np.int64)[None, :]
    anchors = np.argwhere(_tree_anchor(ax, az))
    for i, k in anchors:
        tx, tz = int(ax[i, 0]), int(az[0, k])
        base = int(_height(np.array(tx), np.array(tz))) + 1
        for dx in range(-r, r + 1):
            for dz in range(-r, r + 1):
                for dy in range(3, 6):
                    if abs(dx) + abs(dz) + abs(dy - 4) <= 3:
                        _put(out, (x0, y0, z0), (tx + dx, base + dy, tz + dz), Block.OAK_LEAVES)
        for dy in range(5):
            _put(out, (x0, y0, z0), (tx, base + dy, tz), Block.OAK_LOG)
    return out


def _put(out: U8, origin: tuple[int, int, int], p: tuple[int, int, int], block: int) -> None:
    i, j, k = p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]
    if 0 <= i < out.shape[0] and 0 <= j < out.shape[1] and 0 <= k < out.shape[2]:
        out[i, j, k] = block


def synthetic_padded(cx: int, cy: int, cz: int) -> U8:
    """The padded chunk (34^3) of the synthetic world at chunk (cx, cy, cz)."""
    return synthetic_region(32 * cx - 1, 32 * cy - 1, 32 * cz - 1, 34, 34, 34)


def checkerboard(a: int = Block.STONE, b: int = Block.AIR) -> U8:
    """The 3D checkerboard worst case, apron included."""
    i, j, k = np.indices((34, 34, 34))
    return np.where((i + j + k) % 2 == 0, a, b).astype(np.uint8)


def random_padded(rng: np.random.Generator, blocks: tuple[int, ...], density: float) -> U8:
    """Uniform random blocks (apron included), ``density`` the chance of a non-air voxel."""
    solid = rng.random((34, 34, 34)) < density
    ids = rng.choice(np.array(blocks, np.uint8), size=(34, 34, 34))
    return np.where(solid, ids, 0).astype(np.uint8)


# ----------------------------------------------------------------------------- mesh -> comparable keys

_FACE_OF_NORMAL = {(1, 0, 0): 0, (-1, 0, 0): 1, (0, 1, 0): 2, (0, -1, 0): 3, (0, 0, 1): 4, (0, 0, -1): 5}
_PASS_NAMES = ("opaque", "cutout", "translucent")


def _canon(t: tuple[tuple[int, int, int], ...]) -> tuple[tuple[int, int, int], ...]:
    i = t.index(min(t))
    return (t[i], t[(i + 1) % 3], t[(i + 2) % 3])


def keys_from_mesh(mesh: ChunkMesh, shift: tuple[int, int, int] = (0, 0, 0)) -> list[tuple[object, ...]]:
    """Reference-comparable keys (see reference_mesher.face_key) from a ChunkMesh's quad arrays."""
    keys = []
    for name, sub in zip(_PASS_NAMES, mesh.passes, strict=True):
        corners = sub.corners().tolist()
        for q, (cell, f, b, ao, flip) in enumerate(
            zip(sub.position.tolist(), sub.face.tolist(), sub.block.tolist(), sub.ao.tolist(),
                sub.flipped.tolist(), strict=True)
        ):  # fmt: skip
            c = [tuple(v + s for v, s in zip(p, shift, strict=True)) for p in corners[q]]
            tris = (
                ((c[0], c[1], c[3]), (c[1], c[2], c[3])) if flip else ((c[0], c[1], c[2]), (c[0], c[2], c[3]))
            )
            cell_s = tuple(v + s for v, s in zip(cell, shift, strict=True))
            keys.append((name, cell_s, f, b, tuple(ao), tuple(c), tuple(sorted(_canon(t) for t in tris))))
    return keys


def keys_from_wire(data: bytes, shift: tuple[int, int, int] = (0, 0, 0)) -> list[tuple[object, ...]]:
    """The same keys rebuilt from an encoded mesh alone: vertex buffers and index buffers as sent."""
    dec = decode_mesh(data)
    keys: list[tuple[object, ...]] = []
    for name, sub in zip(_PASS_NAMES, dec.passes, strict=True):
        n = len(sub)
        if n == 0:
            continue
        pos = np.rint(sub.positions()).astype(np.int64).reshape(n, 4, 3) + np.array(shift)
        packed = sub.ao_packed().reshape(n, 4)
        assert (packed == packed[:, :1]).all(), "all 4 vertices of a face carry the same AO byte"
        ao = ((packed[:, 0, None] >> np.array([0, 2, 4, 6])) & 3).tolist()
        block = sub.block().reshape(n, 4)[:, 0].tolist()
        normal = np.sign(np.cross(pos[:, 1] - pos[:, 0], pos[:, 3] - pos[:, 0]))
        cell = (pos.min(axis=1) - np.maximum(normal, 0)).tolist()
        flat = (sub.positions().astype(np.int64) + np.array(shift)).tolist()
        idx = sub.indices.astype(np.int64).reshape(n, 6).tolist()
        corners = pos.tolist()
        for q in range(n):
            f = _FACE_OF_NORMAL[tuple(normal[q].tolist())]
            tris = [_canon(tuple(tuple(flat[i]) for i in idx[q][3 * t : 3 * t + 3])) for t in range(2)]
            c = tuple(tuple(p) for p in corners[q])
            keys.append((name, tuple(cell[q]), f, block[q], tuple(ao[q]), c, tuple(sorted(tris))))
    return keys
