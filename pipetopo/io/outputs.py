"""The one class that owns an output folder's layout.

Every stage asks :class:`OutputFolder` where its files go, so the layout lives in one place::

    OUT/
      map.json, map.graphml, map.geojson, map.png     build_map (contract section 4)
      map.svg                                         build_map: map.png as vector graphics
      panoramas/<visit>.png                           stitch
      visits/<visit>.stitch.json                      stitch: per-visit record
      visits/<visit>.exits.json                       detect_exits: per-visit record
      reports/<stage>.json                            each stage's report, with its timing
      run.json                                        the run record: config, versions, timings
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class OutputFolder:
    """Paths of everything pipetopo writes for one mission.

    Parameters
    ----------
    root
        The output folder (created on first write).
    """

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def panoramas_dir(self) -> Path:
        return self.root / "panoramas"

    @property
    def visits_dir(self) -> Path:
        return self.root / "visits"

    @property
    def reports_dir(self) -> Path:
        return self.root / "reports"

    def panorama_png(self, visit: str) -> Path:
        return self.panoramas_dir / f"{visit}.png"

    def visit_record(self, visit: str, stage: str) -> Path:
        """The per-visit JSON record a stage (``stitch``, ``exits``) writes."""
        return self.visits_dir / f"{visit}.{stage}.json"

    def stage_report(self, stage: str) -> Path:
        return self.reports_dir / f"{stage}.json"

    @property
    def map_json(self) -> Path:
        return self.root / "map.json"

    @property
    def map_graphml(self) -> Path:
        return self.root / "map.graphml"

    @property
    def map_geojson(self) -> Path:
        return self.root / "map.geojson"

    @property
    def map_png(self) -> Path:
        return self.root / "map.png"

    @property
    def map_svg(self) -> Path:
        return self.root / "map.svg"

    @property
    def run_record(self) -> Path:
        return self.root / "run.json"
