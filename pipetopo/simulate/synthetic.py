"""Observation-level simulation: what identification would see on a route through a layout.

Rendering images is the faithful test of the whole pipeline; this module is the cheap one, for
identification alone at any scale (thousands of visits in a second). From a layout and a route it
draws per-visit observations with the errors a real robot has (exit heading noise and missed
exits, IMU drift and noise, odometry scale error and noise, heading error on arrival) and an
appearance model in which look-alike junctions (same exit count) score nearly as high as true
revisits. Pure and deterministic for a seed.

Routes: any route of :mod:`pipetopo.simulate.route` (``exploration_route``, ``random_route``,
the drives the renderer uses) is simulated as it is; :func:`route_explore` (a random depth-first
exploration) and :func:`route_wander` (a bounded joystick drive) are two more drives, as visit
lists of (node, pipe arrived by).

Frames: the layout's world frame is rotated and shifted into the mission frame so that the robot
starts at the origin facing heading 0, as the IMU defines it.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.angles import wrap180, wrap360
from pipetopo.layout import Layout
from pipetopo.mapping.observe import VisitObservation
from pipetopo.simulate.route import Route, RouteStep

__all__ = [
    "SensorErrors",
    "Stop",
    "SyntheticAppearance",
    "SyntheticMission",
    "route_explore",
    "route_wander",
    "score_assignment",
    "simulate_observations",
    "stops",
]

Stop = tuple[str, str | None]  # (node id, pipe arrived by; None for the first visit)


def route_explore(layout: Layout, seed: int, start: str | None = None) -> list[Stop]:
    """A depth-first exploration that picks unexplored pipes at random (not the right-most rule).

    The robot turns back when it reaches a node already visited, backtracks when a node has no
    unexplored pipe, and ends back at the start: every pipe is driven at least once.

    Parameters
    ----------
    layout
        The network.
    seed
        Seed of the choices.
    start
        First node (default: the layout's entry).

    Returns
    -------
    list of (node, pipe)
        The visits in order with the pipe each was reached by.
    """
    rng = np.random.default_rng(seed)
    current = start or layout.entry.id
    route: list[Stop] = [(current, None)]
    visited = {current}
    explored: set[str] = set()
    stack: list[tuple[str, str]] = []  # (node we came from, pipe) to backtrack along
    while True:
        options = [e for e in layout.exits(current) if e.pipe.id not in explored]
        if options:
            chosen = options[int(rng.integers(len(options)))]
            explored.add(chosen.pipe.id)
            route.append((chosen.to, chosen.pipe.id))
            if chosen.to in visited:
                route.append((current, chosen.pipe.id))  # loop closed: turn back
                continue
            visited.add(chosen.to)
            stack.append((current, chosen.pipe.id))
            current = chosen.to
            continue
        if not stack:
            return route
        parent, pipe = stack.pop()
        route.append((parent, pipe))
        current = parent


def route_wander(layout: Layout, seed: int, visits: int, start: str | None = None) -> list[Stop]:
    """A joystick-like drive: random pipes, preferring unexplored ones, for a number of visits."""
    rng = np.random.default_rng(seed)
    current = start or layout.entry.id
    route: list[Stop] = [(current, None)]
    explored: set[str] = set()
    while len(route) < visits:
        exits = layout.exits(current)
        fresh = [e for e in exits if e.pipe.id not in explored]
        pool = fresh if fresh and rng.random() < 0.8 else list(exits)
        chosen = pool[int(rng.integers(len(pool)))]
        explored.add(chosen.pipe.id)
        route.append((chosen.to, chosen.pipe.id))
        current = chosen.to
    return route


@dataclass(frozen=True)
class SensorErrors:
    """Errors of the simulated robot (standard deviations unless said otherwise).

    Attributes
    ----------
    exit_sigma_deg
        Exit heading noise (deg).
    miss_probability
        Chance that an exit is not detected at a visit (a visit keeps at least one).
    arrival_sigma_deg
        Body heading error on arrival at a junction (deg).
    imu_drift_deg_per_s
        IMU heading drift rate (deg/s), a random sign per mission.
    imu_walk_deg_per_sqrt_s
        IMU random-walk drift (deg/sqrt(s)).
    imu_noise_deg
        Heading noise of one reading (deg).
    odometry_scale
        Odometry scale error, fraction (a random sign per mission).
    odometry_sigma_per_sqrt_m
        Odometry noise (m/sqrt(m)).
    speed_m_s
        Driving speed (m/s).
    capture_s
        Time spent at each junction (s).
    merge_deg
        Exits closer than this are seen as one (as an exit detector merges them) (deg).
    appearance_same, appearance_lookalike, appearance_different
        Mean and standard deviation of the similarity of two visits of one junction, of two
        junctions with the same exit count, of two junctions of different shape.
    """

    exit_sigma_deg: float = 1.5
    miss_probability: float = 0.0
    arrival_sigma_deg: float = 5.0
    imu_drift_deg_per_s: float = 0.005
    imu_walk_deg_per_sqrt_s: float = 0.02
    imu_noise_deg: float = 0.3
    odometry_scale: float = 0.02
    odometry_sigma_per_sqrt_m: float = 0.02
    speed_m_s: float = 0.2
    capture_s: float = 15.0
    merge_deg: float = 12.0
    appearance_same: tuple[float, float] = (0.6, 0.12)
    appearance_lookalike: tuple[float, float] = (0.45, 0.15)
    appearance_different: tuple[float, float] = (0.25, 0.08)


@dataclass(frozen=True)
class SyntheticMission:
    """Observations of a simulated route and their truth.

    Attributes
    ----------
    observations
        One per visit.
    truth
        The layout node of each visit.
    appearance
        The appearance model (similarity between visits).
    mission_rotation_deg, mission_origin
        World -> mission frame: mission = R(-rotation) (world - origin).
    """

    observations: tuple[VisitObservation, ...]
    truth: tuple[str, ...]
    appearance: SyntheticAppearance
    mission_rotation_deg: float
    mission_origin: tuple[float, float]


class SyntheticAppearance:
    """Pairwise visit similarity drawn per pair, deterministic for the seed."""

    def __init__(
        self,
        truth: Sequence[str],
        shapes: Sequence[int],
        drift_deg: Sequence[float],
        errors: SensorErrors,
        seed: int,
    ):
        self.truth = list(truth)
        self.shapes = list(shapes)
        self.drift = list(drift_deg)
        self.errors = errors
        self.seed = seed

    def similarity(self, i: int, j: int) -> tuple[float, float]:
        a, b = min(i, j), max(i, j)
        digest = hashlib.blake2b(f"{self.seed}:{a}:{b}".encode(), digest_size=8).digest()
        rng = np.random.default_rng(int.from_bytes(digest, "little"))
        if self.truth[i] == self.truth[j]:
            mean, sigma = self.errors.appearance_same
        elif self.shapes[i] == self.shapes[j]:
            mean, sigma = self.errors.appearance_lookalike
        else:
            mean, sigma = self.errors.appearance_different
        score = float(np.clip(rng.normal(mean, sigma), -1.0, 1.0))
        # Headings of visit i carry drift[i]; adding drift[j] - drift[i] lines them up with j.
        rotation = wrap180(self.drift[j] - self.drift[i] + float(rng.normal(0.0, 1.0)))
        if self.truth[i] != self.truth[j]:
            rotation = float(rng.uniform(-180.0, 180.0))
        return score, rotation


@dataclass
class _Robot:
    """The simulated robot between visits: clock (s), random-walk drift (deg), odometry (m)."""

    layout: Layout
    errors: SensorErrors
    rng: np.random.Generator
    drift_rate: float  # deg/s
    scale: float  # odometry scale
    rotation: float  # world -> mission frame (deg)
    origin: tuple[float, float]  # world position of the mission origin (m)
    t: float = 0.0
    walk: float = 0.0
    cumulative: float = 0.0

    def to_mission(self, x: float, y: float) -> tuple[float, float]:
        cos_r, sin_r = math.cos(math.radians(-self.rotation)), math.sin(math.radians(-self.rotation))
        dx, dy = x - self.origin[0], y - self.origin[1]
        return cos_r * dx - sin_r * dy, sin_r * dx + cos_r * dy

    def drive(
        self, previous: str, node_id: str, pipe_id: str
    ) -> tuple[float, tuple[float, float], float, float, float]:
        """One drive: (odometry distance m, displacement m, leave and arrive heading deg, body
        heading on arrival deg), all in the mission frame with the IMU's drift."""
        layout, errors, rng, rotation = self.layout, self.errors, self.rng, self.rotation
        pipe = layout.pipe(pipe_id)
        travel = pipe.length_m / errors.speed_m_s
        leave_true = pipe.heading_at(previous) - rotation
        arrive_true = pipe.heading_at(node_id) + 180.0 - rotation
        drift_leave = self.drift_rate * self.t + self.walk
        self.t += travel
        self.walk += errors.imu_walk_deg_per_sqrt_s * math.sqrt(travel) * float(rng.normal())
        drift_arrive = self.drift_rate * self.t + self.walk
        measured = pipe.length_m * self.scale + errors.odometry_sigma_per_sqrt_m * math.sqrt(
            pipe.length_m
        ) * float(rng.normal())
        distance = max(0.0, measured)
        self.cumulative += distance
        a = self.to_mission(layout.node(previous).x, layout.node(previous).y)
        b = self.to_mission(layout.node(node_id).x, layout.node(node_id).y)
        chord = math.hypot(b[0] - a[0], b[1] - a[1])
        chord_heading = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
        reach = distance * chord / pipe.length_m if pipe.length_m > 0 else 0.0
        h = math.radians(chord_heading + 0.5 * (drift_leave + drift_arrive))
        displacement = (reach * math.cos(h), reach * math.sin(h))
        leave = leave_true + drift_leave + float(rng.normal(0.0, 1.0))
        arrive = arrive_true + drift_arrive + float(rng.normal(0.0, 1.0))
        body = arrive_true + float(rng.normal(0.0, errors.arrival_sigma_deg))
        return distance, displacement, leave, arrive, body


def stops(route: Route | Sequence[Stop | RouteStep]) -> list[Stop]:
    """(node, pipe arrived by) of every visit, from a :class:`~pipetopo.simulate.route.Route`,
    its steps, or (node, pipe) pairs."""
    steps = route.steps if isinstance(route, Route) else route
    return [(s.node, s.arrive_via) if isinstance(s, RouteStep) else s for s in steps]


def simulate_observations(
    layout: Layout,
    route: Route | Sequence[Stop | RouteStep],
    errors: SensorErrors,
    seed: int,
    imu: bool = True,
    odometry: bool = True,
) -> SyntheticMission:
    """Draw the observations of a route.

    Parameters
    ----------
    layout
        The network (world frame).
    route
        The visits: a :class:`~pipetopo.simulate.route.Route` or its steps, or (node, pipe
        arrived by) pairs such as :func:`route_explore` gives.
    errors
        The robot's errors.
    seed
        Seed of the draws.
    imu, odometry
        Whether the robot logged them (without, the fields stay None).

    Returns
    -------
    SyntheticMission
    """
    visits = stops(route)
    if not visits:
        raise ValueError("a route needs at least one visit")
    rng = np.random.default_rng(seed)
    drift_rate = errors.imu_drift_deg_per_s * (1.0 if rng.random() < 0.5 else -1.0)
    scale = 1.0 + errors.odometry_scale * (1.0 if rng.random() < 0.5 else -1.0)
    start = layout.node(visits[0][0])
    exits0 = layout.exits_deg(start.id)
    # The robot starts facing its first exit (any fixed choice defines the mission frame).
    rotation = exits0[0] if exits0 else 0.0
    origin = (start.x, start.y)
    robot = _Robot(layout, errors, rng, drift_rate, scale, rotation, origin)
    observations: list[VisitObservation] = []
    drifts: list[float] = []
    shapes: list[int] = []
    previous: str | None = None
    for index, (node_id, pipe_id) in enumerate(visits):
        distance = displacement = leave = arrive = None
        if pipe_id is None:
            body = 0.0
        else:
            assert previous is not None
            distance, displacement, leave, arrive, body = robot.drive(previous, node_id, pipe_id)
        t, cumulative = robot.t, robot.cumulative
        drift = drift_rate * t + robot.walk
        true_exits = [wrap360(e - rotation) for e in layout.exits_deg(node_id)]
        seen = [e for e in true_exits if rng.random() >= errors.miss_probability] or true_exits[:1]
        noisy = sorted(wrap360(e + drift + float(rng.normal(0.0, errors.exit_sigma_deg))) for e in seen)
        exits = _merge(noisy, errors.merge_deg)
        heading = body + drift + float(rng.normal(0.0, errors.imu_noise_deg))
        observations.append(
            VisitObservation(
                visit=f"{index:04d}",
                index=index,
                exits_deg=tuple(exits) if imu else tuple(wrap360(e - heading) for e in exits),
                heading_deg=heading if imu else None,
                time_s=t,
                distance_m=distance if odometry else None,
                odometry_m=cumulative if odometry else None,
                displacement_m=displacement if (imu and odometry) else None,
                leave_heading_deg=leave if imu else None,
                arrive_heading_deg=arrive if imu else None,
            )
        )
        drifts.append(drift if imu else drift - heading)
        shapes.append(len(true_exits))
        robot.t += errors.capture_s
        previous = node_id
    truth = tuple(step[0] for step in visits)
    appearance = SyntheticAppearance(truth, shapes, drifts, errors, seed)
    return SyntheticMission(tuple(observations), truth, appearance, rotation, origin)


def _merge(headings: list[float], within_deg: float) -> list[float]:
    """Sorted headings with runs closer than ``within_deg`` (cyclically) replaced by their mean."""
    if len(headings) < 2 or within_deg <= 0.0:
        return headings
    groups: list[list[float]] = [[headings[0]]]
    for h in headings[1:]:
        if h - groups[-1][-1] < within_deg:
            groups[-1].append(h)
        else:
            groups.append([h])
    if len(groups) > 1 and headings[0] + 360.0 - groups[-1][-1] < within_deg:
        groups[0] = [g - 360.0 for g in groups.pop()] + groups[0]
    return sorted(wrap360(sum(g) / len(g)) for g in groups)


def score_assignment(truth: Sequence[str], assignment: Sequence[int]) -> tuple[int, bool]:
    """Visits identified correctly and whether the whole assignment is right.

    A visit is correct when its decision matches the truth: new exactly when its junction was
    not visited before, and otherwise the node of the junction's first visit.

    Returns
    -------
    (correct, exact)
        Number of correct visits; whether all are.
    """
    if len(truth) != len(assignment):
        raise ValueError(f"{len(truth)} truth visits but {len(assignment)} assigned")
    node_of_truth: dict[str, int] = {}
    truth_of_node: dict[int, str] = {}
    correct = 0
    for true, node in zip(truth, assignment, strict=True):
        if true not in node_of_truth and node not in truth_of_node:
            node_of_truth[true] = node
            truth_of_node[node] = true
            correct += 1
        elif node_of_truth.get(true) == node:
            correct += 1
        else:
            truth_of_node.setdefault(node, true)
            node_of_truth.setdefault(true, node)
    return correct, correct == len(truth)
