"""Atomic file writes: a reader sees the old file or the whole new one, never half of one.

Each write goes to a temporary file in the target's own folder (so the final rename stays on
one file system), is flushed to disk, then renamed over the target with ``os.replace``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from pipetopo.text import utf8_text, utf8_values

if TYPE_CHECKING:  # imported by write_png: a batch's parent process writes JSON only
    import numpy as np


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


@contextmanager
def atomic_open(path: str | Path, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the block ends without error.

    On an error the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        # mkstemp makes the file private (0600); outputs are for other tools and users too.
        os.fchmod(descriptor, 0o666 & ~_UMASK)
        with os.fdopen(descriptor, mode, encoding=None if "b" in mode else encoding) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8; a file name's undecodable bytes as ``\\xNN``,
    :func:`pipetopo.text.utf8_text`)."""
    with atomic_open(path, "w") as handle:
        handle.write(utf8_text(text))


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path, "wb") as handle:
        handle.write(data)


def dumps_json(data: Any) -> str:
    """Deterministic JSON text: fixed indentation, key order as given, a final newline.

    A string holding a file name that is not UTF-8 (lone surrogates) is written in the
    ``\\xNN`` form of :func:`pipetopo.text.utf8_text`: the text stays valid UTF-8 and JSON.
    """
    text = json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    if utf8_text(text) != text:  # rare: the walk only when a string is not valid UTF-8
        text = json.dumps(utf8_values(data), indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    return text


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as deterministic JSON to ``path`` atomically."""
    write_text(path, dumps_json(data))


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write an image (uint8, or float in 0..1) as PNG to ``path`` atomically.

    Parameters
    ----------
    image
        (H, W) greyscale or (H, W, 3) BGR; floats are scaled from 0..1 to 0..255.
    """
    import cv2
    import numpy as np

    if image.dtype != np.uint8:
        image = np.clip(np.rint(np.asarray(image, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} as PNG")
    write_bytes(path, encoded.tobytes())


def replace_path(made: str | Path, out: str | Path) -> None:
    """Put the complete file or folder ``made`` at ``out``, replacing what is there.

    A folder cannot be swapped by one rename: the old one is moved aside into a private folder
    beside ``out`` first, so ``out`` is briefly absent but never half-written, and then removed.
    """
    made, out = Path(made), Path(out)
    if out.exists():
        trash = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
        os.replace(out, trash / out.name)
        os.replace(made, out)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.replace(made, out)


def working_directory_in(target: Path) -> str | None:
    """``"is"`` where the resolved ``target`` is the working directory, ``"holds"`` where it
    holds it, else None (also when the working directory is gone: it is in nothing)."""
    try:
        here = Path.cwd().resolve()
    except OSError:
        return None
    if target == here:
        return "is"
    return "holds" if target in here.parents else None
