"""The wheel carries every package and every configuration preset (a non-editable install works)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

from tests.conftest import REPO


def test_wheel_holds_every_package_and_preset(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q", "-w", str(tmp_path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    wheel = next(tmp_path.glob("pipetopo-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    packages = [p.parent.relative_to(REPO) for p in (REPO / "pipetopo").rglob("__init__.py")]
    assert not any(name.startswith("cli/") for name in names), "cli/ must install as pipetopo.cli"
    assert "pipetopo/cli/__init__.py" in names and "pipetopo/cli/main.py" in names
    for package in packages:
        assert f"{package.as_posix()}/__init__.py" in names, f"{package} is missing from the wheel"
    for preset in (REPO / "configs").glob("*.yaml"):
        assert f"pipetopo/configs/{preset.name}" in names, f"{preset.name} is missing from the wheel"
