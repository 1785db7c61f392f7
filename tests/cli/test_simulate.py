"""``pipetopo simulate``'s options: bad values are usage errors (exit 2), never internal ones."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.layout import layout_to_geojson, load_layout
from tests.conftest import REPO

TREE6 = REPO / "sample_missions" / "tree6" / "layout.yaml"


def test_a_negative_seed_is_a_usage_error(tmp_path: Path) -> None:
    # Before: numpy's SeedSequence refused it mid-run, "internal error", exit 3.
    result = CliRunner().invoke(cli, ["simulate", str(TREE6), "--out", str(tmp_path / "m"), "--seed", "-1"])
    assert result.exit_code == 2, result.output
    assert "--seed" in result.stderr and "x>=0" in result.stderr
    assert not (tmp_path / "m").exists()


def test_settings_pipetopo_could_not_map_are_refused_before_anything_is_written(tmp_path: Path) -> None:
    # Before: rc 0 and 11 visits of one image each, every one of which build-map then failed.
    out = tmp_path / "m"
    result = CliRunner().invoke(
        cli, ["simulate", str(TREE6), "--out", str(out), "--set", "simulate.capture.images=1"]
    )
    assert result.exit_code == 2, result.output
    assert result.stderr.count("\n") == 1
    assert result.stderr.startswith("error: 'simulate.capture.images': 1 image(s) of 30° steps")
    assert "cannot cover 360°" in result.stderr and not out.exists()


def test_a_burst_that_does_not_close_is_simulated(tmp_path: Path) -> None:
    # Before: refused (exit 2, "no visit's panorama could close"), though validate accepts the
    # mission and build-map maps tree6 from it exactly (open panoramas). (R3B 1)
    out = tmp_path / "m"
    small = ["simulate.camera.width=64", "simulate.camera.height=48", "simulate.capture.images=10"]
    result = CliRunner().invoke(
        cli, ["simulate", str(TREE6), "--out", str(out), "-q", *[a for s in small for a in ("--set", s)]]
    )
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (out / "junctions" / "0000").iterdir())[-2:] == ["009.png", "frames.csv"]


def test_a_bag_whose_bursts_would_split_is_refused_naming_the_setting(tmp_path: Path) -> None:
    # Before: every image was rendered, then exit 2 naming a temporary folder that was gone
    # (".m.zxbwrhp7.folder/mission: visit 0000: images 0 (t=1 s) and 1 (t=5 s) ..."). (R3B 6)
    out = tmp_path / "m"
    args = ["simulate", str(TREE6), "--out", str(out), "--format", "rosbag2"]
    result = CliRunner().invoke(cli, [*args, "--set", "simulate.capture.image_time_s=4"])
    assert result.exit_code == 2, result.output
    assert result.stderr.count("\n") == 1
    assert result.stderr.startswith("error: 'simulate.capture.image_time_s': images 4 s apart")
    assert "mission.visit_gap_s (3 s)" in result.stderr and ".folder" not in result.stderr
    assert list(tmp_path.iterdir()) == []


def _lonlat_survey(path: Path) -> None:
    """tree6's layout as a GIS export: placed at (430000, 433000) m of British National Grid,
    written in RFC 7946 lon/lat degrees (as the hostile user's lonlat.geojson)."""
    import pyproj

    to_lonlat = pyproj.Transformer.from_crs("EPSG:27700", "EPSG:4326", always_xy=True)
    data = layout_to_geojson(load_layout(TREE6))
    for feature in data["features"]:
        geometry = feature["geometry"]
        points = [geometry["coordinates"]] if geometry["type"] == "Point" else geometry["coordinates"]
        for point in points:
            point[0], point[1] = to_lonlat.transform(430000.0 + point[0], 433000.0 + point[1])
        for key in ("length_m", "heading_from_deg", "heading_to_deg"):
            feature["properties"].pop(key, None)
    path.write_text(json.dumps(data))


def test_a_lonlat_geojson_is_simulated_with_crs(tmp_path: Path) -> None:
    # Before: told to "give --crs", simulate answered "No such option '--crs'" (hu3 D7).
    pytest.importorskip("pyproj")
    survey, out = tmp_path / "lonlat.geojson", tmp_path / "m"
    _lonlat_survey(survey)
    small = ["simulate.camera.width=64", "simulate.camera.height=48", "simulate.capture.images=6"]
    small.append("simulate.capture.yaw_step_deg=60")
    args = ["simulate", str(survey), "--out", str(out), *(a for o in small for a in ("--set", o))]
    refused = CliRunner().invoke(cli, args)
    assert refused.exit_code == 2 and "give --crs EPSG:NNNN" in refused.stderr
    result = CliRunner().invoke(cli, [*args, "--crs", "EPSG:27700"])
    assert result.exit_code == 0, result.output
    written = {n["id"]: n for n in yaml.safe_load((out / "layout.yaml").read_text())["nodes"]}
    for node in load_layout(TREE6).nodes:  # the survey's metres, back to within a millimetre
        assert abs(written[node.id]["x"] - 430000.0 - node.x) < 1e-3
        assert abs(written[node.id]["y"] - 433000.0 - node.y) < 1e-3
    assert CliRunner().invoke(cli, ["validate", str(out)]).exit_code == 0
