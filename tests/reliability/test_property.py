"""Property: any drawn mission ends in a map or in exit 2 with one line; never a traceback, never
over the memory limit.

Hypothesis draws mission.yaml values (non-finite, huge, tiny and negative numbers among them),
CSV cells of the three logs and frames.csv rows, over a tiny rendered mission (3 visits of 6
images, 64x48, tests/fixtures/property_mission). Each example runs ``pipetopo build-map`` in one
long-lived worker process under ``RLIMIT_AS`` (tests/reliability/worker.py), so the imports are
paid once. CI runs the ``reliability-ci`` profile (tests/reliability/conftest.py); the long run
is by hand (docs/reliability.md)::

    PIPETOPO_RELIABILITY_PROFILE=reliability-long PIPETOPO_RELIABILITY_REPORT=/tmp/long.json \\
        nice -n 10 python -m pytest -q tests/reliability/test_property.py
"""

from __future__ import annotations

import collections
import copy
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import FIXTURES, REPO

BASE = FIXTURES / "property_mission"
PROFILE = os.environ.get("PIPETOPO_RELIABILITY_PROFILE", "reliability-ci")
MEMORY_LIMIT = 3 * 1024**3  # bytes of address space for the worker (it starts at about 1.3 GB)
WORKER = Path(__file__).with_name("worker.py")


class Worker:
    """The worker process, restarted when an example kills it."""

    def __init__(self) -> None:
        self.process: subprocess.Popen[str] | None = None

    def start(self) -> None:
        env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
        self.process = subprocess.Popen(
            [sys.executable, str(WORKER), str(MEMORY_LIMIT)],
            cwd=REPO,
            env=env,
            text=True,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )

    def run(self, args: list[str]) -> dict[str, Any]:
        if self.process is None or self.process.poll() is not None:
            self.start()
        assert self.process is not None and self.process.stdin and self.process.stdout
        self.process.stdin.write(json.dumps({"args": args}) + "\n")
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            code = self.process.wait()
            self.process = None
            return {"code": f"worker died ({code})", "stdout": "", "stderr": "", "exception": None}
        return json.loads(line)

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.close()
            self.process.wait(timeout=30)


OUTCOMES: collections.Counter[str] = collections.Counter()


@pytest.fixture(scope="module")
def worker() -> Iterator[Worker]:
    running = Worker()
    yield running
    running.stop()
    report = os.environ.get("PIPETOPO_RELIABILITY_REPORT")
    if report:
        Path(report).write_text(
            json.dumps({"profile": PROFILE, "outcomes": dict(OUTCOMES.most_common())}, indent=2) + "\n"
        )


# Numbers a hostile file holds: non-finite, huge, tiny, negative, plausible.
SPECIAL = [0, -0.0, 1, -1, 0.5, 2, 90, 180, 360, 1e-300, 5e-324, 1e300, 1e308, -1e308, 10**400, -(10**30)]
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1000, max_value=1000),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.sampled_from(SPECIAL),
)
cells = st.one_of(
    numbers.map(str),
    st.floats(-50.0, 50.0).map(lambda v: f"{v:.3f}"),
    st.sampled_from(["", " ", "nan", "inf", "-inf", "x", "1e999", "0x10", "1_000", "--1", "1e-400"]),
)


def _mutate(draw: st.DrawFn, rate: int = 8) -> bool:
    """Whether to change one field (one in ``rate``), so most examples stay near a valid mission."""
    return draw(st.integers(0, rate - 1)) == 0


# Near each key's physical range, where the loader must decide and the pipeline must survive.
PLAUSIBLE = {
    "width": st.integers(1, 200),
    "height": st.integers(1, 200),
    "hfov_deg": st.floats(0.1, 179.99),
    "occluded_bottom": st.floats(0.0, 0.999),
    "fx": st.floats(0.1, 400.0),
    "fy": st.floats(0.1, 400.0),
    "cx": st.floats(-20.0, 90.0),
    "cy": st.floats(-20.0, 70.0),
    "yaw_step_deg": st.floats(-200.0, 200.0),
    "axis_offset_m": st.floats(-1.5, 1.5),
    "pipe_diameter_m": st.floats(0.0, 12.0),
}
distortions = st.one_of(
    st.lists(numbers, min_size=0, max_size=15),
    st.lists(st.floats(-3.0, 3.0), min_size=5, max_size=5),
    st.lists(st.floats(-0.5, 0.5), min_size=8, max_size=8),
)


def _value(draw: st.DrawFn, key: str) -> Any:
    return draw(st.one_of(numbers, PLAUSIBLE[key]))


@st.composite
def mission_yaml(draw: st.DrawFn, base: dict[str, Any]) -> dict[str, Any]:
    data = copy.deepcopy(base)
    camera, capture = data["camera"], data["capture"]
    for key in ("width", "height", "hfov_deg", "occluded_bottom"):
        if _mutate(draw):
            camera[key] = _value(draw, key)
    if _mutate(draw):
        camera["distortion"] = draw(distortions)
    if _mutate(draw):
        del camera["hfov_deg"]
        for key in ("fx", "fy", "cx", "cy"):
            if draw(st.integers(0, 5)) > 0:
                camera[key] = _value(draw, key)
    for key in ("yaw_step_deg", "axis_offset_m"):
        if _mutate(draw):
            capture[key] = _value(draw, key)
    if _mutate(draw):
        data["pipe_diameter_m"] = _value(draw, "pipe_diameter_m")
    return data


@st.composite
def csv_edits(draw: st.DrawFn, rows: int, columns: int) -> list[tuple[int, int, str]]:
    """A few (row, column, cell) replacements; none most of the time."""
    if not _mutate(draw, 3):
        return []
    return draw(
        st.lists(
            st.tuples(st.integers(0, rows - 1), st.integers(0, columns - 1), cells), min_size=1, max_size=4
        )
    )


NAMES = ["000.png", "009.png", "../x.png", "", "/etc/passwd", "frames.csv", "001.PNG"]


@st.composite
def frames_edits(draw: st.DrawFn) -> list[tuple[str, Any]]:
    """Row edits of visit 0000's frames.csv: duplicate, drop, rename, or a new time or pan cell."""
    if not _mutate(draw, 3):
        return []
    edit = st.one_of(
        st.tuples(st.just("duplicate"), st.integers(0, 5)),
        st.tuples(st.just("drop"), st.integers(0, 5)),
        st.tuples(st.just("file"), st.tuples(st.integers(0, 5), st.sampled_from(NAMES))),
        st.tuples(st.just("cell"), st.tuples(st.integers(0, 5), st.integers(1, 2), cells)),
    )
    return draw(st.lists(edit, min_size=1, max_size=3))


def _read_rows(path: Path) -> list[list[str]]:
    return [line.split(",") for line in path.read_text().splitlines()]


def _write_rows(path: Path, rows: list[list[str]]) -> None:
    path.write_text("".join(",".join(row) + "\n" for row in rows))


def _apply_csv(path: Path, edits: list[tuple[int, int, str]]) -> None:
    rows = _read_rows(path)
    for row, column, cell in edits:
        rows[1 + row % (len(rows) - 1)][column % len(rows[0])] = cell
    _write_rows(path, rows)


def _apply_frames(path: Path, edits: list[tuple[str, Any]]) -> None:
    rows = _read_rows(path)
    for kind, value in edits:
        body = rows[1:]
        if not body:
            break
        if kind == "duplicate":
            row = value % len(body)
            body.insert(row, list(body[row]))
        elif kind == "drop":
            del body[value % len(body)]
        elif kind == "file":
            body[value[0] % len(body)][0] = value[1]
        else:
            body[value[0] % len(body)][value[1]] = value[2]
        rows = [rows[0], *body]
    _write_rows(path, rows)


def _log_shapes() -> dict[str, tuple[int, int]]:
    return {
        name: (len(_read_rows(BASE / name)) - 1, len(_read_rows(BASE / name)[0]))
        for name in ("imu.csv", "odometry.csv", "range.csv")
    }


BASE_YAML = yaml.safe_load((BASE / "mission.yaml").read_text())
SHAPES = _log_shapes()
examples = st.fixed_dictionaries(
    {
        "mission": mission_yaml(BASE_YAML),
        "logs": st.fixed_dictionaries({name: csv_edits(*shape) for name, shape in SHAPES.items()}),
        "frames": frames_edits(),
    }
)


def _error_line(answer: dict[str, Any]) -> str:
    """The one error a refused run gave: with --json it is {"error": ...} on stdout."""
    try:
        return str(json.loads(answer["stdout"])["error"])
    except (ValueError, KeyError, TypeError):
        return ""


def _classify(answer: dict[str, Any]) -> str:
    """An outcome's kind for the report: the exit code and the error without numbers or paths."""
    code = answer["code"]
    if code != 2:
        return f"exit {code}"
    line = _error_line(answer)
    line = re.sub(r"\S*/", "", line)
    return "exit 2: " + re.sub(r"-?\d[\d.e+\-]*", "N", line)[:90]


@settings(
    settings.get_profile(PROFILE),
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(example=examples)
def test_every_drawn_mission_ends_in_a_map_or_one_line(worker: Worker, example: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory(prefix="pipetopo-property-") as scratch:
        mission = Path(scratch) / "mission"
        shutil.copytree(BASE, mission)
        (mission / "mission.yaml").write_text(yaml.safe_dump(example["mission"], sort_keys=False))
        for name, edits in example["logs"].items():
            _apply_csv(mission / name, edits)
        _apply_frames(mission / "junctions" / "0000" / "frames.csv", example["frames"])
        out = Path(scratch) / "out"
        answer = worker.run(["build-map", str(mission), "--out", str(out), "--json"])
        OUTCOMES[_classify(answer)] += 1
        assert answer["exception"] is None, answer["exception"]
        assert "Traceback" not in answer["stderr"], answer["stderr"]
        assert answer["code"] in (0, 1, 2), answer
        if answer["code"] == 2:
            error = _error_line(answer)
            assert error and "\n" not in error, answer
            assert json.loads(answer["stdout"])["exit_code"] == 2
            assert not out.exists()
        else:
            assert (out / "map.json").is_file()
            json.loads(answer["stdout"])
