"""Typed, frozen configuration of every stage, loaded strictly from YAML.

``configs/default.yaml`` holds every key with its meaning and unit; it is the single source of
the default values. A user's partial YAML (``--config FILE``) and ``--set section.key=value``
overrides are merged over it, and the result is checked against the section dataclasses: an
unknown key is an error that lists the allowed ones, a value of the wrong type is an error that
names the key. YAML is only ever read with ``yaml.safe_load``.

Modules: ``bounds`` (field bounds), one module of sections per area (``mission``, ``geometry``,
``identify``, ``simulate``, ``evaluate``), ``strict_yaml`` (bounded, strict YAML reading shared
with missions and layouts), ``typed`` (building the dataclasses from YAML data) and ``load``
(:class:`Config`, presets, merging, overrides, renamed keys). A stage adds its frozen dataclass
to its area's module, a field of that type to :class:`Config` and the name here; the loader needs
no other change.
"""

from __future__ import annotations

from pipetopo.config.bounds import above, at_least, between, positive
from pipetopo.config.evaluate import EvaluateConfig
from pipetopo.config.geometry import ExitsConfig, StitchConfig
from pipetopo.config.identify import IdentifyConfig, MapConfig, ThesisCh3Config, ThesisCh4Config
from pipetopo.config.load import (
    PRESET_NAME,
    PRESET_SUFFIX,
    RENAMED_KEYS,
    Config,
    ConfigDeprecationWarning,
    config_to_dict,
    configs_dir,
    default_config,
    load_config,
    parse_override,
    preset_names,
    resolve_config_file,
)
from pipetopo.config.mission import McapTopics, MissionConfig
from pipetopo.config.simulate import (
    RenderConfig,
    SimCameraConfig,
    SimCaptureConfig,
    SimErrorsConfig,
    SimLogsConfig,
    SimMotionConfig,
    SimOutputConfig,
    SimRandomLayoutConfig,
    SimRouteConfig,
    SimSceneConfig,
    SimulateConfig,
)
from pipetopo.config.strict_yaml import MAX_YAML_BYTES, MAX_YAML_DEPTH, check_keys, parse_yaml, read_yaml
from pipetopo.config.typed import _check_value  # noqa: F401  (tests check one value's conversion)

__all__ = [
    "MAX_YAML_BYTES",
    "MAX_YAML_DEPTH",
    "PRESET_NAME",
    "PRESET_SUFFIX",
    "RENAMED_KEYS",
    "Config",
    "ConfigDeprecationWarning",
    "EvaluateConfig",
    "ExitsConfig",
    "IdentifyConfig",
    "MapConfig",
    "McapTopics",
    "MissionConfig",
    "RenderConfig",
    "SimCameraConfig",
    "SimCaptureConfig",
    "SimErrorsConfig",
    "SimLogsConfig",
    "SimMotionConfig",
    "SimOutputConfig",
    "SimRandomLayoutConfig",
    "SimRouteConfig",
    "SimSceneConfig",
    "SimulateConfig",
    "StitchConfig",
    "ThesisCh3Config",
    "ThesisCh4Config",
    "above",
    "at_least",
    "between",
    "check_keys",
    "config_to_dict",
    "configs_dir",
    "default_config",
    "load_config",
    "parse_override",
    "parse_yaml",
    "positive",
    "preset_names",
    "read_yaml",
    "resolve_config_file",
]
