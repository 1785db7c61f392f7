"""``pipetopo build-map --json`` names the visits whose burst does not close the circle."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import yaml
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.config import load_config
from pipetopo.layout import parse_layout
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission
from tests.simulate.conftest import LOOP_LAYOUT


def test_open_bursts_are_listed(tmp_path: Path) -> None:
    # Six images at 60° under a 90° field of view: a stalled servo leaves a 120° gap no image
    # bridges, so every second visit (repeat_frame_every: 2) cannot close its circle.
    overrides = [
        "simulate.camera.width=160",
        "simulate.camera.height=120",
        "simulate.capture.images=6",
        "simulate.capture.yaw_step_deg=60.0",
        "simulate.errors.repeat_frame_every=2",
    ]
    sim = simulate(parse_layout(yaml.safe_load(LOOP_LAYOUT)), load_config((), overrides), 6)
    sim = dataclasses.replace(sim, visits=sim.visits[:4])
    write_mission(sim, tmp_path / "m")
    stalled = [v.name for v in sim.visits if np.any(np.abs(np.diff(v.pans_deg)) < 1e-9)]
    assert stalled, "the fixture has stalled bursts"
    result = CliRunner().invoke(
        cli, ["-q", "build-map", str(tmp_path / "m"), "--out", str(tmp_path / "out"), "--json"]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["open_bursts"] == stalled
    assert json.loads((tmp_path / "out" / "reports" / "build_map.json").read_text())["open_bursts"] == stalled
