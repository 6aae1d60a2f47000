"""Chunk mesher: visible faces of a padded chunk, with per-vertex ambient occlusion packed per face.

Input is a *padded* chunk (``uint8[34, 34, 34]``, see :mod:`worldgen.coords`); faces are produced for the
32^3 interior only, and the 1-voxel apron supplies the neighbours for culling and AO, so the faces at a
chunk border are exactly those of the whole world.

Rules (domain.md sections 1, 2 and 7):

* A face of a non-air voxel is drawn when its outward neighbour is not opaque. A translucent face
  against a voxel of the *same* block is hidden (no water walls inside a lake). Cutout blocks (leaves)
  hide nothing, so two adjacent leaves both draw their shared faces.
* Only opaque blocks occlude AO. Each face lands in the sub-mesh of its own block's render class:
  ``opaque``, ``cutout`` or ``translucent``.
* AO per corner from the 3 voxels of the outward layer that touch it (``side1``, ``side2``, ``corner``):

  ====================  =====================  ===================================
  occluders             ``ao=4`` (0fps)        ``ao=3`` (the seed's 3 levels)
  ====================  =====================  ===================================
  none                  3                      3
  corner only           2                      2
  one side              2                      1
  one side + corner     1                      1
  both sides (+corner)  0                      1
  ====================  =====================  ===================================

* ``ao_packed``: one byte per face, bits ``2i..2i+1`` = AO level of corner ``i``.
* ``flipped``: the 0fps anisotropy fix. The quad ``0-1-2-3`` is split along the diagonal whose AO sum is
  larger: ``a0 + a2 > a1 + a3`` -> triangles ``(0,1,2), (0,2,3)`` (not flipped); otherwise
  ``(0,1,3), (1,2,3)`` (flipped, split along 1-3). Ties go to 1-3.

Faces and corners. Axes: x east, y up, z south (right-handed). Faces are named by signed axis::

    POS_X=0  NEG_X=1  POS_Y=2  NEG_Y=3  POS_Z=4  NEG_Z=5

Each face has a tangent frame ``(U, V)`` with ``U x V = outward normal``; corner ``i`` sits at
``(u, v)`` = ``(0,0), (1,0), (1,1), (0,1)`` for ``i = 0, 1, 2, 3``, so ``0-1-2-3`` is counter-clockwise
seen from outside (front-facing in OpenGL / WebGL / three.js)::

      v
      ^
    3 +-------+ 2        face   normal   U     V
      |       |          POS_X  +x       -z    +y
      |       |          NEG_X  -x       +z    +y
      |       |          POS_Y  +y       +x    -z
    0 +-------+ 1 --> u  NEG_Y  -y       +x    +z
                         POS_Z  +z       +x    +y
    (seen from outside)  NEG_Z  -z       -x    +y

Side faces have ``V = +y`` (textures upright); the top face has ``U`` east and ``V`` north.

Quads. A sub-mesh is a ``uint8[n, 8]`` array, one row per quad, columns :data:`QUAD_FIELDS`:
``x, y, z`` (local cell 0..31 of the quad's lowest cell), ``face``, ``block``, ``su, sv`` (extent in cells
along ``U`` and ``V``: 1 for ``mesher="culled"``), ``ao_packed``. ``mesher="greedy"`` merges coplanar
neighbouring faces of the same block and the same packed AO byte only, so a greedy quad never mixes AO.

Quad order (deterministic, not part of any contract): by face, then x, y, z of the lowest cell
(greedy: by face, layer, then first tangent axis).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from numba import njit
from numba.cpython.unsafe.numbers import trailing_zeros as _trailing_zeros

from .blocks import RENDER_CLASSES
from .coords import PADDED_SIZE
from .errors import OptionError

__all__ = [
    "AO_MODES",
    "CORNER_UV",
    "FACE_NORMALS",
    "FACE_U",
    "FACE_V",
    "MESHERS",
    "QUAD_FIELDS",
    "ChunkMesh",
    "Face",
    "SubMesh",
    "ao_level",
    "check_mesh_options",
    "corner_positions",
    "flip_table",
    "mesh_chunk",
    "pack_ao",
    "unpack_ao",
]


class Face(IntEnum):
    """Face directions by signed axis; the values are part of the wire format."""

    POS_X = 0
    NEG_X = 1
    POS_Y = 2
    NEG_Y = 3
    POS_Z = 4
    NEG_Z = 5


AO_MODES: Final = (4, 3)
MESHERS: Final = ("culled", "greedy")
PASSES: Final = ("opaque", "cutout", "translucent")
QUAD_FIELDS: Final = ("x", "y", "z", "face", "block", "su", "sv", "ao_packed")

_I8 = np.int8
FACE_NORMALS: npt.NDArray[np.int8] = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=_I8
)
FACE_U: npt.NDArray[np.int8] = np.array([[0, 0, -1], [0, 0, 1], [1, 0, 0], [1, 0, 0], [1, 0, 0], [-1, 0, 0]], dtype=_I8)
FACE_V: npt.NDArray[np.int8] = np.array([[0, 1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1], [0, 1, 0], [0, 1, 0]], dtype=_I8)
CORNER_UV: Final = ((0, 0), (1, 0), (1, 1), (0, 1))
for _arr in (FACE_NORMALS, FACE_U, FACE_V):
    _arr.setflags(write=False)


def ao_level(side1: int, side2: int, corner: int, mode: int = 4) -> int:
    """AO level 0..3 of one corner from its three occluder flags (the table in the module docstring)."""
    if mode == 4:
        if side1 and side2:
            return 0
        return 3 - (side1 + side2 + corner)
    if side1 or side2:
        return 1
    return 2 if corner else 3


def pack_ao(levels: tuple[int, int, int, int] | list[int]) -> int:
    """Pack 4 corner levels into one byte: bits ``2i..2i+1`` = corner ``i``."""
    return levels[0] | (levels[1] << 2) | (levels[2] << 4) | (levels[3] << 6)


def unpack_ao(packed: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """Corner levels ``[..., 4]`` of packed AO bytes."""
    p = np.asarray(packed, dtype=np.uint8)
    return ((p[..., None] >> np.array([0, 2, 4, 6], dtype=np.uint8)) & 3).astype(np.uint8)


def flip_table() -> npt.NDArray[np.bool_]:
    """``flipped`` for every packed AO byte: split along corners 1-3 unless ``a0 + a2 > a1 + a3``."""
    a = unpack_ao(np.arange(256, dtype=np.uint8)).astype(np.int32)
    return np.asarray(a[:, 0] + a[:, 2] <= a[:, 1] + a[:, 3])


_FLIP: npt.NDArray[np.bool_] = flip_table()
_FLIP.setflags(write=False)


def _axis(vec: npt.NDArray[np.int8]) -> tuple[int, int]:
    axis = int(np.flatnonzero(vec)[0])
    return axis, int(vec[axis])


def _corner_tables() -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32], npt.NDArray[np.int32]]:
    """Per face and corner, per axis: position = cell + k0 + ku * su + kv * sv."""
    k0 = np.zeros((6, 4, 3), np.int32)
    ku = np.zeros((6, 4, 3), np.int32)
    kv = np.zeros((6, 4, 3), np.int32)
    for f in range(6):
        na, ns = _axis(FACE_NORMALS[f])
        ua, us = _axis(FACE_U[f])
        va, vs = _axis(FACE_V[f])
        for c, (uc, vc) in enumerate(CORNER_UV):
            k0[f, c, na] = 1 if ns > 0 else 0
            # Along a negative tangent, u = 0 is the high end of the quad.
            ku[f, c, ua] = uc if us > 0 else 1 - uc
            kv[f, c, va] = vc if vs > 0 else 1 - vc
    return k0, ku, kv


_K0, _KU, _KV = _corner_tables()


def corner_positions(quads: npt.NDArray[np.uint8]) -> npt.NDArray[np.int32]:
    """Local corner positions ``int32[n, 4, 3]`` of quads, corners in emitted order."""
    q = quads.astype(np.int32)
    f = q[:, 3]
    cell = q[:, None, 0:3]
    return np.asarray(cell + _K0[f] + _KU[f] * q[:, 5, None, None] + _KV[f] * q[:, 6, None, None])


def _tangents(f: int) -> tuple[int, int]:
    """The two tangent axes of face ``f`` in increasing axis order (the ring index frame)."""
    na = _axis(FACE_NORMALS[f])[0]
    a, b = (ax for ax in range(3) if ax != na)
    return a, b


def _ao_tables() -> npt.NDArray[np.uint8]:
    """``lut[mode, face, ring]`` -> packed AO byte (mode 0: 4 levels, 1: 3 levels).

    ``ring`` has bit ``3t + s`` set when the outward-layer voxel at offset ``(t - 1, s - 1)`` along the
    face's two tangent axes (increasing axis order) is opaque; bit 4 (the outward neighbour) is unused.
    """
    lut = np.zeros((2, 6, 512), np.uint8)
    for f in range(6):
        a, b = _tangents(f)
        ua, us = _axis(FACE_U[f])
        va, vs = _axis(FACE_V[f])
        for ring in range(512):

            def occ(off: dict[int, int], ring: int = ring, a: int = a, b: int = b) -> int:
                t, s = off.get(a, 0) + 1, off.get(b, 0) + 1
                return (ring >> (3 * t + s)) & 1

            for m, mode in enumerate(AO_MODES):
                levels = []
                for uc, vc in CORNER_UV:
                    du = us * (1 if uc else -1)
                    dv = vs * (1 if vc else -1)
                    s1 = occ({ua: du})
                    s2 = occ({va: dv})
                    cc = occ({ua: du, va: dv})
                    levels.append(ao_level(s1, s2, cc, mode))
                lut[m, f, ring] = pack_ao(levels)
    return lut


_AO_LUT = _ao_tables()
_ctz: Any = _trailing_zeros  # an LLVM cttz intrinsic; Any because numba's typing of it confuses mypy
_CLASSES = np.ascontiguousarray(RENDER_CLASSES)
# An int64 table is measurably faster in the mask loop than the uint8 one (no widening per voxel).
# Per block: opaque at bit 0, non-air at bit 21, translucent at bit 42 (see the mask loop).
_LANES = (
    (RENDER_CLASSES == 1).astype(np.int64)
    | ((RENDER_CLASSES != 0).astype(np.int64) << 21)
    | ((RENDER_CLASSES == 3).astype(np.int64) << 42)
)
# Per block: 1 + index among translucent blocks, else 0. One bitmask per translucent block lets whole
# rows of hidden faces inside water be culled at once instead of face by face.
_TRANSLUCENT_IDS = np.flatnonzero(RENDER_CLASSES == 3)
_TGROUP = np.zeros(256, np.int64)
_TGROUP[_TRANSLUCENT_IDS] = np.arange(1, _TRANSLUCENT_IDS.size + 1)


@njit(cache=True)
def _popcount(v: int) -> int:  # pragma: no cover - numba
    v = v - ((v >> 1) & 0x5555555555555555)
    v = (v & 0x3333333333333333) + ((v >> 2) & 0x3333333333333333)
    v = (v + (v >> 4)) & 0x0F0F0F0F0F0F0F0F
    return ((v * 0x0101010101010101) & 0xFFFFFFFFFFFFFFFF) >> 56


@njit(cache=True)
def _culled_kernel(vox, classes, lanes, tgroup, lut):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """Culled faces of a padded chunk -> quads ``uint8[n, 8]`` per pass (opaque, cutout, translucent).

    Bitmask algorithm: per padded (x, y) row, a 34-bit mask along z of opaque and of non-air voxels.
    Visible faces of a row are ``solid & ~opaque(neighbour row)``, minus translucent faces whose
    neighbour is the same block (one mask per translucent block); the 3x3 ring of an AO lookup is three
    3-bit slices of neighbouring rows (x and y faces) or nine single bits (z faces).
    """
    n = vox.shape[0]
    h = n // 2  # 17: a row is read as two halves of 17 voxels
    m17 = (np.int64(1) << h) - 1
    opq = np.empty((n, n), np.int64)
    solid = np.empty((n, n), np.int64)
    trans = np.empty((n, n), np.int64)
    ngroups = 0
    for b in range(256):
        ngroups = max(ngroups, tgroup[b])
    group = np.zeros((max(ngroups, 1), n, n), np.int64)
    any_trans = False
    for i in range(n):
        for j in range(n):
            row = vox[i, j]
            # ``lanes[b]`` holds opaque at bit 0, non-air at bit 21, translucent at bit 42: one table
            # load, shift and or per voxel build all three masks of a half row at once.
            a = np.int64(0)
            z = np.int64(0)
            for k in range(h):
                a |= lanes[row[k]] << k
                z |= lanes[row[k + h]] << k
            opq[i, j] = (a & m17) | ((z & m17) << h)
            solid[i, j] = ((a >> 21) & m17) | (((z >> 21) & m17) << h)
            t = ((a >> 42) & m17) | (((z >> 42) & m17) << h)
            trans[i, j] = t
            if t != 0:
                any_trans = True
                for k in range(n):
                    g = tgroup[row[k]]
                    if g != 0:
                        group[g - 1, i, j] |= np.int64(1) << k
    interior = np.int64(0x1FFFFFFFE)
    n_opq = 0
    n_other = 0
    # Rows with at least one voxel that has a non-opaque neighbour: the only rows that can show faces.
    row_i = np.empty((n - 2) * (n - 2), np.int64)
    row_j = np.empty((n - 2) * (n - 2), np.int64)
    nrows = 0
    for i in range(1, n - 1):
        for j in range(1, n - 1):
            o = opq[i, j]
            enclosed = opq[i + 1, j] & opq[i - 1, j] & opq[i, j + 1] & opq[i, j - 1] & (o >> 1) & (o << 1)
            if solid[i, j] & ~enclosed & interior:
                row_i[nrows] = i
                row_j[nrows] = j
                nrows += 1
                n_opq += _popcount(o & interior)
                n_other += _popcount(solid[i, j] & ~o & interior)
    # One buffer of packed quads (one little-endian u64 = the 8 quad bytes), three regions: switching
    # arrays in the loop would cost refcounting per face.
    base1 = 6 * n_opq
    base2 = 6 * (n_opq + n_other)
    out = np.empty(6 * (n_opq + 2 * n_other), np.uint64)
    q0 = 0
    q1 = base1
    q2 = base2
    for f in range(6):
        fword = (np.uint64(f) << np.uint64(24)) | np.uint64(0x0001010000000000)
        for r in range(nrows):
            i = row_i[r]
            j = row_j[r]
            if f == 0:
                nb = opq[i + 1, j]
            elif f == 1:
                nb = opq[i - 1, j]
            elif f == 2:
                nb = opq[i, j + 1]
            elif f == 3:
                nb = opq[i, j - 1]
            elif f == 4:
                nb = opq[i, j] >> 1
            else:
                nb = opq[i, j] << 1
            cand = solid[i, j] & ~nb & interior
            if any_trans and (cand & trans[i, j]) != 0:
                hidden = np.int64(0)
                for g in range(ngroups):
                    mine = group[g, i, j]
                    if f == 0:
                        other = group[g, i + 1, j]
                    elif f == 1:
                        other = group[g, i - 1, j]
                    elif f == 2:
                        other = group[g, i, j + 1]
                    elif f == 3:
                        other = group[g, i, j - 1]
                    elif f == 4:
                        other = mine >> 1
                    else:
                        other = mine << 1
                    hidden |= mine & other
                cand &= ~hidden
            if cand == 0:
                continue
            row = vox[i, j]
            lut_f = lut[f]
            xy = np.uint64(i - 1) | (np.uint64(j - 1) << np.uint64(8)) | fword
            if f < 2:
                ii = i + 1 if f == 0 else i - 1
                r0 = opq[ii, j - 1]
                r1 = opq[ii, j]
                r2 = opq[ii, j + 1]
            elif f < 4:
                jj = j + 1 if f == 2 else j - 1
                r0 = opq[i - 1, jj]
                r1 = opq[i, jj]
                r2 = opq[i + 1, jj]
            while cand != 0:
                k = _ctz(cand)
                cand &= cand - 1
                b = row[k]
                if f < 4:
                    sh = k - 1
                    ring = ((r0 >> sh) & 7) | (((r1 >> sh) & 7) << 3) | (((r2 >> sh) & 7) << 6)
                else:
                    kk = k + 1 if f == 4 else k - 1
                    ring = np.int64(0)
                    for t in range(3):
                        for w in range(3):
                            ring |= ((opq[i - 1 + t, j - 1 + w] >> kk) & 1) << (3 * t + w)
                word = (
                    xy
                    | (np.uint64(k - 1) << np.uint64(16))
                    | (np.uint64(b) << np.uint64(32))
                    | (np.uint64(lut_f[ring]) << np.uint64(56))
                )
                c = classes[b]
                if c == 1:
                    out[q0] = word
                    q0 += 1
                elif c == 2:
                    out[q1] = word
                    q1 += 1
                else:
                    out[q2] = word
                    q2 += 1
    return (
        out[0:q0].copy().view(np.uint8).reshape(q0, 8),
        out[base1:q1].copy().view(np.uint8).reshape(q1 - base1, 8),
        out[base2:q2].copy().view(np.uint8).reshape(q2 - base2, 8),
    )


@njit(cache=True)
def _greedy_one(quads, tangent_a, tangent_b, normal_axis, u_is_a):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Merge the unit faces of one pass into rectangles of equal (block, packed AO) key.

    Faces are bucketed by (face, layer) with a counting sort; per bucket, over the 32x32 grid of the
    tangent axes (a, b): take the lowest free cell, grow along b while the key matches, then along a
    while the whole strip matches. ``occ`` holds one 32-bit mask along b per row a, so the scan costs
    per face, not per cell, and the grid is one reused 4 KiB array.
    """
    size = 32
    nq = quads.shape[0]
    start = np.zeros(6 * size + 1, np.int64)
    for q in range(nq):
        f = quads[q, 3]
        start[f * size + quads[q, normal_axis[f]] + 1] += 1
    for bkt in range(6 * size):
        start[bkt + 1] += start[bkt]
    fill = start[:-1].copy()
    order = np.empty(nq, np.int64)
    for q in range(nq):
        f = quads[q, 3]
        bkt = f * size + quads[q, normal_axis[f]]
        order[fill[bkt]] = q
        fill[bkt] += 1
    g = np.empty((size, size), np.int32)  # read only where ``m`` is set
    m = np.zeros(size, np.int64)
    out = np.empty((nq, 8), np.uint8)
    n = 0
    for bkt in range(6 * size):
        if start[bkt] == start[bkt + 1]:
            continue
        f = bkt // size
        layer = bkt % size
        ta = tangent_a[f]
        tb = tangent_b[f]
        for r in range(start[bkt], start[bkt + 1]):
            q = order[r]
            a = quads[q, ta]
            b = quads[q, tb]
            g[a, b] = (np.int32(quads[q, 4]) << 8) | np.int32(quads[q, 7])
            m[a] |= np.int64(1) << b
        for a in range(size):
            while m[a] != 0:
                b = _ctz(m[a])
                key = g[a, b]
                wb = 1
                while b + wb < size and (m[a] >> (b + wb)) & 1 and g[a, b + wb] == key:
                    wb += 1
                strip = ((np.int64(1) << wb) - 1) << b
                ha = 1
                while a + ha < size and (m[a + ha] & strip) == strip:
                    ok = True
                    for t in range(wb):
                        if g[a + ha, b + t] != key:
                            ok = False
                            break
                    if not ok:
                        break
                    ha += 1
                for s in range(ha):
                    m[a + s] &= ~strip
                out[n, normal_axis[f]] = layer
                out[n, ta] = a
                out[n, tb] = b
                out[n, 3] = f
                out[n, 4] = key >> 8
                if u_is_a[f]:
                    out[n, 5] = ha
                    out[n, 6] = wb
                else:
                    out[n, 5] = wb
                    out[n, 6] = ha
                out[n, 7] = key & 255
                n += 1
    return out[:n].copy()


def _greedy_axes() -> tuple[npt.NDArray[np.int64], ...]:
    ta = np.zeros(6, np.int64)
    tb = np.zeros(6, np.int64)
    na = np.zeros(6, np.int64)
    ua = np.zeros(6, np.bool_)
    for f in range(6):
        ta[f], tb[f] = _tangents(f)
        na[f] = _axis(FACE_NORMALS[f])[0]
        ua[f] = _axis(FACE_U[f])[0] == ta[f]
    return ta, tb, na, ua  # type: ignore[return-value]


_GREEDY_AXES = _greedy_axes()


@dataclass(frozen=True, slots=True)
class SubMesh:
    """The quads of one render pass: ``quads`` is ``uint8[n, 8]`` with columns :data:`QUAD_FIELDS`."""

    quads: npt.NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.quads.shape[0])

    @property
    def position(self) -> npt.NDArray[np.uint8]:
        """``[n, 3]`` local x, y, z (0..31) of each quad's lowest cell."""
        return self.quads[:, 0:3]

    @property
    def face(self) -> npt.NDArray[np.uint8]:
        return self.quads[:, 3]

    @property
    def block(self) -> npt.NDArray[np.uint8]:
        return self.quads[:, 4]

    @property
    def size(self) -> npt.NDArray[np.uint8]:
        """``[n, 2]`` extent in cells along the face's U and V axes."""
        return self.quads[:, 5:7]

    @property
    def ao_packed(self) -> npt.NDArray[np.uint8]:
        return self.quads[:, 7]

    @property
    def ao(self) -> npt.NDArray[np.uint8]:
        """``[n, 4]`` AO level of each corner, in emitted order."""
        return unpack_ao(self.quads[:, 7])

    @property
    def flipped(self) -> npt.NDArray[np.bool_]:
        """True where the quad is split along corners 1-3 (the 0fps anisotropy fix)."""
        return np.asarray(_FLIP[self.quads[:, 7]])

    def corners(self) -> npt.NDArray[np.int32]:
        """``int32[n, 4, 3]`` local corner positions (0..32), in emitted order."""
        return corner_positions(self.quads)


@dataclass(frozen=True, slots=True)
class ChunkMesh:
    """The mesh of one chunk's 32^3 interior: three sub-meshes and the options that made them."""

    opaque: SubMesh
    cutout: SubMesh
    translucent: SubMesh
    ao: int
    mesher: str

    @property
    def passes(self) -> tuple[SubMesh, SubMesh, SubMesh]:
        """The sub-meshes in wire order: opaque, cutout, translucent."""
        return (self.opaque, self.cutout, self.translucent)

    @property
    def quad_count(self) -> int:
        return len(self.opaque) + len(self.cutout) + len(self.translucent)


_PROBES = (PADDED_SIZE**3 // 4, PADDED_SIZE**3 // 2, 3 * PADDED_SIZE**3 // 4)  # cheap early outs
_NO_QUADS = np.zeros((0, 8), np.uint8)
_NO_QUADS.setflags(write=False)
_EMPTY_SUB = SubMesh(_NO_QUADS)


def check_mesh_options(ao: object, mesher: object) -> None:
    """Raise :class:`OptionError` naming ``"ao"`` or ``"mesher"`` unless both are valid.

    For callers that want to refuse bad options before filling a chunk.
    """
    if isinstance(ao, bool) or ao not in AO_MODES:
        raise OptionError("ao", f"must be 4 (0fps) or 3 (3-level), got {ao!r}")
    if mesher not in MESHERS:
        raise OptionError("mesher", f"must be one of {', '.join(MESHERS)}, got {mesher!r}")


def _check_options(padded: object, ao: object, mesher: object) -> npt.NDArray[np.uint8]:
    check_mesh_options(ao, mesher)
    if not isinstance(padded, np.ndarray):
        raise OptionError("padded", f"must be a numpy array, got {type(padded).__name__}")
    if padded.dtype != np.uint8:
        raise OptionError("padded", f"dtype must be uint8, got {padded.dtype}")
    shape = (PADDED_SIZE,) * 3
    if padded.shape != shape:
        raise OptionError("padded", f"shape must be {shape}, got {padded.shape}")
    return np.ascontiguousarray(padded)


def mesh_chunk(padded: npt.NDArray[np.uint8], *, ao: int = 4, mesher: str = "culled") -> ChunkMesh:
    """Mesh the 32^3 interior of a padded chunk ``uint8[34, 34, 34]``.

    ``ao``: 4 (0fps, levels 0..3) or 3 (the seed's variant, levels 1..3). ``mesher``: ``"culled"`` (one
    quad per visible face) or ``"greedy"`` (AO-safe merging). Raises :class:`OptionError` naming
    ``"padded"``, ``"ao"`` or ``"mesher"``.
    """
    vox = _check_options(padded, ao, mesher)
    flat = vox.reshape(-1)
    b0 = flat[0]
    # Sky and solid rock: a uniform chunk of a non-cutout block shows no face. Checking the last voxel
    # first makes the test nearly free for every other chunk.
    if (
        b0 == flat[-1]
        and b0 == flat[_PROBES[0]]
        and b0 == flat[_PROBES[1]]
        and b0 == flat[_PROBES[2]]
        and _CLASSES[b0] != 2
        and bool((flat == b0).all())
    ):
        return ChunkMesh(_EMPTY_SUB, _EMPTY_SUB, _EMPTY_SUB, int(ao), str(mesher))
    lut = _AO_LUT[0 if ao == 4 else 1]
    subs = _culled_kernel(vox, _CLASSES, _LANES, _TGROUP, lut)
    if mesher == "greedy":
        subs = tuple(_greedy_one(s, *_GREEDY_AXES) for s in subs)
    return ChunkMesh(SubMesh(subs[0]), SubMesh(subs[1]), SubMesh(subs[2]), int(ao), str(mesher))
