"""The strict configuration loader: defaults, files, presets, overrides and their errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from pipetopo.config import Config, config_to_dict, configs_dir, load_config, parse_override, preset_names
from pipetopo.errors import ConfigError


def test_defaults_load_and_are_frozen() -> None:
    config = load_config()
    assert isinstance(config, Config)
    assert config.mission.visit_gap_s == 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.mission.visit_gap_s = 1.0  # type: ignore[misc]


def test_every_default_key_is_commented() -> None:
    """Each key line of default.yaml has a comment line (or a run of them) right above it."""
    lines = (configs_dir() / "default.yaml").read_text().splitlines()
    for number, line in enumerate(lines):
        stripped = line.strip()
        if not stripped or stripped.startswith("#") or ":" not in stripped:
            continue
        previous = lines[number - 1].strip() if number else ""
        is_section = stripped.endswith(":")
        if not is_section:
            commented = previous.startswith("#") or "#" in line
            assert commented, f"default.yaml:{number + 1} has no comment: {line}"


def test_partial_file_merges_over_defaults(tmp_path: Path) -> None:
    layer = tmp_path / "mine.yaml"
    layer.write_text("mission:\n  visit_gap_s: 5\n  topics:\n    imu: /robot/imu\n")
    config = load_config([layer])
    assert config.mission.visit_gap_s == 5.0 and isinstance(config.mission.visit_gap_s, float)
    assert config.mission.topics.imu == "/robot/imu"
    assert config.mission.topics.odometry == "/odom"  # untouched keys keep their defaults


def test_override_wins_and_is_parsed_as_yaml() -> None:
    config = load_config([], ["mission.visit_gap_s=0.5", "mission.topics.pan=/pan"])
    assert config.mission.visit_gap_s == 0.5
    assert config.mission.topics.pan == "/pan"
    assert parse_override("a.b=[1, 2]") == (["a", "b"], [1, 2])


def test_unknown_key_lists_allowed_keys(tmp_path: Path) -> None:
    layer = tmp_path / "bad.yaml"
    layer.write_text("mission:\n  visit_gap: 5\n")
    with pytest.raises(ConfigError) as info:
        load_config([layer])
    text = str(info.value)
    assert "bad.yaml" in text and "mission.visit_gap" in text and "visit_gap_s" in text
    with pytest.raises(ConfigError, match="unknown key 'nosuchstage'"):
        load_config([], ["nosuchstage.key=1"])


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("mission.visit_gap_s=fast", "must be a number"),
        ("mission.max_image_pixels=1.5", "must be an integer"),
        ("mission.topics=3", "must be a mapping"),
        ("mission.topics.imu=[1]", "must be a string"),
        ("novalue", "section.key=value"),
    ],
)
def test_wrong_types_name_the_key(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_config([], [override])


def test_malformed_yaml_names_file_and_line(tmp_path: Path) -> None:
    layer = tmp_path / "broken.yaml"
    layer.write_text("mission:\n  visit_gap_s: [1, 2\n")
    with pytest.raises(ConfigError, match=r"broken.yaml:\d+: malformed YAML"):
        load_config([layer])


def test_unknown_preset_lists_presets() -> None:
    with pytest.raises(ConfigError, match="no preset named 'sim-impossible'; presets: default"):
        load_config(["sim-impossible"])


def test_every_preset_loads() -> None:
    for name in preset_names():
        if name != "default":
            load_config([name])


def test_config_round_trips_through_yaml(tmp_path: Path) -> None:
    config = load_config()
    dumped = tmp_path / "full.yaml"
    dumped.write_text(yaml.safe_dump(config_to_dict(config)))
    assert load_config([dumped]) == config


def test_typed_tuples_are_checked_item_by_item() -> None:
    from pipetopo.config import _check_value

    assert _check_value([1, 2.5], tuple[float, float], "pair") == (1.0, 2.5)
    assert _check_value([1, 2], tuple[float, ...], "many") == (1.0, 2.0)
    with pytest.raises(ConfigError, match=r"'pair' must have 2 items"):
        _check_value([1.0], tuple[float, float], "pair")
    with pytest.raises(ConfigError, match=r"'pair\[1\]' must be a number"):
        _check_value([1.0, "x"], tuple[float, float], "pair")
    with pytest.raises(ConfigError, match=r"'flag' must be true or false"):
        _check_value(1, bool, "flag")
    assert _check_value(None, float | None, "maybe") is None


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("mission.visit_gap_s=.nan", "finite number"),
        ("mission.visit_gap_s=.inf", "finite number"),
        ("mission.visit_gap_s=-5", "greater than 0"),
        ("mission.max_image_pixels=-1", "greater than 0"),
        ("mission.visit_gap_s=" + "9" * 400, "finite number"),
    ],
)
def test_values_out_of_range_are_refused(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_config([], [override])


def test_exponent_without_a_dot_is_a_number() -> None:
    assert load_config([], ["mission.visit_gap_s=1e-3"]).mission.visit_gap_s == 0.001


def test_type_error_in_a_file_names_the_file(tmp_path: Path) -> None:
    layer = tmp_path / "typed.yaml"
    layer.write_text("mission:\n  visit_gap_s: soon\n")
    with pytest.raises(ConfigError, match=r"typed.yaml: 'mission.visit_gap_s' must be a number"):
        load_config([layer])


def test_preset_names_cannot_leave_the_configs_folder() -> None:
    with pytest.raises(ConfigError, match="neither a YAML file nor a preset name"):
        # A name that climbs out of configs/ (and names nothing here) is not taken as a preset.
        load_config(["../../../pipetopo-no-such-folder/x"])


def test_split_keys_must_agree_with_the_exit_thresholds() -> None:
    with pytest.raises(ConfigError, match=r"'exits\.split_depth' must be above 0 and at most"):
        load_config(overrides=["exits.split_depth=0.6"])
    with pytest.raises(ConfigError, match=r"'exits\.split_depth' must be above 0"):
        load_config(overrides=["exits.split_depth=0"])
    with pytest.raises(ConfigError, match=r"'exits\.split_darkness' must be at least 'exits\.min_darkness'"):
        load_config(overrides=["exits.split_darkness=0.5"])


@pytest.mark.parametrize(
    ("override", "reason"),
    [
        ("stitch.overlap=2024-13-45", "month must be in 1..12"),
        ("stitch.overlap=" + "1" * 4301, "an integer of over 4300 digits"),
        ("stitch={a: 1, a: 2}", "duplicate key"),
    ],
)
def test_an_override_yaml_cannot_hold_is_a_config_error(override: str, reason: str) -> None:
    # Before: a ValueError (exit 3, "a bug") for the first two; the repeated key kept its last value.
    with pytest.raises(ConfigError) as caught:
        parse_override(override)
    assert str(caught.value).startswith(f"override '{override}': value is not valid YAML ("), str(
        caught.value
    )
    assert reason in str(caught.value)
