"""Text pipetopo writes into its outputs: always valid UTF-8.

A file name on Linux is bytes; Python hands one that is not valid UTF-8 over as a ``str`` with
lone surrogates (``'caf\\udce9'`` for the Latin-1 ``café``), which no UTF-8 file can hold. Such a
name is written with each undecodable byte as ``\\xNN`` (``caf\\xe9``): mission and visit names
in maps, a batch's manifest keys and summary rows. The files themselves are still read by their
real paths.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def utf8_text(text: str) -> str:
    """``text`` with every undecodable file-name byte (a lone surrogate) written as ``\\xNN``;
    any other lone surrogate as ``\\udcNN``. Text that is valid already is returned as it is."""
    if text.isascii():
        return text
    try:
        text.encode("utf-8")
        return text
    except UnicodeEncodeError:
        pass
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a surrogate no file name gave (U+D800..U+DC7F)
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


def utf8_values(value: Any) -> Any:
    """``value`` (str, list, tuple, dict, or a scalar) with :func:`utf8_text` applied to every
    string in it, keys included; anything else is returned as it is."""
    if isinstance(value, str):
        return utf8_text(value)
    if isinstance(value, dict):
        return {utf8_values(k): utf8_values(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(utf8_values(v) for v in value)
    return value


def first_few(items: Sequence[Any], most: int) -> str:
    """The first ``most`` of ``items`` for a message, as text: ``a, b, c and 4 more``."""
    shown = ", ".join(str(item) for item in items[:most])
    return shown + (f" and {len(items) - most} more" if len(items) > most else "")


def markdown_cell(text: str) -> str:
    """``text`` as a cell of a Markdown table: ``|`` escaped, line breaks as spaces (the
    evaluation's report.md, and the batch's rewrite of the paths in it)."""
    return text.replace("|", "\\|").replace("\n", " ")
