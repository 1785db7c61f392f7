"""Parsing a JSON input file, bounded: the one place pipetopo's JSON readers parse through.

Python's ``json`` recurses once per nesting level, so a document of 100 000 nested brackets
ends in a RecursionError, which would surface as an internal error (exit 3). Real pipetopo
files nest a handful of levels (a GeoJSON MultiLineString's coordinates: 7), so anything deeper
than :data:`MAX_JSON_DEPTH` is refused as not a pipetopo file, with the same bound and words
as the YAML reader (:mod:`pipetopo.config.strict_yaml`). An integer too long for Python's
``int()`` (over 4300 digits) is read as one still beyond a double, so that the readers' number
check (:func:`pipetopo.schemas.files.non_finite`) names where it is.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pipetopo.errors import PipetopoError

# As MAX_YAML_DEPTH: real files nest under 10 levels; json recurses per level (RecursionError near 1000).
MAX_JSON_DEPTH = 64
BOM = "\ufeff"  # a UTF-8 byte-order mark as read_text(encoding="utf-8") gives it
# A double holds integers of up to 309 digits; Python's int() refuses over 4300 (sys.int_info).
LONGEST_INT = 400


def _parse_int(digits: str) -> int:
    """A JSON integer; one of over :data:`LONGEST_INT` digits cut to its first ones (still beyond
    a double, which the readers refuse by path) rather than json's position-less ValueError."""
    return int(digits[: LONGEST_INT + 1]) if len(digits) > LONGEST_INT else int(digits)


def json_depth(data: Any) -> int:
    """The nesting depth of parsed JSON (a scalar 0, ``[]`` 1, ``{"a": [1]}`` 2), iteratively;
    beyond :data:`MAX_JSON_DEPTH` only ``MAX_JSON_DEPTH + 1`` is told."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(data, 0)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict):
            children: Any = value.values()
        elif isinstance(value, list):
            children = value
        else:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_JSON_DEPTH:
            break  # deep enough to refuse: the rest need not be walked
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return deepest


def _at_column(message: str, column: int) -> str:
    """json's message with its column (the line is the error's own): ``Unterminated string
    starting at column 12``, ``Expecting value at column 3``."""
    return f"{message} column {column}" if message.endswith(" at") else f"{message} at column {column}"


def loads_json(text: str, path: str | Path | None, error: type[PipetopoError]) -> Any:
    """``text`` parsed as JSON (a leading byte-order mark skipped), every failure one ``error``
    naming ``path`` (and the line; the column in the message).

    Raises
    ------
    error
        ``malformed JSON: ... at column N`` with the line, or ``JSON nested more than 64 levels
        deep; not a pipetopo file`` (found while parsing, or after it for a depth json itself
        survives).
    """
    deep = f"JSON nested more than {MAX_JSON_DEPTH} levels deep; not a pipetopo file"
    try:
        # A UTF-8 byte-order mark (Windows editors, GIS exports save one) is no part of the
        # document, as the YAML and CSV readers take it; json alone refuses it.
        data = json.loads(text.removeprefix(BOM), parse_int=_parse_int)
    except RecursionError as err:
        raise error(deep, path) from err
    except json.JSONDecodeError as err:
        raise error(f"malformed JSON: {_at_column(err.msg, err.colno)}", path, err.lineno) from err
    if json_depth(data) > MAX_JSON_DEPTH:
        raise error(deep, path)
    return data
