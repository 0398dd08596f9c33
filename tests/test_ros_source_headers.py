"""What the live source reads from the messages' headers (its callbacks fed directly, a stand-in node for the clock
and the log, no ROS graph): the stamp of a skeleton array that starts with a DELETEALL, the output frame_id (the
paired frames', not a dropped image's), and one warning when depth is in another frame than colour."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")

from rclpy.serialization import serialize_message
from ros_support import StandInNode

from ocular_skill.types import CameraIntrinsics

pytestmark = pytest.mark.ros

MS = 1_000_000
T = 1_700_000_000 * 1_000_000_000  # a camera and a tracker on the system clock
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)
COLOUR_FRAME = "camera_color_optical_frame"


def make_source(skeleton_source: str = "markers") -> tuple[Any, StandInNode]:
    from ocular_skill.config import OcularConfig
    from ocular_skill.ros.source import RosFrameSource

    source = RosFrameSource(OcularConfig(), skeleton_source=skeleton_source)
    node = StandInNode()
    source.node = node  # not attach(): no callback group, no subscriptions
    return source, node


def feed(source: Any, stamp_ns: int, colour_frame: str = COLOUR_FRAME, depth_frame: str = COLOUR_FRAME) -> None:
    from ocular_skill.messages import camera_info_message, color_message, depth_message, python_message_class

    f, rng = python_message_class, np.random.default_rng(stamp_ns // MS)
    source._on_camera_info(camera_info_message(f, K, stamp_ns, colour_frame))
    source._on_depth(depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), stamp_ns, depth_frame))
    source._on_color(color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), stamp_ns, colour_frame))


def cleared_body(stamp_ns: int) -> bytes:
    """A serialised body array that starts with a DELETEALL marker, its header left at 0 (the RViz habit)."""
    from robust_scene import person
    from visualization_msgs.msg import Marker

    from ocular_skill.messages import marker_array_message, python_message_class

    arr = marker_array_message(python_message_class, [person(1.2, stamp_ns / 1e9)], stamp_ns, "depth_camera_link")
    arr.markers.insert(0, Marker(action=Marker.DELETEALL))
    return serialize_message(arr)


def test_an_array_that_starts_with_a_deleteall_is_stamped_by_its_body():
    """The reviewer's case: read as stamped 0, the arrays at t, t+33 and t+66 ms all waited as "at or before" the
    frame stamped t, which then decoded only the t+66 ms one (a future skeleton: no skeleton for the frame), and the
    topic's statistics took stamp 0 for 1.7e9 s of clock offset (a false "another time base" warning)."""
    source, node = make_source()
    for i in range(3):  # the tracker's arrays come before the camera's frame stamped t
        node.now_ns = T + i * 33 * MS
        source._on_raw_markers(cleared_body(T + i * 33 * MS))
    feed(source, T)
    frame, skeleton = source.latest()
    assert frame is not None and frame.stamp == T / 1e9
    assert skeleton is not None and skeleton.stamp == T / 1e9
    assert source._sync.skeletons.stamps == [T]  # the later two wait for a later frame: not decoded for this one
    assert [w[2] for w in source._raw_markers] == [T + 33 * MS, T + 66 * MS]
    for i in range(3, 200):  # 6.6 s of arrays stamped on the node's clock
        node.now_ns = T + i * 33 * MS
        source._on_raw_markers(cleared_body(T + i * 33 * MS))
    assert source.stats["skeleton"].clock_offset() is None
    source._warn_clock_offsets(node.now_ns * 1e-9)
    assert not any("time base" in w or "clock" in w for w in node.warnings), node.warnings


def test_the_output_frame_id_is_the_paired_frames_not_a_dropped_or_waiting_images():
    """The reviewer's case: a mono8 image from another camera on the colour topic (dropped) re-labelled the markers
    and object_position of the frames in use."""
    from ocular_skill.messages import color_message, python_message_class

    source, _node = make_source("depth")
    feed(source, T)
    assert source.latest()[0] is not None and source.frame_id == COLOUR_FRAME
    mono = color_message(python_message_class, np.zeros((6, 8, 3), np.uint8), T + 33 * MS, "ir_camera_optical_frame")
    mono.encoding, mono.step, mono.data = "mono8", 8, bytes(48)
    source._guard("colour", source._on_color)(mono)
    assert dict(source.stats["colour"].dropped) == {"unsupported colour encoding 'mono8'": 1}
    assert source.frame_id == COLOUR_FRAME
    waiting = color_message(python_message_class, np.zeros((6, 8, 3), np.uint8), T + 66 * MS, "other_optical_frame")
    source._on_color(waiting)  # valid, but no depth for it yet: not a frame
    assert source.frame_id == COLOUR_FRAME


@pytest.mark.parametrize(("depth_frame", "warned"), [
    ("camera_depth_optical_frame", True), (COLOUR_FRAME, False), (f"cam1/{COLOUR_FRAME}", False), ("", False)],
    ids=["unregistered", "registered", "tf-prefix", "unnamed"])
def test_depth_in_another_frame_than_colour_warns_once_and_is_paired(depth_frame, warned):
    """The reviewer's case: a RealSense with align_depth off (both 640x480, depth in camera_depth_optical_frame) was
    paired silently, so the 3D ROI read depth from the wrong pixels."""
    source, node = make_source("depth")
    for i in range(5):
        feed(source, T + i * 33 * MS, depth_frame=depth_frame)
    assert source.frames == 5
    said = [w for w in node.warnings if "depth must be registered" in w]
    assert len(said) == (1 if warned else 0), node.warnings
    if warned:
        assert said[0].startswith(f"{source.topics['colour']}, {source.topics['depth']}: depth images are in frame "
                                  f"'{depth_frame}', colour images in '{COLOUR_FRAME}'")
        assert "aligned_depth_to_color" in said[0]
