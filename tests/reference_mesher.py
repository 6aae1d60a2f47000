"""A slow, obvious pure-Python mesher: the specification the numba kernel is tested against.

It works on any padded region (shape ``(sx + 2, sy + 2, sz + 2)``), so the seam tests can mesh two
chunks together. It shares no code or tables with ``worldgen.meshing`` except the block registry.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from worldgen.blocks import RENDER_CLASSES

Pos = tuple[int, int, int]
Tri = tuple[Pos, Pos, Pos]

# Per face: outward normal and the 4 corners of the unit cube face in emitted order, counter-clockwise
# seen from outside (written out by hand from the figure in worldgen/meshing.py).
FACES: dict[int, tuple[Pos, tuple[Pos, Pos, Pos, Pos]]] = {
    0: ((1, 0, 0), ((1, 0, 1), (1, 0, 0), (1, 1, 0), (1, 1, 1))),  # POS_X
    1: ((-1, 0, 0), ((0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0))),  # NEG_X
    2: ((0, 1, 0), ((0, 1, 1), (1, 1, 1), (1, 1, 0), (0, 1, 0))),  # POS_Y
    3: ((0, -1, 0), ((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1))),  # NEG_Y
    4: ((0, 0, 1), ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))),  # POS_Z
    5: ((0, 0, -1), ((1, 0, 0), (0, 0, 0), (0, 1, 0), (1, 1, 0))),  # NEG_Z
}
PASS_OF_CLASS = {1: "opaque", 2: "cutout", 3: "translucent"}


class RefFace(NamedTuple):
    pass_name: str
    cell: Pos  # local cell (0-based in the region's interior)
    face: int
    block: int
    ao: tuple[int, int, int, int]
    corners: tuple[Pos, Pos, Pos, Pos]  # local lattice positions, emitted order
    triangles: tuple[Tri, Tri]


def ao_4(side1: int, side2: int, corner: int) -> int:
    if side1 and side2:
        return 0
    return 3 - (side1 + side2 + corner)


def ao_3(side1: int, side2: int, corner: int) -> int:
    if side1 or side2:
        return 1
    if corner:
        return 2
    return 3


def canonical_triangle(t: Tri) -> Tri:
    """Rotate so the smallest vertex comes first; rotation keeps the winding."""
    i = t.index(min(t))
    return (t[i], t[(i + 1) % 3], t[(i + 2) % 3])


def mesh_reference(padded: npt.NDArray[np.uint8], ao_mode: int = 4) -> list[RefFace]:
    vox = padded.tolist()
    sx, sy, sz = (n - 2 for n in padded.shape)
    cls = RENDER_CLASSES.tolist()
    ao_fn = ao_4 if ao_mode == 4 else ao_3

    def opaque(p: Pos) -> int:
        return 1 if cls[vox[p[0]][p[1]][p[2]]] == 1 else 0

    faces: list[RefFace] = []
    for x in range(1, sx + 1):
        for y in range(1, sy + 1):
            for z in range(1, sz + 1):
                b = vox[x][y][z]
                c = cls[b]
                if c == 0:
                    continue
                for f, (n, corner_offsets) in FACES.items():
                    out = (x + n[0], y + n[1], z + n[2])
                    nb = vox[out[0]][out[1]][out[2]]
                    if cls[nb] == 1:
                        continue  # hidden by an opaque neighbour
                    if c == 3 and nb == b:
                        continue  # inside a body of the same translucent block
                    normal_axis = next(a for a in range(3) if n[a] != 0)
                    tangents = [a for a in range(3) if a != normal_axis]
                    levels = []
                    corners = []
                    for off in corner_offsets:
                        lattice = (x + off[0], y + off[1], z + off[2])
                        # The 4 outward-layer cells touching this lattice point.
                        side_flags = []
                        diag = 0
                        for d0 in (0, 1):
                            for d1 in (0, 1):
                                cell = list(out)
                                cell[tangents[0]] = lattice[tangents[0]] - d0
                                cell[tangents[1]] = lattice[tangents[1]] - d1
                                differs = sum(cell[a] != out[a] for a in tangents)
                                if differs == 1:
                                    side_flags.append(opaque((cell[0], cell[1], cell[2])))
                                elif differs == 2:
                                    diag = opaque((cell[0], cell[1], cell[2]))
                        levels.append(ao_fn(side_flags[0], side_flags[1], diag))
                        corners.append((lattice[0] - 1, lattice[1] - 1, lattice[2] - 1))
                    a0, a1, a2, a3 = levels
                    c0, c1, c2, c3 = corners
                    if a0 + a2 > a1 + a3:
                        tris: tuple[Tri, Tri] = ((c0, c1, c2), (c0, c2, c3))
                    else:
                        tris = ((c0, c1, c3), (c1, c2, c3))
                    faces.append(
                        RefFace(
                            PASS_OF_CLASS[c],
                            (x - 1, y - 1, z - 1),
                            f,
                            b,
                            (a0, a1, a2, a3),
                            (c0, c1, c2, c3),
                            tris,
                        )
                    )
    return faces


def face_key(f: RefFace) -> tuple[object, ...]:
    """What must match between meshers: pass, cell, face, block, AO and the triangles sent."""
    tris = tuple(sorted(canonical_triangle(t) for t in f.triangles))
    return (f.pass_name, f.cell, f.face, f.block, f.ao, f.corners, tris)
