"""worldgen.options: the accepted values and defaults of the chunk options, and that every wrong value
raises OptionError naming its field, from Python values and from text alike."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import worldgen
from worldgen import World, wire
from worldgen.errors import OptionError
from worldgen.meshing import mesh_chunk
from worldgen.options import (
    AO_LEVELS,
    DEFAULT_AO,
    DEFAULT_FORMAT,
    DEFAULT_LAYOUT,
    DEFAULT_MESHER,
    DEFAULT_PADDING,
    FORMATS,
    LAYOUTS,
    MESHERS,
    PADDINGS,
    MeshOptions,
    check_ao,
    check_format,
    check_layout,
    check_mesher,
    check_padding,
    parse_format,
    parse_padding,
)

# Not exactly an accepted value: near misses in text (case, whitespace, signs, leading zeros, decimals)
# and in type (bools, floats, bytes, containers, None where no default applies).
WRONG_TEXT = ["", " compact", "compact ", "Compact", "COMPACT", "compact\n", "culled,greedy", "greedy\0"]
WRONG_AO = [2, 5, 0, -4, 3.0, 4.0, True, False, "04", "4.0", "3.0", " 4", "4 ", "+4", "-3", "4\n", "", "four",
            b"4", [4], None, np.float64(4)]  # fmt: skip
WRONG_PADDING = [2, -1, 1.0, True, False, "01", "1.0", " 1", "+1", "", b"1", [1], np.float32(0)]
WRONG_FORMAT = [0, 3, -2, 2.0, 1.0, True, False, "02", "2.0", " 2", "+2", "v2", "", b"2", [2], np.float64(2)]


def test_vocabulary() -> None:
    assert LAYOUTS == ("compact", "standard")
    assert AO_LEVELS == (4, 3)
    assert MESHERS == ("culled", "greedy")
    assert PADDINGS == (0, 1)
    assert FORMATS == (1, 2)
    assert (DEFAULT_LAYOUT, DEFAULT_AO, DEFAULT_MESHER, DEFAULT_PADDING) == ("compact", 4, "culled", 1)
    assert DEFAULT_FORMAT == wire.FORMAT_VERSION == FORMATS[-1] == 2
    assert worldgen.MeshOptions is MeshOptions and worldgen.parse_padding is parse_padding
    assert worldgen.parse_format is parse_format and worldgen.check_format is check_format


def test_wire_codes_are_the_vocabulary_order() -> None:
    """A mesh header's layout and mesher bytes are indices into LAYOUTS and MESHERS."""
    v = np.zeros((34, 34, 34), np.uint8)
    v[5, 5, 5] = 1
    for mesher in MESHERS:
        for layout in LAYOUTS:
            data = wire.encode_mesh(mesh_chunk(v, mesher=mesher), (0, 0, 0), layout=layout)
            assert data[24] == LAYOUTS.index(layout) and data[26] == MESHERS.index(mesher)
            decoded = wire.decode_mesh(data)
            assert (decoded.layout, decoded.mesher) == (layout, mesher)


def test_mesh_options_defaults_and_fields() -> None:
    """The server's MeshOptions has exactly these fields and defaults; it is frozen and hashable."""
    opts = MeshOptions()
    assert (opts.layout, opts.ao, opts.mesher, opts.format) == ("compact", 4, "culled", 2)
    assert [f.name for f in dataclasses.fields(MeshOptions)] == ["layout", "ao", "mesher", "format"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.ao = 3  # type: ignore[misc]
    assert hash(MeshOptions(ao=3)) == hash(MeshOptions("compact", 3, "culled", 2))
    assert MeshOptions(format=1) != MeshOptions()


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("ao", AO_LEVELS)
@pytest.mark.parametrize("mesher", MESHERS)
def test_every_accepted_combination(layout: str, ao: int, mesher: str, fmt: int) -> None:
    want = MeshOptions(layout, ao, mesher, fmt)  # type: ignore[arg-type]
    assert MeshOptions.parse(layout, ao, mesher, fmt) == want
    assert MeshOptions.parse(layout, str(ao), mesher, str(fmt)) == want
    assert (check_layout(layout), check_ao(ao), check_mesher(mesher)) == (layout, ao, mesher)
    assert check_format(fmt) == parse_format(fmt) == parse_format(str(fmt)) == fmt


def test_parse_takes_none_as_the_default() -> None:
    assert MeshOptions.parse(None, None, None) == MeshOptions()
    assert MeshOptions.parse("standard", None, None) == MeshOptions(layout="standard")
    assert MeshOptions.parse(None, "3", None) == MeshOptions(ao=3)
    assert MeshOptions.parse(None, None, "greedy") == MeshOptions(mesher="greedy")
    assert MeshOptions.parse(None, None, None, "1") == MeshOptions(format=1)
    assert MeshOptions.parse(None, None, None, None) == MeshOptions(format=2)
    assert parse_padding(None) == DEFAULT_PADDING == 1
    assert parse_format(None) == DEFAULT_FORMAT == 2


def test_padding_accepted_values() -> None:
    for p in PADDINGS:
        assert parse_padding(p) == parse_padding(str(p)) == check_padding(p) == p
        assert type(parse_padding(str(p))) is int


def test_numpy_integers_become_ints() -> None:
    opts = MeshOptions(ao=np.int64(3))  # type: ignore[arg-type]
    assert opts == MeshOptions(ao=3) and type(opts.ao) is int
    assert type(check_ao(np.uint8(4))) is int and type(check_padding(np.int32(0))) is int
    assert MeshOptions.parse(None, np.int16(4), None) == MeshOptions()  # type: ignore[arg-type]
    opts = MeshOptions(format=np.uint8(1))  # type: ignore[arg-type]
    assert opts == MeshOptions(format=1) and type(opts.format) is int and type(check_format(np.int64(2))) is int


@pytest.mark.parametrize("value", [*WRONG_TEXT, None, 0, b"compact", ["compact"]])
def test_wrong_layout_names_layout(value: object) -> None:
    with pytest.raises(OptionError) as e:
        check_layout(value)
    assert e.value.field == "layout" and repr(value) in str(e.value)
    with pytest.raises(OptionError) as e:
        MeshOptions(layout=value)  # type: ignore[arg-type]
    assert e.value.field == "layout"
    if value is not None:
        with pytest.raises(OptionError) as e:
            MeshOptions.parse(value, None, None)  # type: ignore[arg-type]
        assert e.value.field == "layout"


@pytest.mark.parametrize("value", [*WRONG_TEXT, None, 1, b"culled", ("culled",)])
def test_wrong_mesher_names_mesher(value: object) -> None:
    with pytest.raises(OptionError) as e:
        check_mesher(value)
    assert e.value.field == "mesher"
    with pytest.raises(OptionError) as e:
        MeshOptions(mesher=value)  # type: ignore[arg-type]
    assert e.value.field == "mesher"
    if value is not None:
        with pytest.raises(OptionError) as e:
            MeshOptions.parse(None, None, value)  # type: ignore[arg-type]
        assert e.value.field == "mesher"


@pytest.mark.parametrize("value", WRONG_AO)
def test_wrong_ao_names_ao(value: object) -> None:
    with pytest.raises(OptionError) as e:
        MeshOptions(ao=value)  # type: ignore[arg-type]
    assert e.value.field == "ao"
    if value is not None:
        with pytest.raises(OptionError) as e:
            MeshOptions.parse(None, value, None)  # type: ignore[arg-type]
        assert e.value.field == "ao"


@pytest.mark.parametrize("value", WRONG_FORMAT)
def test_wrong_format_names_format(value: object) -> None:
    for make in (check_format, parse_format, lambda v: MeshOptions(format=v)):
        with pytest.raises(OptionError) as e:
            make(value)
        assert e.value.field == "format"
    if value is not None:
        with pytest.raises(OptionError) as e:
            MeshOptions.parse(None, None, None, value)  # type: ignore[arg-type]
        assert e.value.field == "format"


def test_typed_checks_refuse_text() -> None:
    """From Python, ao, padding and format are integers: only parse_* read the texts "3", "4", "0", "1", "2"."""
    for value, check, field in (
        ("4", check_ao, "ao"), ("3", check_ao, "ao"), ("1", check_padding, "padding"), ("2", check_format, "format"),
    ):  # fmt: skip
        with pytest.raises(OptionError) as e:
            check(value)
        assert e.value.field == field


@pytest.mark.parametrize("value", WRONG_PADDING)
def test_wrong_padding_names_padding(value: object) -> None:
    with pytest.raises(OptionError) as e:
        parse_padding(value)  # type: ignore[arg-type]
    assert e.value.field == "padding"
    with pytest.raises(OptionError) as e:
        check_padding(value)
    assert e.value.field == "padding"


def test_parse_names_the_first_wrong_field() -> None:
    with pytest.raises(OptionError) as e:
        MeshOptions.parse("fancy", "7", "smart")
    assert e.value.field == "layout"
    with pytest.raises(OptionError) as e:
        MeshOptions.parse("compact", "7", "smart")
    assert e.value.field == "ao"


def test_world_refuses_what_options_refuse(world: World) -> None:
    """World and the pipeline check options before any fill, with the same vocabulary."""
    for kwargs, field in (
        ({"layout": "Compact"}, "layout"),
        ({"ao": 4.0}, "ao"),
        ({"mesher": "greedy "}, "mesher"),
        ({"format": 3}, "format"),
    ):
        with pytest.raises(OptionError) as e:
            world.chunk_mesh(0, 0, 0, **kwargs)  # type: ignore[arg-type]
        assert e.value.field == field
    for p in (2, "0", 1.0):
        with pytest.raises(OptionError) as e:
            world.chunk_voxels_encoded(0, 0, 0, padding=p)  # type: ignore[arg-type]
        assert e.value.field == "padding"
    with pytest.raises(OptionError) as e:
        world.chunk_voxels_encoded(0, 0, 0, format="2")  # type: ignore[arg-type]
    assert e.value.field == "format"
    with pytest.raises(OptionError) as e:
        wire.encode_mesh(mesh_chunk(np.zeros((34, 34, 34), np.uint8)), (0, 0, 0), layout="std")
    assert e.value.field == "layout"
