"""ocular_skill.messages on rclpy's own message classes (what the ROS node receives) and the live pairing rules."""

from __future__ import annotations

import array

import numpy as np
import pytest

from ocular_skill.config import SyncConfig
from ocular_skill.messages import (
    FrameSync,
    MessageError,
    camera_info_message,
    color_message,
    decode_color,
    decode_depth,
    depth_message,
    intrinsics_from_camera_info,
    marker_array_message,
    python_message_class,
    select_person,
    skeletons_from_markers,
    truth_from_json,
    truth_json,
)
from ocular_skill.messages.pairing import SKIP_COLOR_UNPAIRED, SKIP_NO_CAMERA_INFO, StampHistory
from ocular_skill.session import Truth
from ocular_skill.types import JOINTS, CameraIntrinsics, Skeleton

K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)
RNG = np.random.default_rng(0)
COLOR = RNG.integers(0, 256, (6, 8, 3), dtype=np.uint8)
DEPTH = RNG.uniform(0.5, 3.0, (6, 8)).astype(np.float32)


def person(user_id: int, depth: float) -> Skeleton:
    joints = {name: np.array([0.1 * i, -0.05 * i, depth + 0.01 * i]) for i, name in enumerate(JOINTS)}
    return Skeleton(joints=joints, confidence={n: 0.5 for n in JOINTS}, stamp=0.0, user_id=user_id)


@pytest.fixture
def rclpy_classes():
    pytest.importorskip("sensor_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    return python_message_class


@pytest.mark.ros
def test_rclpy_messages_round_trip_through_the_builders_and_readers(rclpy_classes):
    f = rclpy_classes
    c = color_message(f, COLOR, 1_500_000_000, "cam", encoding="bgr8")
    assert type(c).__module__.startswith("sensor_msgs.msg") and isinstance(c.data, array.array)
    np.testing.assert_array_equal(decode_color(c), COLOR)
    d = depth_message(f, DEPTH, 1_500_000_000, "cam")
    np.testing.assert_allclose(decode_depth(d), np.rint(DEPTH * 1000) / 1000, atol=1e-6)
    assert intrinsics_from_camera_info(camera_info_message(f, K, 1, "cam")) == K
    bodies = skeletons_from_markers(marker_array_message(f, [person(3, 2.0), person(1, 1.2)], 7, "depth_camera_link"))
    assert bodies.stamp_ns == 7 and bodies.frame_id == "depth_camera_link"
    assert [s.user_id for s in bodies.skeletons] == [1, 3]
    np.testing.assert_allclose(bodies.skeletons[1].joints["left_hand"], person(3, 2.0).joints["left_hand"])
    assert bodies.skeletons[0].confidence["head"] == 0.5
    assert select_person(bodies.skeletons).user_id == 1  # the nearer one
    assert select_person(bodies.skeletons, "lowest_id").user_id == 1


@pytest.mark.ros
def test_bad_rclpy_images_give_the_reason(rclpy_classes):
    c = color_message(rclpy_classes, COLOR, 2_000_000_000, "cam")
    c.encoding = "yuv422"
    with pytest.raises(MessageError, match="unsupported colour encoding 'yuv422'; supported: rgb8") as err:
        decode_color(c)
    assert err.value.stamp_ns == 2_000_000_000
    c.encoding, c.step = "rgb8", 8 * 3 + 1
    with pytest.raises(MessageError, match=r"data is 144 bytes, step 25 x height 6 = 150"):
        decode_color(c)
    assert python_message_class("std_msgs/String")(data="x").data == "x"
    with pytest.raises(LookupError, match="'no_such_msgs' is not installed"):
        python_message_class("no_such_msgs/msg/Thing")


@pytest.mark.ros
def test_frame_sync_on_live_rclpy_messages(rclpy_classes):
    """The node's path: images arrive before and after CameraInfo and skeletons; a stalled depth is bounded."""
    f = rclpy_classes
    skips: list[tuple[str, str, int]] = []
    sync = FrameSync(SyncConfig(), on_skip=lambda reason, stream, stamp, detail: skips.append((reason, stream, stamp)),
                     history=4)
    ms = 1_000_000
    assert sync.add_image("colour", color_message(f, COLOR, 1000 * ms, "cam")) == []
    assert sync.add_image("depth", depth_message(f, DEPTH, 1005 * ms, "cam")) == []  # a nearer colour may follow
    assert sync.add_image("colour", color_message(f, COLOR, 1033 * ms, "cam")) == []  # pair done, no CameraInfo yet
    assert skips == [(SKIP_NO_CAMERA_INFO, "camera_info", 1000 * ms)]
    sync.add_camera_info(camera_info_message(f, K, 1033 * ms, "cam"))
    sync.add_markers(marker_array_message(f, [person(2, 1.5)], 1020 * ms, "cam"), receive_ns=1021 * ms)
    (got,) = sync.add_image("depth", depth_message(f, DEPTH, 1034 * ms, "cam")) + sync.add_image(
        "colour", color_message(f, COLOR, 1066 * ms, "cam")
    )
    assert got.stamp_ns == 1033 * ms and got.frame.intrinsics == K and got.skeleton.user_id == 2
    np.testing.assert_array_equal(got.frame.color, COLOR)
    for i in range(6):  # depth stalls: the pending colour queue stays at history=4
        sync.add_image("colour", color_message(f, COLOR, (1100 + 33 * i) * ms, "cam"))
    assert len(sync.pairer.queues["colour"]) == 4
    assert sync.skipped[SKIP_COLOR_UNPAIRED] >= 3


def test_stamp_history_is_newest_at_or_before_and_bounded():
    h: StampHistory[str] = StampHistory(maxlen=3)
    for stamp, value in ((10, "a"), (30, "c"), (20, "b"), (30, "c2"), (40, "d")):
        h.add(stamp, value)
    assert h.stamps == [30, 30, 40]  # bounded: the oldest went
    assert h.at_or_before(35) == (30, "c2")  # of equal stamps the later added
    assert h.at_or_before(29) is None


def test_truth_json_both_ways_and_its_errors():
    assert truth_from_json(truth_json(Truth("cup", "learn"))) == Truth("cup", "learn")
    assert truth_from_json("null") is None
    with pytest.raises(MessageError, match=r"unknown ground-truth key 'objekt' \(did you mean 'object'\?\)"):
        truth_from_json('{"objekt": "cup", "gesture": "learn"}')
    with pytest.raises(MessageError, match="gesture must be one of learn, recognise, none"):
        truth_from_json('{"object": null, "gesture": "wave"}')
    with pytest.raises(ValueError, match="non-empty string or None"):
        truth_json(Truth("", "learn"))


def test_sync_config_rejects_bad_tolerances():
    with pytest.raises(ValueError, match=r"sync\.pair_tolerance must be a finite number of seconds >= 0"):
        SyncConfig(pair_tolerance=float("nan"))
    with pytest.raises(ValueError, match=r"sync\.person must be 'closest' or 'lowest_id'"):
        SyncConfig(person="tallest")  # type: ignore[arg-type]
