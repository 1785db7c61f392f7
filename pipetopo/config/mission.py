"""Sections of how a mission is read: ``mission`` and its MCAP topics.

Field docs live in ``configs/default.yaml``, next to the values.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipetopo.config.bounds import positive


@dataclass(frozen=True)
class McapTopics:
    """Topic names of the MCAP (ROS 2) mission form."""

    image_compressed: str
    image_raw: str
    camera_info: str
    pan: str
    imu: str
    odometry: str
    range_front: str
    range_left: str
    range_right: str


@dataclass(frozen=True)
class MissionConfig:
    """How a mission is read."""

    visit_gap_s: float = positive()
    max_image_pixels: int = positive()
    max_visit_pixels: int = positive()
    max_chunk_bytes: int = positive()
    topics: McapTopics
