"""The figures' PNG encoder: files that another decoder (Pillow) reads back exactly."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from stsmc_pin.png import SIGNATURE, encode_rgb


@pytest.mark.parametrize("channels", [3, 4])
def test_decodes_to_the_same_rgb_pixels(channels: int) -> None:
    rng = np.random.default_rng(7)
    pixels = rng.integers(0, 256, size=(37, 53, channels), dtype=np.uint8)
    pixels[:10] = 255  # flat rows, as most of a figure
    data = encode_rgb(pixels, dpi=110)
    assert data.startswith(SIGNATURE)
    image = Image.open(io.BytesIO(data))
    assert image.mode == "RGB" and image.size == (53, 37)
    np.testing.assert_array_equal(np.asarray(image), pixels[:, :, :3])
    assert image.info["dpi"] == pytest.approx((110, 110), abs=0.01)


def test_every_level_decodes_and_no_dpi_records_none() -> None:
    pixels = np.zeros((4, 5, 3), dtype=np.uint8)
    pixels[1, 2] = (10, 20, 30)
    for level in (0, 1, 9):
        image = Image.open(io.BytesIO(encode_rgb(pixels, level=level)))
        np.testing.assert_array_equal(np.asarray(image), pixels)
        assert "dpi" not in image.info


@pytest.mark.parametrize(
    "pixels",
    [np.zeros((4, 5), np.uint8), np.zeros((4, 5, 2), np.uint8), np.zeros((4, 5, 3), np.float64)],
)
def test_refuses_what_is_not_rgb_bytes(pixels: np.ndarray) -> None:
    with pytest.raises(ValueError, match="pixels: expected uint8"):
        encode_rgb(pixels)
