"""geometry_stage.process_visits: records, panoramas, per-visit errors, resumption and atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipetopo.config import default_config, load_config
from pipetopo.io.outputs import OutputFolder
from pipetopo.mission import load_mission
from pipetopo.pipeline import geometry_stage as process
from pipetopo.pipeline.geometry_stage import process_visits
from pipetopo.pipeline.records import read_panorama_png
from tests.geometry.scenes import heading_errors


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.parent.name != "reports"
    }


def test_records_errors_and_resume(
    rendered_mission: tuple[Path, dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root, truth = rendered_mission
    mission = load_mission(root)
    config = default_config()
    out = OutputFolder(tmp_path / "out")
    first = process_visits(mission, config, out)
    assert [r.visit for r in first] == ["0000", "0001", "0002"]
    for result in first[:2]:
        assert result.ok and not result.reused
        matched, missed, spurious = heading_errors(np.array(result.exits.headings_deg), truth[result.visit])
        assert (missed, spurious) == (0, 0)
        assert np.max(matched) < 4.0
        image, valid = read_panorama_png(out.panorama_png(result.visit).read_bytes())
        assert np.array_equal(image, result.panorama.image) and np.array_equal(valid, result.panorama.valid)
    assert first[2].error is not None and "1 image" in first[2].error
    record = json.loads(out.visit_record("0002", "stitch").read_text())
    assert record["status"] == "error" and "1 image" in record["error"]
    report = json.loads(out.stage_report("stitch").read_text())
    assert (report["visits"], report["computed"], report["failed"]) == (3, 3, 1)
    assert "seconds_total" in report
    written = _files(out.root)
    assert not [name for name in written if name.endswith(".part")]

    # The second run reads everything back: no stitching, same results, same bytes.
    def fail(*args: object, **kwargs: object) -> None:
        raise AssertionError("recomputed")

    monkeypatch.setattr(process, "_stitch", fail)
    second = process_visits(load_mission(root), config, out)
    assert all(r.reused for r in second)
    assert _files(out.root) == written
    for a, b in zip(first, second, strict=True):
        assert a.error == b.error
        if a.panorama is not None:
            assert np.array_equal(a.panorama.image, b.panorama.image)
            assert a.panorama.image_yaw_deg == b.panorama.image_yaw_deg
            assert a.exits.exits == b.exits.exits
            assert np.array_equal(a.exits.profile, b.exits.profile)
    assert json.loads(out.stage_report("stitch").read_text())["reused"] == 3


def test_changed_config_recomputes(rendered_mission: tuple[Path, dict], tmp_path: Path) -> None:
    root, _ = rendered_mission
    mission = load_mission(root)
    out = OutputFolder(tmp_path / "out")
    process_visits(mission, default_config(), out, stages=("stitch",))
    assert not out.visit_record("0000", "exits").exists()
    changed = process_visits(mission, load_config([], ["exits.method=template"]), out)
    # Stitch records are current, but the exits records are missing: the visit is redone.
    assert not any(r.reused for r in changed)
    assert changed[0].exits.method == "template"
    again = process_visits(mission, load_config([], ["stitch.method=thesis"]), out)
    assert again[0].panorama.method == "thesis" and not again[0].reused


def test_writes_are_atomic(
    rendered_mission: tuple[Path, dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root, _ = rendered_mission
    calls: list[str] = []
    real_replace = process.atomic.os.replace

    def spy(source: str, target: str) -> None:
        calls.append(str(target))
        assert Path(source).parent == Path(target).parent
        real_replace(source, target)

    monkeypatch.setattr(process.atomic.os, "replace", spy)
    out = OutputFolder(tmp_path / "out")
    process_visits(load_mission(root), default_config(), out)
    written = {str(p) for p in out.root.rglob("*") if p.is_file()}
    assert written == set(calls)


def test_in_memory_run_writes_nothing(rendered_mission: tuple[Path, dict], tmp_path: Path) -> None:
    root, _ = rendered_mission
    results = process_visits(load_mission(root), default_config(), None)
    assert results[0].ok and results[0].panorama is not None
    assert not (tmp_path / "out").exists()


def test_keep_drops_each_panorama_for_what_it_kept(
    rendered_mission: tuple[Path, dict], tmp_path: Path
) -> None:
    # build-map keeps a descriptor per visit, not its pixels (issue 16): memory flat in visits.
    root, _ = rendered_mission
    mission, config = load_mission(root), default_config()
    full = process_visits(mission, config, OutputFolder(tmp_path / "full"))
    seen: list[str] = []

    def keep(panorama: process.Panorama) -> tuple[str, tuple[int, ...], float]:
        seen.append(panorama.visit)
        return panorama.visit, panorama.image.shape, float(panorama.image.sum())

    kept = process_visits(mission, config, OutputFolder(tmp_path / "kept"), keep=keep)
    assert seen == [g.visit for g in full if g.panorama is not None] and len(seen) >= 2
    for f, k in zip(full, kept, strict=True):
        assert k.panorama is None and k.error == f.error and k.visit == f.visit
        assert k.kept == (None if f.panorama is None else keep(f.panorama))
        assert (k.exits is None) == (f.exits is None)
    for stage in process.STAGES:
        reports = [
            json.loads(OutputFolder(tmp_path / name).stage_report(stage).read_text())
            for name in ("full", "kept")
        ]
        for report in reports:
            report.pop("seconds_total"), report.pop("seconds_per_computed_visit")
            for entry in report["per_visit"]:
                entry.pop("seconds")
        assert reports[0] == reports[1]
        assert any("loop_residual_deg" in e for e in reports[1]["per_visit"]) or stage == "exits"


def test_records_with_a_differently_deflated_png_resume(
    rendered_mission: tuple[Path, dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Records written before the ISA-L deflate hold zlib's (or OpenCV's) bytes for the same pixels:
    # each PNG is checked against its own record's hash, so they resume as they are.
    import cv2

    from pipetopo.pipeline.records import panorama_png, sha256_hex

    root, _ = rendered_mission
    config = default_config()
    out = OutputFolder(tmp_path / "out")
    first = process_visits(load_mission(root), config, out)
    for result in first:
        if result.panorama is None:
            continue
        path = out.panorama_png(result.visit)
        ok, encoded = cv2.imencode(".png", panorama_png(result.panorama))  # BGRA, libpng's zlib
        assert ok and encoded.tobytes() != path.read_bytes()
        path.write_bytes(encoded.tobytes())
        for stage in process.STAGES:
            record_path = out.visit_record(result.visit, stage)
            record = json.loads(record_path.read_text())
            record["panorama_sha256"] = sha256_hex(encoded.tobytes())
            record_path.write_text(json.dumps(record))

    def fail(*args: object, **kwargs: object) -> None:
        raise AssertionError("recomputed")

    monkeypatch.setattr(process, "_stitch", fail)
    second = process_visits(load_mission(root), config, out)
    assert all(r.reused for r in second) and sum(r.panorama is not None for r in second) >= 2
    for a, b in zip(first, second, strict=True):
        assert a.error == b.error
        if a.panorama is not None:
            assert np.array_equal(a.panorama.image, b.panorama.image)
            assert np.array_equal(a.panorama.valid, b.panorama.valid)
            assert a.exits.exits == b.exits.exits


class _Later:
    """A worker's result: not done until this process asks for it (and so waits)."""

    def __init__(self, value: object, log: list[str]):
        self.value, self.log, self.asked = value, log, False

    def done(self) -> bool:
        return self.asked

    def result(self) -> object:
        self.log.append("wait")
        self.asked = True
        return self.value


class _Runner:
    """A stand-in for parallel.Runner: the first ``here`` visits done at once, the rest in a worker."""

    window, jobs = 100, 2

    def __init__(self, here: int, log: list[str]):
        self.here, self.log, self.spares = here, log, []

    def submit(self, visit, heading, *args, spare=0):
        from pipetopo.pipeline.parallel import Done
        from pipetopo.pipeline.records import VisitGeometry

        self.spares.append(spare)
        made = VisitGeometry(visit.name, None, None, heading, None, False, 0.0)
        self.here -= 1
        return Done(made) if self.here >= 0 else _Later(made, self.log)


@pytest.mark.parametrize(("here", "idle_calls"), [(0, 1), (2, 1), (3, 0)])
def test_idle_is_called_once_before_the_first_wait_for_a_worker(
    rendered_mission: tuple[Path, dict], here: int, idle_calls: int
) -> None:
    # build-map imports the modules of its end there, when it has nothing to compute; a run whose
    # every visit was done here (one process) never waits, and imports them when it needs them.
    mission = load_mission(rendered_mission[0])
    log: list[str] = []
    finished = process._finish_in_order(
        mission, ("stitch",), {}, None, _Runner(here, log), None, lambda: log.append("idle")
    )
    assert [g.visit for g, _ in finished] == ["0000", "0001", "0002"]
    assert log.count("idle") == idle_calls
    assert log == ["idle", *["wait"] * (3 - here)][1 - idle_calls :]


def test_idle_comes_before_a_wait_the_window_forces_mid_run(rendered_mission: tuple[Path, dict]) -> None:
    # Holding more than ``window`` results unfinished makes this process wait for the oldest in
    # the visit loop, not only after it: idle is called there, before that first wait.
    mission = load_mission(rendered_mission[0])
    log: list[str] = []
    runner = _Runner(0, log)
    runner.window = 1
    finished = process._finish_in_order(
        mission, ("stitch",), {}, None, runner, None, lambda: log.append("idle")
    )
    first = next(finished)
    assert first[0].visit == "0000" and log == ["idle", "wait"]  # waited inside the loop
    assert [g.visit for g, _ in finished] == ["0001", "0002"]
    assert log == ["idle", "wait", "wait", "wait"]


def test_the_last_visits_queue_deeper_in_a_worker_only_while_idle_is_to_come(
    rendered_mission: tuple[Path, dict], monkeypatch: pytest.MonkeyPatch
) -> None:
    from pipetopo.pipeline import parallel

    monkeypatch.setattr(parallel, "END_QUEUED_PER_WORKER", 2)  # one worker: the last two visits
    mission = load_mission(rendered_mission[0])
    for idle, spares in ((lambda: None, [0, 2, 2]), (None, [0, 0, 0])):
        runner = _Runner(0, [])
        list(process._finish_in_order(mission, ("stitch",), {}, None, runner, None, idle))
        assert runner.spares == spares
