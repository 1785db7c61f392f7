"""The whole configuration and its loading: presets, merged layers, ``--set`` overrides, renamed keys.

``configs/default.yaml`` holds every key with its meaning and unit; it is the single source of
the default values. A user's partial YAML (``--config FILE``) and ``--set section.key=value``
overrides are merged over it, and the result is checked against the section dataclasses.
"""

from __future__ import annotations

import copy
import dataclasses
import re
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from pipetopo.config.evaluate import EvaluateConfig
from pipetopo.config.geometry import ExitsConfig, StitchConfig
from pipetopo.config.identify import IdentifyConfig, MapConfig
from pipetopo.config.mission import MissionConfig
from pipetopo.config.simulate import RenderConfig, SimulateConfig
from pipetopo.config.strict_yaml import parse_yaml, read_yaml
from pipetopo.config.typed import _build, _build_partial_check
from pipetopo.errors import ConfigError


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


def _deep_merge(base: dict[str, Any], over: dict[str, Any], where: str) -> dict[str, Any]:
    """Merge ``over`` into a copy of ``base``; nested mappings merge, other values replace."""
    merged = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _deep_merge(merged[key], value, f"{where}{key}.")
        else:
            merged[key] = value
    return merged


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
        # The files' own reader: a repeated key or a value no type holds is refused there too.
        value = parse_yaml(raw, None) if raw.strip() else ""
    except ConfigError as err:
        raise ConfigError(f"override '{text}': value is not valid YAML ({err.message})") from err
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
        raise ConfigError(f"no preset named '{name_or_path}'; presets: {', '.join(preset_names())}")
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
            raise ConfigError(
                f"'{'.'.join(old)}' and '{'.'.join(new)}' both given{where}; keep '{'.'.join(new)}'"
            )
        cursor[new[-1]] = value
        warnings.warn(
            f"configuration key '{'.'.join(old)}'{where} is deprecated: use '{'.'.join(new)}'",
            ConfigDeprecationWarning,
            stacklevel=3,
        )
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
            _build_partial_check(layer, Config)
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
    config.identify.check_relations()
    exits = config.exits
    if not 0.0 < exits.split_depth <= exits.min_depth:
        raise ConfigError(
            f"'exits.split_depth' must be above 0 and at most 'exits.min_depth' "
            f"({exits.min_depth}), got {exits.split_depth}"
        )
    if exits.split_darkness < exits.min_darkness:
        raise ConfigError(
            f"'exits.split_darkness' must be at least 'exits.min_darkness' "
            f"({exits.min_darkness}), got {exits.split_darkness}"
        )


def default_config() -> Config:
    """The configuration of ``configs/default.yaml`` alone."""
    return load_config()
