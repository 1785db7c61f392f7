"""Section ``evaluate``: how a map is registered to and scored against a surveyed layout.

Field docs live in ``configs/default.yaml``, next to the values.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipetopo.config.bounds import at_least, between, positive


@dataclass(frozen=True)
class EvaluateConfig:
    """How a map is registered to and scored against a surveyed layout (pipetopo.evaluate)."""

    gate_m: float = positive()
    gate_pipe_fraction: float = at_least(0.0)
    heading_gate_deg: float = between(0.0, 180.0)
    anchors: int = positive()
    quick_sample: int = positive()
    refine_top: int = positive()
    refine_iterations: int = positive()
    ambiguity_ratio: float = between(0.0, 1.0)
    path_max_interior: int = at_least(0)
    path_length_tolerance: float = at_least(0.0)
    ged_max_nodes: int = at_least(0)
    ged_timeout_s: float = positive()
