"""Properties of the streaming order (server/streaming/ordering.py): pure, no server."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from server.streaming.ordering import (
    DIRECTION_WEIGHT,
    Region,
    normalise_direction,
    order_coords,
    plan,
    priority_key,
    replan,
)
from worldgen.coords import CHUNK_X_RANGE, CHUNK_Y_RANGE, ChunkCoord

xz = st.integers(CHUNK_X_RANGE[0], CHUNK_X_RANGE[1])
ys = st.integers(CHUNK_Y_RANGE[0], CHUNK_Y_RANGE[1])
centres = st.builds(ChunkCoord, xz, ys, xz)
near_centres = st.builds(ChunkCoord, st.integers(-50, 50), st.integers(-4, 4), st.integers(-50, 50))
radii = st.integers(0, 7)
unit = st.floats(-1, 1, allow_nan=False)
directions = st.one_of(
    st.none(),
    st.tuples(unit, unit, unit)
    .filter(lambda v: math.sqrt(sum(c * c for c in v)) > 1e-3)
    .map(normalise_direction),
)


def brute_force(region: Region) -> set[ChunkCoord]:
    cx, cy, cz = region.centre
    r = max(region.radius, region.vradius) + 1
    xr, yr = CHUNK_X_RANGE, CHUNK_Y_RANGE
    out = set()
    for x in range(cx - r, cx + r + 1):
        for y in range(cy - r, cy + r + 1):
            for z in range(cz - r, cz + r + 1):
                c = ChunkCoord(x, y, z)
                in_world = all(lo <= v <= hi for v, (lo, hi) in zip((x, y, z), (xr, yr, xr), strict=True))
                if in_world and region.contains(c):
                    out.add(c)
    return out


def offset(c: ChunkCoord, centre: ChunkCoord) -> tuple[int, int, int]:
    return (c.cx - centre.cx, c.cy - centre.cy, c.cz - centre.cz)


def chebyshev(o: tuple[int, int, int]) -> int:
    return max(abs(v) for v in o)


@settings(max_examples=150, deadline=None)
@given(centres, radii, radii, directions)
def test_every_chunk_in_range_exactly_once(centre, radius, vradius, direction):
    region = Region(centre, radius, vradius)
    order = plan(region, direction)
    assert len(order) == len(set(order))
    assert set(order) == brute_force(region)


@settings(max_examples=150, deadline=None)
@given(near_centres, radii, radii, directions)
def test_ring_first_then_biased_distance_nondecreasing(centre, radius, vradius, direction):
    order = plan(Region(centre, radius, vradius), direction)
    offsets = [offset(c, centre) for c in order]
    rings = [chebyshev(o) <= 1 for o in offsets]
    n_ring = sum(rings)
    assert all(rings[:n_ring]) and not any(rings[n_ring:])
    if order:
        assert order[0] == centre
    keys = [priority_key(o, direction) for o in offsets]
    assert keys == sorted(keys)
    dist = [math.sqrt(sum(v * v for v in o)) for o in offsets[n_ring:]]
    if direction is None:
        assert dist == sorted(dist)
    else:
        # The documented bound on the bias: later chunks are at most (1-w)/(1+w) closer.
        lo, hi = 1 - DIRECTION_WEIGHT, 1 + DIRECTION_WEIGHT
        running_max = 0.0
        for d in dist:
            assert d * hi >= running_max * lo - 1e-9
            running_max = max(running_max, d)


def test_known_small_order():
    order = plan(Region(ChunkCoord(0, 0, 0), 2, 0))
    assert order[0] == (0, 0, 0)
    # The 4 edge neighbours before the 4 corners, all before distance 2.
    edges = {(1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1)}
    assert {offset(c, ChunkCoord(0, 0, 0)) for c in order[1:5]} == edges
    assert all(chebyshev(offset(c, ChunkCoord(0, 0, 0))) == 1 for c in order[5:9])
    assert len(order) == 13  # disc of radius 2: 1 + 4 + 4 + 4


def test_view_direction_brings_chunks_ahead_forward():
    centre = ChunkCoord(0, 0, 0)
    order = plan(Region(centre, 6, 0), normalise_direction([1, 0, 0]))
    pos = {c: i for i, c in enumerate(order)}
    ahead, behind = ChunkCoord(5, 0, 0), ChunkCoord(-5, 0, 0)
    assert pos[ahead] < pos[behind]
    assert pos[ChunkCoord(6, 0, 0)] < pos[ChunkCoord(-4, 0, 0)]  # 6*0.75 = 4.5 < 4*1.25 = 5
    # The ring still comes first whatever the direction.
    assert all(chebyshev(offset(c, centre)) <= 1 for c in order[:9])


def test_order_is_deterministic_and_direction_rounded():
    r = Region(ChunkCoord(3, 1, -2), 5, 2)
    assert plan(r, normalise_direction([0.3, 0.1, 0.9])) == plan(r, normalise_direction([0.3, 0.1, 0.9]))
    assert normalise_direction([0.3, 0.1, 0.9]) == normalise_direction([0.30000001, 0.1, 0.9])


def test_world_edges_are_clipped():
    top = ChunkCoord(CHUNK_X_RANGE[1], CHUNK_Y_RANGE[1], 0)
    order = plan(Region(top, 1, 1))
    assert all(c.cy <= CHUNK_Y_RANGE[1] and c.cx <= CHUNK_X_RANGE[1] for c in order)
    assert len(order) == 3 * 2 + 2  # dy in {-1, 0}; (dx, dz) in the disc of radius 1 with dx <= 0: 4


@pytest.mark.parametrize(
    "bad",
    [[0, 0, 0], [1, 2], [1, 2, 3, 4], [float("nan"), 0, 1], [float("inf"), 0, 0], [1e-12, 0, 0]],
)
def test_bad_directions_are_rejected(bad):
    with pytest.raises(ValueError):
        normalise_direction(bad)


def test_region_rejects_negative_radius():
    with pytest.raises(ValueError):
        Region(ChunkCoord(0, 0, 0), -1, 0)


def test_order_coords_dedupes_and_sorts_by_centre():
    coords = [ChunkCoord(5, 0, 0), ChunkCoord(0, 0, 0), ChunkCoord(5, 0, 0), ChunkCoord(2, 0, 0)]
    assert order_coords(coords) == [ChunkCoord(5, 0, 0), ChunkCoord(0, 0, 0), ChunkCoord(2, 0, 0)]
    assert order_coords(coords, centre=ChunkCoord(0, 0, 0)) == [
        ChunkCoord(0, 0, 0),
        ChunkCoord(2, 0, 0),
        ChunkCoord(5, 0, 0),
    ]


moves = st.tuples(st.integers(-4, 4), st.integers(-2, 2), st.integers(-4, 4))


@settings(max_examples=150, deadline=None)
@given(near_centres, radii, radii, directions, moves, radii, st.integers(0, 60))
def test_replan_covers_new_region_exactly(centre, radius, vradius, direction, move, new_radius, n_sent):
    old = Region(centre, radius, vradius)
    old_order = plan(old, direction)
    sent = set(old_order[:n_sent])
    pending = old_order[n_sent:]
    new_centre = ChunkCoord(centre.cx + move[0], centre.cy + move[1], centre.cz + move[2])
    new = Region(new_centre, new_radius, vradius)
    rp = replan(new, direction, pending, sent)

    assert len(rp.order) == len(set(rp.order))
    kept_sent = sent - set(rp.forgotten)
    assert not (kept_sent & set(rp.order))
    assert set(rp.order) | kept_sent == brute_force(new)
    assert all(not new.contains(c) for c in rp.dropped)
    assert set(rp.dropped) == {c for c in pending if not new.contains(c)}
    assert set(rp.added) == set(rp.order) - set(pending)
    assert all(not new.contains(c) for c in rp.forgotten)
    # The new queue is in the new priority order.
    keys = [priority_key(offset(c, new_centre), direction) for c in rp.order]
    assert keys == sorted(keys)


def test_replan_after_a_step_east():
    centre = ChunkCoord(0, 0, 0)
    old = plan(Region(centre, 3, 0))
    sent = set(old[:9])  # the ring
    rp = replan(Region(ChunkCoord(1, 0, 0), 3, 0), None, old[9:], sent)
    assert ChunkCoord(-3, 0, 0) in rp.dropped
    assert ChunkCoord(4, 0, 0) in rp.added
    assert rp.forgotten == []  # the old ring is still within radius 3 of (1, 0, 0)
    assert rp.order[0] == ChunkCoord(2, 0, 0)  # the nearest not yet sent: the new ring's east side
