"""3D box ROI and 2D crop around the hand (ocular_skill.perception.roi), on synthetic scenes and real Kinect frames."""

from __future__ import annotations

import csv
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import replace

import cv2
import numpy as np
import pytest

from ocular_skill.config import RoiConfig
from ocular_skill.perception import roi as roi_module
from ocular_skill.perception.roi import box_corners, extract_roi, project_box, voxel_downsample
from ocular_skill.types import CameraIntrinsics, RGBDFrame

# Deliberately off-centre, fx != fy, non-round: nothing may assume 525/320/240.
K = CameraIntrinsics(fx=540.3, fy=515.7, cx=301.2, cy=250.9, width=640, height=480)

BARE = RoiConfig(drop_background=False, drop_forearm=False, voxel_size=0.0, min_points=0, crop_min_side=0)
"""Box only: no filters, no downsampling, no upscaling."""

WALL, TORSO, OBJECT, ARM, BOARD, BESIDE = 1, 2, 3, 4, 5, 6


def render(k: CameraIntrinsics, rects: list[tuple[int, float, float, float, float, float]]):
    """Ray-cast fronto-parallel rectangles (label, x0, x1, y0, y1, z): depth (float32 m) and label images."""
    v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
    rx, ry = (u - k.cx) / k.fx, (v - k.cy) / k.fy
    depth = np.full((k.height, k.width), np.inf)
    label = np.zeros((k.height, k.width), np.int32)
    for lab, x0, x1, y0, y1, z in rects:
        hit = (rx * z >= x0) & (rx * z <= x1) & (ry * z >= y0) & (ry * z <= y1) & (z < depth)
        depth[hit], label[hit] = z, lab
    depth[~np.isfinite(depth)] = 0.0
    return depth.astype(np.float32), label


def frame_of(depth: np.ndarray, k: CameraIntrinsics = K, seed: int = 0) -> RGBDFrame:
    color = np.random.default_rng(seed).integers(0, 256, (k.height, k.width, 3), dtype=np.uint8)
    return RGBDFrame(color, depth, k, 0.0)


def in_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Brute force over any array of points (..., 3): inside the closed box in all three axes (NaN -> False)."""
    p = np.asarray(points, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.all((p >= lo) & (p <= hi), axis=-1)


def sort_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(a.T[::-1])]


HAND = np.array([0.2, -0.02, 1.5])
HALF = np.array(RoiConfig().half_size)


def person_scene(hand: np.ndarray = HAND):
    """Wall at 3 m, a torso plane at hand depth just beside the box, the held object, a forearm strip along +x."""
    hx, hy, hz = hand
    return render(
        K,
        [
            (WALL, -10, 10, -10, 10, 3.0),
            (TORSO, hx + 0.102, hx + 0.6, -10, 10, hz),  # at hand depth: a z slab would keep it
            (ARM, hx + 0.02, hx + 0.35, hy - 0.03, hy + 0.03, hz + 0.02),
            (OBJECT, hx - 0.06, hx + 0.025, hy - 0.07, hy + 0.07, hz - 0.02),
        ],
    )


# --- intrinsics ---------------------------------------------------------------------------------------------------


def test_project_backproject_round_trip_off_centre():
    rng = np.random.default_rng(1)
    u, v = rng.uniform(0, 640, 200), rng.uniform(0, 480, 200)
    z = rng.uniform(0.4, 4.0, 200)
    p = K.backproject(u, v, z)
    assert p.shape == (200, 3)
    np.testing.assert_allclose(p[:, 2], z)
    np.testing.assert_allclose(p[:, 0], (u - 301.2) * z / 540.3)
    np.testing.assert_allclose(p[:, 1], (v - 250.9) * z / 515.7)
    np.testing.assert_allclose(K.project(p), np.stack([u, v], axis=1), atol=1e-9)
    # the principal point is where the optical axis lands, not the image centre
    np.testing.assert_allclose(K.project(np.array([[0.0, 0.0, 2.0]])), [[301.2, 250.9]])


def test_depth_to_points_matches_backproject_and_marks_missing():
    rng = np.random.default_rng(2)
    depth = rng.uniform(0.5, 3.0, (480, 640)).astype(np.float32)
    depth[10, 20], depth[30, 40] = 0.0, np.nan
    cloud = K.depth_to_points(depth)
    assert cloud.shape == (480, 640, 3) and cloud.dtype == np.float32
    assert np.isnan(cloud[10, 20]).all() and np.isnan(cloud[30, 40]).all()
    np.testing.assert_allclose(cloud[100, 600], K.backproject(600, 100, depth[100, 600]), rtol=1e-6)
    uv = K.project(cloud[200:210, 300:310].reshape(-1, 3))
    vv, uu = np.mgrid[200:210, 300:310]
    np.testing.assert_allclose(uv, np.stack([uu.ravel(), vv.ravel()], axis=1), atol=1e-3)


# --- 3D box --------------------------------------------------------------------------------------------------------


def test_box_keeps_exactly_the_points_inside_the_box():
    depth, label = person_scene()
    frame = frame_of(depth)
    lo, hi = HAND - HALF, HAND + HALF
    cloud = K.depth_to_points(depth)  # brute force: the whole image
    inside = in_box(cloud, lo, hi)
    # well posed: no point sits on a face within float32 rounding
    pts = cloud[inside].astype(np.float64)
    assert np.min(np.abs(np.concatenate([pts - lo, pts - hi]))) > 1e-5
    # the scene is discriminating: the torso is at hand depth and under the 2D box, but outside the 3D box
    x0, y0, x1, y1 = project_box(K, lo, hi)
    slab = (np.abs(cloud[..., 2] - HAND[2]) <= HALF[2])[y0:y1, x0:x1]
    assert np.any(slab & (label[y0:y1, x0:x1] == TORSO))
    assert not np.any(inside & (label == TORSO))
    assert set(np.unique(label[inside])) == {OBJECT, ARM}

    roi = extract_roi(frame, HAND, None, BARE)
    assert roi.valid, roi.reason
    assert roi.points.dtype == np.float32 and roi.colors.dtype == np.uint8
    assert roi.n_points_raw == roi.points.shape[0] == int(inside.sum())
    np.testing.assert_allclose(sort_rows(roi.points), sort_rows(cloud[inside]), atol=1e-6)
    np.testing.assert_array_equal(roi.box_min, lo)
    np.testing.assert_array_equal(roi.box_max, hi)
    # colours are those of the points' own pixels
    uv = np.rint(K.project(roi.points)).astype(int)
    np.testing.assert_array_equal(roi.colors, frame.color[uv[:, 1], uv[:, 0]])
    # nothing in the box lies outside the 2D bounds that were back-projected
    outside_bbox = np.ones((480, 640), bool)
    outside_bbox[y0:y1, x0:x1] = False
    assert not np.any(inside & outside_bbox)


def test_background_removal_drops_what_is_behind_the_hand():
    hx, hy, hz = HAND
    depth, label = render(
        K,
        [
            (WALL, -10, 10, -10, 10, 3.0),
            (BOARD, hx - 0.1, hx + 0.1, hy - 0.1, hy + 0.1, hz + 0.10),  # a chair back / torso 10 cm behind
            (OBJECT, hx - 0.04, hx + 0.04, hy - 0.05, hy + 0.05, hz - 0.01),
        ],
    )
    frame = frame_of(depth)
    cfg = replace(BARE, half_size=(0.1, 0.1, 0.15), background_margin=0.05)
    cloud = K.depth_to_points(depth)
    inside = in_box(cloud, HAND - cfg.half_size, HAND + cfg.half_size)
    n_board, n_object = int(np.sum(inside & (label == BOARD))), int(np.sum(inside & (label == OBJECT)))
    assert n_board > 500 and n_object > 500

    off = extract_roi(frame, HAND, None, cfg)
    assert off.n_points_raw == n_board + n_object
    on = extract_roi(frame, HAND, None, replace(cfg, drop_background=True))
    assert on.valid and on.n_points_raw == n_object
    assert np.all(on.points[:, 2] <= hz + 0.05)
    assert np.sum(on.mask == 255) == n_object


def test_forearm_removal_drops_the_arm_and_keeps_the_hand():
    hx = HAND[0]
    depth, label = person_scene()
    frame = frame_of(depth)
    cloud = K.depth_to_points(depth)
    inside = in_box(cloud, HAND - HALF, HAND + HALF)
    elbow = HAND + np.array([0.28, 0.0, 0.0])  # forearm along +x, beside the hand at hand depth
    cfg = replace(BARE, drop_forearm=True)  # forearm_radius 0.045, forearm_keep 0.04
    arm_behind = inside & (label == ARM) & (cloud[..., 0] - hx > cfg.forearm_keep)
    arm_near_hand = inside & (label == ARM) & (cloud[..., 0] - hx <= cfg.forearm_keep)
    assert arm_behind.sum() > 200 and arm_near_hand.sum() > 0

    roi = extract_roi(frame, HAND, elbow, cfg)
    assert roi.valid
    expected = inside & ~arm_behind
    assert roi.n_points_raw == int(expected.sum())
    np.testing.assert_allclose(sort_rows(roi.points), sort_rows(cloud[expected]), atol=1e-6)
    # every object point survives although many lie within forearm_radius of the axis
    assert roi.n_points_raw == int(np.sum(inside & (label == OBJECT))) + int(arm_near_hand.sum())
    # no elbow, an elbow on the hand or a NaN elbow: nothing is dropped
    for e in (None, HAND.copy(), np.array([np.nan, 0.0, 1.0])):
        assert extract_roi(frame, HAND, e, cfg).n_points_raw == int(inside.sum())


def test_forearm_pointing_at_camera_drops_only_behind_the_hand():
    """LEARN pose: the arm runs away from the camera; "behind" is along the arm, not a sphere round the hand."""
    hx, hy, hz = HAND
    depth, label = render(
        K,
        [
            (WALL, -10, 10, -10, 10, 3.0),
            (ARM, hx - 0.03, hx + 0.03, hy - 0.03, hy + 0.03, hz + 0.045),  # arm visible round the hand
            (BESIDE, hx + 0.03, hx + 0.08, hy - 0.01, hy + 0.01, hz),  # thumb/object beside the joint
            (OBJECT, hx - 0.02, hx + 0.02, hy - 0.02, hy + 0.02, hz - 0.03),  # held object in front
        ],
    )
    frame = frame_of(depth)
    cloud = K.depth_to_points(depth)
    inside = in_box(cloud, HAND - HALF, HAND + HALF)
    counts = {lab: int(np.sum(inside & (label == lab))) for lab in (ARM, BESIDE, OBJECT)}
    assert min(counts.values()) > 20
    roi = extract_roi(frame, HAND, HAND + np.array([0.0, 0.0, 0.28]), replace(BARE, drop_forearm=True))
    # BESIDE lies within 4.5 cm of the axis and > 4 cm from the joint: a sphere would drop part of it
    assert roi.n_points_raw == counts[BESIDE] + counts[OBJECT]
    assert np.all(roi.points[:, 2] < hz + 0.04)


def test_default_config_on_person_scene():
    depth, _ = person_scene()
    roi = extract_roi(frame_of(depth), HAND, HAND + np.array([0.28, 0.0, 0.0]), RoiConfig())
    assert roi.valid, roi.reason
    assert np.all(in_box(roi.points, roi.box_min - 1e-6, roi.box_max + 1e-6))
    assert roi.n_points_raw > roi.points.shape[0] > 0  # downsampled
    assert min(roi.crop.shape[:2]) >= 128 and roi.mask.shape == roi.crop.shape[:2]


# --- 2D crop and mask ----------------------------------------------------------------------------------------------


def expected_bbox(k: CameraIntrinsics, lo: np.ndarray, hi: np.ndarray) -> tuple[int, int, int, int]:
    """Independent derivation: x/z over a box (z > 0) is extreme at xmin or xmax, at zmin or zmax."""

    def bounds(a_lo, a_hi, f, c, size):
        lo_ = c + f * min(a_lo / lo[2], a_lo / hi[2])
        hi_ = c + f * max(a_hi / lo[2], a_hi / hi[2])
        return max(0, math.ceil(lo_)), min(size, math.floor(hi_) + 1)

    x0, x1 = bounds(lo[0], hi[0], k.fx, k.cx, k.width)
    y0, y1 = bounds(lo[1], hi[1], k.fy, k.cy, k.height)
    return x0, y0, x1, y1


@pytest.mark.parametrize("pixel", [(15.3, 9.7), (630.4, 472.2), (-20.0, 240.0)])
def test_crop_is_the_clipped_projected_box_near_image_corners(pixel):
    hand = K.backproject(pixel[0], pixel[1], 1.2)
    hz = hand[2]
    depth, _ = render(
        K,
        [
            (WALL, -10, 10, -10, 10, hz + 0.5),
            (OBJECT, hand[0] - 0.1, hand[0] + 0.06, hand[1] - 0.07, hand[1] + 0.08, hz + 0.01),
        ],
    )
    frame = frame_of(depth, seed=3)
    lo, hi = hand - HALF, hand + HALF
    x0, y0, x1, y1 = expected_bbox(K, lo, hi)
    assert x0 == 0 or x1 == 640 or y0 == 0 or y1 == 480  # really clipped
    assert project_box(K, lo, hi) == (x0, y0, x1, y1)
    roi = extract_roi(frame, hand, None, BARE)
    assert roi.valid, roi.reason
    assert roi.bbox == (x0, y0, x1, y1) and roi.scale == 1.0
    np.testing.assert_array_equal(roi.crop, frame.color[y0:y1, x0:x1])
    assert not np.shares_memory(roi.crop, frame.color)  # a copy: later edits of either stay apart
    # mask: exactly the crop pixels whose depth point is in the box
    cloud = K.depth_to_points(depth)
    want = in_box(cloud, lo, hi)[y0:y1, x0:x1]
    assert 0 < want.sum() < want.size
    np.testing.assert_array_equal(roi.mask, want.astype(np.uint8) * 255)
    assert roi.n_points_raw == int(want.sum())
    # mask_2d off: the whole crop
    full = extract_roi(frame, hand, None, replace(BARE, mask_2d=False))
    assert full.mask.shape == want.shape and np.all(full.mask == 255)


def test_box_corners_and_projected_corners_lie_in_bbox():
    c = box_corners(HAND, HALF)
    assert c.shape == (8, 3)
    assert {tuple(r) for r in np.round(c - HAND, 9)} == {
        (sx * 0.1, sy * 0.1, sz * 0.05) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)
    }
    x0, y0, x1, y1 = project_box(K, c.min(axis=0), c.max(axis=0))
    (umin, vmin), (umax, vmax) = K.project(c).min(axis=0), K.project(c).max(axis=0)
    # the first/last pixel columns and rows are the first/last integer coordinates within the projection
    assert x0 - 1 < umin <= x0 and x1 - 1 <= umax < x1
    assert y0 - 1 < vmin <= y0 and y1 - 1 <= vmax < y1
    assert project_box(K, c.min(axis=0) - [0, 0, 3], c.max(axis=0) - [0, 0, 3]) == (0, 0, 0, 0)  # behind camera
    assert project_box(K, [-0.1, -0.1, -0.5], [0.1, 0.1, 0.5]) == (0, 0, 640, 480)  # reaches behind: whole image


def test_upscaling_gives_min_side_and_matching_mask():
    hand = np.array([0.1, 0.05, 2.4])  # far: the box projects to ~45 px
    depth, _ = render(
        K,
        [(WALL, -10, 10, -10, 10, 3.5), (OBJECT, 0.02, 0.16, -0.03, 0.12, 2.41)],
    )
    depth[np.random.default_rng(6).random(depth.shape) < 0.3] = 0.0  # Kinect-like holes: an irregular mask
    frame = frame_of(depth, seed=4)
    small = extract_roi(frame, hand, None, BARE)
    h, w = small.mask.shape
    assert max(h, w) < 128 and 0 < small.mask.sum() < small.mask.size * 255
    roi = extract_roi(frame, hand, None, replace(BARE, crop_min_side=128))
    nh, nw = roi.mask.shape
    assert min(nh, nw) == 128 and roi.crop.shape == (nh, nw, 3) and roi.crop.dtype == np.uint8
    assert abs(nw / nh - w / h) <= 1.0 / min(nh, nw)  # aspect kept to the pixel
    assert roi.scale == pytest.approx(128 / min(h, w))
    assert set(np.unique(roi.mask)) <= {0, 255}
    # nearest neighbour, centre-aligned: destination pixel centre -> source pixel
    si = np.minimum(((np.arange(nh) + 0.5) * h / nh).astype(int), h - 1)
    sj = np.minimum(((np.arange(nw) + 0.5) * w / nw).astype(int), w - 1)
    np.testing.assert_array_equal(roi.mask, small.mask[np.ix_(si, sj)])
    # the colour crop is the same region: its mean colour matches the unscaled crop's
    np.testing.assert_allclose(roi.crop.reshape(-1, 3).mean(0), small.crop.reshape(-1, 3).mean(0), atol=3)
    # the points do not depend on the crop size; a big crop is left alone
    assert roi.n_points_raw == small.n_points_raw
    near = extract_roi(frame_of(render(K, [(WALL, -10, 10, -10, 10, 0.6)])[0]), [0, 0, 0.6], None, RoiConfig())
    assert near.scale == 1.0 and min(near.crop.shape[:2]) > 128


def test_upscaling_a_sliver_at_the_border_is_bounded():
    # a tall box whose projection ends less than a pixel into the image: the crop is 1 x 480 px; scaled until its
    # short side is 128 it would be 128 x 61,440 px (~31 MB of colour and mask)
    tall = replace(BARE, half_size=(0.1, 0.5, 0.05))
    hand = np.array([(0.5 - K.cx) * 1.05 / K.fx - 0.1, 0.0, 1.0])
    frame = frame_of(render(K, [(WALL, -10, 10, -10, 10, 1.049)])[0])  # column 0 meets the box near its back
    sliver = extract_roi(frame, hand, None, tall)
    assert sliver.bbox == (0, 0, 1, 480) and sliver.n_points_raw > 400
    roi = extract_roi(frame, hand, None, replace(tall, crop_min_side=128))
    assert roi.valid and roi.crop.shape == (4 * 128, 1, 3) and roi.mask.shape == (4 * 128, 1)
    assert roi.scale == pytest.approx(4 * 128 / 480)
    assert roi.crop.nbytes + roi.mask.nbytes < 4096
    assert roi.mask.any() and set(np.unique(roi.mask)) <= {0, 255}
    # a sliver already longer than the bound (4 x 100 < 480) keeps its size
    long = extract_roi(frame, hand, None, replace(tall, crop_min_side=100))
    assert long.scale == 1.0 and long.crop.shape[:2] == (480, 1)


def gradient_frame(depth: np.ndarray, k: CameraIntrinsics = K) -> RGBDFrame:
    """A colour image whose red is 0.25 x the column and green 0.4 x the row (smooth: a resized crop's colour
    says which image pixel it came from)."""
    v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
    color = np.stack([0.25 * u + 40, 0.4 * v + 20, np.full_like(u, 128)], axis=2)
    return RGBDFrame(np.rint(color).astype(np.uint8), depth, k, 0.0)


@pytest.mark.parametrize("max_side", [128, 64], ids=["factor_below_2", "factor_3_blocks_first"])
def test_a_large_crop_is_downscaled_to_max_crop_side_with_a_consistent_scale(max_side):
    # hand 0.6 m away: the box projects to ~196 x 187 px, as a 1080p camera's box does at ~1.1 m
    hand = np.array([0.01, -0.02, 0.6])
    depth, _ = render(K, [(WALL, -10, 10, -10, 10, 3.0), (OBJECT, -0.04, 0.07, -0.06, 0.05, 0.59)])
    depth[np.random.default_rng(3).random(depth.shape) < 0.2] = 0.0  # holes: an irregular mask
    frame = gradient_frame(depth)
    full = extract_roi(frame, hand, None, replace(BARE, max_crop_side=0))
    h, w = full.mask.shape
    assert min(h, w) > 180 and 0 < full.mask.sum() < full.mask.size * 255
    roi = extract_roi(frame, hand, None, replace(BARE, max_crop_side=max_side))
    nh, nw = roi.mask.shape
    assert roi.valid and max(nh, nw) == max_side and roi.crop.shape == (nh, nw, 3) and roi.crop.dtype == np.uint8
    assert roi.scale == pytest.approx(max_side / max(h, w)) and roi.scale < 1
    assert abs(nw / nh - w / h) <= 1.0 / min(nh, nw)  # aspect kept to the pixel
    assert roi.bbox == full.bbox and roi.n_points_raw == full.n_points_raw  # the 3D half does not change
    assert np.array_equal(roi.pixels, full.pixels)
    # the mask: nearest neighbour, centre-aligned (destination pixel centre -> source pixel), still 0/255
    assert set(np.unique(roi.mask)) <= {0, 255}
    si = np.minimum(((np.arange(nh) + 0.5) * h / nh).astype(int), h - 1)
    sj = np.minimum(((np.arange(nw) + 0.5) * w / nw).astype(int), w - 1)
    np.testing.assert_array_equal(roi.mask, full.mask[np.ix_(si, sj)])
    # Roi.scale maps crop pixels back to image pixels (what ros/outgoing.py does with keypoints): the colour of
    # crop pixel (i, j) is the gradient's at x0 + (j + 0.5) / scale - 0.5, y0 + (i + 0.5) / scale - 0.5
    x0, y0 = roi.bbox[:2]
    u = x0 + (np.arange(nw) + 0.5) / roi.scale - 0.5
    v = y0 + (np.arange(nh) + 0.5) / roi.scale - 0.5
    inner = (slice(2, nh - 2), slice(2, nw - 2))  # OpenCV replicates the border pixel at the edges
    np.testing.assert_allclose(roi.crop[..., 0][inner], np.broadcast_to(0.25 * u + 40, (nh, nw))[inner], atol=1.5)
    np.testing.assert_allclose(roi.crop[..., 1][inner], np.broadcast_to((0.4 * v + 20)[:, None], (nh, nw))[inner],
                               atol=1.5)
    assert not np.shares_memory(roi.crop, frame.color)  # a new array, never a view of the frame


def test_a_crop_within_max_crop_side_is_unchanged_bit_for_bit():
    """Below the bound the crop is what it was before the bound existed: the plain cut, or the upscaled crop."""
    depth, _ = person_scene()
    frame = frame_of(depth, seed=5)
    for cfg in (RoiConfig(), BARE, replace(BARE, crop_min_side=256)):  # upscaled (x ~2 and x ~4), and not
        off = extract_roi(frame, HAND, None, replace(cfg, max_crop_side=0))
        assert max(off.crop.shape[:2]) < 512
        for max_side in (512, max(off.crop.shape[:2]), 4096):
            on = extract_roi(frame, HAND, None, replace(cfg, max_crop_side=max(max_side, cfg.crop_min_side)))
            assert on.scale == off.scale and on.crop.tobytes() == off.crop.tobytes() and on.crop.shape == off.crop.shape
            assert on.mask.tobytes() == off.mask.tobytes() and on.mask.shape == off.mask.shape
        x0, y0, x1, y1 = off.bbox
        if off.scale == 1.0:
            assert off.crop.tobytes() == frame.color[y0:y1, x0:x1].tobytes()
    assert RoiConfig().max_crop_side == 512  # the default: what no 640x480 crop of a person 1-2.5 m away reaches
    # the sliver of test_upscaling_a_sliver_at_the_border_is_bounded, upscaled to 4 x 128 = 512 px: the default bound
    # leaves it as it was; a smaller one bounds the upscaling too
    tall = replace(BARE, half_size=(0.1, 0.5, 0.05), crop_min_side=128)
    hand = np.array([(0.5 - K.cx) * 1.05 / K.fx - 0.1, 0.0, 1.0])
    wall = frame_of(render(K, [(WALL, -10, 10, -10, 10, 1.049)])[0])
    sliver = extract_roi(wall, hand, None, replace(tall, max_crop_side=0))
    same = extract_roi(wall, hand, None, tall)
    assert same.crop.shape == (512, 1, 3) and same.crop.tobytes() == sliver.crop.tobytes()
    assert same.mask.tobytes() == sliver.mask.tobytes() and same.scale == sliver.scale
    bounded = extract_roi(wall, hand, None, replace(tall, max_crop_side=300))
    assert bounded.crop.shape == (300, 1, 3) and bounded.scale == pytest.approx(300 / 480)


@pytest.mark.parametrize(("value", "crop_min_side", "why"), [
    (-1, 128, r"in \[128, 4096\]"), (32, 0, r"in \[64, 4096\]"), (100, 128, "crop_min_side"), (5000, 128, "4096"),
])
def test_max_crop_side_is_validated_naming_the_key(value, crop_min_side, why, tmp_path):
    with pytest.raises(ValueError, match=r"roi\.max_crop_side must be") as err:
        RoiConfig(max_crop_side=value, crop_min_side=crop_min_side)
    assert re.search(why, str(err.value)), str(err.value)
    for ok in (0, 64, 512, 4096):
        assert RoiConfig(max_crop_side=ok, crop_min_side=min(ok, 64)).max_crop_side == ok
    # from YAML: refused at the key's line, naming it; so is a fractional number of pixels
    from ocular_skill.config import load_config
    from ocular_skill.yamlsupport import YamlError

    p = tmp_path / "c.yaml"
    for text in (str(value), "512.5"):
        p.write_text(f"roi:\n  crop_min_side: {crop_min_side}\n  max_crop_side: {text}\n")
        with pytest.raises(YamlError) as yaml_err:
            load_config(p)
        assert yaml_err.value.line == 3 and "max_crop_side" in str(yaml_err.value), str(yaml_err.value)


# --- voxel grid ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("extent", [0.1, 20.0], ids=["dense_grid", "sparse_large_extent"])
def test_voxel_downsample_one_centroid_per_occupied_voxel(extent):
    rng = np.random.default_rng(5)
    pts = rng.uniform(-extent, extent, (3000, 3)).astype(np.float32)
    pts[1500:] = pts[:1500] + rng.uniform(-0.004, 0.004, (1500, 3)).astype(np.float32)  # shared voxels
    cols = rng.integers(0, 256, (3000, 3), dtype=np.uint8)
    leaf = 0.02
    groups: dict[tuple[int, ...], list[int]] = {}
    for i, p in enumerate(pts.astype(np.float64)):
        groups.setdefault(tuple(math.floor(c / leaf) for c in p), []).append(i)
    want_p = np.array([pts[idx].astype(np.float64).mean(axis=0) for idx in groups.values()])
    want_c = np.array([np.rint(cols[idx].astype(np.float64).mean(axis=0)) for idx in groups.values()])
    got_p, got_c = voxel_downsample(pts, leaf, cols)
    assert got_p.shape == (len(groups), 3) and got_p.dtype == np.float32 and got_c.dtype == np.uint8
    order_w, order_g = np.lexsort(want_p.T[::-1]), np.lexsort(got_p.T[::-1].astype(np.float64))
    np.testing.assert_allclose(got_p[order_g], want_p[order_w], atol=1e-6)
    np.testing.assert_array_equal(got_c[order_g], want_c[order_w])
    # centroids, not voxel centres; each in its own voxel
    keys = {tuple(math.floor(c / leaf) for c in p) for p in got_p.astype(np.float64)}
    assert len(keys) == len(groups)
    centres = (np.floor(got_p / leaf) + 0.5) * leaf
    assert np.mean(np.abs(got_p - centres)) > 1e-3


def test_roi_downsampling_matches_the_voxel_grid_of_the_raw_points():
    depth, _ = person_scene()
    frame = frame_of(depth)
    raw = extract_roi(frame, HAND, None, BARE)
    roi = extract_roi(frame, HAND, None, replace(BARE, voxel_size=0.01))
    n_vox = len({tuple(k) for k in np.floor(raw.points.astype(np.float64) / 0.01).astype(int)})
    assert roi.n_points_raw == raw.n_points_raw and roi.points.shape == (n_vox, 3) and n_vox < raw.n_points_raw
    assert roi.colors.shape == (n_vox, 3)


# --- invalid and bad input -----------------------------------------------------------------------------------------


def test_invalid_rois_have_reasons():
    depth, _ = person_scene()
    frame = frame_of(depth)
    nan = extract_roi(frame, [np.nan, 0.0, 1.0], None, RoiConfig())
    assert not nan.valid and "not finite" in nan.reason and nan.points.shape == (0, 3)
    behind = extract_roi(frame, [0.0, 0.0, -0.5], None, RoiConfig())
    assert not behind.valid and "behind camera" in behind.reason
    assert not extract_roi(frame, [0.0, 0.0, 0.0], None, RoiConfig()).valid
    outside = extract_roi(frame, K.backproject(-200, 240, 1.0), None, RoiConfig())
    assert not outside.valid and outside.reason == "box outside image" and outside.bbox == (0, 0, 0, 0)
    # only the wall (3 m) is there at 2 m: no points; few points: reason names the count and the minimum
    empty = extract_roi(frame, [-0.8, 0.0, 2.0], None, RoiConfig())
    assert not empty.valid and empty.reason == "only 0 points in the 3D ROI (min 50)"
    few_depth, _ = render(K, [(OBJECT, -0.004, 0.004, -0.004, 0.004, 1.0)])
    few = extract_roi(frame_of(few_depth), [0.0, 0.0, 1.0], None, RoiConfig())
    assert not few.valid and few.reason == f"only {few.n_points_raw} points in the 3D ROI (min 50)"
    assert 0 < few.n_points_raw < 50 and few.crop.size > 0  # the crop is still there for debugging


def test_wrong_typed_input_raises_naming_it():
    depth, _ = person_scene()
    frame = frame_of(depth)
    with pytest.raises(ValueError, match="frame must be an RGBDFrame"):
        extract_roi({"depth": depth}, HAND, None, RoiConfig())
    with pytest.raises(ValueError, match="cfg must be a RoiConfig"):
        extract_roi(frame, HAND, None, None)
    with pytest.raises(ValueError, match="hand must be 3 numbers"):
        extract_roi(frame, [0.1, 0.2], None, RoiConfig())
    with pytest.raises(ValueError, match="hand must be 3 numbers"):
        extract_roi(frame, "left_hand", None, RoiConfig())
    with pytest.raises(ValueError, match="elbow must be 3 numbers"):
        extract_roi(frame, HAND, np.zeros(4), RoiConfig())
    with pytest.raises(ValueError, match="voxel_size"):
        RoiConfig(voxel_size=-0.01)


# --- real Kinect frames --------------------------------------------------------------------------------------------


def _grabber(shared_data):
    stem = "frame_20121214T142255.814212"
    # the file holds two top-level elements (<rgb>, <depth>) after the declaration: wrap them to parse
    text = shared_data.path("pcl", "grabber_sequences", "pclzf", f"{stem}.xml").read_text()
    d = ET.fromstring("<frame>" + text.split("?>", 1)[1] + "</frame>").find("depth")
    rgb_raw = cv2.imread(str(shared_data.path("pcl", "grabber_sequences", "tiff", f"{stem}_rgb.tiff")))
    depth_raw = cv2.imread(
        str(shared_data.path("pcl", "grabber_sequences", "tiff", f"{stem}_depth.tiff")), cv2.IMREAD_UNCHANGED
    )
    k = CameraIntrinsics(
        float(d.findtext("focal_length_x")),
        float(d.findtext("focal_length_y")),
        float(d.findtext("principal_point_x")),
        float(d.findtext("principal_point_y")),
        depth_raw.shape[1],
        depth_raw.shape[0],
    )
    scale = float(d.findtext("z_multiplication_factor"))  # 0.001: the TIFF is millimetres
    return rgb_raw, depth_raw, scale, k, (250, 220)  # a pixel on the laptop lid


def _mosd(shared_data):
    with open(shared_data.path("mosd", "MANIFEST.csv"), newline="") as f:
        row = next(r for r in csv.DictReader(f) if r["scene"] == "learn_learn0")
    assert row["depth_units"].startswith("uint16 millimetres")
    rgb_raw = cv2.imread(str(shared_data.path("mosd", row["rgb_path"])))
    depth_raw = cv2.imread(str(shared_data.path("mosd", row["depth_path"])), cv2.IMREAD_UNCHANGED)
    k = CameraIntrinsics(
        float(row["fx_fit"]), float(row["fy_fit"]), float(row["cx_fit"]), float(row["cy_fit"]), 640, 480
    )
    return rgb_raw, depth_raw, 0.001, k, (270, 300)  # a pixel on the front cereal box


@pytest.mark.shared_data
@pytest.mark.parametrize("source", [_grabber, _mosd], ids=["grabber_tiff", "mosd"])
def test_real_kinect_frame_roi_is_valid_and_inside_the_box(shared_data, source):
    rgb_raw, depth_raw, to_m, k, (u, v) = source(shared_data)
    assert depth_raw.dtype == np.uint16 and rgb_raw.shape == (480, 640, 3)
    depth = depth_raw.astype(np.float32) * np.float32(to_m)  # 0 stays "no data"
    frame = RGBDFrame(cv2.cvtColor(rgb_raw, cv2.COLOR_BGR2RGB), depth, k, 0.0)
    patch = depth[v - 2 : v + 3, u - 2 : u + 3]
    assert np.all(patch > 0.3) and np.all(patch < 3.0)  # metres, on a real surface
    z = float(np.median(patch))
    hand = k.backproject(u, v, z - 0.02)  # a hand just in front of the surface, holding something against it
    elbow = hand + np.array([0.22, 0.08, 0.12])
    roi = extract_roi(frame, hand, elbow, RoiConfig())
    assert roi.valid, roi.reason
    assert roi.n_points_raw >= RoiConfig().min_points and roi.points.shape[0] > 0
    assert np.all(in_box(roi.points, roi.box_min - 1e-6, roi.box_max + 1e-6))
    assert np.all(roi.points[:, 2] <= hand[2] + RoiConfig().background_margin + 1e-6)
    assert min(roi.crop.shape[:2]) >= 128 and roi.mask.shape == roi.crop.shape[:2]
    # box only: exactly the brute-force in-box points of the whole real image
    bare = extract_roi(frame, hand, None, replace(BARE, min_points=1))
    inside = in_box(k.depth_to_points(depth), bare.box_min, bare.box_max)
    assert bare.n_points_raw == int(inside.sum()) >= roi.n_points_raw
    np.testing.assert_allclose(sort_rows(bare.points), sort_rows(k.depth_to_points(depth)[inside]), atol=1e-6)


def test_depth_window_test_selects_what_the_float64_test_selects():
    """The ROI's z test on the float32 depth window (issue 12: bounds rounded inwards to float32, one unsigned
    compare of the bit patterns) picks exactly the pixels ``(z > 0) & (z >= lo) & (z <= hi)`` in float64 picks:
    every float32 class (NaN, +-inf, -0.0, 0, subnormals, negatives) and every value one ulp either side of a
    bound, with bounds that are and are not float32 values, below zero, crossed (lo > hi), not finite."""
    rng = np.random.default_rng(11)
    bounds = [(1.2, 1.45), (float(np.float32(1.3)), float(np.float32(1.4))), (1.3 + 1e-12, 1.3 + 2e-12),
              (-0.5, 1.4), (0.0, 1.4), (1e-45, 2e-45), (1.45, 1.2), (1.3, 1.3), (1.3, np.inf), (-np.inf, 1.3),
              (0.5, -0.1), (0.5, -1e-50), (0.5, 0.0)]  # hi < 0 < lo: a negative hi's sign bit
    special = np.array([np.nan, np.inf, -np.inf, -0.0, 0.0, 1e-45, -1e-45, -1.3, 3e38], np.float32)
    for lo, hi in bounds:
        near = [np.float32(b) for b in (lo, hi) if np.isfinite(b)]
        edges = [np.nextafter(b, np.float32(d)) for b in near for d in (-np.inf, np.inf)] + near
        depth = np.concatenate([special, np.array(edges, np.float32), rng.uniform(-1, 3, 300).astype(np.float32)])
        depth = depth.reshape(1, -1)
        z = depth.astype(np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            want = (z > 0) & (z >= lo) & (z <= hi)
            got = roi_module._depth_in(depth, lo, hi)
        assert got.dtype == bool and np.array_equal(got, want), (lo, hi, depth[0][got[0] != want[0]])
    wide = np.array([[0.0, 1.3, 1.5]], np.float64)  # not float32: the plain test
    assert roi_module._depth_in(wide, 1.2, 1.4).tolist() == [[False, True, False]]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_voxel_downsample_refuses_non_finite_points_naming_them(bad):
    pts = np.zeros((5, 3))
    pts[3, 1] = bad
    with pytest.raises(ValueError, match=r"1 of 5 points are not finite \(NaN or inf\), the first at row 3"):
        voxel_downsample(pts, 0.01)


def test_voxel_downsample_refuses_an_extent_too_large_to_index():
    pts = np.array([[0.0, 0.0, 0.0], [1e7, 1e7, 1e7]])  # 10,000 km cubed in millimetre voxels
    with pytest.raises(ValueError, match="too many to index"):
        voxel_downsample(pts, 0.001)
    assert voxel_downsample(pts, 1e6)[0].shape == (2, 3)  # the same points in 1000 km voxels are fine
    far = np.array([[1e17, 0.0, 0.0], [1e17 + 1e3, 0.0, 0.0]])  # a small extent far away: its voxel numbers overflow
    with pytest.raises(ValueError, match="too many to index"):
        voxel_downsample(far, 0.01)
