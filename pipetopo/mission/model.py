"""The mission model: typed, frozen records of one robot run (contract section 1).

Nothing here reads files except :meth:`Frame.load`, which decodes one image on request, so a
mission of 100,000 images costs a few hundred bytes per image until its pixels are needed.

Frames and units: metres, seconds; headings in degrees, counter-clockwise seen from above, in
the mission frame (x along the robot's heading at the mission start) unless a name says
otherwise (``_rad``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np

from pipetopo.mission import logs
from pipetopo.mission.images import ImageMode, ImageSource, decode_grey
from pipetopo.mission.logs import HeadingLog, OdometryLog, RangeLog
from pipetopo.text import utf8_text


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics of the junction camera.

    Attributes
    ----------
    width, height
        Image size in pixels.
    fx, fy, cx, cy
        Focal lengths and principal point in pixels (pixel centres at integer coordinates).
    distortion
        OpenCV distortion coefficients ``k1 k2 p1 p2 k3`` (4, 5, 8, 12 or 14 values).
    occluded_bottom
        Fraction of image rows, from the bottom, hidden by the robot body (0 to < 1).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    occluded_bottom: float = 0.0

    @classmethod
    def from_hfov(
        cls,
        width: int,
        height: int,
        hfov_deg: float,
        distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0),
        occluded_bottom: float = 0.0,
    ) -> Camera:
        """A camera with square pixels and the principal point at the image centre.

        Parameters
        ----------
        width, height
            Image size in pixels.
        hfov_deg
            Horizontal field of view in degrees, 0 < hfov < 180.
        """
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
        fx = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(
            width=width,
            height=height,
            fx=fx,
            fy=fx,
            cx=(width - 1) / 2.0,
            cy=(height - 1) / 2.0,
            distortion=tuple(float(d) for d in distortion),
            occluded_bottom=occluded_bottom,
        )

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees (of the undistorted pinhole model)."""
        return math.degrees(2.0 * math.atan((self.width / 2.0) / self.fx))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees (of the undistorted pinhole model)."""
        return math.degrees(2.0 * math.atan((self.height / 2.0) / self.fy))

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 intrinsic matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64)

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return any(d != 0.0 for d in self.distortion)


@dataclass(frozen=True)
class CaptureSettings:
    """How the camera turns at a junction.

    Attributes
    ----------
    yaw_step_deg
        Camera turn between consecutive images in degrees, positive counter-clockwise.
    axis_offset_m
        Distance of the optical centre from the turning axis in metres.
    """

    yaw_step_deg: float
    axis_offset_m: float = 0.0


@dataclass(frozen=True)
class FileImage:
    """An image stored as a file of its own."""

    path: Path

    @property
    def name(self) -> str:
        """The file's path, for messages."""
        return str(self.path)

    def read_bytes(self) -> bytes:
        """The whole file."""
        return self.path.read_bytes()

    def open_stream(self) -> BinaryIO:
        """The file, opened for binary reading."""
        return self.path.open("rb")

    def read_ends(self, head: int, tail: int) -> tuple[bytes, bytes]:
        """The first ``head`` and last ``tail`` bytes of the file, in few system calls."""
        descriptor = os.open(self.path, os.O_RDONLY)
        try:
            size = os.fstat(descriptor).st_size
            return os.pread(descriptor, head, 0), os.pread(descriptor, tail, max(0, size - tail))
        finally:
            os.close(descriptor)


@dataclass(frozen=True)
class Frame:
    """One image of a visit's burst.

    Attributes
    ----------
    index
        Position in capture order, from 0.
    source
        Where the encoded image is read from.
    t
        Capture time on the mission clock in seconds, or None when the visit has no times.
    pan_deg
        Camera turn relative to the robot body in degrees (logged, else ``index * yaw_step``).
    pan_logged
        Whether ``pan_deg`` was logged rather than taken from the nominal yaw step.
    """

    index: int
    source: ImageSource
    t: float | None
    pan_deg: float
    pan_logged: bool = False

    def load(self, mode: ImageMode = "float32", camera: Camera | None = None) -> np.ndarray:
        """Decode the image as greyscale.

        Parameters
        ----------
        mode
            ``"uint8"`` for values 0..255, ``"float32"`` for values 0..1.
        camera
            When given, the image size is checked against it from the header, before decoding.

        Returns
        -------
        ndarray, shape (height, width)
            The greyscale image.

        Raises
        ------
        MissionError
            If the image is missing, corrupt, truncated or of the wrong size.
        """
        expected = (camera.width, camera.height) if camera is not None else None
        return decode_grey(self.source, mode=mode, expected_size=expected)


@dataclass(frozen=True)
class Visit:
    """One stop at a junction: a burst of images turning through a full circle.

    Attributes
    ----------
    name
        The visit's name (its folder name in the folder form).
    index
        Position in the mission, from 0.
    frames
        The images in capture order.
    """

    name: str
    index: int
    frames: tuple[Frame, ...]

    def __post_init__(self) -> None:
        # A folder name that is not UTF-8 would make every output holding it unwritable.
        object.__setattr__(self, "name", utf8_text(self.name))

    @property
    def has_times(self) -> bool:
        """Whether every frame has a capture time, so logs can be tied to the visit."""
        return all(f.t is not None for f in self.frames)

    @property
    def start_time(self) -> float | None:
        """Capture time of the first image (s), or None."""
        return self.frames[0].t if self.has_times else None

    @property
    def end_time(self) -> float | None:
        """Capture time of the last image (s), or None."""
        return self.frames[-1].t if self.has_times else None

    @property
    def pans_deg(self) -> np.ndarray:
        """Camera pan of every image in degrees, shape (n_images,)."""
        return np.array([f.pan_deg for f in self.frames], dtype=np.float64)


@dataclass(frozen=True)
class Mission:
    """One run of a robot through a pipe network.

    Attributes
    ----------
    root
        The mission folder.
    name, robot
        Free text from mission.yaml.
    pipe_diameter_m
        Nominal pipe diameter in metres, or None when not given.
    camera, capture
        The junction camera and how it turns.
    visits
        The visits in time order.
    imu, odometry, range
        The logs found, each None when absent.
    warnings
        Things a user should know that do not stop the mission being read.
    """

    root: Path
    name: str
    robot: str
    pipe_diameter_m: float | None
    camera: Camera
    capture: CaptureSettings
    visits: tuple[Visit, ...]
    imu: HeadingLog | None = None
    odometry: OdometryLog | None = None
    range: RangeLog | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        # The name defaults to the folder's, and warnings name files: both reach the outputs.
        object.__setattr__(self, "name", utf8_text(self.name))
        object.__setattr__(self, "warnings", tuple(utf8_text(w) for w in self.warnings))

    @property
    def truth_path(self) -> Path | None:
        """``truth.yaml`` beside the mission, when there is one."""
        path = self.root / "truth.yaml"
        return path if path.is_file() else None

    def visit_heading_deg(self, visit: Visit) -> float | None:
        """IMU heading at the visit's capture start (degrees, mission frame, unwrapped).

        None when the mission has no IMU log, the visit has no times, or the log does not
        cover the capture start.
        """
        if self.imu is None or visit.start_time is None:
            return None
        return logs.heading_deg_at(self.imu, visit.start_time)

    def distance_since_previous_m(self, visit: Visit) -> float | None:
        """Path length driven from the end of the previous visit to this visit's start (m).

        None for the first visit, when there is no odometry, or when either time is unknown
        or outside the log.
        """
        if self.odometry is None or visit.index == 0:
            return None
        previous = self.visits[visit.index - 1]
        if previous.end_time is None or visit.start_time is None:
            return None
        return logs.distance_between_m(self.odometry, previous.end_time, visit.start_time)
