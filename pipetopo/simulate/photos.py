"""Real wall texture for the simulator: a folder of forward-looking pipe photos (CCTV frames).

``render.wall_photos`` names the folder; each photo's near wall becomes a texture
(:func:`pipetopo.simulate.textures.photo_detail`) laid on the rendered walls in place of the
procedural material, so a mission can be rendered with real stains, joints and deposits.
"""

from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np

from pipetopo.simulate import textures

PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg")


@functools.lru_cache(maxsize=2)
def wall_details(folder: str) -> tuple[np.ndarray, ...]:
    """The wall texture of every photo in ``folder``, in name order (read once per process).

    Raises
    ------
    ValueError
        If the folder does not exist, holds no .png or .jpg image, or one cannot be read or is
        too small (the file is named).
    """
    path = Path(folder)
    if not path.is_dir():
        raise ValueError(f"render.wall_photos: {folder} is not a folder")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in PHOTO_SUFFIXES)
    if not files:
        raise ValueError(f"render.wall_photos: no .png or .jpg image in {folder}")
    details = []
    for file in files:
        # From bytes, not cv2.imread: a path that is not UTF-8 makes cv2.imread segfault.
        try:
            data = np.fromfile(file, dtype=np.uint8)
        except OSError:
            data = np.empty(0, dtype=np.uint8)
        image = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
        if image is None:
            raise ValueError(f"render.wall_photos: cannot read {file} as an image")
        try:
            details.append(textures.photo_detail(image))
        except ValueError as err:
            raise ValueError(f"render.wall_photos: {file}: {err}") from err
    return tuple(details)
