"""What a bag cannot hold is refused by saying what is wrong: which visit, which images, when."""

from __future__ import annotations

import dataclasses
import itertools
import re
from pathlib import Path

import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from tests.conftest import REPO

CONFIG = default_config().mission
TREE6 = REPO / "sample_missions" / "tree6"


def _with_visits(mission, visits):
    return dataclasses.replace(mission, visits=tuple(visits))


def test_images_out_of_time_order_are_named_with_their_times(tmp_path: Path) -> None:
    mission = load_mission(TREE6, CONFIG)
    visits = list(mission.visits)
    frames = list(visits[2].frames)
    late, early = frames[3].t, frames[4].t
    frames[3], frames[4] = dataclasses.replace(frames[3], t=early), dataclasses.replace(frames[4], t=late)
    visits[2] = dataclasses.replace(visits[2], frames=tuple(frames))
    with pytest.raises(MissionError) as caught:
        convert(_with_visits(mission, visits), tmp_path / "a.mcap", "mcap", CONFIG)
    message = caught.value.message
    assert f"visit {visits[2].name}" in message and "not in time order" in message
    assert f"image 4 at t={late:.9g} s comes before image 3 at t={early:.9g} s" in message
    assert CONFIG.topics.image_compressed in message
    assert not (tmp_path / "a.mcap").exists()


def test_visits_out_of_time_order_are_named_with_their_spans(tmp_path: Path) -> None:
    mission = load_mission(TREE6, CONFIG)
    v = mission.visits
    with pytest.raises(MissionError) as caught:
        convert(_with_visits(mission, (v[0], v[2], v[1], *v[3:])), tmp_path / "b", "rosbag2", CONFIG)
    message = caught.value.message
    assert message.startswith("visits are not in time order")
    assert f"visit {v[1].name} (t={v[1].frames[0].t:.9g} to {v[1].frames[-1].t:.9g} s)" in message
    assert f"visit {v[2].name} (t={v[2].frames[0].t:.9g} to {v[2].frames[-1].t:.9g} s)" in message
    assert "merge" not in message and not re.search(r"-\d", message.split("(t=")[0])


def test_a_gap_inside_a_visit_names_the_two_images(tmp_path: Path) -> None:
    mission = load_mission(TREE6, CONFIG)
    frames = mission.visits[0].frames
    steps = [b.t - a.t for a, b in itertools.pairwise(frames)]
    config = dataclasses.replace(CONFIG, visit_gap_s=max(steps) - 1e-3)
    widest = steps.index(max(steps))
    with pytest.raises(
        MissionError,
        match=rf"visit {mission.visits[0].name}: images {widest} "
        rf"\(t=.* s\) and {widest + 1} .* apart, more than visit_gap_s",
    ):
        convert(mission, tmp_path / "c.mcap", "mcap", config)
