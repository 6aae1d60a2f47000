"""WebSocket message validation (server/routes/ws.py: parse_message), pure: no server.

Every client text either parses into a message or raises ProtocolError with a documented close code;
nothing else ever escapes (a crash would be a 1011 and a traceback)."""

from __future__ import annotations

import json
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from server.routes.ws import Close, Position, ProtocolError, parse_message
from server.settings import Settings
from worldgen.options import MeshOptions

SETTINGS = Settings(workers=1)
CODES = {Close.INVALID_JSON, Close.POLICY, Close.TOO_BIG}

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
field_values = st.one_of(
    st.integers(-(10**12), 10**12),
    st.integers(-5, 40),
    st.floats(),
    st.text(max_size=8),
    st.none(),
    st.booleans(),
    st.lists(st.floats(allow_nan=True) | st.integers(-(10**400), 10**400), max_size=4),
)
position_like = st.fixed_dictionaries(
    {"type": st.sampled_from(["position", "ack", "ping", "nope"])},
    optional={
        k: field_values
        for k in (
            "cx", "cy", "cz", "radius", "vradius", "dir", "layout", "ao", "mesher", "format", "window", "seq", "n", "zz"
        )
    },
)


def check(text: str) -> Any:
    try:
        msg = parse_message(text, SETTINGS, MeshOptions(), 8)
    except ProtocolError as exc:
        assert exc.code in CODES
        assert exc.detail
        if exc.field is not None:
            assert exc.field in exc.detail
        return exc
    assert isinstance(msg, Position | dict)
    return msg


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_any_text_parses_or_is_refused_with_a_close_code(text: str) -> None:
    check(text)


@settings(max_examples=300, deadline=None)
@given(json_values)
def test_any_json_parses_or_is_refused_with_a_close_code(value: Any) -> None:
    check(json.dumps(value))


@settings(max_examples=500, deadline=None)
@given(position_like)
def test_message_shaped_objects_parse_or_name_the_bad_field(msg: dict[str, Any]) -> None:
    text = json.dumps(msg)
    result = check(text)
    if isinstance(result, Position):
        assert 0 <= result.region.radius <= SETTINGS.max_radius
        assert 1 <= result.window <= SETTINGS.ws_max_window
    elif isinstance(result, ProtocolError):
        # huge generated integers can push the message over the size limit, refused before parsing
        too_big = len(text.encode()) > SETTINGS.ws_max_message_bytes
        assert result.code == (Close.TOO_BIG if too_big else Close.POLICY)


def test_a_valid_position_keeps_unspecified_options_and_window() -> None:
    opts = MeshOptions(layout="standard", ao=3, mesher="greedy", format=1)
    pos = parse_message('{"type":"position","cx":1,"cy":2,"cz":3,"radius":4}', SETTINGS, opts, 5)
    assert isinstance(pos, Position)
    assert pos.opts == opts and pos.window == 5 and pos.direction is None
    assert pos.region.vradius == min(4, SETTINGS.stream_default_vradius)
    pos = parse_message('{"type":"position","cx":1,"cy":2,"cz":3,"radius":4,"format":2}', SETTINGS, opts, 5)
    assert isinstance(pos, Position) and pos.opts == MeshOptions(layout="standard", ao=3, mesher="greedy")


def test_oversize_is_refused_before_parsing() -> None:
    exc = check(" " * (SETTINGS.ws_max_message_bytes + 1))
    assert isinstance(exc, ProtocolError) and exc.code == Close.TOO_BIG
    # Multi-byte characters count in bytes, not characters.
    exc = check(json.dumps({"type": "ping", "p": "é" * (SETTINGS.ws_max_message_bytes // 2)}, ensure_ascii=False))
    assert isinstance(exc, ProtocolError) and exc.code == Close.TOO_BIG


def test_direction_with_huge_components() -> None:
    for d in ([10**400, 0, 0], [1e300, 1e300, 0], [1e-300, 0, 0]):
        result = check(json.dumps({"type": "position", "cx": 0, "cy": 0, "cz": 0, "radius": 1, "dir": d}))
        if isinstance(result, Position):
            assert result.direction is not None and abs(sum(c * c for c in result.direction) - 1) < 0.01
