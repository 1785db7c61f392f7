"""The mission: its model, its readers and its log queries."""

from pipetopo.mission.folder import load_mission
from pipetopo.mission.model import Camera, CaptureSettings, FileImage, Frame, Mission, Visit

__all__ = ["Camera", "CaptureSettings", "FileImage", "Frame", "Mission", "Visit", "load_mission"]
