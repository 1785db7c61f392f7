"""The configuration's values checked as they are loaded: bounds, and errors in YAML's words."""

from __future__ import annotations

import dataclasses
from typing import Any, get_type_hints

import pytest
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.config import Config, default_config, load_config
from pipetopo.errors import ConfigError


def _bounded(cls: type, prefix: str = "") -> list[tuple[str, dict[str, Any]]]:
    """Every numeric key of the configuration with its bounds, as ``section.key``."""
    found: list[tuple[str, dict[str, Any]]] = []
    hints = get_type_hints(cls)
    for item in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[item.name]):
            found += _bounded(hints[item.name], f"{prefix}{item.name}.")
        elif item.metadata:
            found.append((f"{prefix}{item.name}", dict(item.metadata)))
    return found


POSITIVE = [key for key, bounds in _bounded(Config) if bounds.get("above") == 0]


def test_scales_sizes_and_spreads_are_bounded() -> None:
    keys = {key for key, _ in _bounded(Config)}
    # The keys of the user's report and their kind: a zero or negative value is no setting.
    for key in ("stitch.px_per_deg", "stitch.pan_sigma_deg", "identify.grid_cell_m", "map.plot_dpi"):
        assert key in keys, key
    assert len(POSITIVE) >= 30


@pytest.mark.parametrize("key", POSITIVE)
def test_a_positive_key_refuses_zero_and_negative_values(key: str) -> None:
    for value in ("0", "-1"):
        with pytest.raises(ConfigError, match=f"'{key}' must be greater than 0, got"):
            load_config([], [f"{key}={value}"])


def test_non_positive_px_per_deg_is_bad_input_naming_the_key() -> None:
    for value in ("0", "-1"):
        result = CliRunner().invoke(cli, ["config", "show", "--set", f"stitch.px_per_deg={value}"])
        # Before: accepted (exit 0), and build-map made 36x11-pixel panoramas.
        assert result.exit_code == 2 and "'stitch.px_per_deg' must be greater than 0" in result.output
    assert load_config([], ["stitch.px_per_deg=null"]).stitch.px_per_deg is None  # the camera's own
    assert load_config([], ["stitch.px_per_deg=2.5"]).stitch.px_per_deg == 2.5


def test_every_default_and_bound_agree() -> None:
    config = default_config()
    for key, bounds in _bounded(Config):
        value: Any = config
        for part in key.split("."):
            value = getattr(value, part)
        if value is None:
            continue
        assert value > bounds.get("above", -float("inf")) and value >= bounds.get("min", -float("inf")), key
        assert value <= bounds.get("max", float("inf")) and value < bounds.get("below", float("inf")), key


def test_smoothing_scales_must_be_positive() -> None:
    with pytest.raises(ConfigError, match=r"'exits\.smooth_deg' must be positive"):
        load_config([], ["exits.smooth_deg=[2.0, 0]"])
    assert load_config([], ["exits.smooth_deg=[]"]).exits.smooth_deg == ()


@pytest.mark.parametrize(
    ("value", "shown"),
    [
        ("true", "got true (a boolean)"),
        ("null", "got null (no value)"),
        ("abc", "got 'abc' (text)"),
        ("[1, 2]", "got a list [1, 2]"),
        ("{a: 1}", "got a mapping"),
    ],
)
def test_errors_name_the_value_in_yamls_words(value: str, shown: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config([], [f"stitch.search_deg={value}"])
    # Before: "got True", "got None" (Python's words for YAML's true and null).
    assert str(caught.value) == f"'stitch.search_deg' must be a number, {shown}"
