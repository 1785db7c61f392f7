"""Reading the folder form: the tiny fixture's exact numbers, and every bad input refused."""

from __future__ import annotations

import math
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from tests.conftest import TINY_MISSION


def test_tiny_fixture_reads_with_hand_computed_values() -> None:
    mission = load_mission(TINY_MISSION)
    assert mission.name == "tiny-fixture"
    assert mission.robot == "handmade"
    assert mission.pipe_diameter_m == pytest.approx(0.15)
    assert (mission.camera.width, mission.camera.height) == (32, 24)
    # fx = (32 / 2) / tan(50°)
    assert mission.camera.fx == pytest.approx(16.0 / math.tan(math.radians(50.0)))
    assert mission.camera.hfov_deg == pytest.approx(100.0)
    assert mission.camera.occluded_bottom == pytest.approx(0.125)
    assert [v.name for v in mission.visits] == ["0000", "0001", "0002"]
    assert all(len(v.frames) == 4 for v in mission.visits)

    first, second, third = mission.visits
    # frames.csv with pan_deg: the logged pans are used.
    assert list(first.pans_deg) == [0.0, 91.0, 179.5, 270.0]
    assert all(f.pan_logged for f in first.frames)
    # frames.csv without pan_deg: i * yaw_step.
    assert list(second.pans_deg) == [0.0, 90.0, 180.0, 270.0]
    assert (second.start_time, second.end_time) == (5.0, 6.5)
    # No frames.csv: name order, no times.
    assert third.start_time is None and not third.has_times

    # IMU: yaw 0 until t=2, then 0.25 rad/s until t=6.
    assert mission.visit_heading_deg(first) == pytest.approx(0.0)
    assert mission.visit_heading_deg(second) == pytest.approx(math.degrees(0.75))
    assert mission.visit_heading_deg(third) is None
    # Odometry: 0 m until t=2, then 0.5 m/s until t=6; visit 0000 ends at 2.0, 0001 starts at 5.0.
    assert mission.distance_since_previous_m(first) is None
    assert mission.distance_since_previous_m(second) == pytest.approx(1.5)
    assert mission.distance_since_previous_m(third) is None
    # range.csv: empty cells are no return (NaN).
    assert math.isnan(mission.range.front_m[1])
    assert mission.range.left_m[1] == pytest.approx(0.08)
    assert any("0002" in w and "no capture times" in w for w in mission.warnings)


def test_images_are_lazy_and_decode_on_request() -> None:
    mission = load_mission(TINY_MISSION)
    frame = mission.visits[1].frames[2]
    grey = frame.load("uint8", mission.camera)
    assert grey.shape == (24, 32) and grey.dtype == np.uint8
    expected = cv2.imread(str(TINY_MISSION / "junctions/0001/002.png"), cv2.IMREAD_GRAYSCALE)
    np.testing.assert_array_equal(grey, expected)
    as_float = frame.load("float32")
    assert as_float.dtype == np.float32
    np.testing.assert_allclose(as_float, expected / 255.0, atol=1e-6)


def test_mission_reads_without_any_log(tiny_mission: Path) -> None:
    for name in ("imu.csv", "odometry.csv", "range.csv"):
        (tiny_mission / name).unlink()
    mission = load_mission(tiny_mission)
    assert mission.imu is None and mission.odometry is None and mission.range is None
    assert mission.visit_heading_deg(mission.visits[0]) is None
    assert any("no IMU log" in w for w in mission.warnings)


@pytest.mark.parametrize(
    ("variant", "header", "row"),
    [
        ("quaternion", "t,qw,qx,qy,qz", lambda t, yaw: f"{t},{math.cos(yaw / 2)},0,0,{math.sin(yaw / 2)}"),
        ("gyro_z", "t,gyro_z_rad_s", None),
    ],
)
def test_imu_variants_give_the_same_heading(tiny_mission: Path, variant: str, header: str, row) -> None:
    times = np.linspace(0.0, 10.0, 201)
    # Heading: 0 until t=2, then 0.25 rad/s until t=6, then constant (as the yaw_rad fixture),
    # wound past ±180° to check unwrapping.
    yaw = np.clip(times - 2.0, 0.0, 4.0) * 0.25 * 4.0
    if variant == "quaternion":
        lines = [row(t, y) for t, y in zip(times, yaw, strict=True)]
    else:
        rate = np.gradient(yaw, times)
        lines = [f"{t},{r}" for t, r in zip(times, rate, strict=True)]
    (tiny_mission / "imu.csv").write_text(header + "\n" + "\n".join(lines) + "\n")
    mission = load_mission(tiny_mission)
    assert mission.imu.source == variant
    heading = mission.visit_heading_deg(mission.visits[1])  # t = 5.0: yaw = 3.0 rad
    assert heading == pytest.approx(math.degrees(3.0), abs=1.0 if variant == "gyro_z" else 1e-6)


def _expect(tiny: Path, *fragments: str) -> MissionError:
    with pytest.raises(MissionError) as info:
        load_mission(tiny)
    text = str(info.value)
    for fragment in fragments:
        assert fragment in text, text
    return info.value


def test_missing_folder_and_missing_yaml(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="not found"):
        load_mission(tmp_path / "nowhere")
    with pytest.raises(MissionError, match=r"mission.yaml not found"):
        load_mission(tmp_path)


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("camera: [1, 2\n", ("malformed YAML", "mission.yaml:")),
        ("- a\n- b\n", ("must be a mapping",)),
        (
            "format: other/2\ncamera: {width: 32, height: 24, hfov_deg: 90}\ncapture: {yaw_step_deg: 90}\n",
            ("unsupported format",),
        ),
        (
            "camera: {width: 32, height: 24, hfov_deg: 90}\ncapture: {yaw_step_deg: 90}\ncolour: red\n",
            ("unknown key 'colour'", "allowed keys"),
        ),
        (
            "camera: {width: 32, height: 24, hfov_deg: 90, lens: x}\ncapture: {yaw_step_deg: 90}\n",
            ("unknown key 'lens' in camera",),
        ),
        (
            "camera: {width: '32', height: 24, hfov_deg: 90}\ncapture: {yaw_step_deg: 90}\n",
            ("camera.width' must be an integer",),
        ),
        ("camera: {width: 32, height: 24}\ncapture: {yaw_step_deg: 90}\n", ("needs 'hfov_deg'",)),
        ("camera: {width: 32, height: 24, hfov_deg: 90}\n", ("missing key 'capture'",)),
        ("camera: {width: 32, height: 24, hfov_deg: 90}\ncapture: {yaw_step_deg: 0}\n", ("non-zero",)),
        (
            "camera: {width: 32, height: 24, hfov_deg: 90, distortion: [1, 2]}\n"
            "capture: {yaw_step_deg: 90}\n",
            ("camera.distortion",),
        ),
        (
            "camera: {width: 32, height: 24, hfov_deg: 90}\ncapture: {yaw_step_deg: 90}\n"
            "pipe_diameter_m: -1\n",
            ("must be positive",),
        ),
        ("!!python/object/apply:os.system ['echo unsafe']\n", ("malformed YAML",)),
    ],
)
def test_bad_mission_yaml(tiny_mission: Path, text: str, fragments: tuple[str, ...]) -> None:
    (tiny_mission / "mission.yaml").write_text(text)
    _expect(tiny_mission, *fragments)


def test_missing_and_empty_junctions(tiny_mission: Path) -> None:
    for visit in (tiny_mission / "junctions").iterdir():
        for f in visit.iterdir():
            f.unlink()
        visit.rmdir()
    _expect(tiny_mission, "holds no visit folders")
    (tiny_mission / "junctions").rmdir()
    _expect(tiny_mission, "no junctions/ folder")


def test_visit_without_images(tiny_mission: Path) -> None:
    (tiny_mission / "junctions" / "0003").mkdir()
    _expect(tiny_mission, "0003", "no PNG or JPEG")


def test_image_size_differs_from_camera(tiny_mission: Path) -> None:
    cv2.imwrite(str(tiny_mission / "junctions/0002/000.png"), np.zeros((30, 40), np.uint8))
    _expect(tiny_mission, "0002/000.png", "40x30", "32x24")


def test_image_size_differs_within_mission(tiny_mission: Path) -> None:
    cv2.imwrite(str(tiny_mission / "junctions/0001/003.png"), np.zeros((30, 40), np.uint8))
    _expect(tiny_mission, "0001/003.png", "image is 40x30", "32x24")


def test_image_changed_after_loading_is_refused_at_decode(tiny_mission: Path) -> None:
    mission = load_mission(tiny_mission)
    cv2.imwrite(str(tiny_mission / "junctions/0001/003.png"), np.zeros((30, 40), np.uint8))
    with pytest.raises(MissionError, match=r"0001/003.png: image is 40x30"):
        mission.visits[1].frames[3].load("uint8", mission.camera)


def test_corrupt_and_truncated_images_are_named(tiny_mission: Path) -> None:
    (tiny_mission / "junctions/0000/000.png").write_bytes(b"not an image at all")
    err = _expect(tiny_mission, "0000/000.png", "corrupt image: no image format recognises its first bytes")
    assert "_io." not in err.message and "<" not in err.message  # no Python object shown to the user
    noise = np.random.default_rng(0).integers(0, 255, (24, 32), np.uint8)
    _, png = cv2.imencode(".png", noise)
    (tiny_mission / "junctions/0000/000.png").write_bytes(png.tobytes()[:-40])
    _expect(tiny_mission, "0000/000.png", "truncated PNG")
    (tiny_mission / "junctions/0000/000.png").write_bytes(png.tobytes())
    _, jpg = cv2.imencode(".jpg", noise)
    (tiny_mission / "junctions/0002/001.png").unlink()
    (tiny_mission / "junctions/0002/001.jpg").write_bytes(jpg.tobytes()[:-100])
    _expect(tiny_mission, "0002/001.jpg", "truncated JPEG")


def test_jpeg_and_png_with_trailing_bytes_are_complete(tiny_mission: Path) -> None:
    noise = np.random.default_rng(0).integers(0, 255, (24, 32), np.uint8)
    _, jpg = cv2.imencode(".jpg", noise)
    (tiny_mission / "junctions/0002/001.png").unlink()
    (tiny_mission / "junctions/0002/001.jpg").write_bytes(jpg.tobytes() + b"\r\n" + b"\0" * 200)
    _, png = cv2.imencode(".png", noise)
    (tiny_mission / "junctions/0002/002.png").write_bytes(png.tobytes() + b"trailer")
    mission = load_mission(tiny_mission)
    frames = {Path(f.source.name).name: f for f in mission.visits[2].frames}
    assert frames["001.jpg"].load("uint8", mission.camera).shape == (24, 32)
    np.testing.assert_array_equal(frames["002.png"].load("uint8", mission.camera), noise)


def test_exif_orientation_is_ignored(tiny_mission: Path) -> None:
    """A JPEG tagged 'rotate 90°' decodes as stored, the layout the intrinsics describe."""
    from PIL import Image

    noise = np.random.default_rng(1).integers(0, 255, (24, 32), np.uint8)
    exif = Image.Exif()
    exif[0x0112] = 6  # Orientation: rotate 90° clockwise to display
    target = tiny_mission / "junctions/0002/001.jpg"
    Image.fromarray(noise).save(target, exif=exif, quality=95)
    (tiny_mission / "junctions/0002/001.png").unlink()
    mission = load_mission(tiny_mission)
    frame = next(f for f in mission.visits[2].frames if f.source.name.endswith("001.jpg"))
    assert frame.load("uint8", mission.camera).shape == (24, 32)


def test_decompression_bomb_refused_from_header(tiny_mission: Path) -> None:
    # A valid PNG header claiming 100000 x 100000 pixels; its pixels are never decoded.
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", 100_000, 100_000, 8, 0, 0, 0, 0)
    pixels = chunk(b"IDAT", zlib.compress(b"\0" * 1000))
    bomb = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + pixels + chunk(b"IEND", b"")
    (tiny_mission / "junctions/0001/000.png").write_bytes(bomb)
    _expect(tiny_mission, "0001/000.png", "100000x100000")


@pytest.mark.parametrize(
    ("name", "text", "fragments"),
    [
        ("imu.csv", "t,heading\n0,1\n", ("imu.csv:1", "yaw_rad")),
        ("imu.csv", "t,yaw_rad\n0,0\n1,abc\n", ("imu.csv:3", "'abc' is not a finite number")),
        ("imu.csv", "t,yaw_rad\n0,0\n1,nan\n", ("imu.csv:3", "'nan'")),
        ("imu.csv", "t,yaw_rad\n0,0\n2,0.1\n1,0.2\n", ("imu.csv:4", "time goes backwards")),
        ("imu.csv", "t,yaw_rad\n0,0\n\n1,\n", ("imu.csv:4", "empty cell")),
        ("odometry.csv", "t,dist\n0,0\n", ("odometry.csv:1", "missing column 'distance_m'")),
        ("odometry.csv", "t,distance_m\n0,0\n1,2\n2,1\n", ("odometry.csv:4", "distance decreases")),
        ("range.csv", "t,front_m,left_m,right_m\n0,1,1,x\n", ("range.csv:2", "'x'")),
        ("range.csv", "", ("range.csv", "empty CSV")),
        ("imu.csv", "t,yaw_rad\n", ("imu.csv", "no rows")),
    ],
)
def test_bad_csv_names_file_and_line(
    tiny_mission: Path, name: str, text: str, fragments: tuple[str, ...]
) -> None:
    (tiny_mission / name).write_text(text)
    _expect(tiny_mission, *fragments)


def test_frames_csv_problems(tiny_mission: Path) -> None:
    frames = tiny_mission / "junctions/0001/frames.csv"
    frames.write_text("file,t\n000.png,5.0\n009.png,5.5\n")
    _expect(tiny_mission, "frames.csv:3", "'009.png' does not exist")
    frames.write_text("file,t\n000.png,5.0\n001.png,4.0\n")
    _expect(tiny_mission, "frames.csv:3", "time goes backwards")
    frames.write_text("name,t\n000.png,5.0\n")
    _expect(tiny_mission, "frames.csv:1", "missing column 'file'")


@pytest.mark.parametrize("escape", ["../0000/000.png", "/etc/passwd", "link.png"])
def test_frames_csv_paths_outside_are_refused_unread(tiny_mission: Path, escape: str, tmp_path: Path) -> None:
    outside = tmp_path / "secret.png"
    outside.write_bytes(b"never to be read")
    os.symlink(outside, tiny_mission / "junctions/0001/link.png")
    (tiny_mission / "junctions/0001/frames.csv").write_text(f"file,t\n000.png,5.0\n{escape},5.5\n")
    _expect(tiny_mission, "frames.csv:3", "outside its folder", "refused")


def test_symlinked_image_outside_refused_without_frames_csv(tiny_mission: Path, tmp_path: Path) -> None:
    outside = tmp_path / "secret.png"
    outside.write_bytes(b"never to be read")
    os.symlink(outside, tiny_mission / "junctions/0002/004.png")
    _expect(tiny_mission, "outside its folder")


def test_apple_double_files_are_no_images_without_frames_csv(tiny_mission: Path) -> None:
    # Before: a macOS copy's `._001.png` (a resource fork) was taken as an image: "corrupt image".
    folder = tiny_mission / "junctions/0002"  # no frames.csv: the images are taken in name order
    names = sorted(p.name for p in folder.iterdir())
    (folder / "._001.png").write_bytes(b"\x00\x05\x16\x07 Mac OS X")
    (tiny_mission / "junctions/__MACOSX").mkdir()  # the zip's fork folder: skipped, as before
    mission = load_mission(tiny_mission)
    visit = next(v for v in mission.visits if v.name == "0002")
    assert [f.source.path.name for f in visit.frames] == names


def test_log_named_in_yaml_must_exist(tiny_mission: Path) -> None:
    text = (tiny_mission / "mission.yaml").read_text() + "logs:\n  imu: gyro.csv\n"
    (tiny_mission / "mission.yaml").write_text(text)
    _expect(tiny_mission, "gyro.csv", "does not exist")
    (tiny_mission / "mission.yaml").write_text(text.replace("gyro.csv", "../imu.csv"))
    _expect(tiny_mission, "outside its folder")


def test_log_under_its_default_name_may_be_absent(tiny_mission: Path) -> None:
    # A recorder may write the contract's default logs block although it logged no odometry.
    text = (tiny_mission / "mission.yaml").read_text() + "logs:\n  imu: imu.csv\n  odometry: odometry.csv\n"
    (tiny_mission / "mission.yaml").write_text(text)
    (tiny_mission / "odometry.csv").unlink()
    mission = load_mission(tiny_mission)
    assert mission.odometry is None and mission.imu is not None
    assert any("odometry.csv: named in mission.yaml but absent" in w for w in mission.warnings)


def test_camera_larger_than_the_pixel_limit_is_refused(tiny_mission: Path) -> None:
    from pipetopo.config import load_config

    config = load_config([], ["mission.max_image_pixels=100"])
    with pytest.raises(MissionError, match=r"exceeds mission\.max_image_pixels"):
        load_mission(tiny_mission, config.mission)


def test_csv_row_of_the_wrong_length_names_the_line(tiny_mission: Path) -> None:
    (tiny_mission / "odometry.csv").write_text("t,distance_m\n0,0\n1,1,1\n")
    _expect(tiny_mission, "odometry.csv:3", "expected 2 cells")


def test_csv_row_with_an_extra_cell_is_not_misread(tiny_mission: Path) -> None:
    (tiny_mission / "imu.csv").write_text("t,yaw_rad\n0,0,5\n5,0.5,5\n")
    _expect(tiny_mission, "imu.csv:2", "expected 2 cells")


def test_byte_order_marks_are_accepted(tiny_mission: Path) -> None:
    frames = tiny_mission / "junctions/0001/frames.csv"
    frames.write_bytes(b"\xef\xbb\xbf" + frames.read_bytes())
    imu = tiny_mission / "imu.csv"
    imu.write_bytes(b"\xef\xbb\xbf" + imu.read_bytes().replace(b"\n", b"\r\n"))
    mission = load_mission(tiny_mission)
    assert mission.visits[1].start_time == 5.0
    assert mission.visit_heading_deg(mission.visits[1]) == pytest.approx(math.degrees(0.75))


def test_huge_yaml_number_is_a_clear_error(tiny_mission: Path) -> None:
    text = (tiny_mission / "mission.yaml").read_text().replace("hfov_deg: 100.0", "hfov_deg: " + "9" * 400)
    (tiny_mission / "mission.yaml").write_text(text)
    _expect(tiny_mission, "camera.hfov_deg' must be a number")


def test_hidden_folders_are_not_visits(tiny_mission: Path) -> None:
    (tiny_mission / "junctions/.thumbs").mkdir()
    (tiny_mission / "junctions/__MACOSX").mkdir()
    mission = load_mission(tiny_mission)
    assert [v.name for v in mission.visits] == ["0000", "0001", "0002"]
    assert any(".thumbs" in w and "skipped" in w for w in mission.warnings)


def test_symlinked_visit_folder_or_frames_csv_outside_is_refused(tiny_mission: Path, tmp_path: Path) -> None:
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "000.png").write_bytes((tiny_mission / "junctions/0000/000.png").read_bytes())
    os.symlink(outside, tiny_mission / "junctions/0003")
    _expect(tiny_mission, "junctions/0003", "outside its folder")
    (tiny_mission / "junctions/0003").unlink()
    (outside / "frames.csv").write_text("file,t\n000.png,5.0\n")
    (tiny_mission / "junctions/0001/frames.csv").unlink()
    os.symlink(outside / "frames.csv", tiny_mission / "junctions/0001/frames.csv")
    _expect(tiny_mission, "frames.csv", "outside its folder")


def test_symlinked_visit_folder_inside_the_mission_is_read(tiny_mission: Path) -> None:
    # 0002 has no capture times: a link to it cannot break the visits' time order.
    os.symlink(tiny_mission / "junctions/0002", tiny_mission / "junctions/0003")
    assert [v.name for v in load_mission(tiny_mission).visits] == ["0000", "0001", "0002", "0003"]


def test_empty_file_cell_is_named(tiny_mission: Path) -> None:
    (tiny_mission / "junctions/0001/frames.csv").write_text("file,t\n000.png,5.0\n,5.5\n")
    _expect(tiny_mission, "frames.csv:3", "empty cell in column 'file'")


def test_mcap_form_gets_a_clear_message(tmp_path: Path) -> None:
    (tmp_path / "mission.mcap").write_bytes(b"\x89MCAP0\r\n")
    (tmp_path / "mission.yaml").write_text(
        "camera: {width: 32, height: 24, hfov_deg: 90}\ncapture: {yaw_step_deg: 90}\n"
    )
    _expect(tmp_path, "mission.mcap", "truncated", "byte 8")  # read as a bag (pipetopo.mission.forms)


def _rename_visits(tiny: Path, names: dict[str, str]) -> None:
    for old, new in names.items():
        (tiny / "junctions" / old).rename(tiny / "junctions" / new)


def test_visits_whose_times_go_back_in_name_order_are_refused(tiny_mission: Path) -> None:
    # Folders 9, 10, 11 sort as text 10, 11, 9: visit 9 (t=0.5 s) would follow visit 10 (t=5 s).
    _rename_visits(tiny_mission, {"0000": "9", "0001": "10", "0002": "11"})
    err = _expect(tiny_mission, "visits are not in time order", "visit 9 (t=0.5 to 2 s)")
    assert "starts before visit 10 (t=5 to 6.5 s) ends" in err.message
    assert "(10 before 9): zero-pad the numbers (0009, 0010)" in err.message
    assert err.path == tiny_mission / "junctions" / "9"


def test_overlapping_visits_are_refused_whatever_their_names(tiny_mission: Path) -> None:
    csv = tiny_mission / "junctions" / "0001" / "frames.csv"
    csv.write_text(csv.read_text().replace("5.0\n", "1.5\n", 1))  # starts before 0000 ends (t=2 s)
    err = _expect(tiny_mission, "visit 0001 (t=1.5", "starts before visit 0000 (t=0.5 to 2 s) ends")
    assert "zero-pad" not in err.message


def test_a_burst_short_of_360_is_warned_with_or_without_times_or_logged_pans(tiny_mission: Path) -> None:
    # Before: a visit without frames.csv, or with logged pans, was never checked (it failed only
    # later, in build-map's stitcher).
    for name in ("002.png", "003.png"):
        (tiny_mission / "junctions/0002" / name).unlink()  # 0002 has no frames.csv
    frames = tiny_mission / "junctions/0000/frames.csv"
    frames.write_text(frames.read_text().replace("003.png,2.0,270.0", "003.png,2.0,200.0"))
    warnings = load_mission(tiny_mission).warnings
    assert "visit 0002: 2 images of 90° steps with a 100° field of view do not cover 360°" in warnings
    assert (
        "visit 0000: 4 images whose logged pans leave a 160° gap with a 100° field of view do not cover 360°"
    ) in warnings
    assert not any("0001" in w for w in warnings)
    assert not any("cover 360" in w for w in load_mission(TINY_MISSION).warnings)


def test_many_short_bursts_are_one_warning_not_one_each() -> None:
    # A bag read with too small a mission.visit_gap_s: one visit per image, 132 lines before.
    from pipetopo.mission.folder import mission_warnings
    from pipetopo.mission.model import Camera, CaptureSettings, FileImage, Frame, Visit

    camera = Camera.from_hfov(32, 24, 90.0)
    visits = tuple(
        Visit(f"{i:04d}", i, (Frame(0, FileImage(Path(f"{i}.png")), float(i), 30.0 * i, True),))
        for i in range(7)
    )
    warnings = mission_warnings(camera, CaptureSettings(30.0), visits, None, None)
    assert warnings[0] == (
        "7 visits' bursts do not cover 360° with the 90° field of view (0000, 0001, 0002, 0003, "
        "0004, ...); the first, visit 0000: 1 image whose logged pans leave a 360° gap"
    )
    assert len([w for w in warnings if "cover 360" in w]) == 1


def test_untimed_visits_named_as_unpadded_numbers_get_a_warning(tiny_mission: Path) -> None:
    for visit in ("0000", "0001"):
        (tiny_mission / "junctions" / visit / "frames.csv").unlink()
    _rename_visits(tiny_mission, {"0000": "9", "0001": "10", "0002": "11"})
    mission = load_mission(tiny_mission)
    assert [v.name for v in mission.visits] == ["10", "11", "9"]  # the contract's name order
    assert any("11 sorts before 9 as text" in w and "(0009, 0011)" in w for w in mission.warnings)
    assert not any("sorts before" in w for w in load_mission(TINY_MISSION).warnings)


def test_images_frames_csv_leaves_out_are_left_out_with_a_warning(tiny_mission: Path) -> None:
    # A frames.csv cut short once dropped its images silently; a stray preview.JPG beside the
    # burst then became an error (exit 2). frames.csv says which images the visit has.
    import shutil

    folder = tiny_mission / "junctions" / "0000"
    csv = folder / "frames.csv"
    rows = csv.read_text().splitlines(keepends=True)
    shutil.copyfile(folder / "000.png", folder / "preview.PNG")
    (folder / "notes.txt").write_text("not an image\n")
    mission = load_mission(tiny_mission)
    listed = [row.split(",")[0] for row in rows[1:]]
    assert [f.source.path.name for f in mission.visits[0].frames] == listed
    assert "junctions/0000: frames.csv lists 4 of the 5 images; left out: preview.PNG" in mission.warnings
    csv.write_text("".join(rows[:2]))  # header + the first row
    mission = load_mission(tiny_mission)
    assert [f.source.path.name for f in mission.visits[0].frames] == listed[:1]
    assert (
        "junctions/0000: frames.csv lists 1 of the 5 images; left out: 001.png, 002.png, 003.png, preview.PNG"
        in mission.warnings
    )
    assert not any("left out" in w for w in load_mission(TINY_MISSION).warnings)


def test_an_image_frames_csv_lists_that_is_absent_is_an_error(tiny_mission: Path) -> None:
    csv = tiny_mission / "junctions" / "0000" / "frames.csv"
    (tiny_mission / "junctions" / "0000" / "002.png").unlink()
    err = _expect(tiny_mission, "image '002.png' does not exist")
    assert err.path == csv and err.line == 4


def test_a_folder_name_that_is_not_utf8_gives_text_the_outputs_can_hold(tiny_mission: Path) -> None:
    # A mission folder named caf<0xE9> (Latin-1) once crashed build-map writing map.json (exit 3).
    import json
    import shutil

    root = Path(os.fsdecode(os.fsencode(tiny_mission.parent) + b"/caf\xe9"))
    try:
        shutil.copytree(tiny_mission, root)
    except (OSError, UnicodeError):
        pytest.skip("this file system does not take file names that are not UTF-8")
    text = (root / "mission.yaml").read_text()
    kept = [line for line in text.splitlines() if not line.startswith("name:")]
    (root / "mission.yaml").write_text("\n".join(kept) + "\n")
    (root / "junctions" / "0002").rename(Path(os.fsdecode(os.fsencode(root) + b"/junctions/0002-\xff")))
    mission = load_mission(root)
    assert mission.name == "caf\\xe9"  # the byte that is not UTF-8, as a backslash escape
    assert [v.name for v in mission.visits] == ["0000", "0001", "0002-\\xff"]
    document = {"mission": mission.name, "visits": [v.name for v in mission.visits], "w": mission.warnings}
    json.dumps(document, ensure_ascii=False).encode("utf-8")  # strict: no lone surrogate left
    assert load_mission(TINY_MISSION).name == "tiny-fixture"


def test_name_and_robot_are_the_text_written(tiny_mission: Path) -> None:
    # Contract 1a calls both free text: an unquoted date or "on" is that text, not a date or True.
    yaml_path = tiny_mission / "mission.yaml"
    text = yaml_path.read_text()
    kept = [line for line in text.splitlines() if not line.startswith(("name:", "robot:"))]
    yaml_path.write_text("\n".join(["name: 2024-03-02", "robot: on", *kept]) + "\n")
    mission = load_mission(tiny_mission)
    assert (mission.name, mission.robot) == ("2024-03-02", "on")
    yaml_path.write_text("\n".join(["name: [a, b]", *kept]) + "\n")
    _expect(tiny_mission, "'name' must be text", "in quotes")


@pytest.mark.parametrize("offset, wrap", [(300.0, "0..360"), (150.0, "-180..180")])
def test_pans_logged_as_a_wrapped_angle_are_unwrapped_as_a_bag_s_are(
    tmp_path: Path, offset: float, wrap: str
) -> None:
    # Before: every visit failed in build-map ("camera pans are not monotonic ([299.9, 329.7,
    # 359.3, 29.4, ...])"), and validate blamed "12 images whose logged pans leave a 330° gap".
    import shutil

    from pipetopo.config import default_config
    from pipetopo.geometry.stitch import _check_pattern
    from pipetopo.mission.convert import convert
    from tests.conftest import REPO

    tree6 = REPO / "sample_missions" / "tree6"
    shutil.copytree(tree6, tmp_path / "m")
    for frames in sorted((tmp_path / "m" / "junctions").glob("*/frames.csv")):
        lines = frames.read_text().splitlines()
        rows = [line.rsplit(",", 1) for line in lines[1:]]
        shifted = [float(pan) + offset for _, pan in rows]
        wrapped = [p % 360.0 if wrap == "0..360" else (p + 180.0) % 360.0 - 180.0 for p in shifted]
        assert np.any(np.abs(np.diff(wrapped)) > 180.0)  # the burst crosses the wrap
        frames.write_text(
            "\n".join([lines[0], *(f"{r[0]},{p:.4f}" for r, p in zip(rows, wrapped, strict=True))]) + "\n"
        )
    original, mission = load_mission(tree6), load_mission(tmp_path / "m")
    for before, after in zip(original.visits, mission.visits, strict=True):
        turns = np.round((after.pans_deg[0] - before.pans_deg[0] - offset) / 360.0)
        np.testing.assert_allclose(after.pans_deg, before.pans_deg + offset + 360.0 * turns, atol=1e-3)
        assert _check_pattern(after.pans_deg, mission.camera, after.name, []) == 1.0
    assert not any("cover 360" in w for w in mission.warnings)
    convert(mission, tmp_path / "m.mcap", "mcap", default_config().mission)  # read back the same
    for folder_visit, bag_visit in zip(mission.visits, load_mission(tmp_path / "m.mcap").visits, strict=True):
        np.testing.assert_allclose(bag_visit.pans_deg, folder_visit.pans_deg, atol=1e-6)


def test_continuous_pans_are_read_bit_for_bit() -> None:
    # Unwrapping must not move a valid mission's pans (its map stays byte-identical).
    from pipetopo.mission.bounds import unwrap_pans
    from tests.conftest import REPO

    for name in ("tree6", "loop5"):
        for visit in load_mission(REPO / "sample_missions" / name).visits:
            pans = visit.pans_deg
            assert unwrap_pans(pans).tobytes() == pans.tobytes()
            assert unwrap_pans(pans, direction=30.0).tobytes() == pans.tobytes()
            assert unwrap_pans(np.radians(pans), turn=2.0 * math.pi).tobytes() == np.radians(pans).tobytes()


@pytest.mark.parametrize("step", [30.0, -30.0])
def test_frames_dropped_mid_burst_keep_the_capture_s_turn(tmp_path: Path, step: float) -> None:
    # Six frames lost between 60° and 270°: a 210° step the capture's way, not 150° back (which
    # would read as a burst that turns round and fail every visit as "not monotonic").
    from pipetopo.mission.bounds import unwrap_pans

    logged = [0.0, step, 2 * step, 9 * step, 10 * step, 11 * step]
    wrapped = [p % 360.0 for p in logged]
    np.testing.assert_allclose(unwrap_pans(wrapped, direction=step) - wrapped[0], logged, atol=1e-9)
    np.testing.assert_allclose(unwrap_pans(logged, direction=step), logged, atol=0)
    assert not np.allclose(unwrap_pans(logged) - logged[0], logged)  # the shorter way: 150° back


def test_a_folder_visit_with_frames_dropped_keeps_its_wide_step(tmp_path: Path) -> None:
    import shutil

    from tests.conftest import REPO

    shutil.copytree(REPO / "sample_missions" / "tree6", tmp_path / "m")
    visit = tmp_path / "m" / "junctions" / "0000"
    lines = (visit / "frames.csv").read_text().splitlines()
    kept = [lines[0], *lines[1:4], *lines[10:]]  # images 3-8 lost: a ~210° step between 2 and 9
    for line in lines[4:10]:
        (visit / line.split(",")[0]).unlink()
    (visit / "frames.csv").write_text("\n".join(kept) + "\n")
    pans = load_mission(tmp_path / "m").visits[0].pans_deg
    assert np.all(np.diff(pans) > 0) and 200.0 < float(np.max(np.diff(pans))) < 220.0


def test_a_clockwise_servo_logged_in_0_360_reads_clockwise_whatever_yaw_step_says(tmp_path: Path) -> None:
    # The contract reads yaw_step_deg only where pans are not logged: the pans' own steps say
    # which way the burst turns (tree6's mission.yaml keeps its positive step here).
    import shutil

    from tests.conftest import REPO

    shutil.copytree(REPO / "sample_missions" / "tree6", tmp_path / "m")
    visit = tmp_path / "m" / "junctions" / "0000"
    lines = (visit / "frames.csv").read_text().splitlines()
    rows = [line.rsplit(",", 1) for line in lines[1:]]
    clockwise = [(100.0 - float(pan)) % 360.0 for _, pan in rows]  # 99.9, 70.3, ..., 10.x, 340.x, ...
    kept = [lines[0], *(f"{r[0]},{p:.4f}" for r, p in zip(rows, clockwise, strict=True))]
    del kept[4:7]  # and three frames dropped: a step of about -120°
    for line in lines[4:7]:
        (visit / line.split(",")[0]).unlink()
    (visit / "frames.csv").write_text("\n".join(kept) + "\n")
    pans = load_mission(tmp_path / "m").visits[0].pans_deg
    assert np.all(np.diff(pans) < 0) and -130.0 < float(np.min(np.diff(pans))) < -110.0
