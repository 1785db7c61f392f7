"""A published version for the io tests: one run's map.json and one panorama, published."""

from __future__ import annotations

from pathlib import Path

from pipetopo.io.publish import Publisher


def write_version(out: Path, text: str) -> Path:
    """Publish a version of ``out`` whose map.json and panoramas/0000.png hold ``text``; its folder."""
    with Publisher(out).run() as run:
        (run.staging / "map.json").write_text(text)
        (run.staging / "panoramas").mkdir()
        (run.staging / "panoramas" / "0000.png").write_text(text)
        return run.publish()
