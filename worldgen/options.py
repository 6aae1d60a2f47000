"""The chunk options: their names, accepted values, defaults, parsing from text and validation.

This module is the one owner of that vocabulary; the mesher, the wire format, ``World`` and adapters
such as the HTTP server take it from here.

::

    option   values                 default   meaning
    layout   "compact", "standard"  compact   vertex layout: 8 bytes a vertex, or 24 (float32
                                              position + float16x4 UV + float16x2 face, tile; 20
                                              in format 1): docs/wire-format.md
    ao       4, 3                   4         AO levels: 0fps's four (0..3) or the seed devlog's
                                              three (1..3)
    mesher   "culled", "greedy"     culled    a quad per visible face, or merged (AO-safe) quads
    padding  0, 1                   1         the voxel apron around a chunk's 32^3: 32^3 or 34^3
                                              block ids
    format   1, 2                   2         wire format version of mesh and voxel payloads: v2's
                                              standard vertex also carries face and tile (24
                                              bytes); v1 stays servable for older clients

Two ways in, both raising :class:`~worldgen.errors.OptionError` naming the field (``layout``, ``ao``,
``mesher``, ``padding``, ``format``):

* ``check_*`` take typed values from Python callers: text for ``layout`` and ``mesher``, an integer
  for ``ao``, ``padding`` and ``format`` (``int`` or a numpy integer; never a bool, a float or a text).
* :meth:`MeshOptions.parse`, :func:`parse_padding` and :func:`parse_format` take values from outside
  as well, such as query parameters: also the exact texts ``"3"``, ``"4"``, ``"0"``, ``"1"``, ``"2"``
  (no whitespace, sign, leading zero or decimal point), and ``None`` for the default.

The order of ``LAYOUTS`` and ``MESHERS`` is part of the wire format: a mesh header's ``layout`` and
``mesher`` bytes are indices into them. Never reorder them; only append.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal, TypeVar

from .errors import OptionError

__all__ = [
    "AO_LEVELS",
    "DEFAULT_AO",
    "DEFAULT_FORMAT",
    "DEFAULT_LAYOUT",
    "DEFAULT_MESHER",
    "DEFAULT_PADDING",
    "FORMATS",
    "LAYOUTS",
    "MESHERS",
    "PADDINGS",
    "AoLevels",
    "Layout",
    "MeshOptions",
    "Mesher",
    "WireFormat",
    "check_ao",
    "check_format",
    "check_layout",
    "check_mesher",
    "check_padding",
    "parse_format",
    "parse_padding",
]

Layout = Literal["compact", "standard"]
AoLevels = Literal[3, 4]
Mesher = Literal["culled", "greedy"]
WireFormat = Literal[1, 2]

LAYOUTS: Final[tuple[Layout, ...]] = ("compact", "standard")
AO_LEVELS: Final[tuple[AoLevels, ...]] = (4, 3)
MESHERS: Final[tuple[Mesher, ...]] = ("culled", "greedy")
PADDINGS: Final[tuple[int, ...]] = (0, 1)
FORMATS: Final[tuple[WireFormat, ...]] = (1, 2)
"""The wire format versions the library writes and reads (docs/wire-format.md), oldest first."""
DEFAULT_LAYOUT: Final[Layout] = "compact"
DEFAULT_AO: Final[AoLevels] = 4
DEFAULT_MESHER: Final[Mesher] = "culled"
DEFAULT_PADDING: Final = 1
DEFAULT_FORMAT: Final[WireFormat] = 2

_T = TypeVar("_T")

_EXPECTED: Final = {  # what each error message says is accepted
    "layout": f"one of {', '.join(LAYOUTS)}",
    "ao": "4 (0fps) or 3 (3-level)",
    "mesher": f"one of {', '.join(MESHERS)}",
    "padding": " or ".join(map(str, PADDINGS)),
    "format": " or ".join(map(str, FORMATS)),
}


def _choose(field: str, value: object, accepted: tuple[_T, ...]) -> _T:
    """The accepted value equal to ``value`` and of its type (a bool is not an int here), else
    OptionError naming ``field``."""
    for choice in accepted:
        if isinstance(value, type(choice)) and not isinstance(value, bool) and value == choice:
            return choice
    raise OptionError(field, f"must be {_EXPECTED[field]}, got {value!r}")


def _integer(value: object) -> object:
    """``value`` as a plain int if it is an integer (``int`` or a numpy integer) other than a bool,
    else unchanged."""
    if type(value) is int:
        return value
    index = getattr(type(value), "__index__", None)
    if index is None or isinstance(value, bool):
        return value
    try:
        return int(index(value))
    except TypeError:  # numpy's bool has __index__, and refuses
        return value


def check_layout(value: object) -> Layout:
    """``value`` if it is one of :data:`LAYOUTS`, else :class:`OptionError` naming ``layout``."""
    return _choose("layout", value, LAYOUTS)


def check_mesher(value: object) -> Mesher:
    """``value`` if it is one of :data:`MESHERS`, else :class:`OptionError` naming ``mesher``."""
    return _choose("mesher", value, MESHERS)


def check_ao(value: object) -> AoLevels:
    """``value`` as a plain int if it is the integer 4 or 3, else :class:`OptionError` naming ``ao``."""
    return _choose("ao", _integer(value), AO_LEVELS)


def check_padding(value: object) -> int:
    """``value`` as a plain int if it is the integer 0 or 1, else :class:`OptionError` naming ``padding``."""
    return _choose("padding", _integer(value), PADDINGS)


def check_format(value: object) -> WireFormat:
    """``value`` as a plain int if it is the integer 1 or 2, else :class:`OptionError` naming ``format``."""
    return _choose("format", _integer(value), FORMATS)


def _parse_integer(field: str, value: str | int | None, accepted: tuple[_T, ...], default: _T) -> _T:
    """``None`` -> ``default``; the exact decimal text of an accepted value -> that value; else as
    the ``check_*`` functions."""
    if value is None:
        return default
    if isinstance(value, str):
        for choice in accepted:
            if value == str(choice):
                return choice
        raise OptionError(field, f"must be {_EXPECTED[field]}, got {value!r}")
    return _choose(field, _integer(value), accepted)


def parse_padding(value: str | int | None) -> int:
    """Padding from outside: ``None`` (the default, 1), ``0``, ``1``, ``"0"`` or ``"1"``."""
    return _parse_integer("padding", value, PADDINGS, DEFAULT_PADDING)


def parse_format(value: str | int | None) -> WireFormat:
    """Wire format version from outside: ``None`` (the default, 2), ``1``, ``2``, ``"1"`` or ``"2"``."""
    return _parse_integer("format", value, FORMATS, DEFAULT_FORMAT)


@dataclass(frozen=True)
class MeshOptions:
    """How a chunk is meshed and encoded. The constructor checks every field as :func:`check_layout`,
    :func:`check_ao`, :func:`check_mesher` and :func:`check_format` do (``ao`` and ``format`` are
    stored as plain ints)."""

    layout: Layout = DEFAULT_LAYOUT
    ao: AoLevels = DEFAULT_AO
    mesher: Mesher = DEFAULT_MESHER
    format: WireFormat = DEFAULT_FORMAT

    def __post_init__(self) -> None:
        check_layout(self.layout)
        ao = check_ao(self.ao)
        check_mesher(self.mesher)
        fmt = check_format(self.format)
        # A numpy integer becomes an int, so equal options hash and print alike. Frozen dataclasses
        # set fields in __post_init__ this way (see the dataclasses documentation).
        if type(self.ao) is not int:
            object.__setattr__(self, "ao", ao)
        if type(self.format) is not int:
            object.__setattr__(self, "format", fmt)

    @classmethod
    def parse(
        cls, layout: str | None, ao: str | int | None, mesher: str | None, format: str | int | None = None
    ) -> MeshOptions:
        """Options from outside (query parameters, messages): ``None`` takes the default; ``ao`` may be
        the text ``"3"`` or ``"4"``, ``format`` ``"1"`` or ``"2"``. Raises :class:`OptionError` naming
        the first wrong field."""
        return cls(
            DEFAULT_LAYOUT if layout is None else check_layout(layout),
            _parse_integer("ao", ao, AO_LEVELS, DEFAULT_AO),
            DEFAULT_MESHER if mesher is None else check_mesher(mesher),
            parse_format(format),
        )
