"""The fault classes of issue 12, each as a user meets it: values that load but cannot be mapped,
absurd log values, exit codes, corrupt images that still decode, warnings, YAML and FIFOs."""

from __future__ import annotations

import json
import os
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from tests.reliability.helpers import cli, one_line_error, tiny_copy


@pytest.fixture
def mission(tmp_path: Path) -> Path:
    return tiny_copy(tmp_path / "mission")


def _set_camera(mission: Path, **camera: object) -> None:
    path = mission / "mission.yaml"
    data = yaml.safe_load(path.read_text())
    data["camera"] = {"width": 32, "height": 24, **camera}
    path.write_text(yaml.safe_dump(data))


@pytest.mark.parametrize(
    ("camera", "key"),
    [
        ({"fx": 20.0, "cx": 900.0, "cy": 12.0}, "camera.cx"),  # principal point far off the image
        ({"fx": 0.01, "cx": 16.0, "cy": 12.0}, "camera.fx"),  # focal length near zero
        ({"hfov_deg": 179.9}, "camera.hfov_deg"),  # field of view near 180°
        ({"fx": 1.4, "cx": 16.0, "cy": 12.0}, "camera.fx"),  # the same through fx: 170° and more
        ({"hfov_deg": 100.0, "occluded_bottom": 0.99}, "camera.occluded_bottom"),  # nearly all rows hidden
        ({"hfov_deg": 100.0, "occluded_bottom": 0.6}, "camera.occluded_bottom"),  # the horizon hidden
        ({"hfov_deg": 100.0, "distortion": [-5.0, 0.0, 0.0, 0.0, 0.0]}, "camera.distortion"),  # folds back
        (
            {"hfov_deg": 100.0, "distortion": [0.0, 0.0, 3.0, 0.0, 0.0]},
            "camera.distortion",
        ),  # absurd tangential
        ({"fx": 20.0, "fy": 60.0, "cx": 16.0, "cy": 12.0}, "camera.fy"),  # pixels three times as tall
    ],
)
def test_camera_values_that_cannot_be_mapped_are_refused_at_load(
    mission: Path, tmp_path: Path, camera: dict, key: str
) -> None:
    _set_camera(mission, **camera)
    for command in (("inspect", str(mission)), ("build-map", str(mission), "--out", str(tmp_path / "out"))):
        code, _, stderr = cli(*command)
        assert code == 2, stderr
        line = one_line_error(stderr)
        assert "mission.yaml" in line and f"'{key}'" in line, line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("name", "text", "fragment"),
    [
        ("imu.csv", "t,gyro_z_rad_s\n0,0\n1,1e308\n2,0\n", "imu.csv:3"),  # a yaw rate of 1e308
        (
            "odometry.csv",
            "t,distance_m\n" + "".join(f"{i},{i * 1e306}\n" for i in range(8)),
            "odometry.csv:3",
        ),
        ("imu.csv", "t,yaw_rad\n" + "".join(f"{i / 100},{i % 2 * 1.5}\n" for i in range(8)), "imu.csv:3"),
        ("range.csv", "t,front_m,left_m,right_m\n0,1e300,1,1\n1,-5,1,1\n", "range.csv:2"),
        ("odometry.csv", "t,distance_m\n0,0\n1e19,1\n", "odometry.csv:3"),  # nanoseconds taken for seconds
    ],
)
def test_finite_but_absurd_logs_are_refused(mission: Path, name: str, text: str, fragment: str) -> None:
    (mission / name).write_text(text)
    code, _, stderr = cli("inspect", str(mission))
    assert code == 2
    assert fragment in one_line_error(stderr)


def test_a_glitch_in_a_log_is_dropped_with_a_warning_naming_its_line(mission: Path, tmp_path: Path) -> None:
    rows = [(t * 0.05, 0.005 * t) for t in range(240)]
    rows[7] = (rows[7][0], 2.9)  # one sample 2.9 rad off in 50 ms: no robot turns at 58 rad/s
    (mission / "imu.csv").write_text("t,yaw_rad\n" + "".join(f"{t},{y}\n" for t, y in rows))
    code, stdout, stderr = cli("build-map", str(mission), "--out", str(tmp_path / "out"), "--json")
    assert code == 0, stderr
    expected = "imu.csv: 1 impossible sample(s) dropped"
    assert expected in stderr and "line(s) 9" in stderr
    assert any(w.startswith(expected) for w in json.loads(stdout)["warnings"])


def test_warnings_reach_every_command_once_and_its_json(mission: Path, tmp_path: Path) -> None:
    (mission / "junctions" / ".DS_Store_folder").mkdir()
    skipped = "junctions/.DS_Store_folder: not a visit folder, skipped"
    for command in (
        ("build-map", "--out", str(tmp_path / "a")),
        ("stitch", "--out", str(tmp_path / "b")),
        ("exits",),
    ):
        code, _, stderr = cli(command[0], str(mission), *command[1:])
        assert code == 0, stderr
        assert stderr.count(skipped) == 1, stderr
        assert stderr.count("no capture times") == 1
        code, _, stderr = cli("-q", command[0], str(mission), *command[1:])
        assert code == 0 and "warning" not in stderr
    report = json.loads((tmp_path / "a" / "reports" / "build_map.json").read_text())
    assert skipped in report["warnings"]
    assert skipped in json.loads((tmp_path / "b" / "reports" / "stitch.json").read_text())["warnings"]


def test_build_map_exits_one_when_every_visit_failed_geometry(mission: Path, tmp_path: Path) -> None:
    for visit in sorted((mission / "junctions").iterdir()):
        for image in sorted(visit.glob("*.png"))[1:]:
            image.unlink()  # a burst of one image cannot be stitched
        frames = visit / "frames.csv"
        if frames.exists():
            frames.write_text("\n".join(frames.read_text().splitlines()[:2]) + "\n")
    code, _, stderr = cli("build-map", str(mission), "--out", str(tmp_path / "out"))
    assert code == 1, stderr
    for name in ("0000", "0001", "0002"):
        assert f"error: visit {name} failed" in stderr
    assert (tmp_path / "out" / "map.json").is_file()


def _cut_jpeg(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 3 // 4] + b"\xff\xd9")  # cut short, end marker put back


def _short_png(path: Path) -> None:
    """The PNG with its image data cut short inside a valid chunk (CRCs right, IEND present)."""
    data = path.read_bytes()
    chunks, i = [], 8
    while i < len(data):
        (length,) = struct.unpack(">I", data[i : i + 4])
        chunks.append((data[i + 4 : i + 8], data[i + 8 : i + 8 + length]))
        i += 12 + length
    idat = b"".join(d for t, d in chunks if t == b"IDAT")

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    header = next(d for t, d in chunks if t == b"IHDR")
    path.write_bytes(
        data[:8] + chunk(b"IHDR", header) + chunk(b"IDAT", idat[: len(idat) // 2]) + chunk(b"IEND", b"")
    )


@pytest.mark.parametrize("damage", ["jpeg", "png"])
def test_an_image_that_is_corrupt_but_decodes_fails_its_visit_by_name(
    mission: Path, tmp_path: Path, damage: str
) -> None:
    visit = mission / "junctions" / "0001"
    if damage == "jpeg":
        for png in sorted(visit.glob("*.png")):
            cv2.imwrite(str(png.with_suffix(".jpg")), cv2.imread(str(png)), [cv2.IMWRITE_JPEG_QUALITY, 95])
            png.unlink()
        frames = visit / "frames.csv"
        frames.write_text(frames.read_text().replace(".png", ".jpg"))
        _cut_jpeg(visit / "002.jpg")
        broken, said = visit / "002.jpg", "Corrupt JPEG data"
    else:
        _short_png(visit / "002.png")
        broken, said = visit / "002.png", "Not enough image data"
    code, _, stderr = cli("build-map", str(mission), "--out", str(tmp_path / "out"))
    assert code == 1, stderr
    assert f"error: visit 0001 failed: {broken}: corrupt image: " in stderr and said in stderr


def test_duplicated_frames_rows_fail_at_load(mission: Path) -> None:
    frames = mission / "junctions" / "0000" / "frames.csv"
    lines = frames.read_text().splitlines()
    frames.write_text("\n".join([*lines[:3], lines[2], *lines[3:]]) + "\n")
    code, _, stderr = cli("inspect", str(mission))
    assert code == 2
    assert "frames.csv:4: image '001.png' is listed twice (first on line 3)" in one_line_error(stderr)


def test_deep_or_malformed_yaml_is_one_line_with_its_cause(mission: Path, tmp_path: Path) -> None:
    path = mission / "mission.yaml"
    original = path.read_text()
    path.write_text(original + "robot: " + "[" * 1000 + "]" * 1000 + "\n")
    code, _, stderr = cli("inspect", str(mission))
    assert code == 2 and "nested more than" in one_line_error(stderr)
    path.write_text(original + "robot: \x00\n")
    code, _, stderr = cli("inspect", str(mission))
    line = one_line_error(stderr)
    assert "unacceptable character" in line and "malformed YAML: malformed YAML" not in line
    config = tmp_path / "deep.yaml"
    config.write_text("stitch: " + "{a: " * 500 + "1" + "}" * 500 + "\n")
    code, _, stderr = cli("inspect", str(mission), "--config", str(config))
    assert code == 2 and "nested more than" in one_line_error(stderr)


def test_a_fifo_named_as_an_image_is_called_what_it_is(mission: Path) -> None:
    image = mission / "junctions" / "0000" / "001.png"
    pixels = image.read_bytes()
    image.unlink()
    os.mkfifo(image)
    code, _, stderr = cli("inspect", str(mission))
    assert code == 2
    assert "not a regular file" in one_line_error(stderr)
    os.unlink(image)
    image.write_bytes(pixels)
    os.mkfifo(mission / "imu.csv.fifo")
    (mission / "imu.csv").unlink()
    os.symlink("imu.csv.fifo", mission / "imu.csv")
    code, _, stderr = cli("inspect", str(mission))
    assert code == 2 and "not a regular file" in one_line_error(stderr)


def test_images_per_visit_are_bounded_before_they_are_decoded(mission: Path) -> None:
    path = mission / "mission.yaml"
    data = yaml.safe_load(path.read_text())
    code, _, stderr = cli("inspect", str(mission), "--set", "mission.max_visit_pixels=3000")
    assert code == 2 and "mission.max_visit_pixels" in one_line_error(stderr)
    data["capture"]["yaw_step_deg"] = 0.1
    path.write_text(yaml.safe_dump(data))
    code, _, stderr = cli("inspect", str(mission))
    assert code == 2 and "'capture.yaw_step_deg'" in one_line_error(stderr)
    assert np.isfinite(data["camera"]["hfov_deg"])


def test_a_burst_that_does_not_close_is_used_with_a_warning_and_exit_zero(
    mission: Path, tmp_path: Path
) -> None:
    visit = mission / "junctions" / "0001"
    frames = visit / "frames.csv"
    frames.write_text(
        "".join(line + "\n" for line in frames.read_text().splitlines() if not line.startswith("002"))
    )
    (visit / "002.png").unlink()  # a dropped frame: a 180° gap, wider than the field of view
    code, stdout, stderr = cli("build-map", str(mission), "--out", str(tmp_path / "out"), "--json")
    assert code == 0, stderr
    said = "visit 0001: the burst does not close the circle; used with weight"
    assert stderr.count(said) == 1
    assert any(w.startswith(said) for w in json.loads(stdout)["warnings"])
