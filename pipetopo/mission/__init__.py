"""The mission: its model, its readers and its log queries."""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pipetopo.mission.folder import load_mission
    from pipetopo.mission.model import Camera, CaptureSettings, FileImage, Frame, Mission, Visit

__all__ = ["Camera", "CaptureSettings", "FileImage", "Frame", "Mission", "Visit", "load_mission"]


def __getattr__(name: str) -> Any:
    # Imported on first use: the model (numpy) and the loader (pandas, OpenCV), so `--help`, the
    # configuration (which takes its simulator bounds from pipetopo.mission.bounds) and light
    # modules stay fast.
    if name == "load_mission":
        from pipetopo.mission.folder import load_mission

        return load_mission
    if name in __all__:
        from pipetopo.mission import model

        return getattr(model, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
