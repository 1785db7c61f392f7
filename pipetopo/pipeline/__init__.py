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

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pipetopo.pipeline.geometry_stage import STAGES, process_visits
    from pipetopo.pipeline.records import VisitGeometry
    from pipetopo.pipeline.resume import RecordCache
    from pipetopo.pipeline.run import (
        PACKAGES,
        BuildResult,
        GeometryResult,
        build_map_mission,
        failures,
        geometry_mission,
        open_bursts,
        summarise_stitch,
        summary,
        versions,
    )

# Each name's module, imported on first use: a worker importing geometry_stage (which runs this
# file first) does not load run's publishing and mission loading (docs/speed.md, seventh pass).
_HOMES = {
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


_SUBMODULES = ("geometry_stage", "parallel", "records", "resume", "run")


def __getattr__(name: str) -> Any:
    # Looked up in its module at each access, not cached here: the import is (sys.modules), and a
    # copy here would keep what a test had patched on the module (``run.versions``) after it.
    import importlib

    if name in _HOMES:
        return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    if name in _SUBMODULES:  # ``pipetopo.pipeline.run`` after a bare ``import pipetopo.pipeline``
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOMES, *_SUBMODULES})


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
