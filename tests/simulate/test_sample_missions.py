"""The committed sample missions: they load, fit their truth, stay small, and their recipe holds."""

from __future__ import annotations

import importlib.util

import pytest
import yaml

from pipetopo.config import load_config
from pipetopo.layout import load_layout
from pipetopo.mission import load_mission
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import csv_text, frames_csv, log_columns, mission_yaml
from tests.conftest import REPO

SAMPLES = REPO / "sample_missions"
LIMIT_BYTES = 5_000_000


def recipes() -> dict:
    spec = importlib.util.spec_from_file_location("sample_missions_make", SAMPLES / "make.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module.RECIPES


def test_sample_missions_are_small() -> None:
    total = sum(p.stat().st_size for name in recipes() for p in (SAMPLES / name).rglob("*") if p.is_file())
    assert 0 < total <= LIMIT_BYTES


@pytest.mark.parametrize("name", sorted(recipes()))
def test_sample_mission_loads_and_fits_its_truth(name: str) -> None:
    mission = load_mission(SAMPLES / name)
    truth = yaml.safe_load((SAMPLES / name / "truth.yaml").read_text())
    layout = load_layout(SAMPLES / name / truth["layout"])
    layout_file, seed, presets, overrides = recipes()[name]
    assert layout == load_layout(SAMPLES / layout_file)
    assert len(mission.visits) == len(truth["visits"]) == 2 * len(layout.pipes) + 1
    assert mission.warnings == ()
    # The recipe still makes these logs and this truth (images aside: they are the renderer's).
    sim = simulate(layout, load_config(presets, overrides), seed)
    assert yaml.safe_load((SAMPLES / name / "truth.yaml").read_text()) == yaml.safe_load(
        yaml.safe_dump(sim.truth())
    )
    for log, columns in log_columns(sim).items():
        assert (SAMPLES / name / log).read_text() == csv_text(columns), log
    assert yaml.safe_load((SAMPLES / name / "mission.yaml").read_text()) == mission_yaml(sim)
    first = sim.visits[0]
    files = [f.source.path.name for f in mission.visits[0].frames]
    assert (SAMPLES / name / "junctions" / first.name / "frames.csv").read_text() == frames_csv(first, files)
