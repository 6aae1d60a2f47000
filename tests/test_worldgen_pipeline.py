"""worldgen.pipeline: the one fill -> mesh -> encode path, its stage timings, and the modules' imports."""

from __future__ import annotations

import itertools

import grimp
import numpy as np
import pytest

from worldgen import World
from worldgen.errors import CoordinateError, OptionError
from worldgen.meshing import mesh_chunk
from worldgen.options import LAYOUTS, MESHERS, MeshOptions
from worldgen.pipeline import MESH_STAGES, VOXEL_STAGES, mesh_payload, voxels_payload
from worldgen.wire import decode_mesh, decode_voxels, encode_mesh, encode_voxels

COORD = (0, 0, 0)


class Recorder:
    def __init__(self) -> None:
        self.stages: list[tuple[str, float]] = []

    def __call__(self, stage: str, seconds: float) -> None:
        self.stages.append((stage, seconds))


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("mesher", MESHERS)
def test_mesh_payload_is_the_three_stages(world: World, layout: str, mesher: str) -> None:
    opts = MeshOptions(layout, 3, mesher)  # type: ignore[arg-type]
    rec = Recorder()
    data = mesh_payload(world, COORD, opts, timings=rec)
    want = encode_mesh(mesh_chunk(world.chunk_voxels(*COORD), ao=3, mesher=mesher), COORD, layout=layout)
    assert data == want == world.chunk_mesh(*COORD, layout=layout, ao=3, mesher=mesher)
    assert tuple(s for s, _ in rec.stages) == MESH_STAGES == ("fill", "mesh", "encode")
    assert all(isinstance(t, float) and t >= 0 for _, t in rec.stages)


@pytest.mark.parametrize("padding", [0, 1])
def test_voxels_payload_is_the_two_stages(world: World, padding: int) -> None:
    rec = Recorder()
    data = voxels_payload(world, COORD, padding, timings=rec)
    want = encode_voxels(world.chunk_voxels(*COORD, padding=padding), COORD, padding=padding)
    assert data == want == world.chunk_voxels_encoded(*COORD, padding=padding)
    assert tuple(s for s, _ in rec.stages) == VOXEL_STAGES == ("fill", "encode")


def test_any_voxel_source_will_do() -> None:
    """The pipeline needs only ``chunk_voxels``: a source of synthetic chunks works as a World does."""

    class OneBlock:
        def chunk_voxels(self, cx: int, cy: int, cz: int, padding: int = 1) -> np.ndarray:
            edge = 32 + 2 * padding
            v = np.zeros((edge,) * 3, np.uint8)
            v[edge // 2, edge // 2, edge // 2] = 1
            return v

    mesh = decode_mesh(mesh_payload(OneBlock(), (1, 2, 3), MeshOptions()))
    assert tuple(mesh.coord) == (1, 2, 3) and len(mesh.opaque) == 6
    vox = decode_voxels(voxels_payload(OneBlock(), (1, 2, 3), 0))
    assert vox.blocks.shape == (32, 32, 32) and int(vox.blocks.sum()) == 1


def test_a_failed_build_reports_no_timings(world: World) -> None:
    rec = Recorder()
    with pytest.raises(CoordinateError):
        mesh_payload(world, (0, 99, 0), MeshOptions(), timings=rec)
    with pytest.raises(OptionError) as e:
        voxels_payload(world, COORD, 2, timings=rec)
    assert e.value.field == "padding" and rec.stages == []


def test_no_import_circles_in_worldgen() -> None:
    """world imports pipeline and preview, never the reverse; no two modules import each other."""
    graph = grimp.build_graph("worldgen")
    for low in ("worldgen.pipeline", "worldgen.preview", "worldgen.options"):
        assert not graph.find_shortest_chains(importer=low, imported="worldgen.world"), low
    modules = sorted(m for m in graph.modules if m != "worldgen")
    for a, b in itertools.combinations(modules, 2):
        there = graph.find_shortest_chain(importer=a, imported=b)
        back = graph.find_shortest_chain(importer=b, imported=a)
        assert not (there and back), (there, back)
