"""``pipetopo config``: the effective configuration and the presets."""

from __future__ import annotations

import click
from pipetopo.cli.common import build_config, config_options, print_json


@click.group("config")
def config_group() -> None:
    """Show the configuration and the named presets."""


@config_group.command("show")
@click.option("--json", "as_json", is_flag=True, help="Print as JSON instead of YAML.")
@config_options
def show(as_json: bool, config_files: tuple[str, ...], overrides: tuple[str, ...]) -> None:
    """Print the effective configuration: the defaults, then --config files, then --set."""
    import yaml

    from pipetopo.config import config_to_dict

    data = config_to_dict(build_config(config_files, overrides))
    if as_json:
        print_json(data)
    else:
        click.echo(yaml.safe_dump(data, sort_keys=False).rstrip())


@config_group.command("presets")
@click.option("--json", "as_json", is_flag=True, help="Print the names as a JSON list.")
def presets(as_json: bool) -> None:
    """List the named presets usable with --config NAME."""
    from pipetopo.config import preset_names

    names = list(preset_names())
    if as_json:
        print_json(names)
    else:
        for name in names:
            click.echo(name)
