"""Tiny archives for the batch tests, made from the sample missions in tmp folders.

``short_tree6`` is tree6 cut to its first visits (with the matching truth), so one mission maps
in about a second; ``as_mcap`` writes a mission as a bare .mcap file with M's converter.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml

from pipetopo.config import default_config
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from tests.conftest import REPO, TINY_MISSION

TREE6 = REPO / "sample_missions" / "tree6"


def short_tree6(target: Path, visits: int = 3) -> Path:
    """tree6's first ``visits`` visits (images, logs, layout, truth cut to match) at ``target``."""
    target.mkdir(parents=True)
    for name in ("mission.yaml", "imu.csv", "odometry.csv", "range.csv", "layout.yaml"):
        shutil.copy2(TREE6 / name, target / name)
    for folder in sorted((TREE6 / "junctions").iterdir())[:visits]:
        shutil.copytree(folder, target / "junctions" / folder.name)
    truth = yaml.safe_load((TREE6 / "truth.yaml").read_text())
    (target / "truth.yaml").write_text(
        yaml.safe_dump(
            {
                "format": truth["format"],
                "layout": "layout.yaml",
                "visits": truth["visits"][:visits],
            }
        )
    )
    return target


def tiny(target: Path) -> Path:
    """The hand-made tiny mission (3 visits, 32x24 images: no truth, no layout)."""
    shutil.copytree(TINY_MISSION, target)
    return target


def as_mcap(mission: Path, target: Path) -> Path:
    """``mission`` written as a bare .mcap file, with ``<stem>.truth.yaml`` and its layout beside."""
    target.parent.mkdir(parents=True, exist_ok=True)
    config = default_config().mission
    convert(load_mission(mission, config), target, "mcap", config)
    stem = target.name[: -len(".mcap")]
    if (mission / "truth.yaml").is_file():
        shutil.copy2(mission / "layout.yaml", target.parent / f"{stem}.layout.yaml")
        truth = yaml.safe_load((mission / "truth.yaml").read_text())
        truth["layout"] = f"{stem}.layout.yaml"
        (target.parent / f"{stem}.truth.yaml").write_text(yaml.safe_dump(truth))
    return target


def corrupt_mcap(target: Path) -> Path:
    """A file named .mcap that is no MCAP (a damaged download)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"\x89MCAP0\r\n" + b"\x00garbage" * 64)
    return target


def map_files(folder: Path) -> set[str]:
    """The files a complete mission output holds (relative names)."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def as_rosbag2(mission: Path, target: Path, split_bytes: int = 100_000) -> Path:
    """``mission`` as a rosbag2 folder split into several .mcap files (truth.yaml travels with it)."""
    from pipetopo.mission.mcap_write import WriteOptions

    config = default_config().mission
    convert(
        load_mission(mission, config),
        target,
        "rosbag2",
        config,
        options=WriteOptions(split_bytes=split_bytes, chunk_bytes=split_bytes // 2),
    )
    return target
