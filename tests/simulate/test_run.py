"""The simulated robot: truth matches the route, logs agree with the truth within the errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipetopo.layout import Layout, load_layout, parse_layout, wrap_deg
from pipetopo.mission import load_mission
from pipetopo.simulate import sensors
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.route import exploration_route
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission
from tests.simulate.conftest import LOOP_LAYOUT, config_with, stand_in_render

NO_ERRORS = [
    f"simulate.errors.{key}=0.0"
    for key in (
        "off_centre_m",
        "arrival_heading_deg",
        "pan_step_deg",
        "pan_log_deg",
        "imu_bias_deg_s",
        "imu_random_walk_deg_sqrt_s",
        "imu_noise_deg",
        "odometry_scale",
        "odometry_noise_m_sqrt_m",
        "range_noise_m",
    )
]


def gap_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def written(layout: Layout, tmp_path: Path, *overrides: str, seed: int = 3, presets=()):
    config = config_with(*overrides, presets=presets)
    sim = simulate(layout, config, seed, renderer=stand_in_render)
    write_mission(sim, tmp_path / "mission")
    truth = yaml.safe_load((tmp_path / "mission" / "truth.yaml").read_text())
    return sim, load_mission(tmp_path / "mission"), truth, config


def test_truth_matches_the_route(loop_layout: Layout, tmp_path: Path) -> None:
    _, mission, truth, _ = written(loop_layout, tmp_path)
    route = exploration_route(loop_layout)
    assert truth["format"] == "pipetopo.truth/1" and truth["layout"] == "layout.yaml"
    assert tuple(truth["visits"]) == route.nodes
    assert [v.name for v in mission.visits] == [v["visit"] for v in truth["visit_truth"]]
    for step, record in zip(route.steps, truth["visit_truth"], strict=True):
        assert (record["node"], record["arrive_via"], record["leave_via"]) == (
            step.node,
            step.arrive_via,
            step.leave_via,
        )
    # The layout beside the truth is the one simulated.
    assert load_layout(tmp_path / "mission" / truth["layout"]) == loop_layout
    assert mission.warnings == ()


def test_truth_geometry_in_the_mission_frame(loop_layout: Layout, tmp_path: Path) -> None:
    _, _, truth, config = written(loop_layout, tmp_path)
    errors = config.simulate.errors
    frame = truth["mission_frame"]
    records = truth["visit_truth"]
    assert records[0]["body_heading_deg"] == 0.0 and frame["origin_node"] == "A"
    for record in records:
        node = loop_layout.node(record["node"])
        expected = sorted(wrap_deg(h - frame["heading_deg"]) for h in loop_layout.exits_deg(node.id))
        assert record["exits_deg"] == pytest.approx(expected, abs=1e-5)
        offset = np.array(record["offset_m"])
        assert np.linalg.norm(offset) <= errors.off_centre_m + 1e-6
        relative = np.array(record["position_m"]) - np.array(record["node_position_m"])
        assert relative == pytest.approx(offset, abs=2e-6)
        if record["arrive_via"] is not None:
            # The robot faces away from the pipe it came by, up to its arrival heading error.
            facing = record["entry_heading_deg"] + 180.0
            assert gap_deg(facing, record["body_heading_deg"]) <= 5 * errors.arrival_heading_deg
            assert record["arrive_via"] in record["exit_pipes"]
    # Node positions in the mission frame keep the layout's distances.
    first = np.array(records[0]["node_position_m"])
    assert first == pytest.approx([0.0, 0.0], abs=1e-9)
    b = next(r for r in records if r["node"] == "B")
    assert np.linalg.norm(np.array(b["node_position_m"])) == pytest.approx(3.0, abs=1e-5)


@pytest.mark.parametrize("preset", ["sim-easy", "sim-realistic", "sim-hard"])
def test_imu_and_odometry_agree_with_truth_within_the_errors(tmp_path: Path, preset: str) -> None:
    layout = random_layout(7, 1, 5)
    _, mission, truth, config = written(layout, tmp_path, presets=[preset], seed=11)
    errors = config.simulate.errors
    records = truth["visit_truth"]
    for visit, record in zip(mission.visits, records, strict=True):
        t = visit.start_time
        heading = mission.visit_heading_deg(visit)
        budget = (
            4 * errors.imu_bias_deg_s * t
            + 5 * errors.imu_random_walk_deg_sqrt_s * math.sqrt(t)
            + 8 * errors.imu_noise_deg
            + 1e-3
        )
        assert abs(heading - record["body_heading_unwrapped_deg"]) <= budget, (visit.name, preset)
        if visit.index == 0:
            continue
        true_distance = record["distance_m"]
        pipe = layout.pipe(record["arrive_via"])
        # The true path is the pipe length, give or take the two off-centre stops.
        assert abs(true_distance - pipe.length_m) <= 2 * errors.off_centre_m + 1e-6
        measured = mission.distance_since_previous_m(visit)
        odometry_budget = (
            4 * errors.odometry_scale * true_distance
            + 5 * errors.odometry_noise_m_sqrt_m * math.sqrt(true_distance)
            + 1e-3
        )
        assert abs(measured - true_distance) <= odometry_budget, (visit.name, preset)


def test_without_errors_the_logs_are_exact(loop_layout: Layout, tmp_path: Path) -> None:
    _, mission, truth, _ = written(loop_layout, tmp_path, *NO_ERRORS)
    for visit, record in zip(mission.visits, truth["visit_truth"], strict=True):
        heading = mission.visit_heading_deg(visit)
        assert heading == pytest.approx(record["body_heading_unwrapped_deg"], abs=1e-4)
        assert record["offset_m"] == [0.0, 0.0]
        if visit.index:
            length = loop_layout.pipe(record["arrive_via"]).length_m
            assert mission.distance_since_previous_m(visit) == pytest.approx(length, abs=1e-4)
        # Pans are the nominal steps exactly, and logged.
        assert list(visit.pans_deg) == pytest.approx([60.0 * i for i in range(6)], abs=1e-4)
        assert all(f.pan_logged for f in visit.frames)


@pytest.mark.parametrize("variant", ["quaternion", "gyro_z"])
def test_imu_variants_read_back_as_the_same_heading(
    loop_layout: Layout, tmp_path: Path, variant: str
) -> None:
    _, reference, _, _ = written(loop_layout, tmp_path / "yaw")
    _, other, _, _ = written(loop_layout, tmp_path / variant, f"simulate.logs.imu={variant}")
    header = (tmp_path / variant / "mission" / "imu.csv").read_text().splitlines()[0]
    assert header == ("t,qw,qx,qy,qz" if variant == "quaternion" else "t,gyro_z_rad_s")
    # Central-difference rates integrated by the reader's trapezoid rule lose a little.
    tolerance = 1e-3 if variant == "quaternion" else 0.1
    for a, b in zip(reference.visits, other.visits, strict=True):
        assert other.visit_heading_deg(b) == pytest.approx(reference.visit_heading_deg(a), abs=tolerance)


def test_renderer_gets_the_actual_pose(loop_layout: Layout) -> None:
    calls = []

    def spy(scene, camera, robot_xy_m, body_heading_deg, pans_deg, axis_offset_m, settings, rng):
        calls.append((scene, robot_xy_m, body_heading_deg, tuple(pans_deg), axis_offset_m))
        return stand_in_render(
            scene, camera, robot_xy_m, body_heading_deg, pans_deg, axis_offset_m, settings, rng
        )

    config = config_with()
    sim = simulate(loop_layout, config, 5, renderer=spy)
    truth = sim.truth()
    for visit, record in zip(sim.visits, truth["visit_truth"], strict=True):
        images = sim.images(visit)
        assert len(images) == 6 and images[0].shape == (48, 64)
        scene, xy, body, pans, axis = calls[-1]
        assert xy == visit.offset_m and axis == config.simulate.capture.axis_offset_m
        # World-frame pose: the mission frame rotated back.
        assert gap_deg(body - sim.mission_heading_deg, record["body_heading_deg"]) < 1e-5
        assert pans == pytest.approx(record["pans_deg"], abs=1e-5)
        world_exits = sorted(wrap_deg(p.heading_deg) for p in scene.pipes)
        assert world_exits == pytest.approx(sorted(loop_layout.exits_deg(visit.node)))
        # Off-centre by its offset, within the configured maximum.
        assert math.hypot(*xy) <= config.simulate.errors.off_centre_m + 1e-12
    # Pan errors: true pans differ from the nominal steps, and the log differs from the truth.
    assert any(abs(p - 60.0 * i) > 1e-3 for v in sim.visits for i, p in enumerate(v.pans_deg))


def test_random_route_and_unlogged_pans(tmp_path: Path) -> None:
    layout = random_layout(8, 2, 6)
    sim, mission, truth, _ = written(
        layout, tmp_path, "simulate.route.rule=random", "simulate.capture.log_pan=false"
    )
    assert truth["route_rule"] == "random"
    assert tuple(truth["visits"]) == sim.route.nodes != exploration_route(layout).nodes
    driven = {r["leave_via"] for r in truth["visit_truth"]} - {None}
    assert driven == {p.id for p in layout.pipes}
    assert not any(f.pan_logged for v in mission.visits for f in v.frames)
    assert (tmp_path / "mission" / "junctions" / "0000" / "frames.csv").read_text().startswith("file,t\n")


def test_look_alikes_share_all_but_texture(tmp_path: Path) -> None:
    layout = random_layout(30, 6, 2)
    sim = simulate(layout, config_with("simulate.scene.lookalike_fraction=1.0"), 1, renderer=stand_in_render)
    nodes = sim.truth()["nodes"]
    copies = [(node_id, look) for node_id, look in nodes.items() if look["lookalike_of"]]
    assert len(copies) >= 5
    for node_id, look in copies:
        original = nodes[look["lookalike_of"]]
        assert (look["material"], look["sediment"], look["joint_spacing_m"], look["chamber"]) == (
            original["material"],
            original["sediment"],
            original["joint_spacing_m"],
            original["chamber"],
        )
        assert look["texture_seed"] != original["texture_seed"]
        assert layout.degree(node_id) == layout.degree(look["lookalike_of"])
    manholes = [n.id for n in layout.nodes if n.kind == "manhole"]
    assert all(nodes[m]["chamber"] == "manhole" for m in manholes)


def test_range_rays_see_the_true_pipe_walls() -> None:
    # A straight run: pipe east 3 m (far junction core 0.1 m) and west 2 m, diameter 0.2 m.
    footprint = sensors.Footprint(
        core_radius_m=0.1,
        headings_deg=np.array([0.0, 180.0]),
        radii_m=np.array([0.1, 0.1]),
        lengths_m=np.array([3.0, 2.0]),
        beyond_m=np.array([0.1, 0.1]),
    )
    origin = np.array([[1.0, 0.03], [1.0, 0.03], [1.0, 0.03], [-0.5, 0.0]])
    heading = np.array([0.0, 90.0, 270.0, 180.0])
    ranges = sensors.cast_rays(footprint, origin, heading)
    assert ranges == pytest.approx([2.0 + 0.1, 0.07, 0.13, 1.5 + 0.1])
    # A dead end: a pipe north; facing south the ray meets the fitting's rounded cap.
    cap = sensors.Footprint(0.1, np.array([90.0]), np.array([0.1]), np.array([4.0]), np.array([0.1]))
    assert sensors.cast_rays(cap, np.array([[0.0, 0.02]]), np.array([270.0])) == pytest.approx([0.12])


def test_range_log_marks_no_return_beyond_the_maximum(loop_layout: Layout, tmp_path: Path) -> None:
    _, mission, _, _ = written(loop_layout, tmp_path, "simulate.logs.range_max_m=1.0")
    front = mission.range.front_m
    assert np.isnan(front).any() and np.nanmax(front) <= 1.0 + 0.05
    # Side ranges inside a 0.2 m pipe are short.
    assert np.nanmedian(mission.range.left_m) < 0.2


def test_parallel_curved_pipes_are_driven_and_seen(tmp_path: Path) -> None:
    data = yaml.safe_load(LOOP_LAYOUT)
    # A second, curved pipe between B and D, leaving B at 30° and D at 150°.
    data["pipes"].append(
        {
            "id": "P7",
            "from": "B",
            "to": "D",
            "diameter_m": 0.15,
            "length_m": 3.4,
            "heading_from_deg": 30.0,
            "heading_to_deg": 150.0,
        }
    )
    layout = parse_layout(data)
    _, mission, truth, _ = written(layout, tmp_path)
    assert sum(r["arrive_via"] == "P7" for r in truth["visit_truth"]) == 2
    d = next(r for r in truth["visit_truth"] if r["node"] == "D")
    assert len(d["exits_deg"]) == 4 and "P7" in d["exit_pipes"]
    assert len(mission.visits) == 2 * len(layout.pipes) + 1


def test_epanet_layout_with_curved_pipes(shared_data: Path, tmp_path: Path) -> None:
    net3 = load_layout(shared_data / "layouts" / "epanet-net3.yaml")
    _, mission, truth, config = written(net3, tmp_path)
    assert set(truth["visits"]) == {n.id for n in net3.nodes}
    assert len(mission.visits) == 2 * len(net3.pipes) + 1
    sigma = config.simulate.errors.arrival_heading_deg
    for record in truth["visit_truth"][1:]:
        # Arriving by a curved pipe, the robot faces along the pipe's own end direction.
        pipe = net3.pipe(record["arrive_via"])
        facing = pipe.heading_at(record["node"]) + 180.0 - truth["mission_frame"]["heading_deg"]
        assert gap_deg(facing, record["body_heading_deg"]) <= 5 * sigma
        assert abs(record["distance_m"] - pipe.length_m) <= 2 * config.simulate.errors.off_centre_m + 1e-6
    # Anytown has 7-way nodes: every one of its scenes is drawable, and the route covers it.
    anytown = load_layout(shared_data / "layouts" / "epanet-anytown.yaml")
    sim = simulate(anytown, config, 1, renderer=stand_in_render)
    assert max(len(anytown.exits(n.id)) for n in anytown.nodes) == 7
    assert {v.node for v in sim.visits} == {n.id for n in anytown.nodes}


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        # Before: the config took these and simulate refused them (or the other way round).
        ("capture.image_time_s", 0.0, "greater than 0"),
        ("capture.settle_time_s", 0.0, "greater than 0"),
        ("camera.occluded_bottom", 1.0, "at most 0.8"),  # a mission.yaml may say no more
        ("camera.hfov_deg", 175.0, "at most 170.0,"),  # the mission reader's 2 x MAX_HALF_FOV_DEG
        ("output.jpeg_quality", 0, "at least 1"),
        ("logs.imu_rate_hz", -1.0, "greater than 0"),
    ],
)
def test_the_config_and_the_simulator_keep_one_rule(key: str, value: float, words: str) -> None:
    from dataclasses import replace

    from pipetopo.config import default_config, load_config
    from pipetopo.errors import ConfigError
    from pipetopo.simulate.run import check_settings

    with pytest.raises(ConfigError, match=rf"'simulate\.{key}' must be {words}") as from_config:
        load_config(overrides=[f"simulate.{key}={value}"])
    section, name = key.split(".")
    settings = default_config().simulate
    bad = replace(settings, **{section: replace(getattr(settings, section), **{name: value})})
    with pytest.raises(ConfigError) as from_simulator:  # a section made without the loader
        check_settings(bad)
    assert str(from_simulator.value) == str(from_config.value)


def test_the_config_bounds_edges_pass_the_simulator_and_the_mission_reader() -> None:
    from pipetopo.config import load_config
    from pipetopo.mission.bounds import MAX_OCCLUDED
    from pipetopo.simulate.run import check_settings

    edges = ["simulate.camera.occluded_bottom=0.8", "simulate.output.jpeg_quality=1"]
    check_settings(load_config(overrides=edges).simulate)  # accepted by the config: simulated
    assert MAX_OCCLUDED == 0.8  # the config's bound is the mission reader's
