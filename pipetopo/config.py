"""Typed, frozen configuration of every stage, loaded strictly from YAML.

``configs/default.yaml`` holds every key with its meaning and unit; it is the single source of
the default values. A user's partial YAML (``--config FILE``) and ``--set section.key=value``
overrides are merged over it, and the result is checked against the dataclasses below: an
unknown key is an error that lists the allowed ones, a value of the wrong type is an error that
names the key. YAML is only ever read with ``yaml.safe_load``.

Each stage adds its own frozen dataclass here and a field of that type to :class:`Config`; the
loader needs no other change.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import re
import types
import typing
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import yaml

from pipetopo.errors import ConfigError, PipetopoError

# Field bounds, checked by the loader (dataclass field metadata).


def positive() -> Any:
    """A dataclass field whose value must be greater than zero."""
    return dataclasses.field(metadata={"above": 0})


def at_least(minimum: float) -> Any:
    """A dataclass field whose value must be at least ``minimum``."""
    return dataclasses.field(metadata={"min": minimum})


def between(minimum: float, maximum: float) -> Any:
    """A dataclass field whose value must lie in ``[minimum, maximum]``."""
    return dataclasses.field(metadata={"min": minimum, "max": maximum})


# ---------------------------------------------------------------------------------------------
# Stage configurations. Field docs live in configs/default.yaml, next to the values.
# ---------------------------------------------------------------------------------------------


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


@dataclass(frozen=True)
class RenderConfig:
    """How the simulator renders junction images (lamp, camera response, textures)."""

    lamp_power: float
    lamp_reference_m: float
    falloff_exponent: float
    lamp_beam_exponent: float
    ambient: float
    exposure: float
    auto_exposure_percentile: float
    auto_exposure_level: float
    auto_exposure_max_gain: float
    flare: float
    flare_radius: float
    exposure_jitter_visit: float
    exposure_jitter_image: float
    gamma: float
    vignetting: float
    blur_sigma_px: float
    noise_read: float
    noise_shot: float
    jpeg_quality: int
    camera_height_m: float
    texture_scale: float
    texture_contrast: float
    joint_depth: float
    joint_width_m: float
    sediment_albedo: float
    body_level: float
    wall_photos: str | None


@dataclass(frozen=True)
class StitchConfig:
    """How a visit's burst becomes a 360° panorama (geometry.stitch)."""

    method: Literal["cylinder", "thesis"]
    px_per_deg: float | None
    search_deg: float
    search_logged_deg: float
    min_overlap_deg: float
    min_ncc: float
    align_row_bin: int
    align_max_px_per_deg: float
    smooth_px: float
    highpass_deg: float
    parallax_radii_m: tuple[float, ...]
    pan_sigma_deg: float
    pan_logged_sigma_deg: float
    min_step_sigma_deg: float
    exposure_compensation: bool
    feather: bool
    max_loop_residual_deg: float
    blank_std: float
    saturated_fraction: float
    thesis_template_fraction: float
    repeat_ncc: float = between(0.0, 1.0)
    repeat_pan_fraction: float = between(0.0, 1.0)
    time_step_tolerance: float = between(0.0, 0.5)
    wide_search: bool
    wide_min_overlap_deg: float = positive()
    wide_min_ncc: float = between(0.0, 1.0)
    wide_margin: float = between(0.0, 1.0)
    open_burst_weight: float = between(0.0, 1.0)


@dataclass(frozen=True)
class ExitsConfig:
    """How the pipe exits are found in a panorama (geometry.detect_exits)."""

    method: Literal["profile", "template"]
    band_deg: float
    smooth_deg: tuple[float, ...]
    min_depth: float
    min_darkness: float = at_least(0.0)
    split_depth: float = at_least(0.0)
    split_darkness: float = at_least(0.0)
    floor_fraction: float
    min_width_deg: float
    max_aspect: float = at_least(1.0)
    wall_mark_entry_ratio: float = between(0.0, 1.0)
    wall_mark_contrast: float = at_least(0.0)
    min_separation_deg: float
    min_valid_fraction: float
    template_width_deg: float
    template_height_deg: float
    template_blur_px: float
    template_threshold: float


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
    beam_width: int
    commit_depth: int
    prune_log_likelihood: float
    exit_sigma_deg: float
    exit_match_tolerance_deg: float
    exit_miss_log_likelihood: float
    exit_chance_spread_deg: float = between(1.0, 360.0)
    departure_tolerance_deg: float
    departure_sigma_deg: float
    hidden_pipe_log_prior: float
    hidden_pipe_trigger: float
    leave_window_m: float
    heading_sigma_deg: float
    drift_rate_deg_per_s: float
    drift_walk_deg_per_sqrt_s: float
    position_sigma_m: float
    position_sigma_per_m: float
    new_node_spread_m: float
    search_radius_m: float
    path_search_m: float
    path_search_unknown_length_m: float
    grid_cell_m: float
    max_candidates: int
    length_sigma_m: float
    length_sigma_fraction: float
    loop_closure_log_prior: float
    violation_log_likelihood: float
    appearance_same_mean: float
    appearance_same_sigma: float
    appearance_different_mean: float
    appearance_different_sigma: float
    appearance_calibration: bool
    appearance_calibration_min_samples: int = at_least(1)
    appearance_sigma_min: float = positive()
    appearance_cap: float
    appearance_references: int
    appearance_rotation_sigma_deg: float
    appearance_px_per_deg: float
    appearance_rows: int
    appearance_highpass_deg: float
    rightmost_prior_without_imu: bool
    posegraph: bool
    posegraph_max_nodes: int = at_least(2)
    defer_depth: int = at_least(0)
    defer_log_likelihood: float = at_least(0.0)
    thesis_ch3: ThesisCh3Config
    thesis_ch4: ThesisCh4Config


@dataclass(frozen=True)
class MapConfig:
    """How the identified visits become the map (mapping.build_map, embed, plot)."""

    exit_min_confidence: float = between(0.0, 1.0)
    explored: Literal["auto", "all", "partial"]
    pipe_exit_tolerance_deg: float = between(0.0, 90.0)
    split_min_separation_deg: float = positive()
    embed_unknown_length_m: float
    plot_size_in: float
    plot_dpi: int


@dataclass(frozen=True)
class SimCameraConfig:
    """The simulated junction camera (written to mission.yaml)."""

    width: int
    height: int
    hfov_deg: float
    occluded_bottom: float
    distortion: tuple[float, ...]


@dataclass(frozen=True)
class SimCaptureConfig:
    """How the simulated robot takes a visit's burst."""

    yaw_step_deg: float
    images: int
    axis_offset_m: float
    image_time_s: float
    settle_time_s: float
    log_pan: bool


@dataclass(frozen=True)
class SimMotionConfig:
    """How fast the simulated robot drives and turns."""

    drive_speed_m_s: float
    turn_rate_deg_s: float


@dataclass(frozen=True)
class SimErrorsConfig:
    """The simulated robot's errors (all standard deviations unless named a maximum)."""

    off_centre_m: float
    arrival_heading_deg: float
    pan_step_deg: float
    pan_log_deg: float
    imu_bias_deg_s: float
    imu_random_walk_deg_sqrt_s: float
    imu_noise_deg: float
    odometry_scale: float
    odometry_noise_m_sqrt_m: float
    range_noise_m: float
    drop_frame_every: int = at_least(0)
    repeat_frame_every: int = at_least(0)


@dataclass(frozen=True)
class SimLogsConfig:
    """Which logs the simulated robot writes, and how often it samples them."""

    imu: Literal["yaw_rad", "quaternion", "gyro_z"]
    imu_rate_hz: float
    odometry_rate_hz: float
    range_rate_hz: float
    range_max_m: float


@dataclass(frozen=True)
class SimRouteConfig:
    """Which way the simulated robot explores."""

    rule: Literal["right-most", "random"]
    unexplored_bias: float


@dataclass(frozen=True)
class SimSceneConfig:
    """How each junction of a layout looks."""

    materials: tuple[str, ...]
    manhole_min_exits: int
    chamber_radius_m: float
    sediment_max: float
    joint_spacing_m: tuple[float, ...]
    lookalike_fraction: float


@dataclass(frozen=True)
class SimRandomLayoutConfig:
    """The shape of ``simulate --random-layout`` networks."""

    pipe_length_m: tuple[float, ...]
    diameter_m: float
    min_angle_deg: float
    clearance_m: float


@dataclass(frozen=True)
class SimOutputConfig:
    """How a simulated mission's images are stored."""

    image_format: Literal["png", "jpeg"]
    jpeg_quality: int


@dataclass(frozen=True)
class SimulateConfig:
    """The simulator (``pipetopo simulate``): robot, camera, errors, route, scenes, output."""

    robot: str
    camera: SimCameraConfig
    capture: SimCaptureConfig
    motion: SimMotionConfig
    errors: SimErrorsConfig
    logs: SimLogsConfig
    route: SimRouteConfig
    scene: SimSceneConfig
    random_layout: SimRandomLayoutConfig
    output: SimOutputConfig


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


@dataclass(frozen=True)
class Config:
    """The whole configuration: one section per stage."""

    mission: MissionConfig
    render: RenderConfig
    stitch: StitchConfig
    exits: ExitsConfig
    identify: IdentifyConfig
    map: MapConfig
    simulate: SimulateConfig
    evaluate: EvaluateConfig


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------

PRESET_SUFFIX = ".yaml"
PRESET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")


def configs_dir() -> Path:
    """Return the folder holding ``default.yaml`` and the named presets.

    Returns
    -------
    Path
        ``configs/`` of the source tree, which the installed package carries as
        ``pipetopo.configs``.
    """
    return Path(str(resources.files("pipetopo.configs")))


def preset_names() -> list[str]:
    """Names of the presets shipped in ``configs/`` (``default`` first)."""
    names = sorted(p.stem for p in configs_dir().glob(f"*{PRESET_SUFFIX}"))
    return ["default", *[n for n in names if n != "default"]]


# Largest YAML file read (bytes): mission.yaml, configurations and layouts are a few kB; a
# larger one is a wrong file, and its parse would be bounded only by memory.
MAX_YAML_BYTES = 16 * 1024 * 1024
# Deepest nesting accepted: real files nest 3 or 4 levels; PyYAML recurses per level and a
# 1000-deep file would end in a RecursionError.
MAX_YAML_DEPTH = 64


def _nesting_depth(text: str) -> int:
    """An upper bound of the flow and block nesting depth of YAML text, without parsing it."""
    depth = deepest = 0
    for char in text:
        if char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth = max(depth - 1, 0)
    indents = {len(line) - len(line.lstrip(" -")) for line in text.splitlines() if line.strip()}
    return max(deepest, len(indents))


def check_keys(data: Mapping[Any, Any], allowed: Sequence[str], where: str,
               error: type[PipetopoError] = ConfigError, path: str | Path | None = None,
               prefix: str = "") -> None:
    """Reject a mapping read from YAML that holds a key not in ``allowed``: the strict check.

    The message names the first unknown key (sorted, so it is the same on every run), ``where``
    it is (``"camera"``, ``"node J3"``) and every allowed key, as one ``error`` naming ``path``;
    ``prefix`` is put before the key's name (``"stitch."``).
    """
    unknown = sorted(str(k) for k in data if k not in allowed)
    if unknown:
        raise error(f"unknown key '{prefix}{unknown[0]}' in {where}; allowed keys: {', '.join(allowed)}",
                    path)


def parse_yaml(text: str, path: str | Path | None, error: type[PipetopoError] = ConfigError) -> Any:
    """Parse YAML text safely (``yaml.safe_load``), every failure one ``error`` naming the line.

    Parameters
    ----------
    text
        The YAML document.
    path
        The file it came from (for messages), or None.
    error
        The PipetopoError subclass raised (ConfigError, MissionError, LayoutError).
    """
    if len(text) > MAX_YAML_BYTES:
        raise error(f"YAML file of {len(text)} bytes is larger than {MAX_YAML_BYTES}; not a pipetopo file",
                    path)
    if _nesting_depth(text) > MAX_YAML_DEPTH:
        raise error(f"YAML nested more than {MAX_YAML_DEPTH} levels deep; not a pipetopo file", path)
    try:
        return yaml.safe_load(text)
    except RecursionError as err:
        raise error(f"YAML nested too deeply (more than {MAX_YAML_DEPTH} levels)", path) from err
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        problem = getattr(err, "problem", None)
        context = getattr(err, "context", None)
        if problem and context:
            problem = f"{problem} ({context})"
        lines = str(err).strip().splitlines()
        message = problem or (lines[0] if lines else type(err).__name__)
        raise error(f"malformed YAML: {message}", path, mark.line + 1 if mark else None) from err


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file safely, wrapping every failure in :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or err
        raise ConfigError(f"cannot read configuration: {reason}", path) from err
    return parse_yaml(text, path)


def _deep_merge(base: dict[str, Any], over: dict[str, Any], where: str) -> dict[str, Any]:
    """Merge ``over`` into a copy of ``base``; nested mappings merge, other values replace."""
    merged = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _deep_merge(merged[key], value, f"{where}{key}.")
        else:
            merged[key] = value
    return merged


def _check_value(value: Any, hint: Any, key: str) -> Any:
    """Check one value against a type hint and return it converted (int -> float, list -> tuple)."""
    origin = get_origin(hint)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(f"'{key}' must be a mapping, got {type(value).__name__}")
        return _build(hint, value, f"{key}.")
    if origin is Literal:
        choices = get_args(hint)
        if value not in choices:
            allowed = ", ".join(repr(c) for c in choices)
            raise ConfigError(f"'{key}' must be one of {allowed}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        options = get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _check_value(value, option, key)
            except ConfigError as err:
                errors.append(err.message)
        raise ConfigError(errors[0] if errors else f"'{key}' has an invalid value {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"'{key}' must be a list, got {type(value).__name__}")
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_value(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"'{key}' must have {len(args)} items, got {len(value)}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_check_value(v, a, f"{key}[{i}]") for i, (v, a) in pairs)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"'{key}' must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{key}' must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, str):
            # YAML 1.1 reads 1e-3 (no dot) as text; a number written so is still meant.
            with contextlib.suppress(ValueError):
                value = float(value.strip())
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"'{key}' must be a number, got {value!r}")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise ConfigError(f"'{key}' must be a finite number, got {value!r}")
        return number
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"'{key}' must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported configuration type {hint!r} for '{key}'")


def _build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """Build dataclass ``cls`` from ``data`` strictly: no unknown keys, no missing keys."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    check_keys(data, names, prefix.rstrip(".") or "the top level", prefix=prefix)
    missing = [n for n in names if n not in data]
    if missing:
        raise ConfigError(f"missing key '{prefix}{missing[0]}'")
    values = {}
    for item in dataclasses.fields(cls):
        key = f"{prefix}{item.name}"
        values[item.name] = _check_value(data[item.name], hints[item.name], key)
        _check_bounds(values[item.name], item.metadata, key)
    return cls(**values)


def _check_bounds(value: Any, bounds: Any, key: str) -> None:
    """Check a number against its field's ``metadata`` bounds: ``min``, ``max``, ``above``."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return
    if "min" in bounds and value < bounds["min"]:
        raise ConfigError(f"'{key}' must be at least {bounds['min']}, got {value}")
    if "max" in bounds and value > bounds["max"]:
        raise ConfigError(f"'{key}' must be at most {bounds['max']}, got {value}")
    if "above" in bounds and value <= bounds["above"]:
        raise ConfigError(f"'{key}' must be greater than {bounds['above']}, got {value}")





def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse one ``--set section.key=value`` override.

    The value is read as YAML, so ``3``, ``0.5``, ``true``, ``[1, 2]`` and ``fused`` all work.

    Returns
    -------
    (path, value)
        The key path split at dots, and the parsed value.
    """
    if "=" not in text:
        raise ConfigError(f"override '{text}' must look like section.key=value")
    key, raw = text.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError(f"override '{text}' names no key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as err:
        raise ConfigError(f"override '{text}': value is not valid YAML") from err
    return path, value


def resolve_config_file(name_or_path: str | Path) -> Path:
    """Return the file of a preset name (``sim-hard``) or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise ConfigError("configuration file not found", candidate)
        return candidate
    if not PRESET_NAME.fullmatch(str(name_or_path)):
        raise ConfigError(
            f"'{name_or_path}' is neither a YAML file nor a preset name; presets: {', '.join(preset_names())}"
        )
    preset = configs_dir() / f"{name_or_path}{PRESET_SUFFIX}"
    if not preset.is_file():
        raise ConfigError(
            f"no preset named '{name_or_path}'; presets: {', '.join(preset_names())}"
        )
    return preset


def config_to_dict(config: Any) -> dict[str, Any]:
    """A plain, YAML/JSON-ready dictionary of a configuration (tuples become lists)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value

    return plain(config)


class ConfigDeprecationWarning(FutureWarning):
    """A configuration key under a name that will stop working (shown to users by default)."""


# Keys that moved: old path -> new path. The old names are read, with a warning, for one release
# (cron jobs hold --set lines and configuration files).
RENAMED_KEYS: dict[tuple[str, ...], tuple[str, ...]] = {
    ("identify", "thesis_ncc_threshold"): ("identify", "thesis_ch3", "ncc_threshold"),
    ("identify", "thesis_exit_tolerance_deg"): ("identify", "thesis_ch4", "exit_tolerance_deg"),
    ("identify", "thesis_imu_tolerance_deg"): ("identify", "thesis_ch4", "imu_tolerance_deg"),
    ("identify", "nominal_pipe_m"): ("identify", "path_search_unknown_length_m"),
    ("map", "nominal_length_m"): ("map", "embed_unknown_length_m"),
    ("map", "min_exit_support"): ("map", "exit_min_confidence"),
}


def _renamed(layer: dict[str, Any], where: str) -> dict[str, Any]:
    """``layer`` with deprecated keys moved to their new names, warning once for each.

    Raises
    ------
    ConfigError
        When a layer gives a key under both its old and its new name.
    """
    for old, new in RENAMED_KEYS.items():
        section = layer.get(old[0])
        if not isinstance(section, dict) or old[-1] not in section:
            continue
        value = section[old[-1]]
        layer = {**layer, old[0]: {k: v for k, v in section.items() if k != old[-1]}}
        cursor = layer
        for key in new[:-1]:
            child = cursor.get(key)
            cursor[key] = dict(child) if isinstance(child, dict) else {}
            cursor = cursor[key]
        if new[-1] in cursor:
            raise ConfigError(f"'{'.'.join(old)}' and '{'.'.join(new)}' both given{where}; "
                              f"keep '{'.'.join(new)}'")
        cursor[new[-1]] = value
        warnings.warn(f"configuration key '{'.'.join(old)}'{where} is deprecated: "
                      f"use '{'.'.join(new)}'", ConfigDeprecationWarning, stacklevel=3)
    return layer


def load_config(
    files: list[str | Path] | tuple[str | Path, ...] = (),
    overrides: list[str] | tuple[str, ...] = (),
) -> Config:
    """Load the effective configuration.

    Parameters
    ----------
    files
        Partial YAML files or preset names, merged over ``configs/default.yaml`` in order.
    overrides
        ``section.key=value`` strings applied last.

    Returns
    -------
    Config
        The frozen, fully typed configuration.

    Raises
    ------
    ConfigError
        On malformed YAML, an unknown key (the message lists the allowed ones) or a wrongly
        typed value.
    """
    data = read_yaml(configs_dir() / "default.yaml")
    if not isinstance(data, dict):
        raise ConfigError("default configuration is not a mapping", configs_dir() / "default.yaml")
    for name in files:
        path = resolve_config_file(name)
        layer = read_yaml(path)
        if layer is None:
            continue
        if not isinstance(layer, dict):
            raise ConfigError("a configuration file must be a mapping of sections", path)
        try:
            layer = _renamed(layer, f" (in {path})")
            _build_partial_check(layer)
            data = _deep_merge(data, layer, "")
            _build(Config, data)  # type errors are named with the file that made them
        except ConfigError as err:
            raise ConfigError(err.message, path) from err
    for text in overrides:
        keys, value = parse_override(text)
        layer: dict[str, Any] = {}
        cursor = layer
        for key in keys[:-1]:
            cursor = cursor.setdefault(key, {})
        cursor[keys[-1]] = value
        data = _deep_merge(data, _renamed(layer, " (in --set)"), "")
    config = _build(Config, data)
    _check_relations(config)
    return config


def _check_relations(config: Config) -> None:
    """Reject values that are each in range but make no sense together, naming both keys."""
    exits = config.exits
    if not 0.0 < exits.split_depth <= exits.min_depth:
        raise ConfigError(f"'exits.split_depth' must be above 0 and at most 'exits.min_depth' "
                          f"({exits.min_depth}), got {exits.split_depth}")
    if exits.split_darkness < exits.min_darkness:
        raise ConfigError(f"'exits.split_darkness' must be at least 'exits.min_darkness' "
                          f"({exits.min_darkness}), got {exits.split_darkness}")


def _build_partial_check(layer: dict[str, Any], cls: type = Config, prefix: str = "") -> None:
    """Reject unknown keys in a partial layer before merging, so the file can be named."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    check_keys(layer, names, prefix.rstrip(".") or "the top level", prefix=prefix)
    for key, value in layer.items():
        if isinstance(value, dict) and dataclasses.is_dataclass(hints[key]):
            _build_partial_check(value, hints[key], f"{prefix}{key}.")


def default_config() -> Config:
    """The configuration of ``configs/default.yaml`` alone."""
    return load_config()
