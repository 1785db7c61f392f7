"""Reading a contract file (layout, truth, map, report) safely, and strict JSON.

A FIFO or a device (``/dev/zero``) given as a file would block forever or grow without end
when read whole, so such paths are refused by their type before they are opened, and a regular
file is read only below a size bound. JSON's NaN and Infinity are not JSON (RFC 8259; strict
readers refuse them), though Python's reader takes them; an integer beyond a double's range
(``10**400``) is JSON and YAML but no number pipetopo can compute with (RFC 8259 section 6 lets a
reader bound the range). :func:`finite_number` is the one test of a usable number and
:func:`non_finite` finds the first unusable one in a parsed document.
"""

from __future__ import annotations

import math
import os
import stat
import sys
from pathlib import Path
from typing import Any

from pipetopo.errors import PipetopoError

# A layout of a whole city (1e5 nodes as GeoJSON) is tens of MB; KY4's 882 nodes are 180 kB.
MAX_LAYOUT_BYTES = 256 * 1024 * 1024
# truth.yaml: one short record per visit (a simulator's, 1.5 kB each); YAML is bounded at 16 MB anyway.
MAX_TRUTH_BYTES = 16 * 1024 * 1024
# map.json / report.json of a KY4-sized mission (2,111 visits) are a few MB.
MAX_JSON_BYTES = 512 * 1024 * 1024
NON_FINITE = "NaN or Infinity is not a JSON number (RFC 8259); give a number or null"
# The largest magnitude a double holds: 1.8e308.
MAX_NUMBER = sys.float_info.max
BEYOND = f"an integer beyond ±{MAX_NUMBER:.2g}"
TOO_LARGE = f"{BEYOND} is out of the range pipetopo reads numbers in (a double's; RFC 8259 section 6)"


def check_regular(path: Path, what: str, error: type[PipetopoError], max_bytes: int) -> None:
    """Raise ``error`` naming ``path`` unless it is a regular file of at most ``max_bytes`` (stat only)."""
    try:
        info = path.stat()
    except OSError as err:
        raise error(f"cannot read {what}: {err.strerror or err}", path) from err
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "a FIFO, device or socket"
        raise error(f"{what} is not a regular file ({kind}); not read", path)
    if info.st_size > max_bytes:
        raise error(f"{what} is {info.st_size} bytes, over {max_bytes}; not a pipetopo {what}", path)


def read_regular_text(path: Path, what: str, error: type[PipetopoError], max_bytes: int) -> str:
    """The UTF-8 text of ``path``, a regular file of at most ``max_bytes``.

    Raises
    ------
    error
        Naming ``path``: absent, not a regular file (a FIFO, device, socket or folder: never
        opened), larger than ``max_bytes``, unreadable or not UTF-8.
    """
    check_regular(path, what, error, max_bytes)
    try:
        # O_NONBLOCK: had the path been swapped for a FIFO since the stat, open would not wait.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as stream:
            if not stat.S_ISREG(os.fstat(stream.fileno()).st_mode):
                raise error(f"{what} is not a regular file; not read", path)
            data = stream.read(max_bytes + 1)
    except OSError as err:
        raise error(f"cannot read {what}: {err.strerror or err}", path) from err
    if len(data) > max_bytes:
        raise error(f"{what} is over {max_bytes} bytes; not a pipetopo {what}", path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"cannot read {what}: not UTF-8 text ({err.reason} at byte {err.start})", path) from err


def _path_text(parts: list[str | int]) -> str:
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


def finite_number(value: Any) -> bool:
    """Whether ``value`` (parsed JSON or YAML) is a number pipetopo can compute with: an int or a
    float, not a boolean, finite and within ±:data:`MAX_NUMBER` (so ``float(value)`` is exact
    enough and finite; ``math.isfinite(10**400)`` would raise OverflowError instead)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    # An int compares with a float exactly, without converting (and so without overflowing).
    return math.isfinite(value) if isinstance(value, float) else -MAX_NUMBER <= value <= MAX_NUMBER


def unusable_number(value: Any) -> str | None:
    """Why ``value`` is a number pipetopo cannot use (:data:`NON_FINITE`, :data:`TOO_LARGE`), or
    None (also for anything that is not a number at all: the schema or the reader says that)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or finite_number(value):
        return None
    return NON_FINITE if isinstance(value, float) else TOO_LARGE


def shown_number(value: Any) -> str:
    """``value`` for a message: its repr, but not the hundreds of digits of a huge integer."""
    return BEYOND if unusable_number(value) == TOO_LARGE else repr(value)


def non_finite(data: Any) -> tuple[str, str] | None:
    """The JSON path (``nodes[0].exits_deg[1]``) of the first NaN, infinity or integer beyond a
    double in ``data``, and what is wrong with it (:func:`unusable_number`), or None.

    Iterative, so a deeply nested document cannot exhaust the stack.
    """
    stack: list[tuple[Any, list[str | int]]] = [(data, [])]
    while stack:
        value, parts = stack.pop()
        # unusable_number() inlined: this runs once per value of a map of megabytes.
        if isinstance(value, float):
            if not math.isfinite(value):
                return _path_text(parts), NON_FINITE
        elif isinstance(value, int) and not -MAX_NUMBER <= value <= MAX_NUMBER:  # a bool is within
            return _path_text(parts), TOO_LARGE
        elif isinstance(value, dict):
            stack.extend((v, [*parts, str(k)]) for k, v in reversed(list(value.items())))
        elif isinstance(value, list):
            stack.extend((v, [*parts, i]) for i, v in reversed(list(enumerate(value))))
    return None
