"""Which chunks a streaming client gets, and in which order (pure logic, no I/O).

The region
----------
A *view region* is a vertical **cylinder** of chunks around a centre chunk ``(cx, cy, cz)``:

* horizontal: ``dx² + dz² <= radius²`` (a disc, as players see a circle of terrain around them);
* vertical: ``|dy| <= vradius``, where ``vradius`` may be smaller than ``radius``: the world is 64
  chunks tall but wide, and the interesting chunks are a thin shell around the surface.

Offsets are ``(dx, dy, dz) = chunk - centre``. Chunks outside the supported world range
(:mod:`worldgen.coords`) are left out silently: a player at the edge of the world just sees less.

The order (nearest first)
-------------------------
Every chunk gets the priority key, smallest first::

    (ring, biased_distance, d2, dy, dx, dz)

* ``ring`` is 0 for the *ring*: the centre chunk and its neighbours (Chebyshev distance <= 1, up
  to 27 chunks), 1 for the rest. The ring always comes first: players notice a missing chunk under
  their feet more than anything else, whatever way they look.
* ``d2 = dx² + dy² + dz²`` and ``d = sqrt(d2)`` is the Euclidean distance in chunks.
* ``biased_distance = d * (1 - DIRECTION_WEIGHT * cos θ)`` where θ is the angle between the offset
  and the (normalised) view direction, or just ``d`` without a view direction. With the weight
  0.25 a chunk straight ahead at distance 10 ranks with a chunk straight behind at distance 6.
  So within the non-ring part the true distances obey ``d_later >= d_earlier * 0.75 / 1.25``.
* ``d2, dy, dx, dz`` break ties deterministically (the key is unique per offset).

The view direction is normalised and rounded to 3 decimals per axis first, so the order is a pure
function of the rounded direction (and small jitter in a client's camera does not reorder).

Re-planning
-----------
When a client moves (or changes radius), :func:`replan` compares the new region with what is
pending and what was sent: pending chunks outside the new region are dropped, new chunks are added,
and the pending queue is rebuilt in the new priority order. Chunks that were sent but have left the
region are *forgotten*, so they are sent again if they come back into range (the client is
expected to unload chunks outside its region, as game clients do).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from worldgen.coords import CHUNK_X_RANGE, CHUNK_Y_RANGE, CHUNK_Z_RANGE, ChunkCoord

__all__ = [
    "DIRECTION_WEIGHT",
    "RING_RADIUS",
    "Direction",
    "Region",
    "Replan",
    "normalise_direction",
    "order_coords",
    "ordered_offsets",
    "plan",
    "priority_key",
    "replan",
]

DIRECTION_WEIGHT = 0.25
"""How strongly the view direction bends the order; 0 ignores it, must stay below 1."""
RING_RADIUS = 1
"""Chebyshev radius of the ring sent before everything else."""

Direction = tuple[float, float, float]
Offset = tuple[int, int, int]
PriorityKey = tuple[int, float, int, int, int, int]


@dataclass(frozen=True)
class Region:
    """A vertical cylinder of chunks: ``dx² + dz² <= radius²`` and ``|dy| <= vradius``."""

    centre: ChunkCoord
    radius: int
    vradius: int

    def __post_init__(self) -> None:
        if self.radius < 0 or self.vradius < 0:
            raise ValueError("radius and vradius must be >= 0")

    def contains(self, coord: ChunkCoord) -> bool:
        dx = coord[0] - self.centre[0]
        dy = coord[1] - self.centre[1]
        dz = coord[2] - self.centre[2]
        return dx * dx + dz * dz <= self.radius * self.radius and abs(dy) <= self.vradius


def normalise_direction(direction: Sequence[float] | None) -> Direction | None:
    """Return the unit view direction rounded to 3 decimals, or ``None`` for no direction.

    Raises ``ValueError`` for anything but three finite numbers that are not all (nearly) zero.
    """
    if direction is None:
        return None
    if len(direction) != 3:
        raise ValueError(f"must have 3 components, got {len(direction)}")
    values = [float(v) for v in direction]
    if not all(math.isfinite(v) for v in values):
        raise ValueError("components must be finite numbers")
    scale = max(abs(v) for v in values)
    if scale < 1e-9:
        raise ValueError("must not be the zero vector")
    values = [v / scale for v in values]  # so that squaring neither overflows nor underflows
    norm = math.sqrt(sum(v * v for v in values))
    x, y, z = (round(v / norm, 3) + 0.0 for v in values)  # + 0.0 turns -0.0 into 0.0
    return (x, y, z)


def priority_key(offset: Offset, direction: Direction | None) -> PriorityKey:
    """The sort key of an offset from the centre (smallest first); see the module docstring."""
    dx, dy, dz = offset
    ring = 0 if max(abs(dx), abs(dy), abs(dz)) <= RING_RADIUS else 1
    d2 = dx * dx + dy * dy + dz * dz
    dist = math.sqrt(d2)
    if direction is not None and d2 > 0:
        dot = dx * direction[0] + dy * direction[1] + dz * direction[2]
        # The rounded direction is not exactly unit length: clamp cos to keep the bias documented.
        cos = max(-1.0, min(1.0, dot / dist))
        dist *= 1.0 - DIRECTION_WEIGHT * cos
    return (ring, dist, d2, dy, dx, dz)


@lru_cache(maxsize=64)
def ordered_offsets(radius: int, vradius: int, direction: Direction | None) -> tuple[Offset, ...]:
    """All offsets of the cylinder, in priority order (cached: clients reuse a few shapes).

    Vectorised with numpy (a radius-16 region has ~7,000 offsets and a moving client changes its
    direction all the time); elementwise IEEE arithmetic in the same order as :func:`priority_key`,
    so the order equals sorting by that key.
    """
    h = np.arange(-radius, radius + 1, dtype=np.int64)
    v = np.arange(-vradius, vradius + 1, dtype=np.int64)
    dx, dy, dz = (a.ravel() for a in np.meshgrid(h, v, h, indexing="ij"))
    keep = dx * dx + dz * dz <= radius * radius
    dx, dy, dz = dx[keep], dy[keep], dz[keep]
    ring = (np.maximum(np.maximum(np.abs(dx), np.abs(dy)), np.abs(dz)) > RING_RADIUS).astype(np.int64)
    d2 = dx * dx + dy * dy + dz * dz
    dist = np.sqrt(d2.astype(np.float64))
    if direction is not None:
        dot = dx * direction[0] + dy * direction[1] + dz * direction[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            cos = np.clip(dot / dist, -1.0, 1.0)
        dist = np.where(d2 > 0, dist * (1.0 - DIRECTION_WEIGHT * cos), dist)
    idx = np.lexsort((dz, dx, dy, d2, dist, ring))  # last key is the primary one
    return tuple(zip(dx[idx].tolist(), dy[idx].tolist(), dz[idx].tolist(), strict=True))


def _in_world(cx: int, cy: int, cz: int) -> bool:
    return (
        CHUNK_X_RANGE[0] <= cx <= CHUNK_X_RANGE[1]
        and CHUNK_Y_RANGE[0] <= cy <= CHUNK_Y_RANGE[1]
        and CHUNK_Z_RANGE[0] <= cz <= CHUNK_Z_RANGE[1]
    )


def plan(region: Region, direction: Direction | None = None) -> list[ChunkCoord]:
    """Every chunk of ``region`` inside the world, exactly once, nearest first."""
    cx, cy, cz = region.centre
    out = []
    for dx, dy, dz in ordered_offsets(region.radius, region.vradius, direction):
        x, y, z = cx + dx, cy + dy, cz + dz
        if _in_world(x, y, z):
            out.append(ChunkCoord(x, y, z))
    return out


def order_coords(
    coords: Iterable[ChunkCoord],
    centre: ChunkCoord | None = None,
    direction: Direction | None = None,
) -> list[ChunkCoord]:
    """Deduplicate an explicit list (first occurrence wins), then sort it by priority from
    ``centre`` if one is given; without a centre the caller's order is the priority order."""
    unique = list(dict.fromkeys(ChunkCoord(*c) for c in coords))
    if centre is None:
        return unique
    cx, cy, cz = centre
    unique.sort(key=lambda c: priority_key((c[0] - cx, c[1] - cy, c[2] - cz), direction))
    return unique


@dataclass(frozen=True)
class Replan:
    """The outcome of a move: see :func:`replan`."""

    order: list[ChunkCoord]
    """The new pending queue: every chunk of the new region not yet sent, nearest first."""
    dropped: list[ChunkCoord]
    """Previously pending chunks outside the new region (cancel their builds), in old order."""
    added: list[ChunkCoord]
    """Chunks of ``order`` that were not pending before, in priority order."""
    forgotten: list[ChunkCoord]
    """Sent chunks outside the new region: remove them from the sent set (re-sent if they return)."""


def replan(
    region: Region,
    direction: Direction | None,
    pending: Sequence[ChunkCoord],
    sent: Collection[ChunkCoord],
) -> Replan:
    """Re-plan a stream after the client moved to ``region``.

    ``pending`` is everything not yet delivered (queued, building or built but unsent); ``sent``
    is what the client already has. The result never lists a chunk twice, and
    ``set(order) | (set(sent) - set(forgotten))`` is exactly the new region (inside the world).
    """
    order = [c for c in plan(region, direction) if c not in sent]
    pending_set = set(pending)
    return Replan(
        order=order,
        dropped=[c for c in dict.fromkeys(pending) if not region.contains(c)],
        added=[c for c in order if c not in pending_set],
        forgotten=sorted(c for c in sent if not region.contains(c)),
    )
