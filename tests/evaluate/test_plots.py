"""The report's plots: what they frame and what they count."""

from __future__ import annotations

from pipetopo.evaluate import plots
from pipetopo.layout import Node, make_layout, straight_pipe
from tests.evaluate.report_fixture import make_case


def _line(n: int):
    nodes = [
        Node(f"L{k}", 1000.0 * k / (n - 1), 0.0, "junction" if 0 < k < n - 1 else "dead_end")
        for k in range(n)
    ]
    pipes = [straight_pipe(f"P{k}", nodes[k], nodes[k + 1], 0.2) for k in range(n - 1)]
    return make_layout("line", nodes, pipes)


def _covering(layout, count: int):
    report = {
        "registration": {"rotation_deg": 0.0, "tx": 0.0, "ty": 0.0},
        "coverage": {"covered_nodes": [n.id for n in layout.nodes[:count]]},
    }
    positions = {f"m{k}": (n.x, n.y) for k, n in enumerate(layout.nodes[:count])}
    return report, positions


def test_overlay_zooms_onto_a_map_that_covers_a_small_part_of_the_layout() -> None:
    layout = _line(21)  # 1 km long
    report, positions = _covering(layout, 4)  # the first 150 m
    main, whole = plots._frames(report, layout, positions, (0.0, 0.0))
    assert whole is not None and whole[0] < 0.0 and whole[1] > 1000.0
    assert main[0] < 0.0 < 150.0 < main[1] < 400.0
    report, positions = _covering(layout, 15)  # 700 m of 1000: the whole layout, no overview
    main, whole = plots._frames(report, layout, positions, (0.0, 0.0))
    assert whole is None and main[1] > 1000.0


def test_heading_errors_per_node_and_per_visit_are_the_report_rows() -> None:
    report, _, _ = make_case()
    per_node, per_visit = plots.heading_errors(report)
    # Right-count nodes only, as the report's median and p95: m3 (2 exits, D has 3) is left out.
    right = [
        n
        for n in report["nodes"]
        if n["layout_node"] is not None and n["exit_count"] == n["layout_exit_count"]
    ]
    assert len(right) == len(report["nodes"]) - 1 and "m3" not in {n["id"] for n in right}
    assert sorted(per_node) == sorted(abs(e["error_deg"]) for n in right for e in n["exits"])
    assert len(per_visit) == sum(len(v["exit_errors_deg"]) for v in report["visits"])
    assert per_node.count(10.0) == 1 and per_visit.count(10.0) == sum(
        v["true_node"] == "B" for v in report["visits"]
    )


def test_error_colours_run_green_to_red_and_grey_for_none() -> None:
    low, high = plots.error_colour(0.0), plots.error_colour(plots.ERROR_SCALE_DEG * 2)
    assert low[1] > low[0] and high[0] > high[1]
    assert plots.error_colour(None) == plots.UNKNOWN


def test_exit_rays_stay_shorter_than_the_map_pipes_drawn_when_the_survey_is_larger() -> None:
    from pipetopo.layout import Node, make_layout, straight_pipe

    # A survey of 40 m mains; the map, zoomed inside it, has 2.5 m pipes.
    nodes = [Node(f"N{k}", 40.0 * k, 0.0, "junction") for k in range(4)]
    pipes = [straight_pipe(f"P{k}", nodes[k], nodes[k + 1], 0.3) for k in range(3)]
    survey = make_layout("big", nodes, pipes)
    segments = [[(0.0, 0.0), (2.5, 0.0)], [(2.5, 0.0), (2.5, 2.5)], [(2.5, 2.5), (5.0, 2.5)]]
    assert abs(plots.ray_length(survey, segments) - 0.3 * 2.5) < 1e-9
    assert abs(plots.ray_length(survey, []) - 0.3 * 40.0) < 1e-9  # no map pipe drawn: the survey's
