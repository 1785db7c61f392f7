"""Sections of the geometry stages: ``stitch`` (geometry.stitch) and ``exits`` (geometry.detect_exits).

Field docs live in ``configs/default.yaml``, next to the values.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

from pipetopo.config.bounds import above, at_least, between, positive
from pipetopo.errors import ConfigError


@dataclass(frozen=True)
class StitchConfig:
    """How a visit's burst becomes a 360° panorama (geometry.stitch)."""

    method: Literal["cylinder", "thesis"]
    px_per_deg: float | None = positive()
    search_deg: float = at_least(0.0)
    search_logged_deg: float = at_least(0.0)
    min_overlap_deg: float = at_least(0.0)
    min_ncc: float = between(-1.0, 1.0)
    align_row_bin: int = at_least(1)
    align_max_px_per_deg: float = positive()
    smooth_px: float = at_least(0.0)
    highpass_deg: float = at_least(0.0)
    parallax_radii_m: tuple[float, ...]
    parallax_search: Literal["nearest-first", "all"]
    pan_sigma_deg: float = positive()
    pan_logged_sigma_deg: float = positive()
    min_step_sigma_deg: float = positive()
    exposure_compensation: bool
    feather: bool
    max_loop_residual_deg: float = at_least(0.0)
    blank_std: float = between(0.0, 1.0)
    saturated_fraction: float = between(0.0, 1.0)
    thesis_template_fraction: float = above(0, at_most=1.0)
    repeat_ncc: float = between(0.0, 1.0)
    repeat_pan_fraction: float = between(0.0, 1.0)
    time_step_tolerance: float = between(0.0, 0.5)
    wide_search: bool
    wide_min_overlap_deg: float = positive()
    wide_min_ncc: float = between(0.0, 1.0)
    wide_margin: float = between(0.0, 1.0)
    open_burst_weight: float = between(0.0, 1.0)

    def __post_init__(self) -> None:
        radii = self.parallax_radii_m
        # Radii are wall distances scanned nearest-first (geometry.align.best_radius); [] = no search.
        if any(not r > 0.0 for r in radii) or any(b <= a for a, b in pairwise(radii)):
            raise ConfigError(
                f"'stitch.parallax_radii_m' must be strictly increasing positive distances (m) "
                f"or [] for no parallax search, got {list(radii)}"
            )


@dataclass(frozen=True)
class ExitsConfig:
    """How the pipe exits are found in a panorama (geometry.detect_exits)."""

    method: Literal["profile", "template"]
    band_deg: float = positive()
    smooth_deg: tuple[float, ...]
    min_depth: float = at_least(0.0)
    min_darkness: float = at_least(0.0)
    split_depth: float = at_least(0.0)
    split_darkness: float = at_least(0.0)
    floor_fraction: float = between(0.0, 1.0)
    min_width_deg: float = at_least(0.0)
    max_aspect: float = at_least(1.0)
    wall_mark_entry_ratio: float = between(0.0, 1.0)
    wall_mark_contrast: float = at_least(0.0)
    min_separation_deg: float = at_least(0.0)
    min_valid_fraction: float = between(0.0, 1.0)
    template_width_deg: float = positive()
    template_height_deg: float = positive()
    template_blur_px: float = at_least(0.0)
    template_threshold: float = between(-1.0, 1.0)

    def __post_init__(self) -> None:
        if any(not s > 0.0 for s in self.smooth_deg):  # [] is no smoothing (exits_profile)
            raise ConfigError(
                f"'exits.smooth_deg' must be positive standard deviations (deg) or [] for none, "
                f"got {list(self.smooth_deg)}"
            )
