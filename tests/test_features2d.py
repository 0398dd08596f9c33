"""ORB extraction and the hue-saturation (or CIELAB) histogram: shapes, masks, config use, and real small crops."""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np
import pytest

from ocular_skill.config import ColourConfig, OcularConfig, OrbConfig
from ocular_skill.perception import features2d
from ocular_skill.perception.features2d import (
    _object_window,
    _orb,
    _upscale_factor,
    _upscaled,
    colour_bins,
    colour_histogram,
    extract_orb,
)


def _texture(h: int = 128, w: int = 128, seed: int = 0) -> np.ndarray:
    """A deterministic blobby RGB texture with plenty of corners."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (h // 8, w // 8, 3), dtype=np.uint8)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_NEAREST)


def test_orb_shapes_and_dtypes():
    f = extract_orb(_texture(), None, OrbConfig())
    assert len(f) > 50
    assert f.keypoints.shape == (len(f), 2) and f.keypoints.dtype == np.float32
    assert f.descriptors.shape == (len(f), 32) and f.descriptors.dtype == np.uint8


def test_orb_flat_or_fully_masked_crop_gives_empty_arrays_not_none():
    flat = np.full((128, 128, 3), 120, np.uint8)
    for crop, mask in ((flat, None), (_texture(), np.zeros((128, 128), np.uint8))):
        f = extract_orb(crop, mask, OrbConfig())
        assert len(f) == 0
        assert f.keypoints.shape == (0, 2) and f.descriptors.shape == (0, 32) and f.descriptors.dtype == np.uint8


def test_orb_keypoints_stay_inside_the_mask():
    mask = np.zeros((128, 128), np.uint8)
    mask[:, :64] = 255
    f = extract_orb(_texture(), mask, OrbConfig())
    assert len(f) > 10
    assert f.keypoints[:, 0].max() < 64
    boolean = extract_orb(_texture(), mask.astype(bool), OrbConfig())  # a bool mask means the same
    np.testing.assert_array_equal(boolean.descriptors, f.descriptors)


def test_orb_uses_every_config_field():
    crop = _texture()
    base = OrbConfig()
    assert len(extract_orb(crop, None, dataclasses.replace(base, nfeatures=20))) <= 20
    few = len(extract_orb(crop, None, dataclasses.replace(base, fast_threshold=60)))
    assert few < len(extract_orb(crop, None, base))
    # a border of 31 px (OpenCV's default) leaves a 128 px crop only its centre
    pts = extract_orb(crop, None, dataclasses.replace(base, edge_threshold=31, patch_size=31)).keypoints
    assert pts.min() >= 31 - 1 and pts.max() <= 128 - 31
    assert len(extract_orb(crop, None, dataclasses.replace(base, nlevels=1))) < len(extract_orb(crop, None, base))


def test_orb_min_side_detects_on_an_upscaled_crop_and_reports_crop_pixels():
    crop = _texture()
    mask = np.zeros((128, 128), np.uint8)
    mask[:, :64] = 255
    base = OrbConfig(edge_threshold=31, patch_size=31, nfeatures=500)
    plain = extract_orb(crop, mask, base)
    big = extract_orb(crop, mask, dataclasses.replace(base, min_side=256))
    assert len(big) > 2 * len(plain)  # a 31 px border leaves a 128 px crop only its centre, not a 256 px one
    assert big.keypoints.min() >= 0 and big.keypoints[:, 0].max() < 64 and big.keypoints[:, 1].max() < 128
    assert big.keypoints[:, 1].min() < 31 - 1  # the border is 31 px of the upscaled image, 15.5 of the crop
    same = extract_orb(crop, mask, dataclasses.replace(base, min_side=128))  # already that large: unchanged
    np.testing.assert_array_equal(same.descriptors, plain.descriptors)
    np.testing.assert_array_equal(same.keypoints, plain.keypoints)


def test_orb_min_side_upscaling_of_a_sliver_is_bounded():
    gray, cfg = np.zeros((10, 480), np.uint8), OrbConfig(min_side=256)
    sliver = np.full((10, 480), 255, np.uint8)
    out, mask, factor = _upscaled(gray, sliver, _upscale_factor(gray.shape, sliver, cfg))
    assert out.shape == mask.shape and out.shape[1] <= 4 * 256 and factor == pytest.approx(out.shape[1] / 480)
    assert _upscale_factor((10, 2000), None, cfg) == 1.0  # already long: not upscaled
    assert _upscale_factor(gray.shape, None, OrbConfig()) == 1.0
    assert _upscaled(gray, None, 1.0)[2] == 1.0


def test_orb_object_side_upscales_by_the_objects_size_within_three_times():
    """``orb.object_side``: the factor makes the mask's sqrt(area) about ``object_side``, 1x for a big object, 3x at
    most; without a mask the crop's area stands for the object's; it takes the place of ``min_side``."""
    cfg = OrbConfig(object_side=160, min_side=512)
    mask = np.zeros((128, 128), np.uint8)
    mask[44:84, 44:84] = 255  # a 40 x 40 object: 160 / 40 = 4, bounded to 3
    assert _upscale_factor(mask.shape, mask, cfg) == 3.0
    mask[:] = 0
    mask[:80, :80] = 255  # 80 x 80: 2x
    assert _upscale_factor(mask.shape, mask, cfg) == pytest.approx(2.0)
    assert _upscale_factor((400, 400), None, cfg) == 1.0  # a big crop, no mask: unchanged (min_side unused)
    crop = _texture()
    big = extract_orb(crop, mask, dataclasses.replace(cfg, edge_threshold=31, patch_size=31))
    assert len(big) > 0 and big.keypoints.min() >= 0 and big.keypoints.max() < 80 + 1  # in crop pixels, on the mask


def _images_orb_sees(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, ...]]:
    """The shapes of the images ORB's detector is given from now on (the list fills as extract_orb runs)."""
    seen: list[tuple[int, ...]] = []
    real = features2d._orb

    class Spy:
        def __init__(self, orb: cv2.ORB) -> None:
            self.orb = orb

        def detectAndCompute(self, image: np.ndarray, m: np.ndarray) -> tuple[object, object]:
            seen.append(image.shape)
            return self.orb.detectAndCompute(image, m)

    monkeypatch.setattr(features2d, "_orb", lambda c: Spy(real(c)))
    return seen


def test_orb_object_side_sees_only_the_masks_box_and_reports_crop_pixels(monkeypatch):
    """A small object in a large crop: ORB sees the mask's box and a margin, upscaled, not the whole upscaled crop
    (its cost follows the object); the keypoints are in the crop's pixels, on the mask, and the same as those of
    the crop cut to that window."""
    cfg = OrbConfig(object_side=160, edge_threshold=31, patch_size=31, nfeatures=500)  # plain ORB: no contrib
    crop, mask = _texture(480, 640), np.zeros((480, 640), np.uint8)
    mask[300:360, 400:460] = 255  # 60 x 60 px: 160 / 60 = 2.67x
    # the margin: 31 px of the top pyramid level (1.2 ** 7 = 3.58x smaller) in crop pixels, 31 * 3.58 / 2.67 = 42
    assert _object_window(mask.shape, mask, 160 / 60, cfg) == (400 - 42, 300 - 42, 460 + 42, 360 + 42)
    seen = _images_orb_sees(monkeypatch)
    f = extract_orb(crop, mask, cfg)
    assert seen == [(384, 384)]  # (60 + 2 * 42) x 2.67, not 1280 x 1707 (the whole crop upscaled)
    assert len(f) > 50
    assert f.keypoints[:, 0].min() >= 400 and f.keypoints[:, 0].max() < 460
    assert f.keypoints[:, 1].min() >= 300 and f.keypoints[:, 1].max() < 360
    cut = extract_orb(np.ascontiguousarray(crop[258:402, 358:502]), np.ascontiguousarray(mask[258:402, 358:502]), cfg)
    np.testing.assert_array_equal(cut.keypoints + np.float32([358, 258]), f.keypoints)
    np.testing.assert_array_equal(cut.descriptors, f.descriptors)
    # without object_side (or not upscaled, or no mask) ORB sees the whole crop, as before
    for c, factor, m in ((OrbConfig(), 1.0, mask), (cfg, 1.0, mask), (cfg, 2.0, None)):
        assert _object_window(mask.shape, m, factor, c) == (0, 0, 640, 480)


def test_orb_object_side_bounds_the_upscaled_window_of_a_scattered_mask(monkeypatch):
    """A speckled mask's box is the whole crop and its few pixels ask for the largest factor: the factor drops so
    the upscaled window holds at most _MAX_OBJECT_WINDOW times a compact object's pixels (none: the crop as it is),
    and the keypoints stay in the crop's pixels, on the mask's box."""
    cfg = OrbConfig(object_side=160, edge_threshold=31, patch_size=31, nfeatures=500)
    limit = features2d._MAX_OBJECT_WINDOW * (160 + 2 * features2d._top_border(cfg)) ** 2
    seen = _images_orb_sees(monkeypatch)
    for h, w in ((480, 640), (200, 200)):
        crop, speck = _texture(h, w), np.zeros((h, w), np.uint8)
        for y, x in ((16, 16), (16, w - 40), (h - 40, 16), (h - 40, w - 40), (h // 2, w // 2)):
            speck[y:y + 24, x:x + 24] = 255  # five 24 px specks in the corners and the middle: the box is the crop
        assert _upscale_factor(speck.shape, speck, cfg) > 2.5  # what the factor alone would ask
        seen.clear()
        f = extract_orb(crop, speck, cfg)
        (sh, sw), = seen
        assert sh * sw <= limit * 1.01 or (sh, sw) == (h, w), (sh, sw)
        assert len(f) > 0 and f.keypoints.min() >= 0
        assert f.keypoints[:, 0].max() < w and f.keypoints[:, 1].max() < h
    assert seen == [(540, 540)]  # the 200 px crop 2.7x, not 3x (the 640 x 480 one as it is, 1x)


def test_orb_object_side_window_at_the_crops_edge_and_not_square(monkeypatch):
    """A mask touching the crop's left edge (x0 = 0, y0 > 0) in a window taller than wide, at a factor whose whole
    pixels differ per axis: the keypoints are those of the crop cut to the window, moved back, and y is divided by
    y's own factor (the window's rows upscaled), not x's."""
    cfg = OrbConfig(object_side=160, edge_threshold=31, patch_size=31, nfeatures=500)
    crop, mask = _texture(480, 640), np.zeros((480, 640), np.uint8)
    mask[110:370, 0:70] = 255  # 70 x 260 px: 160 / sqrt(18200) = 1.186x; the window 164 x 448 px -> 195 x 531
    x0, y0, x1, y1 = _object_window(mask.shape, mask, _upscale_factor(mask.shape, mask, cfg), cfg)
    assert (x0, y0, x1, y1) == (0, 16, 164, 464)
    f = extract_orb(crop, mask, cfg)
    cut = extract_orb(np.ascontiguousarray(crop[y0:y1, x0:x1]), np.ascontiguousarray(mask[y0:y1, x0:x1]), cfg)
    assert len(f) > 50
    np.testing.assert_array_equal(cut.keypoints + np.float32([x0, y0]), f.keypoints)
    # a keypoint at the upscaled window's last pixel comes back at the window's last pixel on both axes
    seen: list[tuple[int, ...]] = []

    class Corner:
        def detectAndCompute(self, image: np.ndarray, m: np.ndarray) -> tuple[object, object]:
            seen.append(image.shape)
            return [cv2.KeyPoint(image.shape[1] - 1, image.shape[0] - 1, 31)], np.zeros((1, 32), np.uint8)

    monkeypatch.setattr(features2d, "_orb", lambda c: Corner())
    corner = extract_orb(crop, mask, cfg).keypoints[0]
    (big_h, big_w), = seen
    assert (big_w, big_h) == (195, 531) and 195 / 164 != 531 / 448  # whole pixels: the axes' factors differ
    np.testing.assert_allclose(corner, [(big_w - 1) * 164 / big_w, y0 + (big_h - 1) * 448 / big_h], atol=1e-3)


def test_orb_detector_is_cached_per_config():
    a = OrbConfig()
    assert _orb(a) is _orb(OrbConfig())
    assert _orb(a) is not _orb(dataclasses.replace(a, nfeatures=100))


def test_orb_is_deterministic():
    a = extract_orb(_texture(), None, OrbConfig())
    b = extract_orb(_texture(), None, OrbConfig())
    np.testing.assert_array_equal(a.descriptors, b.descriptors)


@pytest.mark.parametrize(
    "crop, mask, match",
    [
        (np.zeros((32, 32, 4), np.uint8), None, "HxWx3 uint8"),
        (np.zeros((32, 32, 3), np.float32), None, "HxWx3 uint8"),
        (np.zeros((32, 32, 3), np.uint8), np.zeros((32, 31), np.uint8), "mask must be HxW"),
        (np.zeros((32, 32, 3), np.uint8), np.zeros((32, 32), np.float32), "mask must be uint8 or bool"),
    ],
)
def test_bad_inputs_are_rejected(crop, mask, match):
    with pytest.raises(ValueError, match=match):
        extract_orb(crop, mask, OrbConfig())
    with pytest.raises(ValueError, match=match):
        colour_histogram(crop, mask, ColourConfig())


def _hs_bin(rgb: tuple[int, int, int], cfg: ColourConfig) -> int:
    h, s, _ = cv2.cvtColor(np.uint8([[rgb]]), cv2.COLOR_RGB2HSV)[0, 0]
    return int(h) * cfg.hue_bins // 180 * cfg.saturation_bins + int(s) * cfg.saturation_bins // 256


def test_histogram_is_normalised_and_reads_rgb():
    cfg = ColourConfig()
    red = np.zeros((20, 20, 3), np.uint8)
    red[..., 0] = 255  # RGB red: hue 0; read as BGR it would be blue (hue 120)
    h = colour_histogram(red, None, cfg)
    assert h.shape == (cfg.hue_bins * cfg.saturation_bins,) and h.dtype == np.float32
    assert h.sum() == pytest.approx(1.0)
    assert h[_hs_bin((255, 0, 0), cfg)] == pytest.approx(1.0)
    textured = colour_histogram(_texture(), None, cfg)
    assert textured.sum() == pytest.approx(1.0) and np.count_nonzero(textured) > 10


def test_histogram_uses_only_masked_bright_pixels():
    cfg = ColourConfig(min_value=30)
    crop = np.zeros((10, 30, 3), np.uint8)
    crop[:, :10] = (255, 0, 0)  # red
    crop[:, 10:20] = (0, 0, 255)  # blue
    crop[:, 20:] = (0, 20, 0)  # too dark to count (V = 20)
    mask = np.zeros((10, 30), np.uint8)
    mask[:, :10] = 1
    only_red = colour_histogram(crop, mask, cfg)
    assert only_red[_hs_bin((255, 0, 0), cfg)] == pytest.approx(1.0)
    both = colour_histogram(crop, None, cfg)  # the dark third is left out
    assert both[_hs_bin((255, 0, 0), cfg)] == pytest.approx(0.5)
    assert both[_hs_bin((0, 0, 255), cfg)] == pytest.approx(0.5)
    assert both.sum() == pytest.approx(1.0)


def test_histogram_without_pixels_is_all_zeros():
    cfg = ColourConfig()
    dark = np.full((16, 16, 3), 10, np.uint8)
    assert not colour_histogram(dark, None, cfg).any()
    assert not colour_histogram(_texture(16, 16), np.zeros((16, 16), np.uint8), cfg).any()
    with pytest.raises(ValueError, match="bins"):
        colour_histogram(_texture(16, 16), None, ColourConfig(hue_bins=0))


def _lab_bin(rgb: tuple[int, int, int], cfg: ColourConfig) -> int:
    lab = cv2.cvtColor(np.array([[rgb]], np.uint8), cv2.COLOR_RGB2LAB)[0, 0].astype(int)
    n = cfg.chroma_bins
    return (lab[0] * cfg.lightness_bins // 256 * n + lab[1] * n // 256) * n + lab[2] * n // 256


def test_lab_space_bins_lightness_and_both_opponent_axes_of_masked_pixels():
    cfg = ColourConfig(space="lab", lightness_bins=3, chroma_bins=8)
    crop = np.zeros((10, 40, 3), np.uint8)
    crop[:, :10] = (255, 0, 0)  # red: high a*
    crop[:, 10:20] = (0, 0, 255)  # blue: low b*
    crop[:, 20:30] = (10, 10, 10)  # black: counted (no min_value in lab), the darkest neutral bin
    crop[:, 30:] = (250, 250, 250)  # white: outside the mask
    mask = np.full((10, 40), 255, np.uint8)
    mask[:, 30:] = 0
    h = colour_histogram(crop, mask, cfg)
    assert h.shape == (colour_bins(cfg),) == (3 * 8 * 8,) and h.dtype == np.float32
    assert h.sum() == pytest.approx(1.0)
    bins = [_lab_bin(c, cfg) for c in ((255, 0, 0), (0, 0, 255), (10, 10, 10), (250, 250, 250))]
    assert len(set(bins)) == 4  # four colours, four bins
    assert h[bins[:3]] == pytest.approx([1 / 3] * 3) and h[bins[3]] == 0
    hsv = colour_histogram(crop, mask, ColourConfig())  # the default is still hue x saturation
    assert hsv.shape == (ColourConfig().hue_bins * ColourConfig().saturation_bins,)
    assert not colour_histogram(crop, np.zeros((10, 40), np.uint8), cfg).any()
    assert colour_histogram(crop, None, cfg).shape == (colour_bins(cfg),)


def test_lab_space_config_is_checked():
    assert colour_bins(ColourConfig(space="lab", lightness_bins=2, chroma_bins=6)) == 72
    with pytest.raises(ValueError, match=r"colour\.space"):
        ColourConfig(space="rgb")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="chroma_bins"):
        ColourConfig(space="lab", chroma_bins=0)
    with pytest.raises(ValueError, match="lightness_bins"):
        ColourConfig(lightness_bins=0)


# --------------------------------------------------------------------------------------------- real small crops
@functools.lru_cache(maxsize=1)
def _lmo_crops(root: str) -> list[tuple[np.ndarray, np.ndarray]]:
    from ocular_skill.evaluation.datasets import lmo

    min_side = OcularConfig().roi.crop_min_side
    return [lmo.load_view(v, min_side) for v in lmo.read_manifest(root)]


@pytest.mark.shared_data
def test_default_orb_finds_keypoints_on_real_small_crops(shared_data):
    """Measured on the 700 LM-O crops (40-130 px, upscaled to 128): with the shipped config the median crop has
    126 keypoints and 96 % have at least 10; OpenCV's defaults (edge 31, patch 31, FAST 20) give a median of 13
    and leave 44 % below 10, which is why OrbConfig departs from them."""
    crops = _lmo_crops(str(shared_data.path("lmo")))
    ours = np.array([len(extract_orb(c, m, OrbConfig())) for c, m in crops])
    opencv = OrbConfig(edge_threshold=31, patch_size=31, fast_threshold=20)
    theirs = np.array([len(extract_orb(c, m, opencv)) for c, m in crops])
    assert np.mean(ours >= 10) >= 0.9
    assert np.median(ours) >= 80
    assert np.median(theirs) * 4 <= np.median(ours)
    assert np.mean(theirs < 10) >= 0.3


def test_orb_mask_is_any_nonzero_whatever_its_values_or_layout():
    """Any nonzero uint8 value is inside (the ROI's 0/255, a label image's 1 or 7), and a strided view of a larger
    mask or a Fortran-ordered one gives the same keypoints and descriptors as the contiguous 0/255 mask."""
    crop = _texture(seed=3)
    rng = np.random.default_rng(3)
    inside = np.zeros((128, 128), bool)
    inside[16:112, 8:100] = True
    reference = extract_orb(crop, np.where(inside, 255, 0).astype(np.uint8), OrbConfig())
    assert len(reference) > 10
    labels = np.where(inside, rng.integers(1, 256, inside.shape), 0).astype(np.uint8)  # 1..255 inside
    wide = np.zeros((128, 256), np.uint8)
    wide[:, ::2] = labels
    for mask in (labels, wide[:, ::2], np.asfortranarray(labels), inside):
        got = extract_orb(crop, mask, OrbConfig())
        np.testing.assert_array_equal(got.keypoints, reference.keypoints)
        np.testing.assert_array_equal(got.descriptors, reference.descriptors)


def test_orb_descriptor_is_one_of_its_choices():
    with pytest.raises(ValueError, match=r"orb\.descriptor must be 'orb' or 'teblid'"):
        OrbConfig(descriptor="tebild")  # type: ignore[arg-type]
