"""Sections of the mapping stages: ``identify`` (with its thesis methods) and ``map``.

Field docs live in ``configs/default.yaml``, next to the values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pipetopo.config.bounds import at_least, between, positive
from pipetopo.errors import ConfigError


@dataclass(frozen=True)
class ThesisCh3Config:
    """Method ``thesis-ch3`` of identification (mapping.identify.thesis_ch3)."""

    ncc_threshold: float = between(-1.0, 1.0)


@dataclass(frozen=True)
class ThesisCh4Config:
    """Method ``thesis-ch4`` of identification (mapping.identify.thesis_ch4)."""

    exit_tolerance_deg: float = between(0.0, 180.0)
    imu_tolerance_deg: float = between(0.0, 180.0)


@dataclass(frozen=True)
class IdentifyConfig:
    """How each visit is identified as a new or a known junction (mapping.identify)."""

    method: Literal["fused", "thesis-ch3", "thesis-ch4"]
    beam_width: int = at_least(1)
    beam_keeps_new: bool
    commit_depth: int = at_least(0)
    prune_log_likelihood: float
    exit_sigma_deg: float = positive()
    exit_match_tolerance_deg: float = at_least(0.0)
    exit_miss_log_likelihood: float
    unseen_exit_miss_log_likelihood: float
    exit_chance_spread_deg: float = between(1.0, 360.0)
    departure_tolerance_deg: float = at_least(0.0)
    departure_sigma_deg: float = positive()
    hidden_pipe_log_prior: float
    hidden_pipe_trigger: float
    merged_arrival_log_prior: float
    hidden_pipe_wide_deg: float = at_least(0.0)
    hidden_pipe_wide_log_prior: float
    leave_window_m: float = at_least(0.0)
    heading_sigma_deg: float = positive()
    drift_rate_deg_per_s: float = at_least(0.0)
    drift_walk_deg_per_sqrt_s: float = at_least(0.0)
    drift_rate_walk_deg_per_s_sqrt_s: float = at_least(0.0)
    position_sigma_m: float = positive()
    position_sigma_per_m: float = at_least(0.0)
    new_node_spread_m: float = positive()
    search_radius_m: float = positive()
    path_search_m: float = at_least(0.0)
    path_search_unknown_length_m: float = at_least(0.0)
    grid_cell_m: float = positive()
    max_candidates: int = at_least(1)
    search_gate_sigmas: float = at_least(0.0)
    search_radius_max_m: float = at_least(0.0)
    search_wide_trigger: float
    search_wide_candidates: int = at_least(0)
    length_sigma_m: float = positive()
    length_sigma_fraction: float = at_least(0.0)
    loop_closure_log_prior: float
    violation_log_likelihood: float
    appearance_same_mean: float
    appearance_same_sigma: float = positive()
    appearance_different_mean: float
    appearance_different_sigma: float = positive()
    appearance_calibration: bool
    reheading: bool
    reheading_min_deg: float = at_least(0.0)
    reheading_passes: int = at_least(1)
    appearance_calibration_min_samples: int = at_least(1)
    appearance_sigma_min: float = positive()
    appearance_cap: float = at_least(0.0)
    appearance_references: int = at_least(1)
    appearance_rotation_sigma_deg: float = positive()
    appearance_px_per_deg: float = positive()
    appearance_rows: int = at_least(1)
    appearance_highpass_deg: float = at_least(0.0)
    rightmost_prior_without_imu: bool
    posegraph: bool
    posegraph_max_nodes: int = at_least(2)
    posegraph_log_likelihood: float = at_least(0.0)
    defer_depth: int = at_least(0)
    defer_log_likelihood: float = at_least(0.0)
    revise: bool
    revise_window: int = between(1, 128)
    revise_gap_log_likelihood: float = at_least(0.0)
    revise_rivals: int = at_least(1)
    revise_symptom_log_likelihood: float = at_least(0.0)
    revise_margin_log_likelihood: float = at_least(0.0)
    revise_abort_log_likelihood: float = at_least(0.0)
    revise_replays_per_100_visits: float = at_least(0.0)
    revise_reruns: int = at_least(0)
    revise_rerun_gap_log_likelihood: float = at_least(0.0)
    thesis_ch3: ThesisCh3Config
    thesis_ch4: ThesisCh4Config

    def check_relations(self) -> None:
        """Reject settings each in range but not together (run once on the whole configuration,
        after every file and --set, so a later one may mend an earlier)."""
        # Commits come at commit_depth anyway: a window no longer than it holds nothing, and
        # the switch on would change nothing without saying so (fused: the baselines' own depth).
        if self.revise and self.method == "fused" and self.revise_window <= self.commit_depth:
            raise ConfigError(
                f"'identify.revise_window' ({self.revise_window}) must exceed 'identify.commit_depth' "
                f"({self.commit_depth}): a close call's commit is held past the commit depth; "
                f"raise revise_window (at most 128) or set identify.revise=false"
            )


@dataclass(frozen=True)
class MapConfig:
    """How the identified visits become the map (mapping.build_map, embed, plot)."""

    exit_min_confidence: float = between(0.0, 1.0)
    explored: Literal["auto", "all", "partial"]
    pipe_exit_tolerance_deg: float = between(0.0, 90.0)
    split_min_separation_deg: float = positive()
    embed_unknown_length_m: float = positive()
    plot_size_in: float = positive()
    plot_dpi: int = at_least(1)
