"""One benchmark's section of docs/benchmarks.md, replaced between its markers.

A section is the text between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` (the markers
benchmarks/startup.py began with); a section not yet in the file is added at its end. The rest
of the file is kept byte for byte, and the file is replaced atomically.
"""

from __future__ import annotations

import argparse
import io
import sys
from collections.abc import Iterator
from contextlib import contextmanager, redirect_stdout
from pathlib import Path
from typing import Any

from pipetopo.io.atomic import write_text

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "benchmarks.md"


def markers(name: str) -> tuple[str, str]:
    """The begin and end markers of section ``name``."""
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def replace_section(doc: str, name: str, markdown: str) -> str:
    """``doc`` with section ``name`` holding ``markdown`` (the markers are added around it)."""
    begin, end = markers(name)
    body = f"{begin}\n{markdown.strip(chr(10))}\n{end}"
    if doc.count(begin) > 1 or doc.count(end) > 1:
        raise ValueError(f"docs/benchmarks.md: section {name!r} is marked more than once")
    start, stop = doc.find(begin), doc.find(end)
    if start >= 0 and stop > start:
        return doc[:start] + body + doc[stop + len(end) :]
    if start >= 0 or stop >= 0:
        raise ValueError(f"docs/benchmarks.md: section {name!r} has only one of its markers")
    return doc.rstrip("\n") + "\n\n" + body + "\n"


def write_section(name: str, markdown: str, doc: Path = DOC) -> Path:
    """Replace section ``name`` of ``doc`` (docs/benchmarks.md) with ``markdown``; return ``doc``."""
    text = doc.read_text(encoding="utf-8") if doc.exists() else "# Benchmarks\n"
    write_text(doc, replace_section(text, name, markdown))
    return doc


def add_doc_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--no-doc``: print the section without writing it into docs/benchmarks.md."""
    parser.add_argument(
        "--no-doc", action="store_true", help="print the results only; leave docs/benchmarks.md as it is"
    )


class _Tee(io.TextIOBase):
    """Writes to the terminal and keeps a copy."""

    def __init__(self, out: Any) -> None:
        self.out, self.copy = out, io.StringIO()

    def write(self, text: str) -> int:
        self.out.write(text)
        return self.copy.write(text)

    def flush(self) -> None:
        self.out.flush()


@contextmanager
def section(name: str, write: bool = True, doc: Path = DOC) -> Iterator[None]:
    """Print as usual inside the block; what was printed becomes section ``name`` of ``doc``.

    Nothing is written when the block raises or ``write`` is false (``--no-doc``).
    """
    tee = _Tee(sys.stdout)
    with redirect_stdout(tee):  # type: ignore[type-var]
        yield
    if write:
        write_section(name, tee.copy.getvalue(), doc)
        print(f"wrote section {name} of {doc}", file=sys.stderr)
