"""The colour histogram's grey bins (``colour.grey_bins``): achromatic pixels by brightness, after the hue bins."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ocular_skill.config import ColourConfig
from ocular_skill.perception.features2d import colour_bins, colour_histogram


def _hs_bin(rgb: tuple[int, int, int], cfg: ColourConfig) -> int:
    h, s, _ = cv2.cvtColor(np.uint8([[rgb]]), cv2.COLOR_RGB2HSV)[0, 0]
    return int(h) * cfg.hue_bins // 180 * cfg.saturation_bins + int(s) * cfg.saturation_bins // 256


def test_grey_bins_take_dark_and_unsaturated_pixels_by_brightness() -> None:
    cfg = ColourConfig(grey_bins=4, grey_saturation=25, min_value=30)
    crop = np.zeros((10, 40, 3), np.uint8)
    crop[:, :10] = (255, 0, 0)  # red: chromatic
    crop[:, 10:20] = (10, 10, 10)  # black (V = 10 < min_value): the darkest grey bin, not left out
    crop[:, 20:30] = (140, 140, 150)  # grey-blue, saturation 17 < 25: the bin of V = 150, 150 * 4 // 256 = 2
    crop[:, 30:] = (250, 250, 250)  # white: the brightest grey bin
    h = colour_histogram(crop, None, cfg)
    hs = cfg.hue_bins * cfg.saturation_bins
    assert h.shape == (colour_bins(cfg),) == (hs + 4,) and h.dtype == np.float32
    assert h.sum() == pytest.approx(1.0)
    assert h[_hs_bin((255, 0, 0), cfg)] == pytest.approx(0.25)
    assert h[hs:] == pytest.approx([0.25, 0.0, 0.25, 0.25])
    assert h[:hs].sum() == pytest.approx(0.25)  # no achromatic pixel in a hue bin


def test_grey_bins_obey_the_mask_and_default_to_none() -> None:
    cfg = ColourConfig(grey_bins=8)
    crop = np.zeros((10, 20, 3), np.uint8)
    crop[:, :10] = (0, 0, 255)
    crop[:, 10:] = (0, 0, 0)
    mask = np.zeros((10, 20), np.uint8)
    mask[:, :10] = 255
    h = colour_histogram(crop, mask, cfg)
    assert h[-8:].sum() == 0 and h.sum() == pytest.approx(1.0)  # the black half is outside the mask
    assert colour_histogram(crop, np.zeros((10, 20), np.uint8), cfg).shape == (colour_bins(cfg),)
    plain = colour_histogram(crop, None, ColourConfig())
    assert plain.shape == (ColourConfig().hue_bins * ColourConfig().saturation_bins,)
    assert plain[_hs_bin((0, 0, 255), ColourConfig())] == pytest.approx(1.0)  # black left out without grey bins
    with pytest.raises(ValueError, match="grey_bins"):
        ColourConfig(grey_bins=-1)
