"""mesh_chunk's public surface: option validation names the field, and the public names are pinned."""

from __future__ import annotations

import numpy as np
import pytest

import worldgen.meshing as meshing
import worldgen.wire as wire
from worldgen.errors import OptionError
from worldgen.meshing import mesh_chunk
from worldgen.options import check_ao, check_mesher

GOOD = np.zeros((34, 34, 34), np.uint8)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"ao": 2}, "ao"),
        ({"ao": True}, "ao"),
        ({"ao": "4"}, "ao"),
        ({"mesher": "marching"}, "mesher"),
        ({"mesher": None}, "mesher"),
        ({"ao": 4.0}, "ao"),
    ],
)
def test_bad_options_name_the_field(kwargs: dict[str, object], field: str) -> None:
    """mesh_chunk refuses exactly what worldgen.options refuses, naming the same field."""
    with pytest.raises(OptionError) as e:
        mesh_chunk(GOOD, **kwargs)  # type: ignore[arg-type]
    assert e.value.field == field
    check = {"ao": check_ao, "mesher": check_mesher}[field]
    with pytest.raises(OptionError) as e:
        check(kwargs[field])
    assert e.value.field == field


def test_numpy_integer_ao_is_accepted() -> None:
    mesh = mesh_chunk(GOOD, ao=np.int64(3))  # type: ignore[arg-type]
    assert mesh.ao == 3 and type(mesh.ao) is int


@pytest.mark.parametrize(
    "padded",
    [
        np.zeros((32, 32, 32), np.uint8),
        np.zeros((34, 34, 34), np.int64),
        np.zeros((34, 34), np.uint8),
        [[[0]]],
    ],
)
def test_bad_arrays_name_padded(padded: object) -> None:
    with pytest.raises(OptionError) as e:
        mesh_chunk(padded)  # type: ignore[arg-type]
    assert e.value.field == "padded"


def test_non_contiguous_input_is_accepted() -> None:
    v = np.zeros((34, 34, 34), np.uint8)
    v[5, 5, 5] = 1
    f = np.asfortranarray(v)
    assert mesh_chunk(f).quad_count == mesh_chunk(v).quad_count == 6


def test_public_names() -> None:
    assert set(meshing.__all__) >= {"ChunkMesh", "SubMesh", "Face", "mesh_chunk", "QUAD_FIELDS"}
    assert set(wire.__all__) >= {
        "encode_mesh", "decode_mesh", "encode_voxels", "decode_voxels", "encode_frame", "decode_frame",
        "decode_frames", "DecodedMesh", "DecodedVoxels", "Frame", "FrameKind",
    }  # fmt: skip
    assert [f.name for f in meshing.Face] == ["POS_X", "NEG_X", "POS_Y", "NEG_Y", "POS_Z", "NEG_Z"]
    assert meshing.QUAD_FIELDS == ("x", "y", "z", "face", "block", "su", "sv", "ao_packed")
