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
from numba import njit, types
from numba.extending import intrinsic

from .blocks import RENDER_CLASSES
from .coords import PADDED_SIZE
from .errors import OptionError
from .options import AO_LEVELS, DEFAULT_AO, DEFAULT_MESHER, MESHERS, AoLevels, Mesher, check_ao, check_mesher

__all__ = [
    "CORNER_K0",
    "CORNER_KU",
    "CORNER_KV",
    "CORNER_UV",
    "FACE_NORMALS",
    "FACE_U",
    "FACE_V",
    "FLIP_TABLE",
    "PASSES",
    "QUAD_FIELDS",
    "ChunkMesh",
    "Face",
    "SubMesh",
    "ao_level",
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


FLIP_TABLE: Final[npt.NDArray[np.bool_]] = flip_table()
"""``flip_table()``, computed once: the mesher's quads and the wire encoder's triangles share it."""
FLIP_TABLE.setflags(write=False)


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


CORNER_K0, CORNER_KU, CORNER_KV = _corner_tables()
"""``int32[face, corner, axis]``: corner ``c`` of a quad of face ``f`` at ``cell``, ``su x sv`` cells,
is at ``cell + CORNER_K0[f, c] + CORNER_KU[f, c] * su + CORNER_KV[f, c] * sv``. The mesher's corner
order and the wire encoder's vertices both come from these tables."""
for _table in (CORNER_K0, CORNER_KU, CORNER_KV):
    _table.setflags(write=False)


def corner_positions(quads: npt.NDArray[np.uint8]) -> npt.NDArray[np.int32]:
    """Local corner positions ``int32[n, 4, 3]`` of quads, corners in emitted order."""
    q = quads.astype(np.int32)
    f = q[:, 3]
    cell = q[:, None, 0:3]
    return np.asarray(cell + CORNER_K0[f] + CORNER_KU[f] * q[:, 5, None, None] + CORNER_KV[f] * q[:, 6, None, None])


def _tangents(f: int) -> tuple[int, int]:
    """The two tangent axes of face ``f`` in increasing axis order (the ring index frame)."""
    na = _axis(FACE_NORMALS[f])[0]
    a, b = (ax for ax in range(3) if ax != na)
    return a, b


def _ao_tables() -> npt.NDArray[np.uint8]:
    """``lut[mode, face, ring]`` -> packed AO byte, for ``ao = AO_LEVELS[mode]``.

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

            for m, mode in enumerate(AO_LEVELS):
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
_CLASSES = np.ascontiguousarray(RENDER_CLASSES)
# An int64 table, so the mask loop needs no widening per voxel.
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


# Bit counts as single LLVM intrinsics (one POPCNT / TZCNT instruction each), through numba's public
# extension API: numba exposes no such functions itself. The two names are typed Any because mypy
# reads an intrinsic's typing signature as its call signature.


@intrinsic
def _ctpop_intrinsic(typingctx, src):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """The number of set bits of an integer (LLVM ctpop)."""
    if not isinstance(src, types.Integer):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.ctpop(args[0])

    return src(src), codegen


@intrinsic
def _ctz_intrinsic(typingctx, src):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """The number of trailing zero bits of an integer (LLVM cttz; the bit width for 0)."""
    if not isinstance(src, types.Integer):
        return None

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        # The flag is LLVM's is_zero_poison: false, so 0 gives the bit width, never an undefined value.
        return builder.cttz(args[0], context.get_constant(types.boolean, False))

    return src(src), codegen


_ctpop: Any = _ctpop_intrinsic
_ctz: Any = _ctz_intrinsic


@njit(cache=True)
def _load8(words, o):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """The 8 bytes at byte offset ``o`` (unsigned) of ``words`` as one little-endian u64 (two aligned
    loads)."""
    w = o >> np.uint64(3)  # unsigned: no negative-index wraparound per load
    sh = (o & np.uint64(7)) << np.uint64(3)
    # ``<< 1 << (63 - sh)``: a shift by 64 when ``sh`` is 0 would be undefined.
    return (words[w] >> sh) | ((words[w + 1] << np.uint64(1)) << (np.uint64(63) - sh))


@njit(cache=True)
def _lanes8(lanes, v):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """Class masks of 8 voxels (the bytes of ``v``): opaque at bits 0..7, non-air 21..28, translucent 42..49.

    ``lanes[b]`` holds block ``b``'s three class bits at 0, 21 and 42. A word of one block (air above
    the ground, rock below it: most words) costs one table load instead of eight.
    """
    b0 = v & np.uint64(0xFF)
    if v == b0 * np.uint64(0x0101010101010101):
        return lanes[b0] * np.int64(0xFF)
    x = lanes[b0]
    for k in range(1, 8):
        x |= lanes[(v >> np.uint64(8 * k)) & np.uint64(0xFF)] << k
    return x


@njit(cache=True)
def _shift(v, d):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """``v >> d`` for d >= 0, else ``v << -d``."""
    return v >> d if d >= 0 else v << -d


@njit(cache=True)
def _culled_kernel(vox, classes, lanes, tgroup, lut):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """Culled faces of a padded chunk -> quads ``uint8[n, 8]`` per pass (opaque, cutout, translucent).

    Bitmask algorithm: per padded (x, y) row, a 34-bit mask along z of opaque, non-air and translucent
    voxels, read 8 voxels (one u64 word) at a time. Visible faces of a row are ``solid & ~opaque(
    neighbour row)``, minus translucent faces whose neighbour is the same block (one mask per
    translucent block). A first pass over the rows keeps those that show a face, with their 6 face
    masks, their 3x3 neighbourhood of opaque rows and the exact quad count of each pass; the face loop
    then reads the AO ring of a face from that neighbourhood: three 3-bit slices (x and y faces) or
    eight single bits (z faces). ``vox`` must be C-contiguous. ``classes`` is unused (a face's pass
    follows from the masks); it stays in the signature for callers.
    """
    n = vox.shape[0]
    words = vox.reshape(-1).view(np.uint64)  # 34^3 = 8 * 4913 bytes
    m16 = np.int64(0xFFFF)
    m18 = np.int64(0x3FFFF)
    m34 = np.int64(0x3FFFFFFFF)
    opq = np.empty((n, n), np.int64)
    solid = np.empty((n, n), np.int64)
    trans = np.empty((n, n), np.int64)
    any_trans = False
    for i in range(n):
        for j in range(n):
            # A row is read as 8-voxel words, then as two lane sets: voxels 0..15 in ``a``, 16..33 in
            # ``z`` (see ``_lanes8`` for the three 21-bit lanes), unless it is all one block.
            o = np.uint64((i * n + j) * n)
            v0 = _load8(words, o)
            v1 = _load8(words, o + np.uint64(8))
            v2 = _load8(words, o + np.uint64(16))
            v3 = _load8(words, o + np.uint64(24))
            e0 = vox[i, j, 32]
            e1 = vox[i, j, 33]
            if v0 == v1 and v0 == v2 and v0 == v3 and v0 == np.uint64(e0) * np.uint64(0x0101010101010101) and e1 == e0:
                # A row of one block (most rows of air above the ground and of rock below it).
                lane = lanes[e0]
                opq[i, j] = (lane & 1) * m34
                solid[i, j] = ((lane >> 21) & 1) * m34
                t = ((lane >> 42) & 1) * m34
            else:
                a = _lanes8(lanes, v0) | (_lanes8(lanes, v1) << 8)
                z = _lanes8(lanes, v2) | (_lanes8(lanes, v3) << 8) | (lanes[e0] << 16) | (lanes[e1] << 17)
                opq[i, j] = (a & m16) | ((z & m18) << 16)
                solid[i, j] = ((a >> 21) & m16) | (((z >> 21) & m18) << 16)
                t = ((a >> 42) & m16) | (((z >> 42) & m18) << 16)
            trans[i, j] = t
            any_trans |= t != 0
    # One mask per translucent block, only for chunks that hold any (most chunks have none).
    ngroups = 1
    if any_trans:
        for b in range(256):
            ngroups = max(ngroups, tgroup[b])
    group = np.zeros((ngroups, n, n) if any_trans else (1, 1, 1), np.int64)
    if any_trans:
        for i in range(n):
            for j in range(n):
                if trans[i, j] != 0:
                    for k in range(n):
                        g = tgroup[vox[i, j, k]]
                        if g != 0:
                            group[g - 1, i, j] |= np.int64(1) << k
    interior = np.int64(0x1FFFFFFFE)
    # Rows that show a face, with their 6 visible-face masks; the exact quad count of each pass, so the
    # outputs are allocated once at their final size.
    nmax = (n - 2) * (n - 2)
    # Per shown row: its flat index ``n * i + j`` (unsigned, so the face loop's lookups of neighbouring
    # rows need no negative-index wraparound), its xy quad fields and its 6 face masks.
    rij = np.empty(nmax, np.uint64)
    rxy = np.empty(nmax, np.uint64)
    cands = np.empty((nmax, 6), np.int64)
    nrows = 0
    count0 = 0
    count1 = 0
    count2 = 0
    for i in range(1, n - 1):
        # The 4 neighbouring opaque rows: ``w01``, ``w21`` at x = i -+ 1, ``w10``, ``w12`` at y = j -+ 1.
        w10, w11 = opq[i, 0], opq[i, 1]
        for j in range(1, n - 1):
            w01, w21, w12 = opq[i - 1, j], opq[i + 1, j], opq[i, j + 1]
            o = w11
            s = solid[i, j]
            enclosed = w21 & w01 & w12 & w10 & (o >> 1) & (o << 1)
            if s & ~enclosed & interior != 0:
                t = trans[i, j]
                for f in range(6):
                    if f == 0:
                        nbr = w21
                    elif f == 1:
                        nbr = w01
                    elif f == 2:
                        nbr = w12
                    elif f == 3:
                        nbr = w10
                    elif f == 4:
                        nbr = o >> 1
                    else:
                        nbr = o << 1
                    cand = s & ~nbr & interior
                    if any_trans and (cand & t) != 0:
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
                    cands[nrows, f] = cand
                if s == o:  # an all-opaque row: every face is in the opaque pass
                    # Interior masks use bits 1..32, so two of them fit one 64-bit popcount.
                    for f in range(0, 6, 2):
                        count0 += _ctpop((cands[nrows, f] >> 1) | (cands[nrows, f + 1] << 31))
                else:
                    cu = s & ~o & ~t
                    for f in range(6):
                        count0 += _ctpop(cands[nrows, f] & o)
                        count1 += _ctpop(cands[nrows, f] & cu)
                        count2 += _ctpop(cands[nrows, f] & t)
                rij[nrows] = np.uint64(i * n + j)
                rxy[nrows] = np.uint64(i - 1) | (np.uint64(j - 1) << np.uint64(8))
                nrows += 1
            w10, w11 = w11, w12
    # One buffer of packed quads (one little-endian u64 = the 8 quad bytes), three exact regions.
    out = np.empty(count0 + count1 + count2, np.uint64)
    pos = np.zeros(3, np.uint64)
    pos[1] = count0
    pos[2] = count0 + count1
    masks = np.empty(3, np.int64)
    voxf = vox.reshape(-1)
    opqf = opq.reshape(-1)
    solidf = solid.reshape(-1)
    transf = trans.reshape(-1)
    un = np.uint64(n)
    one = np.uint64(1)
    for f in range(6):
        fword = (np.uint64(f) << np.uint64(24)) | np.uint64(0x0001010000000000)
        # The flat offsets of the three ring rows of x and y faces (3-bit slices at k - 1) from the
        # row's index, as unsigned (wrapping) numbers: (i + 1, j - 1 .. j + 1) for POS_X, and so on.
        if f == 0:
            d0, d1, d2 = un - one, un, un + one
        elif f == 1:
            d0, d1, d2 = -un - one, -un, -un + one
        elif f == 2:
            d0, d1, d2 = -un + one, one, un + one
        else:
            d0, d1, d2 = -un - one, -one, un - one
        for r in range(nrows):
            cand = cands[r, f]
            if cand == 0:
                continue
            ij = rij[r]
            xy = rxy[r] | fword
            base = ij * un
            if f < 4:
                r0 = opqf[ij + d0]
                r1 = opqf[ij + d1]
                r2 = opqf[ij + d2]
            else:
                # z faces: the ring's 8 outer rows (the centre is unused), pre-shifted so that bit k
                # is the voxel at k +- 1.
                sz = 1 if f == 4 else -1
                a0 = _shift(opqf[ij - un - one], sz)
                a1 = _shift(opqf[ij - un], sz)
                a2 = _shift(opqf[ij - un + one], sz)
                b0 = _shift(opqf[ij - one], sz)
                b2 = _shift(opqf[ij + one], sz)
                c0 = _shift(opqf[ij + un - one], sz)
                c1 = _shift(opqf[ij + un], sz)
                c2 = _shift(opqf[ij + un + one], sz)
            o = opqf[ij]
            s = solidf[ij]
            if s == o:
                masks[0] = cand
                npass = 1
            else:
                t = transf[ij]
                masks[0] = cand & o
                masks[1] = cand & s & ~o & ~t
                masks[2] = cand & t
                npass = 3
            for p in range(npass):
                m = masks[p]
                q = pos[p]
                while m != 0:
                    k = _ctz(m)
                    m &= m - 1
                    if f < 4:
                        sh = k - 1
                        ring = ((r0 >> sh) & 7) | (((r1 >> sh) & 7) << 3) | (((r2 >> sh) & 7) << 6)
                    else:
                        ring = (
                            ((a0 >> k) & 1)
                            | (((a1 >> k) & 1) << 1)
                            | (((a2 >> k) & 1) << 2)
                            | (((b0 >> k) & 1) << 3)
                            | (((b2 >> k) & 1) << 5)
                            | (((c0 >> k) & 1) << 6)
                            | (((c1 >> k) & 1) << 7)
                            | (((c2 >> k) & 1) << 8)
                        )
                    uk = np.uint64(k)
                    out[q] = (
                        xy
                        | ((uk - np.uint64(1)) << np.uint64(16))
                        | (np.uint64(voxf[base + uk]) << np.uint64(32))
                        | (np.uint64(lut[f, ring]) << np.uint64(56))
                    )
                    q += np.uint64(1)
                pos[p] = q
    quads = out.view(np.uint8).reshape(out.size, 8)
    return quads[0:count0], quads[count0 : count0 + count1], quads[count0 + count1 :]


@njit(cache=True)
def _culled(vox, mode):  # type: ignore[no-untyped-def]  # pragma: no cover - numba
    """``_culled_kernel`` with its tables as module constants (``ao = AO_LEVELS[mode]``).

    The tables are not arguments because every array argument adds type checks to each call from
    Python. A chunk of one non-cutout block (sky, solid rock) shows no face: tested here, as 8-voxel
    words, where it is cheaper than on the numpy side (the first mismatch usually comes early).
    """
    words = vox.reshape(-1).view(np.uint64)
    b0 = vox[0, 0, 0]
    if _CLASSES[b0] != 2:
        w = np.uint64(b0) * np.uint64(0x0101010101010101)
        uniform = True
        for k in range(words.shape[0]):
            if words[k] != w:
                uniform = False
                break
        if uniform:
            none = np.empty(0, np.uint64).view(np.uint8).reshape(0, 8)
            return none[0:0], none[0:0], none[0:0]
    return _culled_kernel(vox, _CLASSES, _LANES, _TGROUP, _AO_LUT[mode])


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
        return np.asarray(FLIP_TABLE[self.quads[:, 7]])

    def corners(self) -> npt.NDArray[np.int32]:
        """``int32[n, 4, 3]`` local corner positions (0..32), in emitted order."""
        return corner_positions(self.quads)


@dataclass(frozen=True, slots=True)
class ChunkMesh:
    """The mesh of one chunk's 32^3 interior: three sub-meshes and the options that made them."""

    opaque: SubMesh
    cutout: SubMesh
    translucent: SubMesh
    ao: AoLevels
    mesher: Mesher

    @property
    def passes(self) -> tuple[SubMesh, SubMesh, SubMesh]:
        """The sub-meshes in wire order: opaque, cutout, translucent."""
        return (self.opaque, self.cutout, self.translucent)

    @property
    def quad_count(self) -> int:
        return len(self.opaque) + len(self.cutout) + len(self.translucent)


_SHAPE: Final = (PADDED_SIZE,) * 3
_U8: Final = np.dtype(np.uint8)
_AO_MODE: Final = {level: mode for mode, level in enumerate(AO_LEVELS)}  # the index into _AO_LUT
# One shared empty pass (read-only, so sharing is safe): most chunks have no cutout or translucent
# faces, and their meshes then build one SubMesh instead of three.
_EMPTY_QUADS = np.zeros((0, 8), np.uint8)
_EMPTY_QUADS.setflags(write=False)
_EMPTY: Final = SubMesh(_EMPTY_QUADS)


def _checked(padded: object, ao: object, mesher: object) -> tuple[npt.NDArray[np.uint8], AoLevels, Mesher]:
    """The arguments of :func:`mesh_chunk` checked, as a C-contiguous array, a plain int and a str."""
    level = check_ao(ao)
    name = check_mesher(mesher)
    if not isinstance(padded, np.ndarray):
        raise OptionError("padded", f"must be a numpy array, got {type(padded).__name__}")
    if padded.dtype != np.uint8:
        raise OptionError("padded", f"dtype must be uint8, got {padded.dtype}")
    if padded.shape != _SHAPE:
        raise OptionError("padded", f"shape must be {_SHAPE}, got {padded.shape}")
    return np.ascontiguousarray(padded), level, name


def mesh_chunk(padded: npt.NDArray[np.uint8], *, ao: int = DEFAULT_AO, mesher: str = DEFAULT_MESHER) -> ChunkMesh:
    """Mesh the 32^3 interior of a padded chunk ``uint8[34, 34, 34]``.

    ``ao`` and ``mesher`` as in :mod:`worldgen.options`: ``ao`` 4 (0fps, levels 0..3) or 3 (the seed's
    variant, levels 1..3); ``mesher`` ``"culled"`` (one quad per visible face) or ``"greedy"`` (AO-safe
    merging). Raises :class:`OptionError` naming ``"padded"``, ``"ao"`` or ``"mesher"``.
    """
    # The common call (a C-contiguous uint8 array from the filler, an int ao, a str mesher) is checked
    # in one expression, since every chunk the service builds comes this way; anything else takes
    # the full checks, which raise or normalise.
    if (
        type(padded) is np.ndarray
        and padded.dtype is _U8
        and padded.shape == _SHAPE
        and type(ao) is int
        and ao in AO_LEVELS
        and type(mesher) is str
        and mesher in MESHERS
        and padded.flags.c_contiguous
    ):
        vox, level, name = padded, ao, mesher
    else:
        vox, level, name = _checked(padded, ao, mesher)
    subs = _culled(vox, _AO_MODE[level])
    if name == "greedy":
        subs = tuple(_greedy_one(s, *_GREEDY_AXES) for s in subs)
    o, c, t = subs
    return ChunkMesh(
        SubMesh(o) if len(o) else _EMPTY,
        SubMesh(c) if len(c) else _EMPTY,
        SubMesh(t) if len(t) else _EMPTY,
        level,
        name,
    )
