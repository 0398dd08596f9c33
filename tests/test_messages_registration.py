"""Depth in another frame than colour (by ``frame_id``: not registered to colour, e.g. a RealSense with align_depth
off, both at 640x480) is paired with one warning, in the pairing code the bag reader and the live source share: to
the ``on_warn`` hook (the node's log), else the pairing module's logger (the bag reader, which passes none)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from ocular_skill.messages import camera_info_message, color_message, depth_message, python_message_class
from ocular_skill.messages.pairing import SKIP_SIZE_MISMATCH, FrameSync
from ocular_skill.messages.registration import unregistered_depth
from ocular_skill.types import CameraIntrinsics

pytest.importorskip("sensor_msgs", reason="the ROS 2 Jazzy message wheels are not installed")

S = 1_000_000_000
MS = 1_000_000
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)
COLOUR, DEPTH = "camera_color_optical_frame", "camera_depth_optical_frame"
WARNED = "depth must be registered to colour"


def pair(sync: FrameSync, n: int, depth_frame: str, depth_shape: tuple[int, int] = (6, 8)) -> int:
    f = python_message_class
    sync.add_camera_info(camera_info_message(f, K, 100 * S, COLOUR))
    frames = 0
    for i in range(n):
        t = 100 * S + i * 33 * MS
        frames += len(sync.add_image("colour", color_message(f, np.zeros((6, 8, 3), np.uint8), t, COLOUR)))
        frames += len(sync.add_image("depth", depth_message(f, np.ones(depth_shape, np.float32), t, depth_frame)))
    return frames + len(sync.flush())


def test_unregistered_depth_of_the_same_size_is_paired_with_one_warning_to_the_hook():
    said: list[str] = []
    sync = FrameSync(on_warn=said.append)
    assert pair(sync, 5, DEPTH) == 5 and not sync.skipped
    assert said == [unregistered_depth(COLOUR, DEPTH)]
    assert said[0].startswith(f"depth images are in frame '{DEPTH}', colour images in '{COLOUR}': {WARNED}")
    assert "aligned_depth_to_color" in said[0] and "depth_to_rgb" in said[0]


def test_without_a_hook_the_pairing_logger_warns_once(caplog):
    with caplog.at_level(logging.WARNING, logger="ocular_skill.messages.pairing"):
        assert pair(FrameSync(), 5, DEPTH) == 5
    assert [r.getMessage() for r in caplog.records].count(unregistered_depth(COLOUR, DEPTH)) == 1


@pytest.mark.parametrize("depth_frame", [COLOUR, f"cam1/{COLOUR}", ""], ids=["same", "tf-prefix", "unnamed"])
def test_registered_depth_is_not_warned_about(depth_frame):
    said: list[str] = []
    assert pair(FrameSync(on_warn=said.append), 3, depth_frame) == 3 and said == []
    assert unregistered_depth("", DEPTH) is None


def test_a_size_mismatch_is_still_a_skip_not_this_warning():
    said: list[str] = []
    sync = FrameSync(on_warn=said.append)
    assert pair(sync, 3, DEPTH, depth_shape=(12, 16)) == 0
    assert sync.skipped[SKIP_SIZE_MISMATCH] == 3 and said == []


def test_the_bag_reader_says_it(tmp_path, caplog):
    from ocular_skill.bag.reader import BagReader
    from ocular_skill.bag.writer import BagWriter

    with BagWriter(tmp_path / "bag", skeleton_format="markers") as w:
        for i in range(3):
            ns = S + i * 33 * MS
            w.write_color(np.zeros((6, 8, 3), np.uint8), ns / 1e9)
            depth = w.image_message(np.full((6, 8), 800, np.uint16), "16UC1", ns)
            depth.header.frame_id = DEPTH
            w.write_message(w.topics.depth, "sensor_msgs/msg/Image", depth, ns)
            w.write_camera_info(K, ns / 1e9)
    with caplog.at_level(logging.WARNING):
        got = list(BagReader(tmp_path / "bag", require_skeleton=False).frames())
    assert len(got) == 3
    assert sum(WARNED in r.getMessage() for r in caplog.records) == 1, caplog.text
    said = next(r.getMessage() for r in caplog.records if WARNED in r.getMessage())
    assert said.startswith(f"{tmp_path / 'bag'}: /camera/color/image_raw, /camera/depth/image_raw: "), said
