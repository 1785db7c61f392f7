"""The mission: its model, its readers and its log queries."""

from typing import Any

from pipetopo.mission.model import Camera, CaptureSettings, FileImage, Frame, Mission, Visit

__all__ = ["Camera", "CaptureSettings", "FileImage", "Frame", "Mission", "Visit", "load_mission"]


def __getattr__(name: str) -> Any:
    # The loader (pandas, OpenCV) is imported on first use, so `--help` and light modules stay fast.
    if name == "load_mission":
        from pipetopo.mission.folder import load_mission

        return load_mission
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
