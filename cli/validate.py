"""``pipetopo validate``: check a map, report, layout, truth or mission against the contract."""

from __future__ import annotations

from pathlib import Path

import click
from pipetopo.cli.common import (
    GivenPath,
    build_config,
    config_options,
    crs_option,
    print_json,
    quiet,
    show_warnings,
)

KINDS = ("map", "report", "layout", "truth", "mission")  # pipetopo.schemas.KINDS, kept light here


@click.command("validate")
@click.argument("files", metavar="FILE...", nargs=-1, required=True, type=GivenPath())
@click.option(
    "--kind",
    type=click.Choice(KINDS),
    default=None,
    help="What FILE is [default: from its name and content; a folder with map.json is a map].",
)
@crs_option
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
@config_options
@click.pass_context
def validate_command(
    ctx: click.Context,
    files: tuple[Path, ...],
    kind: str | None,
    crs: str | None,
    as_json: bool,
    config_files: tuple[str, ...],
    overrides: tuple[str, ...],
) -> None:
    """Check each FILE against the file contract (docs/mission-format.md).

    Maps (map.json, map.graphml, map.geojson, map.survey.geojson) and report.json are checked
    against their JSON Schemas (docs/schemas/), for references a schema cannot check (edges and
    visits naming nodes of the map, a correspondence entry per map node) and by evaluate's own
    checks; NaN and Infinity are refused in any JSON. A report's relative paths are looked for
    beside it only (never in the working directory). Layouts and truth.yaml are read as
    evaluate reads them (zero-length pipes folded; simulate needs --merge-zero-length for
    that), missions as build-map reads them, with the mission.* settings of --config and --set
    (visit_gap_s, topics, pixel bounds: give those build-map is given). Every problem is listed
    with where it is. Exit code 0 when every FILE is valid, 2 otherwise.

    \b
      pipetopo validate out/tree6/map.json out/tree6/map.graphml out/tree6/map.geojson
      pipetopo validate out/tree6 report/report.json sample_missions/tree6/layout.yaml
      pipetopo validate survey.geojson --kind layout --crs EPSG:27700 --json
      pipetopo validate slow.mcap --set mission.visit_gap_s=6
    """
    from pipetopo.schemas import validate_file

    # A PipetopoError (a bad --config/--set) goes to pipetopo.cli.main's handler: exit 2.
    config = build_config(config_files, overrides)
    results = [validate_file(path, kind, crs, config) for path in files]
    if as_json:
        print_json(results[0].to_dict() if len(results) == 1 else [r.to_dict() for r in results])
    else:
        for result in results:
            if result.valid:
                detail = ", ".join(
                    f"{k} {v}"
                    for k, v in result.summary.items()
                    if isinstance(v, int | str) and k != "format"
                )
                click.echo(f"ok: {result.path} is a valid {result.kind}" + (f" ({detail})" if detail else ""))
                show_warnings(f"{result.path}: {w}" for w in result.summary.get("warnings", []))
                if not quiet():
                    for note in result.summary.get("notes", []):
                        click.echo(f"note: {result.path}: {note}", err=True)
            else:
                click.echo(
                    f"invalid: {result.path} ({result.kind}): {len(result.problems)} "
                    f"problem{'s' * (len(result.problems) != 1)}",
                    err=True,
                )
                for problem in result.problems:
                    click.echo(f"  {problem}", err=True)
    if not all(r.valid for r in results):
        ctx.exit(2)
