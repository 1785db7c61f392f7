"""The simulated robot's true motion: where it stops, how it turns and drives, and what its
range sensors see along the way.

:func:`drive_route` builds the timeline (each visit's stop, burst and turn, the drive along the
next pipe) as heading and path-length key points; :func:`range_log` casts the range sensors'
rays from the true pose at every sample time. Pure, seeded (:func:`stream_rng`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.config import SimulateConfig
from pipetopo.layout import Layout, wrap_deg
from pipetopo.simulate import sensors
from pipetopo.simulate.junction import JunctionScene
from pipetopo.simulate.route import Route
from pipetopo.simulate.simulated import STREAM_BURST_FAULT, STREAM_POSE, SimVisit, stream_rng

# The optical centre keeps at least this far inside the junction's core (m).
INSIDE_MARGIN_M = 0.005


def signed_deg(angle: float) -> float:
    """An angle in degrees mapped to (-180, 180]."""
    wrapped = wrap_deg(angle)
    return wrapped - 360.0 if wrapped > 180.0 else wrapped


def core_radius(scene: JunctionScene) -> float:
    widest = 0.5 * max(p.diameter_m for p in scene.pipes)
    return scene.chamber_radius_m if scene.chamber == "manhole" else widest


def footprints(layout: Layout, scenes: dict[str, JunctionScene]) -> dict[str, sensors.Footprint]:
    cores = {node_id: core_radius(scene) for node_id, scene in scenes.items()}
    result = {}
    for node_id in scenes:
        exits = layout.exits(node_id)
        result[node_id] = sensors.Footprint(
            core_radius_m=cores[node_id],
            headings_deg=np.array([e.heading_deg for e in exits]),
            radii_m=np.array([0.5 * e.pipe.diameter_m for e in exits]),
            lengths_m=np.array([e.pipe.length_m for e in exits]),
            beyond_m=np.array([cores.get(e.to, 0.5 * e.pipe.diameter_m) for e in exits]),
        )
    return result


@dataclass(frozen=True)
class Phase:
    """A stretch of the timeline spent in one junction's frame (for the range sensors)."""

    t0: float
    t1: float
    node: str
    start_xy: tuple[float, float]
    end_xy: tuple[float, float]
    heading_deg: float | None  # fixed ray heading while driving; None = the body's true yaw


def stop_poses(
    route: Route, scenes: dict[str, JunctionScene], settings: SimulateConfig, seed: int
) -> tuple[list[tuple[float, float]], np.ndarray]:
    """Where each stop really is (offset from the node centre, m, world axes) and the body's
    heading error there (deg), shape (visits,)."""
    errors = settings.errors
    rng = stream_rng(seed, STREAM_POSE)
    heading_errors = errors.arrival_heading_deg * rng.standard_normal(len(route.steps))
    offsets = []
    for step in route.steps:
        # The optical centre, ahead of the turning axis, must stay inside the junction.
        room = core_radius(scenes[step.node]) - settings.capture.axis_offset_m - INSIDE_MARGIN_M
        radius = max(min(errors.off_centre_m, room), 0.0) * math.sqrt(float(rng.random()))
        angle = 2.0 * math.pi * float(rng.random())
        offsets.append((radius * math.cos(angle), radius * math.sin(angle)))
    return offsets, heading_errors


def burst_faults(
    index: int, images: int, settings: SimulateConfig, seed: int
) -> tuple[int | None, int | None]:
    """Which image visit ``index`` drops and at which image its servo stalls (None = no fault)."""
    errors = settings.errors
    rng = stream_rng(seed, STREAM_BURST_FAULT, index)
    drop = stall = None
    if errors.drop_frame_every and (index + 1) % errors.drop_frame_every == 0:
        drop = int(rng.integers(1, images))
    if errors.repeat_frame_every and (index + 1) % errors.repeat_frame_every == 0:
        stall = int(rng.integers(1, images))
    return drop, stall


@dataclass(frozen=True)
class Timeline:
    """The robot's true motion: visits, heading and path-length key points, sensor phases."""

    visits: tuple[SimVisit, ...]
    yaw_keys: tuple[tuple[float, float], ...]  # (s, deg unwrapped, world frame)
    distance_keys: tuple[tuple[float, float], ...]  # (s, m cumulative)
    phases: tuple[Phase, ...]
    end_t: float


def _burst(
    index: int, capture_start: float, settings: SimulateConfig, pan_rng: np.random.Generator, seed: int
) -> tuple[tuple[float, ...], np.ndarray, tuple[float, ...] | None]:
    """Visit ``index``'s frame times (s), true pans (deg) and logged pans (deg, or None), with its
    dropped frame and servo stall (:func:`burst_faults`) applied."""
    errors, images = settings.errors, settings.capture.images
    frame_times = tuple(capture_start + i * settings.capture.image_time_s for i in range(images))
    steps_true = settings.capture.yaw_step_deg + errors.pan_step_deg * pan_rng.standard_normal(images - 1)
    drop, stall = burst_faults(index, images, settings, seed)
    if stall is not None:
        steps_true[stall - 1] = 0.0  # the view before is taken again; the rest a step short
    pans = np.concatenate([[0.0], np.cumsum(steps_true)])
    logged = None
    if settings.capture.log_pan:
        logged = tuple(float(p) for p in pans + errors.pan_log_deg * pan_rng.standard_normal(images))
    if drop is not None:
        # The frame is not written; the others keep their times and pans.
        frame_times = frame_times[:drop] + frame_times[drop + 1 :]
        pans = np.delete(pans, drop)
        logged = None if logged is None else logged[:drop] + logged[drop + 1 :]
    return frame_times, pans, logged


def drive_route(
    layout: Layout,
    route: Route,
    scenes: dict[str, JunctionScene],
    settings: SimulateConfig,
    offsets: list[tuple[float, float]],
    heading_errors: np.ndarray,
    pan_rng: np.random.Generator,
    seed: int = 0,
) -> Timeline:
    """Drive the route: stop, settle, take the burst, turn in place, drive the next pipe."""
    steps = route.steps
    count = len(steps)
    images = settings.capture.images
    yaw_keys: list[tuple[float, float]] = []
    distance_keys: list[tuple[float, float]] = [(0.0, 0.0)]
    phases: list[Phase] = []
    visits: list[SimVisit] = []
    width = max(4, len(str(count - 1)))
    t = 0.0
    yaw = route.start_heading_deg + float(heading_errors[0])
    travelled = 0.0
    driven = 0.0
    for k, step in enumerate(steps):
        node = layout.node(step.node)
        if k == 0:
            body = yaw
            yaw_keys.append((0.0, body))
            arrive_t = 0.0
        else:
            # Drive ended aligned with the pipe; the stop adds the arrival heading error.
            arrive_t = t
            body = yaw + float(heading_errors[k])
            yaw_keys.append((t + 0.5 * settings.capture.settle_time_s, body))
        capture_start = arrive_t + settings.capture.settle_time_s
        frame_times, pans, logged = _burst(k, capture_start, settings, pan_rng, seed)
        done = capture_start + images * settings.capture.image_time_s
        yaw_keys.append((done, body))
        visits.append(
            SimVisit(
                name=f"{k:0{width}d}",
                index=k,
                node=node.id,
                arrive_via=step.arrive_via,
                leave_via=step.leave_via,
                frame_times_s=frame_times,
                pans_deg=tuple(float(p) for p in pans),
                pans_logged_deg=logged,
                body_heading_deg=body,
                offset_m=offsets[k],
                distance_m=driven,
                scene=scenes[node.id],
            )
        )
        t = done
        if step.leave_via is None:
            phases.append(Phase(arrive_t, t, node.id, offsets[k], offsets[k], None))
            break
        pipe = layout.pipe(step.leave_via)
        leave_heading = pipe.heading_at(node.id)
        turn = signed_deg(leave_heading - body)
        turn_end = t + abs(turn) / settings.motion.turn_rate_deg_s
        yaw_keys.append((turn_end, body + turn))
        phases.append(Phase(arrive_t, turn_end, node.id, offsets[k], offsets[k], None))
        target = pipe.other_end(node.id)
        arrive_heading = pipe.heading_at(target)
        u_a = (math.cos(math.radians(leave_heading)), math.sin(math.radians(leave_heading)))
        u_b = (math.cos(math.radians(arrive_heading)), math.sin(math.radians(arrive_heading)))
        off_a, off_b = offsets[k], offsets[k + 1]
        along_a = off_a[0] * u_a[0] + off_a[1] * u_a[1]
        along_b = off_b[0] * u_b[0] + off_b[1] * u_b[1]
        driven = max(pipe.length_m - along_a - along_b, 1e-3)
        drive_end = turn_end + driven / settings.motion.drive_speed_m_s
        yaw = body + turn + signed_deg(arrive_heading + 180.0 - leave_heading)
        yaw_keys.append((drive_end, yaw))
        distance_keys.extend([(turn_end, travelled), (drive_end, travelled + driven)])
        travelled += driven
        middle = 0.5 * (turn_end + drive_end)
        half = 0.5 * driven
        # First half seen in the departure junction's frame, second half in the arrival's.
        phases.append(
            Phase(
                turn_end,
                middle,
                node.id,
                off_a,
                (off_a[0] + half * u_a[0], off_a[1] + half * u_a[1]),
                leave_heading,
            )
        )
        phases.append(
            Phase(
                middle,
                drive_end,
                target,
                (off_b[0] + half * u_b[0], off_b[1] + half * u_b[1]),
                off_b,
                wrap_deg(arrive_heading + 180.0),
            )
        )
        t = drive_end
    end_t = t
    distance_keys.append((end_t, travelled))
    return Timeline(tuple(visits), tuple(yaw_keys), tuple(distance_keys), tuple(phases), end_t)


def range_log(
    phases: Sequence[Phase],
    footprints: dict[str, sensors.Footprint],
    key_t: np.ndarray,
    key_yaw: np.ndarray,
    end_t: float,
    settings: SimulateConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """range.csv: front, left and right rays from the true pose at every sample time."""
    t = sensors.sample_times(end_t, settings.logs.range_rate_hz)
    starts = np.array([p.t0 for p in phases])
    which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(phases) - 1)
    # ``which`` is sorted: each phase's samples are one slice.
    first = np.searchsorted(which, np.arange(len(phases)), side="left")
    last = np.searchsorted(which, np.arange(len(phases)), side="right")
    origin = np.empty((t.size, 2))
    heading = np.interp(t, key_t, key_yaw)
    node_names = list(footprints)
    code = {name: i for i, name in enumerate(node_names)}
    node_of = np.empty(t.size, dtype=np.int64)
    for index, phase in enumerate(phases):
        rows = slice(int(first[index]), int(last[index]))
        if rows.start == rows.stop:
            continue
        span = max(phase.t1 - phase.t0, 1e-9)
        fraction = np.clip((t[rows] - phase.t0) / span, 0.0, 1.0)[:, None]
        origin[rows] = np.array(phase.start_xy) * (1.0 - fraction) + np.array(phase.end_xy) * fraction
        if phase.heading_deg is not None:
            heading[rows] = phase.heading_deg
        node_of[rows] = code[phase.node]
    true = np.empty((t.size, 3))
    order = np.argsort(node_of, kind="stable")
    groups = np.split(order, np.flatnonzero(np.diff(node_of[order])) + 1)
    turns = np.array([0.0, 90.0, -90.0])
    for rows in groups:
        if rows.size == 0:
            continue
        footprint = footprints[node_names[int(node_of[rows[0]])]]
        # Front, left and right rays of every sample in one call.
        origins = np.repeat(origin[rows], 3, axis=0)
        directions = (heading[rows][:, None] + turns[None, :]).reshape(-1)
        true[rows] = sensors.cast_rays(footprint, origins, directions).reshape(-1, 3)
    return t, sensors.add_range_noise(true, settings.errors, settings.logs.range_max_m, rng)
