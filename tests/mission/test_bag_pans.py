"""A bag whose per-image pans skip some images of a visit says which images get interpolated pans."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from pipetopo.config import default_config
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from tests.conftest import REPO

CONFIG = default_config().mission
TREE6 = REPO / "sample_missions" / "tree6"


@pytest.mark.parametrize("unlogged", [(2,), (1, 4)])
def test_images_without_their_own_pan_are_named(tmp_path: Path, unlogged: tuple[int, ...]) -> None:
    mission = load_mission(TREE6, CONFIG)
    visits = list(mission.visits)
    frames = tuple(dataclasses.replace(f, pan_logged=f.index not in unlogged) for f in visits[3].frames)
    visits[3] = dataclasses.replace(visits[3], frames=frames)
    convert(dataclasses.replace(mission, visits=tuple(visits)), tmp_path / "m.mcap", "mcap", CONFIG)
    back = load_mission(tmp_path / "m.mcap", CONFIG)
    notes = [w for w in back.warnings if "get pans interpolated" in w]
    assert len(notes) == 1, back.warnings
    count = len(frames)
    assert notes[0].startswith(
        f"visit {visits[3].name}: {CONFIG.topics.pan} logs the pan of "
        f"{count - len(unlogged)} of its {count} images; image(s) "
        f"{', '.join(map(str, unlogged))} have none"
    )


def test_a_fully_logged_mission_says_nothing(tmp_path: Path) -> None:
    mission = load_mission(TREE6, CONFIG)
    convert(mission, tmp_path / "m.mcap", "mcap", CONFIG)
    assert not [w for w in load_mission(tmp_path / "m.mcap", CONFIG).warnings if "interpolated" in w]
