"""The panorama PNG codec: lossless, grey + alpha, readable by OpenCV and Pillow alike."""

from __future__ import annotations

import io
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from PIL import Image

from pipetopo.pipeline.records import encode_png, panorama_png, quantise, read_json, read_panorama_png


def _panorama(shape: tuple[int, int], seed: int) -> SimpleNamespace:
    rng = np.random.default_rng(seed)
    image = quantise(rng.random(shape).astype(np.float32))
    image[:, : shape[1] // 3] = 1.0  # a run of 255 above 0: the Up filter's differences wrap
    return SimpleNamespace(image=image, valid=rng.random(shape) > 0.3)


@pytest.mark.parametrize(("shape", "seed"), [((1, 1), 0), ((3, 7), 1), ((48, 361), 2)])
def test_the_png_holds_the_pixels_and_mask_exactly(shape: tuple[int, int], seed: int) -> None:
    panorama = _panorama(shape, seed)
    data = encode_png(panorama)

    image, valid = read_panorama_png(data)
    assert np.array_equal(image, panorama.image)
    assert np.array_equal(valid, panorama.valid)
    # OpenCV reads it as the BGRA image the codec describes (grey three times, then alpha).
    decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(decoded, panorama_png(panorama))
    # An independent decoder (it checks every chunk's CRC) sees grey + alpha.
    with Image.open(io.BytesIO(data)) as other:
        other.load()
        assert other.mode == "LA" and other.size == (shape[1], shape[0])
        pixels = np.asarray(other)
    assert np.array_equal(pixels[:, :, 0], np.rint(panorama.image * 255).astype(np.uint8))
    assert np.array_equal(pixels[:, :, 1] == 255, panorama.valid)


def test_the_same_panorama_gives_the_same_bytes() -> None:
    assert encode_png(_panorama((20, 50), 3)) == encode_png(_panorama((20, 50), 3))
    assert encode_png(_panorama((20, 50), 3)) != encode_png(_panorama((20, 50), 4))


@pytest.mark.parametrize(("shape", "seed"), [((1, 1), 0), ((3, 7), 1), ((48, 361), 2)])
def test_a_packed_panorama_unpacks_to_the_same_pixels_and_fields(shape: tuple[int, int], seed: int) -> None:
    from pipetopo.geometry.panorama import Panorama
    from pipetopo.pipeline.records import PackedPanorama

    pixels = _panorama(shape, seed)
    panorama = Panorama(
        visit="0007",
        image=pixels.image,
        valid=pixels.valid,
        px_per_deg=5.123456789,
        heading_left_deg=-12.3456789,
        image_yaw_deg=(0.1, 30.2),
        loop_residual_deg=0.0123456789,
        method="fused",
        warnings=("a warning",),
    )
    packed = PackedPanorama.of(panorama)
    if panorama.image.size >= 64:  # what travels to a worker: a byte and a bit a pixel, not 4 and 1
        assert packed.grey.nbytes + packed.bits.nbytes < (panorama.image.nbytes + panorama.valid.nbytes) / 4
    back = packed.unpack()
    assert back.image.dtype == panorama.image.dtype and back.valid.dtype == np.bool_
    assert np.array_equal(back.image, panorama.image) and np.array_equal(back.valid, panorama.valid)
    assert back.image.tobytes() == panorama.image.tobytes()  # bit for bit, not only equal as floats
    rest = {k: v for k, v in vars(back).items() if k not in ("image", "valid")}
    assert rest == {k: v for k, v in vars(panorama).items() if k not in ("image", "valid")}


def test_every_grey_level_survives_quantise_pack_and_unpack() -> None:
    from pipetopo.geometry.panorama import Panorama
    from pipetopo.pipeline.records import PackedPanorama

    image = quantise((np.arange(256, dtype=np.float64) / 255.0).astype(np.float32)[None, :])
    panorama = Panorama("v", image, np.ones(image.shape, bool), 1.0, 0.0, (), 0.0, "m", ())
    assert np.array_equal(PackedPanorama.of(panorama).grey[0], np.arange(256))
    assert PackedPanorama.of(panorama).unpack().image.tobytes() == image.tobytes()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_quantise_grey_gives_quantise_and_the_pngs_grey_in_one_go(dtype: type) -> None:
    from pipetopo.geometry.panorama import Panorama
    from pipetopo.pipeline.records import PackedPanorama, _grey_alpha, quantise_grey

    rng = np.random.default_rng(7)
    raw = (rng.random((37, 301)) * 1.1 - 0.05).astype(dtype)  # out of 0..1 too: clipped alike
    raw[0, :256] = np.arange(256) / 255.0  # every level exactly, and the halves between two
    raw[1, :255] = (np.arange(255) + 0.5) / 255.0
    image, grey = quantise_grey(raw)
    assert image.dtype == np.float32 and grey.dtype == np.uint8
    assert np.array_equal(image, quantise(raw))
    panorama = Panorama("0001", image, rng.random(raw.shape) > 0.2, 5.0, 0.0, (0.0,), 0.0, "fused")
    assert np.array_equal(grey, _grey_alpha(panorama)[0])
    assert encode_png(panorama, grey) == encode_png(panorama)
    given, made = PackedPanorama.of(panorama, grey), PackedPanorama.of(panorama)
    assert np.array_equal(given.grey, made.grey) and np.array_equal(given.bits, made.bits)


def test_a_damaged_record_reads_as_missing_even_nested_past_json_s_recursion(tmp_path) -> None:
    # A record is pipetopo's own cache: damaged means recomputed, never an internal error.
    record = tmp_path / "0002.stitch.json"
    record.write_text('{"visit": "0002", "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    assert read_json(record) is None
    record.write_text('{"visit": "0002"')
    assert read_json(record) is None
    record.write_text('{"visit": "0002"}')
    assert read_json(record) == {"visit": "0002"}
