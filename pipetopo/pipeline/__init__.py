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
