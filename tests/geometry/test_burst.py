"""Bursts that break their capture pattern: pans from capture times, repeated images, a wide search.

Every case is checked against the true pans it was made with; the rendered cases also against
the true exits of the scene.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from pipetopo.config import StitchConfig, default_config, load_config
from pipetopo.errors import ConfigError
from pipetopo.geometry import burst, detect_exits, stitch
from pipetopo.geometry.ncc import PairAlignment
from pipetopo.mission import load_mission
from pipetopo.mission.model import Camera
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.render import render_burst
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission
from tests.geometry.scenes import heading_errors, random_scene
from tests.geometry.synthetic import burst as synthetic_burst
from tests.geometry.synthetic import world_texture
from tests.simulate.conftest import LOOP_LAYOUT, stand_in_render

STEP_S = 0.5


@pytest.fixture(scope="module")
def config() -> StitchConfig:
    # The wide search is off by default (configs/default.yaml says why); these tests exercise it.
    return dataclasses.replace(default_config().stitch, wide_search=True)


@pytest.fixture(scope="module")
def world() -> np.ndarray:
    return world_texture(np.random.default_rng(21))


def _faulty(
    images: int, drop: int | None = None, stall: int | None = None, sigma: float = 0.4, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True pans, capture times and the pans the mission reader gives (``i * step``) of a burst
    with a dropped frame and/or a stalled servo."""
    rng = np.random.default_rng(seed)
    step = 360.0 / images
    steps = step + rng.normal(0.0, sigma, images - 1)
    if stall is not None:
        steps[stall - 1] = 0.0
    true = np.concatenate([[0.0], np.cumsum(steps)])
    times = np.arange(images) * STEP_S + 100.0
    if drop is not None:
        true, times = np.delete(true, drop), np.delete(times, drop)
    return true, times, np.arange(true.size) * step


def test_time_step_counts() -> None:
    counts, problem = burst.time_step_counts([0.0, 0.5, 1.0, 2.0, 2.5], 0.25)
    assert counts.tolist() == [1, 1, 2, 1] and problem is None
    assert burst.time_step_counts(np.arange(6) * 0.5, 0.25)[0].tolist() == [1] * 5
    irregular, problem = burst.time_step_counts([0.0, 0.5, 1.0, 1.8, 2.3], 0.25)
    assert irregular is None and "irregular" in problem
    assert burst.time_step_counts(None, 0.25) == (None, None)
    assert burst.time_step_counts([0.0, 1.0, float("nan")], 0.25) == (None, None)


def test_plan_takes_pans_from_times_and_repeats(config: StitchConfig) -> None:
    rng = np.random.default_rng(3)
    pans = np.arange(6) * 30.0
    times = [0.0, 0.5, 1.5, 2.0, 2.5, 3.0]  # a frame dropped between images 1 and 2
    plan = burst.plan_burst(pans, times, False, None, range(6), config)
    assert plan.pans_deg.tolist() == [0.0, 30.0, 90.0, 120.0, 150.0, 180.0]
    assert plan.kept == tuple(range(6)) and any("1 frame(s) dropped" in w for w in plan.warnings)
    # Image 3 repeats image 2: left out, and every later image is one step back.
    bands = {i: rng.normal(size=(20, 200)) for i in range(6)}
    bands[3] = bands[2] + 0.1 * rng.normal(size=(20, 200))
    plan = burst.plan_burst(pans, None, False, bands, range(6), config)
    assert plan.repeats == ((3, 2),) and plan.kept == (0, 1, 2, 4, 5)
    assert plan.pans_deg.tolist() == [0.0, 30.0, 60.0, 60.0, 90.0, 120.0]
    # Logged pans that did not move are a stall, whatever the images; logged pans stay as they are.
    logged = np.array([0.0, 30.1, 59.9, 59.93, 90.2, 120.0])
    plan = burst.plan_burst(logged, times, True, None, range(6), config)
    assert plan.repeats == ((3, 2),) and plan.pans_deg.tolist() == [0.0, 30.1, 59.9, 59.9, 90.2, 120.0]


def _pairs(steps: list[float], ncc: list[float]) -> list[PairAlignment]:
    return [PairAlignment(s, c, c >= 0.2) for s, c in zip(steps, ncc, strict=True)]


def test_chance_peaks_do_not_overrule_the_pattern(config: StitchConfig) -> None:
    """A dark burst: weak and missing matches, chance peaks elsewhere; the nominal steps stand
    and the burst is not taken for a broken one."""
    nominal = np.full(12, 30.0)
    pairs = _pairs(
        [30.0, 28.9, 30.0, 31.2, 30.0, 29.4, 30.8, 30.0, 29.1, 30.0, 30.6, 29.9],
        [0.3, 0.25, 0.1, 0.28, 0.12, 0.35, 0.3, 0.15, 0.33, 0.1, 0.27, 0.3],
    )
    # Chance peaks a little above the windowed ones, some far from the nominal step, closing
    # the loop only together with a gap.
    found = [[PairAlignment(30.0 + 17.0 * ((k % 3) - 1), 0.36, True)] for k in range(12)]
    found[2] = [PairAlignment(47.9, 0.38, True), PairAlignment(14.7, 0.28, True)]
    check = burst.judge_pattern(pairs, nominal, found, 1.0, 70.0, config)
    assert check.steps is None and not check.broken
    # Without the search the same evidence gives the same verdict.
    off = dataclasses.replace(config, wide_search=False)
    assert burst.judge_pattern(pairs, nominal, found, 1.0, 70.0, off) == check


def test_strong_matches_overrule_the_pattern(config: StitchConfig) -> None:
    """A dropped frame without capture times (11 images, nominal 30° steps): the pair across
    the drop has a strong 60° match and the closing pair a strong 30° one."""
    true = [30.2, 29.8, 30.1, 60.3, 29.7, 30.0, 30.4, 29.6, 30.1, 29.9, 29.9]
    nominal = np.array([30.0] * 10 + [60.0])
    ncc = [0.8, 0.75, 0.82, 0.15, 0.79, 0.8, 0.77, 0.81, 0.78, 0.8, 0.12]
    pairs = _pairs([s if c > 0.2 else n for s, c, n in zip(true, ncc, nominal, strict=True)], ncc)
    found: list[list[PairAlignment]] = [[] for _ in true]
    found[3] = [PairAlignment(60.3, 0.7, True), PairAlignment(12.0, 0.3, True)]
    found[10] = [PairAlignment(29.9, 0.74, True)]
    check = burst.judge_pattern(pairs, nominal, found, 1.0, 70.0, config)
    assert check.broken and check.steps is not None
    assert np.allclose([p.step_deg for p in check.steps], true)
    # Switched off, the search still says the pattern broke (the burst is flagged), steps unchanged.
    off_config = dataclasses.replace(config, wide_search=False)
    off = burst.judge_pattern(pairs, nominal, found, 1.0, 70.0, off_config)
    assert off.broken and off.steps is None
    # A strong match cannot be made a gap: with the drop pair's match gone and the closing
    # pair matched, nothing closes the loop but a gap at a confident pair; the steps stand.
    found[3] = []
    check = burst.judge_pattern(pairs, nominal, found, 1.0, 70.0, config)
    assert check.broken and (
        check.steps is None
        or all(
            new is old or not old.measured or old.ncc < config.wide_min_ncc
            for new, old in zip(check.steps, pairs, strict=True)
        )
    )


@pytest.mark.parametrize(
    "images, drop, stall, times",
    [
        (12, 5, None, True),
        (12, 5, None, False),
        (12, None, 4, True),
        (12, None, 11, False),
        (36, 20, None, False),
        (36, None, 9, True),
        (12, 3, 8, True),
    ],
)
def test_broken_bursts_get_their_true_yaws(
    world: np.ndarray, config: StitchConfig, images: int, drop: int | None, stall: int | None, times: bool
) -> None:
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    true, stamps, given = _faulty(images, drop, stall, seed=images + (drop or 0) + (stall or 0))
    body = 40.0
    panorama = stitch.run(
        synthetic_burst(world, camera, body, true),
        given,
        camera,
        body,
        config,
        "b",
        times_s=stamps if times else None,
    )
    errors = np.abs(np.array(panorama.image_yaw_deg) - true)
    assert np.max(errors) < 0.3
    assert panorama.closes_circle and panorama.weight == 1.0
    assert panorama.warnings, "a broken pattern is said"
    if stall is not None:
        written = stall - int(drop is not None and drop < stall)
        said = [w for w in panorama.warnings if f"image {written} repeats image {written - 1}" in w]
        # An overlay in every image looks like a repeat too (HU4 D3): the warning names the bound.
        assert said and "stitch.repeat_ncc" in said[0]
    elif not times:
        assert any("wide search" in w for w in panorama.warnings)


def test_without_the_evidence_the_pattern_is_a_step_off(world: np.ndarray, config: StitchConfig) -> None:
    """The same dropped-frame burst with the evidence switched off is off by a step (the fault is real)."""
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    true, _, given = _faulty(12, drop=5, seed=5)
    before = dataclasses.replace(config, wide_search=False)
    panorama = stitch.run(synthetic_burst(world, camera, 0.0, true), given, camera, 0.0, before, "b")
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) > 10.0
    assert not panorama.closes_circle and panorama.weight == before.open_burst_weight


def test_a_burst_that_cannot_close_is_flagged(world: np.ndarray, config: StitchConfig) -> None:
    # Six images at 60° and a 90° field of view: a stall leaves a 120° gap no image can bridge.
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    true, stamps, given = _faulty(6, stall=3, sigma=0.3, seed=2)
    panorama = stitch.run(
        synthetic_burst(world, camera, 10.0, true), given, camera, 10.0, config, "s", times_s=stamps
    )
    assert not panorama.closes_circle and panorama.weight == config.open_burst_weight
    assert any("does not close the circle" in w for w in panorama.warnings)
    # The yaws the evidence gives are still right; only the gap is unseen.
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5
    # A dropped frame without capture times: nothing says where the 120° gap is but the
    # matches of the other steps, which leave the gap what they do not cover.
    dropped, _, nominal = _faulty(6, drop=2, sigma=0.3, seed=4)
    panorama = stitch.run(synthetic_burst(world, camera, 10.0, dropped), nominal, camera, 10.0, config, "d")
    assert not panorama.closes_circle and any("a gap of" in w for w in panorama.warnings)
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - dropped)) < 0.5
    # The same with logged pans (the encoder saw the stall): no error on non-monotonic pans.
    logged = true + np.array([0.0, 0.02, -0.03, -0.04, 0.01, 0.0])
    panorama = stitch.run(
        synthetic_burst(world, camera, 10.0, true), logged, camera, 10.0, config, "s", pan_logged=True
    )
    assert not panorama.closes_circle
    assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5


def test_good_bursts_close(world: np.ndarray, config: StitchConfig) -> None:
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    true, stamps, given = _faulty(12, sigma=0.5, seed=8)
    panorama = stitch.run(
        synthetic_burst(world, camera, 0.0, true), given, camera, 0.0, config, "g", times_s=stamps
    )
    assert panorama.closes_circle and panorama.weight == 1.0 and panorama.warnings == ()


@pytest.mark.parametrize("seed, drop, stall", [(31, 7, None), (32, None, 5)])
def test_rendered_broken_bursts_keep_their_exits(
    config: StitchConfig, seed: int, drop: int | None, stall: int | None
) -> None:
    rng = np.random.default_rng(seed)
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
    scene = random_scene(rng, exits=3)
    true, stamps, given = _faulty(12, drop, stall, sigma=0.3, seed=seed)
    body = float(scene.pipes[0].heading_deg + 180.0)
    images = render_burst(scene, camera, (0.01, -0.01), body, true, 0.0, default_config().render, rng)
    for times in (stamps, None):
        panorama = stitch.run(images, given, camera, body, config, "r", times_s=times)
        assert np.max(np.abs(np.array(panorama.image_yaw_deg) - true)) < 0.5
        found = detect_exits.run(panorama, default_config().exits, body + 180.0)
        errors, missed, spurious = heading_errors(
            np.array(found.headings_deg), np.mod([p.heading_deg for p in scene.pipes], 360.0)
        )
        assert missed == 0 and spurious == 0 and np.max(errors) < 3.0


def test_simulated_missions_break_the_pattern_every_nth_burst(tmp_path) -> None:
    from pipetopo.layout import parse_layout

    layout = parse_layout(yaml.safe_load(LOOP_LAYOUT))
    tiny = [
        "simulate.camera.width=64",
        "simulate.camera.height=48",
        "simulate.capture.images=6",
        "simulate.capture.yaw_step_deg=60.0",
    ]
    clean = simulate(layout, load_config((), tiny), 4, renderer=stand_in_render)
    faulty_config = load_config(
        (), [*tiny, "simulate.errors.drop_frame_every=3", "simulate.errors.repeat_frame_every=2"]
    )
    faulty = simulate(layout, faulty_config, 4, renderer=stand_in_render)
    step_s = faulty_config.simulate.capture.image_time_s
    for index, (a, b) in enumerate(zip(clean.visits, faulty.visits, strict=True)):
        dropped = (index + 1) % 3 == 0
        stalled = (index + 1) % 2 == 0
        assert len(b.pans_deg) == 6 - dropped and len(b.frame_times_s) == len(b.pans_deg)
        assert len(b.pans_logged_deg) == len(b.pans_deg)
        gaps = np.round(np.diff(b.frame_times_s) / step_s).astype(int)
        # A dropped frame leaves a two-step gap in the times (none when it was the last image).
        assert set(gaps.tolist()) <= ({1, 2} if dropped else {1})
        assert gaps.sum() == (4 if dropped and max(gaps) == 1 else 5)
        assert set(b.frame_times_s) <= set(a.frame_times_s)
        repeated = int(np.sum(np.abs(np.diff(b.pans_deg)) < 1e-9))
        assert repeated <= int(stalled)
        if stalled and not dropped:
            assert repeated == 1 and b.pans_deg[-1] < a.pans_deg[-1] - 50.0
        if not dropped and not stalled:
            assert b.pans_deg == a.pans_deg and b.frame_times_s == a.frame_times_s
    # truth.yaml records the true pans of the frames written, frames.csv their times.
    write_mission(faulty, tmp_path / "m")
    truth = yaml.safe_load((tmp_path / "m" / "truth.yaml").read_text())
    mission = load_mission(tmp_path / "m")
    for visit, sim_visit, record in zip(mission.visits, faulty.visits, truth["visit_truth"], strict=True):
        assert len(visit.frames) == len(record["pans_deg"]) == len(sim_visit.pans_deg)
        assert np.allclose(record["pans_deg"], sim_visit.pans_deg, atol=1e-6)
        assert np.allclose([f.t for f in visit.frames], sim_visit.frame_times_s, atol=1e-4)
    with pytest.raises(ConfigError, match="images' >= 3"):
        simulate(
            layout,
            load_config((), [*tiny, "simulate.capture.images=2", "simulate.errors.drop_frame_every=1"]),
            0,
            renderer=stand_in_render,
        )


def test_mission_records_flag_a_burst_that_cannot_close(tmp_path) -> None:
    """Through the reader and the geometry stage: a stalled 6 x 60° burst cannot close its circle
    (a 120° gap, 90° field of view); its record says so with a lower weight, the others do not."""
    from pipetopo.io.outputs import OutputFolder
    from pipetopo.layout import parse_layout
    from pipetopo.pipeline import process_visits

    layout = parse_layout(yaml.safe_load(LOOP_LAYOUT))
    overrides = [
        "simulate.camera.width=160",
        "simulate.camera.height=120",
        "simulate.capture.images=6",
        "simulate.capture.yaw_step_deg=60.0",
        "simulate.errors.repeat_frame_every=2",
    ]
    config = load_config((), overrides)
    sim = simulate(layout, config, 6)
    sim = dataclasses.replace(sim, visits=sim.visits[:4])
    write_mission(sim, tmp_path / "m")
    mission = load_mission(tmp_path / "m")
    out = OutputFolder(tmp_path / "out")
    results = process_visits(mission, config, out, stages=("stitch",))
    for index, result in enumerate(results):
        stalled = (index + 1) % 2 == 0
        record = yaml.safe_load(out.visit_record(result.visit, "stitch").read_text())
        assert record["closes_circle"] is (not stalled) and result.panorama.closes_circle is (not stalled)
        assert record["weight"] == (config.stitch.open_burst_weight if stalled else 1.0)
        if stalled:
            assert any("stalled" in w for w in record["warnings"])
            assert any("does not close the circle" in w for w in record["warnings"])
        true = np.asarray(sim.visits[index].pans_deg)
        assert np.max(np.abs(np.array(result.panorama.image_yaw_deg) - true)) < 1.0


def test_dark_noisy_bursts_keep_their_pattern_and_close() -> None:
    """sim-hard renders (dark, noisy, off-axis optics, unlogged pans): their weak matches and the
    near walls' parallax fail the nominal check often, but no burst is changed or flagged."""
    config = load_config(("sim-hard",))
    sim = simulate(random_layout(4, 0, 103), config, 103)
    nominal_only = dataclasses.replace(config.stitch, wide_search=False)
    checked = 0
    for visit in sim.visits[:4]:
        images = sim.images(visit)
        pans = np.arange(len(images)) * config.simulate.capture.yaw_step_deg
        runs = [
            stitch.run(
                images,
                pans,
                sim.camera,
                visit.body_heading_deg,
                c,
                visit.name,
                axis_offset_m=sim.capture.axis_offset_m,
                times_s=visit.frame_times_s,
            )
            for c in (config.stitch, nominal_only)
        ]
        assert runs[0].closes_circle and runs[0].weight == 1.0
        assert not any("wide search" in w or "contradict" in w for w in runs[0].warnings)
        assert runs[0].image_yaw_deg == runs[1].image_yaw_deg
        checked += any("no reliable match" in w or "loop residual" in w for w in runs[0].warnings)
    assert checked, "the fixture exercises the failed nominal check"
