"""Biomes cover climate space; heights are continuous across biome borders."""

from __future__ import annotations

import itertools

import numpy as np

from worldgen import BIOMES, World
from worldgen.biomes import AXIS_WEIGHTS, BIOME_POINTS, nearest_biome
from worldgen.shape import surface_height

# The documented bound (docs/worldgen.md): adjacent columns differ by at most this many voxels of
# height anywhere, biome borders included; it is the slope of the steepest mountains.
MAX_STEP = 8
# Across a biome border the step is no larger than the steepest step inside a biome of the same
# region: borders add no cliffs of their own.


def test_every_point_of_climate_space_has_a_biome() -> None:
    axis = np.linspace(-1.0, 1.0, 7)
    seen = set()
    for p in itertools.product(axis, repeat=5):
        b = nearest_biome(BIOME_POINTS, AXIS_WEIGHTS, np.array(p))
        assert 0 <= b < len(BIOMES)
        seen.add(b)
    assert len(seen) >= 12, f"only {len(seen)} biomes reachable on a coarse grid"


def test_each_biome_owns_its_own_point() -> None:
    for b in BIOMES:
        assert nearest_biome(BIOME_POINTS, AXIS_WEIGHTS, np.array(b.point)) == b.id, b.name


def test_a_world_region_shows_most_biomes(world: World) -> None:
    cols = world.columns(-2048, -2048, 4096)
    present = {BIOMES[i].name for i in np.unique(cols["biome"])}
    assert len(present) >= 14, present


def test_height_ignores_the_biome() -> None:
    # surface_height takes only continuous fields: the same climate gives the same height.
    assert surface_height(0.2, -0.5, 0.3) == surface_height(0.2, -0.5, 0.3)
    # and it is continuous: tiny steps in any input give tiny changes.
    rng = np.random.default_rng(3)
    for c, e, pv in rng.uniform(-1, 1, size=(2000, 3)):
        h = surface_height(c, e, pv)
        for dc, de, dp in ((1e-6, 0, 0), (0, 1e-6, 0), (0, 0, 1e-6)):
            assert abs(surface_height(c + dc, e + de, pv + dp) - h) < 1e-2


def test_no_cliffs_at_biome_borders(world: World) -> None:
    cols = world.columns(-1024, -1024, 2048)
    h = cols["surface_height"].astype(np.int64)
    b = cols["biome"]
    worst_border = 0
    worst_inside = 0
    borders = 0
    for axis in (0, 1):
        dh = np.abs(np.diff(h, axis=axis))
        border = np.diff(b.astype(np.int64), axis=axis) != 0
        borders += int(border.sum())
        worst_border = max(worst_border, int(dh[border].max()))
        worst_inside = max(worst_inside, int(dh[~border].max()))
    assert borders > 1000
    assert worst_border <= MAX_STEP, f"a {worst_border}-voxel cliff at a biome border"
    assert worst_border <= worst_inside, (worst_border, worst_inside)
