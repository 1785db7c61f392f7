"""The geometry tests' rendered mission, shared with the pipeline's tests."""

from tests.geometry.conftest import rendered_mission

__all__ = ["rendered_mission"]
