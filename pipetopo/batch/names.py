"""Names a batch writes down: valid UTF-8 in its files, one line on its console.

A file name on Linux is bytes; Python hands one that is not valid UTF-8 over as a ``str`` with
lone surrogates (``'caf\\udce9'`` for the Latin-1 ``café``), which no UTF-8 file can hold. The
batch writes such a name with each undecodable byte as ``\\xNN`` (``caf\\xe9``): its manifest
key, its summary row and its output folder under OUT all use that form, so every file of OUT
has a valid UTF-8 name and a rerun finds the same key. The mission itself is read by its real
path. A name holding a line break or another control character keeps it in the files (JSON and
CSV quote it); :func:`one_line` escapes it for the console, one line per mission.
"""

from __future__ import annotations

import re

from pipetopo.text import utf8_text, utf8_values

__all__ = ["one_line", "utf8_text", "utf8_values"]
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def one_line(text: str) -> str:
    """``text`` as one printable line: line breaks, tabs and other control characters escaped
    (``\\n``, ``\\t``, ``\\x1b``), undecodable bytes as ``\\xNN``."""
    named = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}
    return _CONTROL.sub(lambda m: named.get(m.group(), f"\\x{ord(m.group()):02x}"), utf8_text(text))
