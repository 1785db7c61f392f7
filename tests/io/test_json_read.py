"""The bounded JSON parse: deep nesting and malformed text are one input error, never a RecursionError."""

from __future__ import annotations

import json
import sys

import pytest

from pipetopo.errors import LayoutError, MapError
from pipetopo.io.json_read import MAX_JSON_DEPTH, json_depth, loads_json


def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


@pytest.mark.parametrize(
    ("text", "depth"), [("1", 0), ("[]", 1), ('{"a": [1]}', 2), ('[{"a": {}}, [[2]]]', 3)]
)
def test_depth_counts_containers(text: str, depth: int) -> None:
    assert json_depth(json.loads(text)) == depth


def test_the_bound_is_inclusive_and_the_same_deep_or_deeper_than_json_survives() -> None:
    assert loads_json(_nested(MAX_JSON_DEPTH), "ok.json", MapError) is not None
    # 65 levels parse in json and are refused after; 100 000 make json itself recurse out.
    for depth in (MAX_JSON_DEPTH + 1, 100_000):
        with pytest.raises(LayoutError) as caught:
            loads_json('{"features": ' + _nested(depth) + "}", "deep.geojson", LayoutError)
        assert str(caught.value) == (
            f"deep.geojson: JSON nested more than {MAX_JSON_DEPTH} levels deep; not a pipetopo file"
        )


def test_malformed_json_names_the_line() -> None:
    with pytest.raises(MapError) as caught:
        loads_json('{\n"a": 1,\n}', "map.json", MapError)
    assert caught.value.line == 3 and str(caught.value).startswith("map.json:3: malformed JSON: ")


def test_a_utf8_byte_order_mark_is_skipped_as_the_yaml_and_csv_readers_skip_it() -> None:
    """A GeoJSON saved by a Windows tool: json alone says 'Unexpected UTF-8 BOM' (exit 2)."""
    assert loads_json('\ufeff{"type": "FeatureCollection"}', "l.geojson", LayoutError) == {
        "type": "FeatureCollection"
    }
    with pytest.raises(MapError, match=r"map.json:1: malformed JSON: Expecting value at column 7$"):
        loads_json('\ufeff{"a": }', "map.json", MapError)  # the column as the user sees it


@pytest.mark.parametrize(
    ("text", "line", "said"),
    [
        ('{"a": 1,\n  "b": "abc', 2, "Unterminated string starting at column 8"),
        ('{\n"a": 1,\n}', 3, "Expecting property name enclosed in double quotes at column 1"),
        ("[1, 2] 3", 1, "Extra data at column 8"),
    ],
)
def test_malformed_json_names_the_column_too(text: str, line: int, said: str) -> None:
    """The message once ended mid-sentence ('Unterminated string starting at')."""
    with pytest.raises(MapError) as caught:
        loads_json(text, "m.json", MapError)
    assert str(caught.value) == f"m.json:{line}: malformed JSON: {said}"


def test_an_integer_too_long_for_int_is_read_as_one_beyond_a_double() -> None:
    """json's int() refuses over 4300 digits with a ValueError (no position): an internal error."""
    data = loads_json('{"x": [1, -' + "7" * 5000 + "]}", "map.json", MapError)
    assert data["x"][0] == 1 and data["x"][1] < -sys.float_info.max  # still beyond a double, of its sign
    assert loads_json("1" + "0" * 5000, "map.json", MapError) == 10**400
    assert loads_json("1" + "0" * 399, "map.json", MapError) == 10**399  # up to 400 digits as given
