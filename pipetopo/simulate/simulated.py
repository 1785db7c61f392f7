"""The simulated mission as :func:`pipetopo.simulate.run.simulate` returns it: every stop, the
logs, how each node looks, and the truth file; images rendered on request.

Randomness: one seeded stream per purpose (:func:`stream_rng`), so the same layout,
configuration and seed give the same mission, byte for byte. Frames as in
:mod:`pipetopo.simulate.run` (the layout's "world" frame for the truth of the scene, the
mission frame for what pipetopo estimates).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipetopo.config import RenderConfig, SimulateConfig
from pipetopo.layout import Layout, wrap_deg
from pipetopo.mission.model import Camera, CaptureSettings
from pipetopo.simulate.junction import JunctionScene
from pipetopo.simulate.route import Route

# Independent random streams, one per purpose (SeedSequence spawn keys).
STREAM_ROUTE, STREAM_POSE, STREAM_PAN, STREAM_IMU, STREAM_ODOMETRY, STREAM_RANGE, STREAM_RENDER = range(7)
# Broken capture patterns (errors.drop_frame_every, repeat_frame_every), one stream per visit.
STREAM_BURST_FAULT = 7

Renderer = Callable[..., list[np.ndarray]]


def stream_rng(seed: int, stream: int, *more: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), stream, *more]))


@dataclass(frozen=True)
class SimVisit:
    """One simulated stop: where the robot really was and what it logged.

    Attributes
    ----------
    name
        Visit folder name (``0000`` ...).
    index
        Position in the mission, from 0.
    node, arrive_via, leave_via
        The layout node and the pipes it came and leaves by (None at the ends).
    frame_times_s
        Capture time of each image written (s, mission clock), shape (images,), less a dropped
        frame (``errors.drop_frame_every``).
    pans_deg
        True camera pan of each image written relative to the body (deg, + = counter-clockwise).
    pans_logged_deg
        The pans as logged (with encoder error), or None when pans are not logged.
    body_heading_deg
        True body heading during the capture (deg, world frame, unwrapped along the mission).
    offset_m
        Turning axis position relative to the node centre (m, world frame axes).
    distance_m
        True path length driven since the previous visit (m; 0 for the first).
    scene
        The junction as the renderer draws it (pipes in world-frame headings).
    """

    name: str
    index: int
    node: str
    arrive_via: str | None
    leave_via: str | None
    frame_times_s: tuple[float, ...]
    pans_deg: tuple[float, ...]
    pans_logged_deg: tuple[float, ...] | None
    body_heading_deg: float
    offset_m: tuple[float, float]
    distance_m: float
    scene: JunctionScene

    @property
    def start_time_s(self) -> float:
        return self.frame_times_s[0]


@dataclass(frozen=True)
class NodeLook:
    """How one node of the layout looks (recorded in truth.yaml).

    Attributes
    ----------
    material, texture_seed, chamber, sediment, joint_spacing_m
        As in :class:`~pipetopo.simulate.render.JunctionScene`.
    lookalike_of
        The earlier node of the same exit pattern whose material, sediment and joints this
        one copies (only the texture differs), or None.
    """

    material: str
    texture_seed: int
    chamber: str
    sediment: float
    joint_spacing_m: float
    lookalike_of: str | None


@dataclass(frozen=True)
class SimulatedMission:
    """A whole simulated mission, images rendered on request.

    Attributes
    ----------
    name, robot
        For mission.yaml.
    seed
        The seed it was made with.
    layout, route
        The network and the route driven.
    camera, capture
        The junction camera and its turning (as written to mission.yaml).
    visits
        Every stop, in order.
    looks
        Per node id, how it looks.
    mission_heading_deg, origin_m
        The mission frame in the world frame: heading of its x axis (deg) and its origin (m).
    imu
        imu.csv's columns (name, values), in order.
    odometry_t_s, odometry_m
        odometry.csv (s; m), shape (n,) each.
    range_t_s, range_m
        range.csv: times (s), shape (n,), and front, left, right ranges (m, NaN = no
        return), shape (n, 3).
    settings
        The ``simulate`` configuration.
    render_settings
        The ``render`` configuration.
    """

    name: str
    robot: str
    seed: int
    layout: Layout
    route: Route
    camera: Camera
    capture: CaptureSettings
    visits: tuple[SimVisit, ...]
    looks: dict[str, NodeLook]
    mission_heading_deg: float
    origin_m: tuple[float, float]
    imu: tuple[tuple[str, np.ndarray], ...]
    odometry_t_s: np.ndarray
    odometry_m: np.ndarray
    range_t_s: np.ndarray
    range_m: np.ndarray
    settings: SimulateConfig
    render_settings: RenderConfig
    renderer: Renderer | None = field(default=None, repr=False, compare=False)

    def images(self, visit: SimVisit) -> list[np.ndarray]:
        """Render one visit's burst from the camera's actual poses.

        Returns
        -------
        list of ndarray, each (camera.height, camera.width) uint8
            In capture order. The same visit always gives the same images.
        """
        renderer = self.renderer
        if renderer is None:
            from pipetopo.simulate.render import render_burst

            renderer = render_burst
        return renderer(
            visit.scene,
            self.camera,
            visit.offset_m,
            visit.body_heading_deg,
            visit.pans_deg,
            self.capture.axis_offset_m,
            self.render_settings,
            stream_rng(self.seed, STREAM_RENDER, visit.index),
        )

    def to_mission_heading(self, world_deg: float) -> float:
        """A world-frame heading in the mission frame (deg, [0, 360))."""
        return wrap_deg(world_deg - self.mission_heading_deg)

    def to_mission_xy(self, world_xy: tuple[float, float]) -> tuple[float, float]:
        """A world-frame position (m) in the mission frame (m)."""
        return self._rotate((world_xy[0] - self.origin_m[0], world_xy[1] - self.origin_m[1]))

    def truth(self, layout_file: str = "layout.yaml") -> dict[str, Any]:
        """truth.yaml's content (contract section 3 plus per-visit truth).

        Extra keys beyond ``format``, ``layout``, ``visits``: ``seed``, ``mission_frame``
        (the mission frame in the layout's), ``visit_truth`` (per visit, mission frame:
        true exits and the pipes they lead into, the entry pipe's heading, body heading,
        position of the turning axis and of the node, off-centre offset, pans, distance
        driven since the previous visit) and ``nodes`` (each node's look).
        """
        entries = []
        start_heading = self.visits[0].body_heading_deg
        for visit in self.visits:
            node = self.layout.node(visit.node)
            exits = sorted(
                (self.to_mission_heading(e.heading_deg), e.pipe.id, e.to) for e in self.layout.exits(node.id)
            )
            offset = self._rotate(visit.offset_m)
            axis = self.to_mission_xy((node.x + visit.offset_m[0], node.y + visit.offset_m[1]))
            entry = None
            if visit.arrive_via is not None:
                entry = self.to_mission_heading(self.layout.pipe(visit.arrive_via).heading_at(node.id))
            entries.append(
                {
                    "visit": visit.name,
                    "node": visit.node,
                    "arrive_via": visit.arrive_via,
                    "leave_via": visit.leave_via,
                    "start_time_s": truth_value(visit.start_time_s),
                    "body_heading_deg": truth_value(
                        wrap_deg(visit.body_heading_deg - self.mission_heading_deg)
                    ),
                    "body_heading_unwrapped_deg": truth_value(visit.body_heading_deg - start_heading),
                    "entry_heading_deg": None if entry is None else truth_value(entry),
                    "exits_deg": [truth_value(h) for h, _, _ in exits],
                    "exit_pipes": [p for _, p, _ in exits],
                    "exit_nodes": [n for _, _, n in exits],
                    "position_m": [truth_value(axis[0]), truth_value(axis[1])],
                    "node_position_m": [truth_value(v) for v in self.to_mission_xy((node.x, node.y))],
                    "offset_m": [truth_value(offset[0]), truth_value(offset[1])],
                    "pans_deg": [truth_value(p) for p in visit.pans_deg],
                    "distance_m": truth_value(visit.distance_m),
                }
            )
        return {
            "format": "pipetopo.truth/1",
            "layout": layout_file,
            "visits": [v.node for v in self.visits],
            "seed": self.seed,
            "route_rule": self.route.rule,
            "mission_frame": {
                "origin_node": self.visits[0].node,
                "origin_m": [truth_value(self.origin_m[0]), truth_value(self.origin_m[1])],
                "heading_deg": truth_value(self.mission_heading_deg),
            },
            "visit_truth": entries,
            "nodes": {
                node_id: {
                    "material": look.material,
                    "texture_seed": look.texture_seed,
                    "chamber": look.chamber,
                    "sediment": truth_value(look.sediment),
                    "joint_spacing_m": look.joint_spacing_m,
                    "lookalike_of": look.lookalike_of,
                }
                for node_id, look in self.looks.items()
            },
        }

    def _rotate(self, vector: tuple[float, float]) -> tuple[float, float]:
        """A world-frame vector in the mission frame's axes."""
        angle = math.radians(self.mission_heading_deg)
        c, s = math.cos(angle), math.sin(angle)
        return (c * vector[0] + s * vector[1], -s * vector[0] + c * vector[1])


def truth_value(value: float) -> float:
    """Rounded for the truth file: 1e-6 of a unit is far below any error we measure."""
    rounded = round(float(value), 6)
    return 0.0 if rounded == 0.0 else rounded
