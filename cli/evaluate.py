"""``pipetopo evaluate``: a map against a surveyed layout (and optionally the truth of every visit)."""

from __future__ import annotations

import logging
from pathlib import Path

import click
from pipetopo.cli.common import (
    UserPath,
    bound_options,
    build_config,
    config_options,
    crs_option,
    parse_bounds,
    print_json,
    result_line,
    show_warnings,
)

from pipetopo.errors import LayoutError, MapError, OutputError, TruthError

logger = logging.getLogger("pipetopo.evaluate")
EXIT_BOUND_MISSED = 1
EXIT_BAD_INPUT = 2


def _summary_line(report: dict) -> str:
    m, reg = report["metrics"], report["registration"]

    def pct(value: float | None) -> str:
        return "n/a" if value is None else f"{100 * value:.1f} %"

    heading = m["exit_heading_error_deg"]
    text = (
        f"visits correct {pct(m['visits_correct'])}, nodes P/R {pct(m['node_precision'])}/"
        f"{pct(m['node_recall'])}, pipes P/R {pct(m['edge_precision'])}/{pct(m['edge_recall'])}, "
        f"exit counts {pct(m['exit_count_accuracy'])}, heading error p95 "
        f"{'n/a' if heading['p95'] is None else format(heading['p95'], '.2f') + '°'}, coverage "
        f"{pct(m['coverage'])}; registration {reg['method']}, confidence {reg['confidence']:.2f}"
    )
    return text + (" (AMBIGUOUS)" if reg["ambiguous"] else "")


@click.command("evaluate")
@click.argument("map_path", metavar="MAP", type=UserPath(MapError))
@click.option(
    "--layout",
    "layout_path",
    required=True,
    type=UserPath(LayoutError),
    help="The surveyed layout: layout.yaml or GeoJSON (lon/lat GeoJSON needs --crs).",
)
@click.option(
    "--truth",
    "truth_path",
    type=UserPath(TruthError),
    default=None,
    help="truth.yaml: the layout node of every visit (without it the map is registered "
    "from the survey alone).",
)
@click.option(
    "--out",
    "out_dir",
    type=UserPath(OutputError),
    default=None,
    help="Output folder, published in one step as build-map's is [default: NAME-evaluation beside "
    "a build-map folder NAME; evaluation/ in a folder of your own holding the map].",
)
@crs_option(
    adds="; with it evaluate also writes map.survey.wgs84.geojson and map.survey.gpkg (needs pipetopo[gis])"
)
@click.option(
    "--entry",
    default=None,
    metavar="NODE",
    help="Layout node the mission started at (anchors the survey-only registration).",
)
@bound_options
@click.option("--json", "as_json", is_flag=True, help='Print report.json (errors as {"error": ...}).')
@config_options
@click.pass_context
def evaluate_command(
    ctx: click.Context,
    map_path: Path,
    layout_path: Path,
    truth_path: Path | None,
    out_dir: Path | None,
    crs: str | None,
    entry: str | None,
    fail_under: tuple[str, ...],
    fail_over: tuple[str, ...],
    as_json: bool,
    config_files: tuple[str, ...],
    overrides: tuple[str, ...],
) -> None:
    """Evaluate MAP (a build-map folder, map.json or map.graphml) against a surveyed layout.

    Writes report.json, report.md, report.html and map.survey.geojson (with --crs also
    map.survey.wgs84.geojson and map.survey.gpkg). Without --truth the map is registered to the
    survey from its positions, exits and pipes; the report says how confident that is and
    whether it is ambiguous. The files are published together (a failed write leaves the
    previous evaluation whole); OUT is a link: copy it with cp -rL. Exit codes: 0 ok, 1 a
    --fail-under/--fail-over bound missed, 2 bad input (one line naming the file and the problem).

    \b
      pipetopo evaluate out/tree6 --layout sample_missions/tree6/layout.yaml
      pipetopo evaluate out/tree6 --layout layout.yaml --truth truth.yaml --fail-under visits_correct=1
      pipetopo evaluate map.json --layout survey.geojson --crs EPSG:27700 \\
          --fail-over exit_heading_error_deg.p95=3
    """
    from pipetopo.evaluate.run import evaluate_map

    # A PipetopoError goes to pipetopo.cli.main's handler (one line, or JSON on stdout with --json; exit 2).
    config = build_config(config_files, overrides)
    bounds = parse_bounds(fail_under, fail_over)
    result = evaluate_map(map_path, layout_path, config, truth_path, out_dir, crs, entry, bounds)
    if as_json:
        print_json(result.report)
    else:
        result_line(f"{_summary_line(result.report)}; report in {result.out}")
        show_warnings(result.report["warnings"])
    reg = result.report["registration"]
    logger.info(
        "registration %s: rotation %.3f deg, t (%.3f, %.3f), %d inliers, confidence %.3f%s",
        reg["method"],
        reg["rotation_deg"],
        reg["tx"],
        reg["ty"],
        reg["inliers"],
        reg["confidence"],
        " (ambiguous)" if reg["ambiguous"] else "",
    )
    logger.info("timings: %s", ", ".join(f"{k} {v:.3f} s" for k, v in result.timings_s.items()))
    for failure in result.failures:
        click.echo(f"bound missed: {failure}", err=True)
    if result.failures:
        ctx.exit(EXIT_BOUND_MISSED)
