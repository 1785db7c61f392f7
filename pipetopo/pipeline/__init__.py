"""Running the stages over a mission: the one owner of stage order, records and resumption.

* :mod:`.run` - ``build_map_mission`` (build-map) and ``geometry_mission`` (stitch, exits):
  a mission folder in, its outputs published;
* :mod:`.geometry_stage` - ``process_visits``: stitch and detect_exits over every visit,
  records written and resumed, reports/<stage>.json;
* :mod:`.records` - the per-visit record schema, the panorama PNG codec, the digests;
* :mod:`.resume` - the record cache kept across runs and the reuse of current records;
* :mod:`.parallel` - visits computed in worker processes (``--jobs``), taken in visit order.

The maths stays in :mod:`pipetopo.geometry` and :mod:`pipetopo.mapping` (pure stages).
"""

from typing import Any

# Imported on first use (PEP 562): a --jobs worker imports pipetopo.pipeline.parallel and
# geometry_stage only, not run's mapping (identify, scipy.sparse) nor the loader (docs/speed.md).
_WHERE = {
    "STAGES": "geometry_stage",
    "process_visits": "geometry_stage",
    "VisitGeometry": "records",
    "RecordCache": "resume",
    **dict.fromkeys(
        (
            "PACKAGES",
            "BuildResult",
            "GeometryResult",
            "build_map_mission",
            "failures",
            "geometry_mission",
            "open_bursts",
            "summarise_stitch",
            "summary",
            "versions",
        ),
        "run",
    ),
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)


__all__ = [
    "PACKAGES",
    "STAGES",
    "BuildResult",
    "GeometryResult",
    "RecordCache",
    "VisitGeometry",
    "build_map_mission",
    "failures",
    "geometry_mission",
    "open_bursts",
    "process_visits",
    "summarise_stitch",
    "summary",
    "versions",
]
